"""DetectedNeedle localisation from a transverse sweep: slice-thickness correction and a 3-D line fit.

In transverse view the needle is a short line, not a point (the slice-thickness artifact); the
centre of the segmented short line stands for the needle's crossing with the image plane (the
paper's correction). The centres, mapped to {b} with each frame's tracked pose, are cleaned with
DBSCAN and fitted with RANSAC plus a least-squares refit on the inliers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from skimage.measure import LineModelND, ransac
from sklearn.cluster import DBSCAN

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


def short_line_point(mask: np.ndarray, spacing: tuple[float, float], mode: str = "centre",
                     cfg: DetectionConfig | None = None) -> tuple[float, float] | None:
    """The (row, col) pixel that stands for the needle's crossing with the plane, or None.

    ``centre`` (the paper's correction) is the midpoint of the fitted short line; ``top`` is its
    shallowest end (no correction, for comparison).
    """
    n = find_needle(mask, spacing, cfg or DetectionConfig(tip_rule="deepest"))
    if n is None:
        return None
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
