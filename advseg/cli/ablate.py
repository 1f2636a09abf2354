"""``scripts/ablate.py`` and ``scripts/report.py``: a suite of training runs and its table
(:func:`advseg.jobs.suite.run_suite`; :func:`advseg.report.table.write_report`)."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from ..config import strip_overrides, to_dict
from ..jobs.launcher import LauncherConfig
from ..jobs.suite import load_suite, run_suite
from ..report.table import write_report

ABLATE_KEYS = ("suite", "report_dir", "task_name", "paths.output_dir", "only", "launcher", "report_only")


def ablate(cfg: DictConfig, task_overrides: list[str] | None = None) -> dict:
    """Every (row, seed) as a job through ``launcher``; the table once every job is evaluated."""
    if task_overrides is None:
        from hydra.core.hydra_config import HydraConfig

        task_overrides = list(HydraConfig.get().overrides.task)
    user = strip_overrides(task_overrides, ABLATE_KEYS)
    launcher = LauncherConfig.from_dict(to_dict(cfg.get("launcher")))
    suite = load_suite(str(cfg.suite))
    return run_suite(suite, Path(cfg.paths.output_dir), user, launcher, Path(cfg.paths.data_dir), to_dict(cfg.get("sim")),
                     list(cfg.get("only") or []), Path(cfg.report_dir) if cfg.get("report_dir") else None,
                     bool(cfg.get("report_only")))


def report(cfg: DictConfig) -> dict:
    out = Path(cfg.paths.output_dir)
    tables = write_report(Path(cfg.runs), out, order=list(cfg.get("order") or []) or None, baseline=cfg.get("baseline"))
    print(tables["md"])
    return tables
