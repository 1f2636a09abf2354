"""Intensity normalisation of a frame: one definition for training, inference and pretraining.

It imports neither Lightning nor albumentations, so a deployed model loads only what inference needs.
"""

from __future__ import annotations

from typing import Callable

import cv2
import numpy as np

from .format import full_scale, to_unit_float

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


def normalise_resized(img: np.ndarray, mode: str, resize: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """``resize(normalise(img, mode))`` for an averaging ``resize`` (weights summing to one, e.g. INTER_AREA).

    ``unit`` and ``minmax`` are one affine map per frame, so they commute with such a resize: the map runs
    on the small frame (equal to float rounding) and the extremes come from the integer frame, about
    5 ms less per 1080 x 860 frame than normalising every native pixel. ``zscore`` does not commute."""
    if mode not in ("unit", "minmax") or img.ndim != 2 or img.dtype not in (np.uint8, np.uint16):
        return resize(normalise(img, mode))
    if mode == "unit":
        lo, hi = 0.0, full_scale(img.dtype)
    else:
        lo, hi = cv2.minMaxLoc(img)[:2]
    small = resize(img.astype(np.float32))
    if hi <= lo:
        return np.zeros_like(small)
    return (small - np.float32(lo)) * np.float32(1.0 / (hi - lo))
