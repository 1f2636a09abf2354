"""Is a predicted mask shaped like a needle? The gate for pseudo-labels in self-training.

A mask passes when it is one thin straight needle: the parts needle determination joins into one
needle (collinear pieces of a shaft the model broke up, :func:`advseg.needle.determination.needle_parts`)
and no other part (after noise), with gaps along it of at most ``max_gap_share`` of its length, of a
length and a mean width within limits, whose centre line stays close to its fitted line, at an
insertion angle within range, and not parallel to the tissue layers around it (a model that marks
a bright fascia produces a straight thin part too, lying along the layers beside it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from ..geometry import fit_line, orientation_diff_deg
from .determination import DetectionConfig, needle_parts


@dataclass
class ShapeLimits:
    """Limits of a needle-shaped mask, in mm and degrees (angles from the image's horizontal)."""

    min_length_mm: float = 5.0
    max_length_mm: float = 80.0
    max_width_mm: float = 2.5  # mean width: area / length
    max_bend_mm: float = 0.5  # RMS distance of the centre line from the fitted line
    angle_range_deg: tuple[float, float] = (3.0, 70.0)  # insertion angle below the horizontal, either side
    min_layer_angle_deg: float = 6.0  # the layers around it must differ by at least this much in orientation
    layer_ring_mm: tuple[float, float] = (1.5, 6.0)  # the ring around the part where the layers are measured
    min_layer_coherence: float = 0.3  # below it the ring has no dominant layer orientation
    min_area_px: int = 8  # smaller parts are noise
    max_gap_share: float = 0.5  # of the needle's length, the stretches between its collinear parts


@dataclass
class ShapeResult:
    ok: bool
    reasons: list[str] = field(default_factory=list)  # one line per failed rule
    failed: list[str] = field(default_factory=list)  # failed rules: parts gaps length width bend angle layers
    length_mm: float = 0.0
    width_mm: float = 0.0
    bend_mm: float = 0.0
    angle_deg: float = 0.0  # orientation in [0, 180) in mm, from +column towards +row
    layer_angle_deg: float | None = None
    layer_coherence: float = 0.0
    n_parts: int = 0  # collinear parts joined into the needle
    gap_share: float = 0.0


def _layer_orientation(image: np.ndarray, ring: np.ndarray, spacing: tuple[float, float]) -> tuple[float, float]:
    """Dominant orientation (degrees in mm, [0, 180)) and coherence of the structures in ``ring``.

    The structure tensor's main eigenvector is the dominant gradient direction; layers lie across it.
    """
    img = cv2.GaussianBlur(image.astype(np.float32), (0, 0), 1.5)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1) / spacing[0]
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0) / spacing[1]
    w = ring.astype(np.float32)
    jxx, jyy, jxy = float((gx * gx * w).sum()), float((gy * gy * w).sum()), float((gx * gy * w).sum())
    tr = jxx + jyy
    if tr <= 0:
        return 0.0, 0.0
    coherence = float(np.hypot(jxx - jyy, 2 * jxy) / tr)
    grad_deg = 0.5 * np.degrees(np.arctan2(2 * jxy, jxx - jyy))
    return float((grad_deg + 90.0) % 180.0), coherence


def check_needle_shape(mask: np.ndarray, image: np.ndarray, spacing: tuple[float, float] = (1.0, 1.0),
                       limits: ShapeLimits | None = None) -> ShapeResult:
    """Check one predicted mask against :class:`ShapeLimits`; every failed rule is listed in ``reasons``."""
    lim = limits or ShapeLimits()
    sr, sc = float(spacing[0]), float(spacing[1])
    kept, rest = needle_parts(mask, spacing, DetectionConfig(min_area_px=lim.min_area_px))
    if not kept or rest:
        why = "no part" if not kept else f"{len(rest)} part(s) off the needle's line (needs one needle alone)"
        return ShapeResult(False, [why], ["parts"], n_parts=len(kept))
    rows = np.concatenate([p["rc"][0] for p in kept])
    cols = np.concatenate([p["rc"][1] for p in kept])
    pts = np.column_stack([cols * sc, rows * sr])  # x, z in mm
    c, d = fit_line(pts)
    along = (pts - c) @ d
    across = (pts - c) @ np.array([-d[1], d[0]])
    length = float(along.max() - along.min()) + min(sr, sc)
    width = len(pts) * sr * sc / length
    # the centre line: the mean offset across the axis in bins one pixel long (empty bins: the gaps)
    bins = np.floor((along - along.min()) / min(sr, sc)).astype(int)
    count = np.bincount(bins)
    centre = np.bincount(bins, across) / np.maximum(count, 1)
    bend = float(np.sqrt(np.mean(centre[count > 0] ** 2)))
    gap_share = float((count == 0).mean())
    angle = float(np.degrees(np.arctan2(d[1], d[0])) % 180.0)
    res = ShapeResult(True, [], [], length, width, bend, angle, n_parts=len(kept), gap_share=gap_share)

    def fail(rule: str, why: str) -> None:
        res.failed.append(rule)
        res.reasons.append(why)

    if gap_share > lim.max_gap_share:
        fail("gaps", f"gaps cover {gap_share:.0%} of its length > {lim.max_gap_share:.0%}")
    if not lim.min_length_mm <= length <= lim.max_length_mm:
        fail("length", f"length {length:.1f} mm outside [{lim.min_length_mm:g}, {lim.max_length_mm:g}]")
    if width > lim.max_width_mm:
        fail("width", f"width {width:.2f} mm > {lim.max_width_mm:g}")
    if bend > lim.max_bend_mm:
        fail("bend", f"centre line {bend:.2f} mm off straight > {lim.max_bend_mm:g}")
    below = min(angle, 180.0 - angle)  # angle below the horizontal, entering from either side
    if not lim.angle_range_deg[0] <= below <= lim.angle_range_deg[1]:
        fail("angle", f"angle {below:.1f} deg outside the insertion range {list(lim.angle_range_deg)}")
    # the ring: pixels 1.5-6 mm from the part (distance transform, in the finer pixel size), in a crop around it
    step = min(sr, sc)
    r_in, r_out = (mm / step for mm in lim.layer_ring_mm)
    pad = int(np.ceil(r_out)) + 2
    r0, r1 = max(rows.min() - pad, 0), min(rows.max() + pad + 1, mask.shape[0])
    c0, c1 = max(cols.min() - pad, 0), min(cols.max() + pad + 1, mask.shape[1])
    outside = np.ones((r1 - r0, c1 - c0), np.uint8)
    outside[rows - r0, cols - c0] = 0
    dist = cv2.distanceTransform(outside, cv2.DIST_L2, 5)
    layer, coh = _layer_orientation(np.asarray(image)[r0:r1, c0:c1], (dist > r_in) & (dist <= r_out), spacing)
    res.layer_coherence = coh
    if coh >= lim.min_layer_coherence:
        res.layer_angle_deg = layer
        if orientation_diff_deg(angle, layer) < lim.min_layer_angle_deg:
            fail("layers", f"parallel to the tissue layers around it ({orientation_diff_deg(angle, layer):.1f} "
                           f"deg < {lim.min_layer_angle_deg:g})")
    res.ok = not res.reasons
    return res
