"""``scripts/tune.py``: an Optuna study whose trials are ordinary training runs (:func:`advseg.jobs.tuning.run_tune`)."""

from __future__ import annotations

from omegaconf import DictConfig

from ..jobs.tuning import run_tune


def tune(cfg: DictConfig, task_overrides: list[str] | None = None) -> dict:
    """The study; ``task_overrides`` default to the command line's."""
    if task_overrides is None:
        from hydra.core.hydra_config import HydraConfig

        task_overrides = list(HydraConfig.get().overrides.task)
    return run_tune(cfg, task_overrides)
