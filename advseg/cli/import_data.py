"""``scripts/import_data.py``: recordings and annotations -> a dataset folder
(:func:`advseg.data.importers.pipeline.import_recordings`), then the checker's summary."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from ..data.check import check_dataset
from ..data.importers.pipeline import ImportRequest, import_recordings


def import_data(cfg: DictConfig) -> Path:
    """Import ``cfg.src`` into ``cfg.out``; returns the dataset folder."""
    out = import_recordings(ImportRequest.from_config(cfg))
    print(check_dataset(out).format_summary())
    return out
