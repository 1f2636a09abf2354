"""Needle line and tip from a segmentation mask (paper Section III-A-1).

1. contours of each connected part and their minimum enclosing rectangles;
2. the largest rectangle is the main part ``S_tag``;
3. another part joins when the line from the main part's centroid to its centroid lies within
   ``slope_tol_deg`` of the main axis; the rest are outliers; repeated until nothing joins;
4. a total-least-squares line through the kept pixels, in millimetres (row and column spacing
   may differ); the segment's ends are the extreme projections of the kept pixels.

Orientation always comes from the fitted line, never from ``minAreaRect``'s angle, whose
convention changed between OpenCV versions. Which end is the tip is a rule (:data:`TIP_RULES`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..config import config_node
from ..geometry import fit_line, orientation_diff_deg

TIP_RULES = ("far_from_entry", "deepest", "entry_left", "entry_right")


@config_node("needle")
@dataclass
class DetectionConfig:
    """Post-processing settings: the structured config ``needle=default``."""

    slope_tol_deg: float = 10.0  # theta_slo^th: a part joins when its direction is within this of the axis
    min_area_px: int = 8  # parts smaller than this (pixels) are noise
    tip_rule: str = "far_from_entry"
    border_px: float = 3.0  # ends whose border distances differ by less than this: fall back to the deeper end

    def __post_init__(self):
        if self.tip_rule not in TIP_RULES:
            raise ValueError(f"needle.tip_rule must be one of {TIP_RULES}, got '{self.tip_rule}'")


@dataclass(frozen=True)
class DetectedNeedle:
    """A fitted needle. Points are (row, col) in pixels; lengths and distances in mm."""

    tip: tuple[float, float]
    tail: tuple[float, float]
    centroid: tuple[float, float]
    direction_mm: tuple[float, float]  # unit vector (x = col, z = row) from tail to tip, in mm
    angle_deg: float  # line angle in [0, 180): from the +column axis towards +row, in mm
    length_mm: float
    n_pixels: int
    n_parts: int


def needle_parts(mask: np.ndarray, spacing: tuple[float, float], cfg: DetectionConfig) -> tuple[list[dict], list[dict]]:
    """The connected parts of a mask that form the needle, and the others (noise parts are dropped).

    The largest part (by its rotated bounding box) seeds the needle; a part whose centroid lies within
    ``cfg.slope_tol_deg`` of the line fitted to the parts so far joins it, until none does (a shaft the
    model broke into collinear pieces is one needle). Each part: ``pts`` (x, z mm), ``rc`` (rows, cols).
    """
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    if m.ndim != 2:
        raise ValueError(f"mask must be 2-D, got shape {mask.shape}")
    if not m.any():
        return [], []
    # Components are labelled inside the mask's bounding box only (the same components, a fraction
    # of the pixels on a full-resolution frame); ox, oy put them back into frame coordinates.
    ox, oy, bw_all, bh_all = cv2.boundingRect(m)
    n_labels, labels, stats, _ = cv2.connectedComponentsWithStats(m[oy:oy + bh_all, ox:ox + bw_all], connectivity=8)
    sy, sx = spacing
    parts = []
    for lab in range(1, n_labels):
        if stats[lab, cv2.CC_STAT_AREA] < cfg.min_area_px:
            continue
        x0, y0 = stats[lab, cv2.CC_STAT_LEFT], stats[lab, cv2.CC_STAT_TOP]
        bw, bh = stats[lab, cv2.CC_STAT_WIDTH], stats[lab, cv2.CC_STAT_HEIGHT]
        rows, cols = np.nonzero(labels[y0 : y0 + bh, x0 : x0 + bw] == lab)
        rows, cols = rows + y0 + oy, cols + x0 + ox
        pts = np.column_stack([cols * sx, rows * sy])
        (_, _), (w, h), _ = cv2.minAreaRect(np.column_stack([cols, rows]).astype(np.float32))
        parts.append({"pts": pts, "rc": (rows, cols), "rect_area": (w + 1) * (h + 1) * sx * sy,
                      "centroid": pts.mean(axis=0)})
    if not parts:
        return [], []
    parts.sort(key=lambda p: -p["rect_area"])
    kept, rest = [parts[0]], parts[1:]
    changed = True
    while changed and rest:
        changed = False
        pts = np.concatenate([p["pts"] for p in kept])
        c, d = fit_line(pts)
        axis = np.degrees(np.arctan2(d[1], d[0])) % 180.0
        still = []
        for p in rest:
            v = p["centroid"] - c
            if np.hypot(*v) < 1e-9 or orientation_diff_deg(np.degrees(np.arctan2(v[1], v[0])) % 180.0, axis) <= cfg.slope_tol_deg:
                kept.append(p)
                changed = True
            else:
                still.append(p)
        rest = still
    return kept, rest


def find_needle(mask: np.ndarray, spacing: tuple[float, float] = (1.0, 1.0), cfg: DetectionConfig | None = None) -> DetectedNeedle | None:
    """Fit the needle in a boolean mask; ``None`` when there is no needle (empty or only noise)."""
    cfg = cfg or DetectionConfig()
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    kept, _ = needle_parts(m, spacing, cfg)
    if not kept:
        return None
    sy, sx = spacing
    pts = np.concatenate([p["pts"] for p in kept])
    c, d = fit_line(pts)
    t = (pts - c) @ d
    ends = [c + t.min() * d, c + t.max() * d]  # (x_mm, z_mm)
    tip_i = _tip_index(ends, m.shape, spacing, cfg)
    tip, tail = ends[tip_i], ends[1 - tip_i]
    u = (tip - tail) / max(np.linalg.norm(tip - tail), 1e-12)
    return DetectedNeedle(
        tip=(float(tip[1] / sy), float(tip[0] / sx)),
        tail=(float(tail[1] / sy), float(tail[0] / sx)),
        centroid=(float(c[1] / sy), float(c[0] / sx)),
        direction_mm=(float(u[0]), float(u[1])),
        angle_deg=float(np.degrees(np.arctan2(d[1], d[0])) % 180.0),
        length_mm=float(t.max() - t.min()),
        n_pixels=int(len(pts)),
        n_parts=len(kept),
    )


def _tip_index(ends: list[np.ndarray], shape: tuple[int, int], spacing: tuple[float, float], cfg: DetectionConfig) -> int:
    """Index (0 or 1) of the end that is the tip under ``cfg.tip_rule``.

    - ``deepest``: the deeper end (larger row);
    - ``entry_left`` / ``entry_right``: the needle is inserted from that side; the tip is the other end;
    - ``far_from_entry`` (default): the end nearer the left, right or top border is where the needle
      enters the image; the tip is the other one. When both ends are about as near (within
      ``border_px``), the deeper end is the tip.
    """
    sy, sx = spacing
    rows = [e[1] / sy for e in ends]
    cols = [e[0] / sx for e in ends]
    deepest = int(rows[1] > rows[0])
    if cfg.tip_rule == "deepest":
        return deepest
    if cfg.tip_rule == "entry_left":
        return int(cols[1] > cols[0])
    if cfg.tip_rule == "entry_right":
        return int(cols[1] < cols[0])
    h, w = shape
    border = [min(cols[i], w - 1 - cols[i], rows[i]) for i in (0, 1)]
    if abs(border[0] - border[1]) <= cfg.border_px:
        return deepest
    return 1 if border[0] < border[1] else 0
