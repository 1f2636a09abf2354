"""``scripts/check_data.py``: validate a dataset folder; non-zero exit with every problem listed."""

from __future__ import annotations

import json
from pathlib import Path

from omegaconf import DictConfig

from ..data.check import CheckReport, check_dataset


def check_data(cfg: DictConfig) -> CheckReport:
    rep = check_dataset(cfg.root)
    print(rep.format_summary())
    if cfg.get("report"):
        path = Path(cfg.report)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"root": str(rep.root), "ok": rep.ok, "problems": rep.problems,
                                    "summary": rep.summary}, indent=2))
    return rep
