"""Intensity normalisation of a frame: one definition for training, inference and pretraining.

It imports neither Lightning nor albumentations, so a deployed model loads only what inference needs.
"""

from __future__ import annotations

from typing import Callable

import cv2
import numpy as np

from .format import full_scale, to_unit_float

NORMALISATIONS = ("minmax", "unit", "zscore", "clahe")

# CLAHE as OpenCV's documentation and most ultrasound pipelines use it; fixed, not fitted to any test set.
CLAHE_CLIP, CLAHE_TILES = 2.0, (8, 8)


def normalise(img: np.ndarray, mode: str) -> np.ndarray:
    """Intensity normalisation at the frame's own size: ``unit`` (by bit depth), ``minmax`` (per image, the
    paper's) or ``zscore``; ``clahe`` is ``minmax`` here and adds :func:`at_input_size` after the resize."""
    x = to_unit_float(img)
    if mode == "unit":
        return x
    if mode in ("minmax", "clahe"):
        lo, hi = float(x.min()), float(x.max())
        return (x - lo) / (hi - lo) if hi > lo else np.zeros_like(x)
    if mode == "zscore":
        return (x - x.mean()) / (x.std() + 1e-6)
    raise ValueError(f"normalise must be one of {NORMALISATIONS}, got '{mode}'")


def at_input_size(x: np.ndarray, mode: str) -> np.ndarray:
    """The part of ``mode`` that runs on the frame as the network sees it (resized, before padding).

    ``clahe``: contrast-limited adaptive histogram equalisation of the min-max frame (8 x 8 tiles, clip
    limit 2, on 256 grey levels), so a structure is judged against its neighbourhood rather than the
    frame's brightest echo; at the input size, so the tiles cover the same anatomy for every native size.
    Every other mode returns ``x`` unchanged."""
    if mode != "clahe":
        return x
    grey = np.clip(np.rint(x * 255.0), 0, 255).astype(np.uint8)
    out = cv2.createCLAHE(clipLimit=CLAHE_CLIP, tileGridSize=CLAHE_TILES).apply(grey)
    return out.astype(np.float32) * np.float32(1.0 / 255.0)


def normalise_resized(img: np.ndarray, mode: str, resize: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """``at_input_size(resize(normalise(img, mode)))`` for an averaging ``resize`` (weights summing to one,
    e.g. INTER_AREA).

    ``unit`` and ``minmax`` are one affine map per frame, so they commute with such a resize: the map runs
    on the small frame (equal to float rounding) and the extremes come from the integer frame, about
    5 ms less per 1080 x 860 frame than normalising every native pixel. ``zscore`` does not commute."""
    return at_input_size(_resized(img, mode, resize), mode)


def _resized(img: np.ndarray, mode: str, resize: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """``resize(normalise(img, mode))``, the affine map after the resize where it commutes with it."""
    if mode not in ("unit", "minmax", "clahe") or img.ndim != 2 or img.dtype not in (np.uint8, np.uint16):
        return resize(normalise(img, mode))
    if mode == "unit":
        lo, hi = 0.0, full_scale(img.dtype)
    else:
        lo, hi = cv2.minMaxLoc(img)[:2]
    small = resize(img.astype(np.float32))
    if hi <= lo:
        return np.zeros_like(small)
    return (small - np.float32(lo)) * np.float32(1.0 / (hi - lo))
