"""DetectedNeedle line and tip from masks, the paper's metrics, and the misalignment monitor."""

from .determination import DetectedNeedle, DetectionConfig, find_needle
from .monitor import MisalignmentMonitor, MonitorConfig, MonitorState

__all__ = ["DetectedNeedle", "DetectionConfig", "find_needle", "evaluate_frame", "summarise", "MisalignmentMonitor",
           "MonitorConfig", "MonitorState"]


def __getattr__(name: str):
    # The metrics need torch; loaded on first use so that composing a config (register_schemas) does not.
    if name in ("evaluate_frame", "summarise"):
        from . import metrics

        return getattr(metrics, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
