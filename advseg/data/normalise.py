"""Intensity normalisation of a frame: one definition for training, inference and pretraining.

It imports neither Lightning nor albumentations, so a deployed model loads only what inference needs.
"""

from __future__ import annotations

import numpy as np

from .format import to_unit_float

NORMALISATIONS = ("minmax", "unit", "zscore")


def normalise(img: np.ndarray, mode: str) -> np.ndarray:
    """Intensity normalisation: ``unit`` (by bit depth), ``minmax`` (per image, the paper's) or ``zscore``."""
    x = to_unit_float(img)
    if mode == "unit":
        return x
    if mode == "minmax":
        lo, hi = float(x.min()), float(x.max())
        return (x - lo) / (hi - lo) if hi > lo else np.zeros_like(x)
    if mode == "zscore":
        return (x - x.mean()) / (x.std() + 1e-6)
    raise ValueError(f"normalise must be one of {NORMALISATIONS}, got '{mode}'")
