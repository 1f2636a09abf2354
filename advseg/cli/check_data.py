"""``scripts/check_data.py``: validate a dataset folder; non-zero exit with every problem listed."""

from __future__ import annotations

import sys
from pathlib import Path

from omegaconf import DictConfig

from ..data.check import CheckReport, check_dataset
from ..data.format import write_template
from ..jsonio import write_json


def check_data(cfg: DictConfig) -> CheckReport | None:
    """Print the checker's summary (and write ``report=`` JSON); exit 1 when the folder has problems."""
    if cfg.get("write_template"):
        path = write_template(Path(cfg.root))
        print(f"wrote {path}: set pixel_spacing_mm (row, col in mm), then run this check again")
        return None
    rep = check_dataset(cfg.root)
    print(rep.format_summary())
    if cfg.get("report"):
        path = Path(cfg.report)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json(path, {"root": str(rep.root), "ok": rep.ok, "problems": rep.problems, "summary": rep.summary})
    if not rep.ok:
        sys.exit(1)
    return rep
