"""A recording with a reference outline burnt into a copy of it -> an evaluation-only dataset.

The shared real recording comes in two copies: the raw screen capture, and a cropped, scaled copy
with another network's needle outline drawn in red. Each frame the copy outlines becomes

- the raw recording's own frame (so no trace of the drawn outline is in the image; inpainting the
  red stroke leaves a smooth band along the needle that a model could mark);
- a reference mask: the region the red outline's centre line encloses (the convex hull of its
  strokes, which stays closed where video compression broke the stroke: a needle's outline is a
  thin convex band; less half the stroke's width, measured as red pixels per hull perimeter),
  without the small closed circle some frames draw at the tip, mapped onto the raw frame by the
  copy's registration (:func:`register_recordings`, template matching).

Frames without an outline are skipped: the other network not finding a needle does not mean there
is none. The pixel spacing is read off the raw frames' depth ruler (:func:`ruler_spacing_mm`).
Never train on these frames.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..format import ImportedFrame, write_dataset
from .sources import SourceError, _video_frames

RED_MIN = 40  # red minus the larger of green and blue: the outline after H.264's chroma blur
MERGE_PX = 6  # stroke pieces closer than this belong to one outline
TIP_MAX_PX = 20  # a closed circle no longer than this, and roundish, marks the tip: not the needle
MIN_OUTLINE_PX = 30  # fewer red pixels than this in a frame: no outline


@dataclass(frozen=True)
class Registration:
    """``raw = (copy + (dx, dy)) / scale``, and the template match's normalised correlation."""

    scale: float
    dx: float
    dy: float
    score: float


def redness(bgr: np.ndarray) -> np.ndarray:
    """Red minus the larger of green and blue, per pixel (int16)."""
    b, g, r = (bgr[..., i].astype(np.int16) for i in range(3))
    return r - np.maximum(g, b)


def outline_mask(bgr: np.ndarray) -> np.ndarray | None:
    """The filled reference outline of one colour frame, or ``None`` when it holds no outline."""
    red = (redness(bgr) > RED_MIN).astype(np.uint8)
    if int(red.sum()) < MIN_OUTLINE_PX:
        return None
    # Pieces of one broken stroke are grouped by dilating, then each group's own red pixels are kept.
    grown = cv2.dilate(red, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (MERGE_PX, MERGE_PX)))
    n, labels = cv2.connectedComponents(grown, connectivity=8)
    best, best_len = None, 0.0
    for k in range(1, n):
        ys, xs = np.nonzero((labels == k) & (red > 0))
        if len(xs) < 3:
            continue
        pts = np.column_stack([xs, ys]).astype(np.float32)
        (_, _), (w, h), _ = cv2.minAreaRect(pts)
        long_side, short_side = max(w, h), max(min(w, h), 1.0)
        if long_side <= TIP_MAX_PX and long_side / short_side < 2.0:
            continue  # the tip circle
        if long_side > best_len:
            best, best_len = pts, long_side
    if best is None:
        return None
    hull = cv2.convexHull(best)
    mask = np.zeros(red.shape, np.uint8)
    cv2.fillConvexPoly(mask, hull.astype(np.int32), 1)
    # The hull reaches the stroke's outer edge; the outline is its centre line. A thin stroke of
    # width t along the length L of the hull's edge that it covers holds about t * L pixels.
    edge = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0][0][:, 0]
    near = cv2.dilate(red, np.ones((5, 5), np.uint8))[edge[:, 1], edge[:, 0]] > 0
    stroke = len(best) / max(cv2.arcLength(hull, True) * float(near.mean()), 1.0)
    inside = cv2.distanceTransform(np.pad(mask, 1), cv2.DIST_L2, 5)[1:-1, 1:-1] > stroke / 2
    return inside if inside.any() else None  # a stroke that encloses nothing is no outline


def ruler_spacing_mm(frame: np.ndarray, tick_mm: float = 2.0, band: tuple[int, int] | None = None) -> float:
    """Pixel spacing (mm) from a depth ruler of bright dots ``tick_mm`` apart down one column band.

    ``band`` is the column range holding the dots (default: the brightest narrow column band in the
    right tenth of the frame, where scanners draw it).
    """
    grey = frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    h, w = grey.shape
    if band is None:
        right = grey[:, int(0.9 * w):].astype(np.float64)
        centre = int(0.9 * w) + int(np.argmax((right > 200).sum(0)))
        band = (max(centre - 8, 0), min(centre + 9, w))
    column = grey[:, band[0]:band[1]].max(1)
    rows = np.nonzero(column > 200)[0]
    if len(rows) < 2:
        raise SourceError("no depth ruler found: fewer than two bright dots in the ruler's column band")
    centres = np.array([g.mean() for g in np.split(rows, np.nonzero(np.diff(rows) > 3)[0] + 1)])
    if len(centres) < 3:
        raise SourceError(f"no depth ruler found: {len(centres)} dot(s) in the ruler's column band")
    return float(tick_mm / np.median(np.diff(centres)))


def register_copy(raw: np.ndarray, copy: np.ndarray, scales: np.ndarray | None = None) -> Registration:
    """Where a cropped, resized copy of a frame lies in the original, by template matching.

    The central half of ``copy`` is searched for in the original resized by each candidate scale
    (default 0.30-0.70 in steps of 0.0025); ``raw = (copy + offset) / scale``.
    """
    raw_g = raw if raw.ndim == 2 else cv2.cvtColor(raw, cv2.COLOR_BGR2GRAY)
    copy_g = copy if copy.ndim == 2 else cv2.cvtColor(copy, cv2.COLOR_BGR2GRAY)
    h, w = copy_g.shape
    y0, x0 = h // 4, w // 4
    tpl = copy_g[y0: 3 * h // 4, x0: 3 * w // 4]
    best = Registration(float("nan"), 0.0, 0.0, -1.0)
    for s in (np.arange(0.30, 0.70, 0.0025) if scales is None else np.atleast_1d(scales)):
        r = cv2.resize(raw_g, None, fx=float(s), fy=float(s), interpolation=cv2.INTER_AREA)
        if r.shape[0] < tpl.shape[0] or r.shape[1] < tpl.shape[1]:
            continue
        _, score, _, (lx, ly) = cv2.minMaxLoc(cv2.matchTemplate(r, tpl, cv2.TM_CCOEFF_NORMED))
        if score > best.score:
            best = Registration(float(s), float(lx - x0), float(ly - y0), float(score))
    return best


def register_recordings(raw: list[np.ndarray], copy: list[np.ndarray], samples: int = 9) -> Registration:
    """One registration for a whole copy (grey frames of both videos): the scale from its middle
    frame, the offset as the median over ``samples`` frames (the same frame index in both)."""
    n = min(len(raw), len(copy))
    mid = n // 2
    scale = register_copy(raw[mid], copy[mid]).scale
    regs = [register_copy(raw[i], copy[i], np.array([scale])) for i in np.linspace(0, n - 1, samples).astype(int)]
    return Registration(scale, float(np.median([r.dx for r in regs])), float(np.median([r.dy for r in regs])),
                        float(np.median([r.score for r in regs])))


def _frames(path: str | Path, grey: bool) -> list[np.ndarray]:
    return [fr.image for fr in _video_frames(Path(path), grey)]


def to_raw(mask: np.ndarray, reg: Registration, raw_shape: tuple[int, int]) -> np.ndarray:
    """A mask drawn on the copy, mapped onto the original frame's pixels."""
    m = np.array([[1 / reg.scale, 0, reg.dx / reg.scale], [0, 1 / reg.scale, reg.dy / reg.scale]], np.float64)
    warped = cv2.warpAffine(mask.astype(np.float32), m, (raw_shape[1], raw_shape[0]), flags=cv2.INTER_LINEAR)
    return warped >= 0.5


def import_outlined(copy_video: str | Path, raw_video: str | Path, out: str | Path, overwrite: bool = False,
                    name: str = "outlined reference") -> Path:
    """Write the raw frames that the copy outlines, with the filled outlines as masks (evaluation only).

    The images are the raw recording's own frames, so no trace of the drawn outline is in them; the
    spacing is read off the raw frames' depth ruler.
    """
    raw, copy = _frames(raw_video, grey=True), _frames(copy_video, grey=False)  # each decoded once
    try:
        spacing = ruler_spacing_mm(raw[0])
    except SourceError as e:
        raise SourceError(f"{raw_video}: {e} (its first frame)") from None
    reg = register_recordings(raw, [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in copy])
    stem = Path(raw_video).stem

    def frames():
        for i, bgr in enumerate(copy):
            mask = outline_mask(bgr) if i < len(raw) else None
            if mask is not None:
                yield f"{stem}_f{i:05d}", ImportedFrame(raw[i], to_raw(mask, reg, raw[i].shape), {"sweep": stem, "frame": i})

    info = {"pixel_spacing_mm": [spacing, spacing], "name": name, "evaluation_only": True,
            "reference": {"outlines": Path(copy_video).name, "scale": reg.scale, "offset_px": [reg.dx, reg.dy],
                          "match_score": reg.score},
            "description": f"frames of {Path(raw_video).name} with the filled outlines of {Path(copy_video).name}; "
                           f"another network's output, not expert ground truth; never train on it"}
    return write_dataset(Path(out), frames(), info, overwrite=overwrite)
