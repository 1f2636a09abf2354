"""The imaging region of a B-mode frame: find the ultrasound field inside a screen capture.

Screen captures put the image inside flat margins (black or grey) with UI text, depth-ruler ticks
and a grey-scale bar. The field is the one large *textured* rectangle: speckle varies from pixel
to pixel, margins do not, and UI marks are too small or too sparse to survive a morphological
opening. :func:`find_imaging_region` returns a :class:`CropBox`, which crops a frame and maps
masks and points back to the full frame exactly.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import cv2
import numpy as np

CROP_MODES = ("none", "auto")


@dataclass(frozen=True)
class CropBox:
    """Rows ``top .. top + height`` and columns ``left .. left + width`` of a frame of ``full_shape``."""

    top: int
    left: int
    height: int
    width: int
    full_shape: tuple[int, int]

    @classmethod
    def whole(cls, shape: tuple[int, ...]) -> CropBox:
        return cls(0, 0, int(shape[0]), int(shape[1]), (int(shape[0]), int(shape[1])))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CropBox:
        return cls(int(d["top"]), int(d["left"]), int(d["height"]), int(d["width"]), tuple(int(v) for v in d["full_shape"]))

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["full_shape"] = list(self.full_shape)
        return d

    @property
    def is_whole(self) -> bool:
        """The box is the whole frame (cropping and uncropping change nothing)."""
        return self.top == 0 and self.left == 0 and (self.height, self.width) == tuple(self.full_shape)

    @property
    def slices(self) -> tuple[slice, slice]:
        return slice(self.top, self.top + self.height), slice(self.left, self.left + self.width)

    def crop(self, a: np.ndarray) -> np.ndarray:
        return a[self.slices]

    def uncrop(self, a: np.ndarray, fill: float = 0) -> np.ndarray:
        """Place a cropped array back into a full frame (``fill`` outside the box)."""
        if a.shape[:2] != (self.height, self.width):
            raise ValueError(f"uncrop: expected {self.height} x {self.width}, got {a.shape[0]} x {a.shape[1]}")
        out = np.full(self.full_shape + a.shape[2:], fill, dtype=a.dtype)
        out[self.slices] = a
        return out

    def to_full(self, row: float, col: float) -> tuple[float, float]:
        """A (row, col) in the crop as a (row, col) in the full frame."""
        return row + self.top, col + self.left


def _texture(img: np.ndarray) -> np.ndarray:
    """Pixels whose 3 x 3 neighbourhood varies: speckle yes, flat margins no."""
    g = img.astype(np.float32)
    mean = cv2.blur(g, (3, 3))
    sq = cv2.blur(g * g, (3, 3))
    return np.sqrt(np.maximum(sq - mean * mean, 0)) > 1.0


def _extent(frac: np.ndarray, start: int, gap: float, run: int, narrow: int) -> tuple[int, int]:
    """First and last textured index around ``start``, ignoring flat runs shorter than ``run``.

    The walk stops at ``run`` consecutive flat entries (``frac < gap``), a margin; segments
    narrower than ``narrow`` beyond a short flat gap at either end are UI (ticks, grey-scale
    bar) next to the field, and are dropped.
    """
    ends = []
    for step in (-1, +1):
        i, last, flat = start, start, 0
        while 0 <= i + step < len(frac) and flat < run:
            i += step
            flat, last = (flat + 1, last) if frac[i] < gap else (0, i)
        ends.append(last)
    lo, hi = ends
    textured = frac[lo:hi + 1] >= gap
    # Segments of textured entries separated by flat runs of two or more.
    edges = np.flatnonzero(np.diff(np.concatenate([[0], textured.astype(int), [0]])))
    segs = [[a, b - 1] for a, b in zip(edges[::2], edges[1::2])]
    merged = [segs[0]]
    for a, b in segs[1:]:
        if a - merged[-1][1] - 1 < 2:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    while len(merged) > 1 and merged[0][1] - merged[0][0] + 1 < narrow and not merged[0][0] <= start - lo <= merged[0][1]:
        merged.pop(0)
    while len(merged) > 1 and merged[-1][1] - merged[-1][0] + 1 < narrow and not merged[-1][0] <= start - lo <= merged[-1][1]:
        merged.pop()
    return lo + merged[0][0], lo + merged[-1][1]


def find_imaging_region(img: np.ndarray, min_fraction: float = 0.15, thr: float = 0.5, gap: float = 0.02) -> CropBox:
    """The ultrasound field of a grayscale frame; the whole frame when no margin is found.

    A rough field, the largest connected region where at least ``thr`` of the pixels are
    textured after an opening with a kernel about 1/30 of the frame (text, ticks and thin lines
    vanish), gives the rows/columns to measure and the most textured row and column to start
    from. Each edge walks outwards until a run of about 1/90 of the frame of flat rows/columns
    (under ``gap`` textured): a margin. A few black rows of tissue inside do not stop the walk;
    narrow UI elements just outside the field (ticks, a grey-scale bar) are dropped.
    """
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.shape[2] == 3 else img[..., 0]
    h, w = img.shape[:2]
    tex = _texture(img)
    k = max(3, int(round(min(h, w) / 30)))
    dense = (cv2.blur(tex.astype(np.float32), (k, k)) >= thr).astype(np.uint8)  # speckle has dark holes
    opened = cv2.morphologyEx(dense, cv2.MORPH_OPEN, np.ones((k, k), np.uint8))
    n, _, stats, _ = cv2.connectedComponentsWithStats(opened, connectivity=4)
    if n <= 1:
        return CropBox.whole(img.shape)
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x, y, bw, bh, area = stats[best]
    if area < min_fraction * h * w:
        return CropBox.whole(img.shape)
    inner_r = slice(y + bh // 4, y + bh - bh // 4)
    inner_c = slice(x + bw // 4, x + bw - bw // 4)
    row_frac, col_frac = tex[:, inner_c].mean(axis=1), tex[inner_r, :].mean(axis=0)
    # Start from the most textured band about k wide, not the single most textured row or column: a
    # few noisy lines at the frame's edge (video encoders leave them) would otherwise win.
    band = np.ones(k) / k
    mid_r = y + int(np.argmax(np.convolve(row_frac, band, "same")[y:y + bh]))
    mid_c = x + int(np.argmax(np.convolve(col_frac, band, "same")[x:x + bw]))
    run = max(3, k // 3)
    top, bottom = _extent(row_frac, mid_r, gap, run, 3 * k)
    left, right = _extent(col_frac, mid_c, gap, run, 3 * k)
    # A 3 x 3 window marks the first margin pixel next to the field as textured too.
    top, left = top + (top > 0), left + (left > 0)
    bottom, right = bottom - (bottom < h - 1), right - (right < w - 1)
    return CropBox(int(top), int(left), int(bottom - top + 1), int(right - left + 1), (h, w))
