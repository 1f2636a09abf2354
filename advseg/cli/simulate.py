"""``scripts/simulate.py``: write a simulated dataset in the AdvSeg folder format."""

from __future__ import annotations

import logging
from pathlib import Path

from omegaconf import DictConfig

from ..config import to_dict
from ..data.check import check_dataset
from ..sim import SimConfig, simulate_dataset

log = logging.getLogger(__name__)


def simulate(cfg: DictConfig) -> Path:
    """Simulate ``cfg.n_sweeps`` sweeps into ``cfg.out`` and print the checker's summary."""
    sim = SimConfig.from_dict(to_dict(cfg.sim))
    out = simulate_dataset(
        cfg.out,
        sim,
        n_sweeps=int(cfg.n_sweeps),
        frames_per_sweep=int(cfg.frames_per_sweep),
        image_size=tuple(cfg.image_size),
        seed=int(cfg.seed),
        mode=str(cfg.mode),
        name=str(cfg.name),
        overwrite=bool(cfg.overwrite),
        composite_fraction=float(cfg.get("composite_fraction", 0.0)),
    )
    if cfg.get("check", True):
        rep = check_dataset(out)
        print(rep.format_summary())
        rep.raise_if_failed()
    return out
