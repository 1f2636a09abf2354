"""Aspect-preserving resize plus padding to a multiple, with the exact inverse to the native grid.

Networks take sides that are multiples of 32 (UNet++) or 16 (DeepLabV3+); metrics in mm need the
prediction back on the native pixel grid. ``Letterbox`` does both directions.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class LetterboxParams:
    native_shape: tuple[int, int]
    resized_shape: tuple[int, int]
    padded_shape: tuple[int, int]
    pad_top: int
    pad_left: int

    @property
    def scale(self) -> tuple[float, float]:
        """(row, col) scale from native to resized pixels."""
        return self.resized_shape[0] / self.native_shape[0], self.resized_shape[1] / self.native_shape[1]

    def to_native_points(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Map network-grid pixel coordinates to native ones (pixel centres)."""
        sy, sx = self.scale
        return (np.asarray(rows) - self.pad_top + 0.5) / sy - 0.5, (np.asarray(cols) - self.pad_left + 0.5) / sx - 0.5

    def to_network_points(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        sy, sx = self.scale
        return (np.asarray(rows) + 0.5) * sy - 0.5 + self.pad_top, (np.asarray(cols) + 0.5) * sx - 0.5 + self.pad_left


class Letterbox:
    """Resize to fit ``size`` (rows, cols) keeping the aspect ratio, then pad to a multiple.

    ``size=None`` keeps the native resolution and only pads.
    """

    def __init__(self, size: tuple[int, int] | None = None, multiple: int = 32):
        if multiple < 1:
            raise ValueError(f"multiple must be >= 1, got {multiple}")
        self.size = tuple(int(v) for v in size) if size is not None else None
        self.multiple = int(multiple)

    def params(self, native_shape: tuple[int, int]) -> LetterboxParams:
        h, w = int(native_shape[0]), int(native_shape[1])
        if self.size is None:
            rh, rw = h, w
            box = (h, w)
        else:
            s = min(self.size[0] / h, self.size[1] / w)
            rh, rw = max(int(round(h * s)), 1), max(int(round(w * s)), 1)
            box = self.size
        m = self.multiple
        ph, pw = -(-max(box[0], rh) // m) * m, -(-max(box[1], rw) // m) * m
        return LetterboxParams((h, w), (rh, rw), (ph, pw), (ph - rh) // 2, (pw - rw) // 2)

    def resize(self, img: np.ndarray, p: LetterboxParams, nearest: bool = False) -> np.ndarray:
        if p.resized_shape == p.native_shape:
            return img
        interp = cv2.INTER_NEAREST if nearest else cv2.INTER_AREA
        return cv2.resize(img, (p.resized_shape[1], p.resized_shape[0]), interpolation=interp)

    @staticmethod
    def pad(img: np.ndarray, p: LetterboxParams, value: float = 0) -> np.ndarray:
        bottom = p.padded_shape[0] - p.resized_shape[0] - p.pad_top
        right = p.padded_shape[1] - p.resized_shape[1] - p.pad_left
        if not (p.pad_top or bottom or p.pad_left or right):
            return img
        return cv2.copyMakeBorder(img, p.pad_top, bottom, p.pad_left, right, cv2.BORDER_CONSTANT, value=value)

    @staticmethod
    def to_native(pred: np.ndarray, p: LetterboxParams, nearest: bool = True) -> np.ndarray:
        """Crop the padding from a network-grid map and resize it back to the native grid."""
        crop = pred[p.pad_top : p.pad_top + p.resized_shape[0], p.pad_left : p.pad_left + p.resized_shape[1]]
        if p.resized_shape == p.native_shape:
            return crop
        interp = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
        out = cv2.resize(crop.astype(np.float32) if crop.dtype == bool else crop,
                         (p.native_shape[1], p.native_shape[0]), interpolation=interp)
        return out > 0.5 if pred.dtype == bool else out
