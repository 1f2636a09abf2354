"""The evaluation engine: a model (or predicted masks) against a dataset's masks, the paper's metrics."""

from .engine import EvalRequest, draw_overlay, evaluate, select_ids

__all__ = ["EvalRequest", "draw_overlay", "evaluate", "select_ids"]
