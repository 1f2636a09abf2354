"""DetectedNeedle localisation from a transverse sweep: slice-thickness correction and a 3-D line fit.

In transverse view the needle is a short line, not a point (the slice-thickness artifact); the
centre of the segmented short line stands for the needle's crossing with the image plane (the
paper's correction). The centres, mapped to {b} with each frame's tracked pose, are cleaned with
DBSCAN and fitted with RANSAC plus a least-squares refit on the inliers.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from skimage.measure import LineModelND, ransac

from ..geometry import fit_line
from ..needle import DetectionConfig, find_needle

FAILURES = ("no_short_line", "too_few_points", "no_cluster", "ransac_failed", "not_visible_after")


class NeedleNotFound(RuntimeError):
    """Too few detections, or no consensus line: the needle could not be localised.

    ``kind`` names the step that failed: ``too_few_points``, ``no_cluster`` or ``ransac_failed``.
    """

    def __init__(self, message: str, kind: str = "too_few_points"):
        super().__init__(message)
        self.kind = kind


SHORT_LINE_MAX_TILT_DEG = 45.0  # from the depth axis: the slice-thickness artifact runs along the beam
SHORT_LINE_ANY_TILT_MM = 2.5  # parts this short may lie any way: the cross-section of an 18 G shaft, blurred


def short_line_mask(mask: np.ndarray, spacing: tuple[float, float], max_length_mm: float | None,
                    min_area_px: int = 1) -> np.ndarray:
    """The largest connected part of ``mask`` that looks like the needle's crossing, or an empty mask.

    Across the needle, its crossing is a short line: the shaft inside the beam's thickness, drawn
    along the depth axis. A part longer than ``max_length_mm`` (its longest extent), or one longer
    than 2.5 mm that runs more than 45 degrees from the depth axis, is a fascia or other specular
    layer (or a piece of one) seen side-on. ``None`` keeps the mask.
    """
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    if max_length_mm is None or not m.any():
        return mask.astype(bool)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    sy, sx = spacing
    best, best_area = 0, 0
    for lab in range(1, n):
        area = int(stats[lab, cv2.CC_STAT_AREA])
        if area < min_area_px or area <= best_area:
            continue
        x0, y0 = stats[lab, cv2.CC_STAT_LEFT], stats[lab, cv2.CC_STAT_TOP]
        bw, bh = stats[lab, cv2.CC_STAT_WIDTH], stats[lab, cv2.CC_STAT_HEIGHT]
        rows, cols = np.nonzero(labels[y0:y0 + bh, x0:x0 + bw] == lab)  # within its box: this runs per search frame
        pts = np.column_stack([(cols + x0) * sx, (rows + y0) * sy])
        centre, axis = fit_line(pts)
        extent = float(np.ptp((pts - centre) @ axis)) + max(sx, sy)  # pixel centres to pixel edges
        tilt = np.degrees(np.arccos(min(abs(float(axis[1])), 1.0)))  # axis = (x, z): 0 along the depth axis
        if extent <= max_length_mm and (extent <= SHORT_LINE_ANY_TILT_MM or tilt <= SHORT_LINE_MAX_TILT_DEG):
            best, best_area = lab, area
    return labels == best if best else np.zeros(mask.shape, bool)


def short_line_point(mask: np.ndarray, spacing: tuple[float, float], mode: str = "centre",
                     cfg: DetectionConfig | None = None, max_length_mm: float | None = None,
                     prob: np.ndarray | None = None) -> tuple[float, float] | None:
    """The (row, col) pixel that stands for the needle's crossing with the plane, or None.

    ``centre`` (the paper's correction) is the midpoint of the fitted short line; ``top`` is its
    shallowest end (no correction, for comparison). With ``max_length_mm`` only the largest part
    that short is considered (:func:`short_line_mask`). With a network's probability map
    ``prob``, ``centre`` is the probability-weighted centroid of that part grown by one pixel: a
    sub-pixel position, where the thresholded mask alone moves in whole pixels.
    """
    cfg = cfg or DetectionConfig(tip_rule="deepest")
    if max_length_mm is not None:
        mask = short_line_mask(mask, spacing, max_length_mm, cfg.min_area_px)
    n = find_needle(mask, spacing, cfg)
    if n is None:
        return None
    if mode == "centre" and prob is not None:
        part = cv2.dilate(np.ascontiguousarray(mask, dtype=np.uint8), np.ones((3, 3), np.uint8)) > 0
        rows, cols = np.nonzero(part)
        w = prob[rows, cols].astype(np.float64)
        return float(w @ rows / w.sum()), float(w @ cols / w.sum())
    if mode == "centre":
        return (n.tip[0] + n.tail[0]) / 2, (n.tip[1] + n.tail[1]) / 2
    if mode == "top":
        return min(n.tip, n.tail, key=lambda p: p[0])
    raise ValueError(f"correction must be 'centre' or 'top', got '{mode}'")


@dataclass
class Line3D:
    point: np.ndarray  # a point on the line (the inliers' centroid), mm
    direction: np.ndarray  # unit vector
    inliers: np.ndarray  # boolean mask over the input points
    rms_mm: float  # RMS distance of the inliers to the line
    n_points: int
    labels: np.ndarray | None = None  # DBSCAN cluster of each input point (-1: noise)

    def distance(self, points: np.ndarray) -> np.ndarray:
        v = np.asarray(points, float) - self.point
        return np.linalg.norm(v - np.outer(v @ self.direction, self.direction), axis=1)

    def at(self, t: np.ndarray | float) -> np.ndarray:
        return self.point + np.multiply.outer(np.asarray(t, float), self.direction)


def fit_needle_3d(points: np.ndarray, eps_mm: float = 1.5, min_samples: int = 3, residual_mm: float = 0.6,
                  max_trials: int = 1000, min_points: int = 5, seed: int = 0) -> Line3D:
    """DBSCAN outlier removal (largest cluster), RANSAC line, least-squares refit on the inliers."""
    pts = np.asarray(points, float).reshape(-1, 3)
    if len(pts) < min_points:
        raise NeedleNotFound(f"needle not found: {len(pts)} detection(s), at least {min_points} needed", "too_few_points")
    from sklearn.cluster import DBSCAN  # here: every verb registers this package's configs, few cluster

    labels = DBSCAN(eps=eps_mm, min_samples=min_samples).fit(pts).labels_
    clustered = labels >= 0
    if not clustered.any():
        raise NeedleNotFound(f"needle not found: DBSCAN (eps {eps_mm} mm) found no cluster in {len(pts)} points",
                             "no_cluster")
    biggest = np.bincount(labels[clustered]).argmax()
    keep = labels == biggest
    if keep.sum() < min_points:
        raise NeedleNotFound(f"needle not found: the largest cluster has {int(keep.sum())} points, {min_points} needed",
                             "too_few_points")
    sub = pts[keep]
    model, inl = ransac(sub, LineModelND, min_samples=2, residual_threshold=residual_mm, max_trials=max_trials,
                        rng=np.random.default_rng(seed))
    if model is None or inl is None or inl.sum() < min_points:
        raise NeedleNotFound(f"needle not found: no RANSAC consensus of {min_points} points within {residual_mm} mm",
                             "ransac_failed")
    c, d = fit_line(sub[inl])
    inliers = np.zeros(len(pts), bool)
    inliers[np.flatnonzero(keep)[inl]] = True
    line = Line3D(c, d, inliers, 0.0, len(pts), labels)
    line.rms_mm = float(np.sqrt(np.mean(line.distance(pts[inliers]) ** 2)))
    return line
