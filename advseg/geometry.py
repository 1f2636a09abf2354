"""Line fitting and orientation arithmetic shared by needle determination and 3-D localisation."""

from __future__ import annotations

import numpy as np


def fit_line(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Total-least-squares line through points of any dimension: centroid and unit direction.

    The direction is the first right-singular vector of the centred points (the first principal
    axis); with fewer than two points it is the first coordinate axis.
    """
    pts = np.asarray(points, dtype=float)
    c = pts.mean(axis=0)
    if len(pts) < 2:
        d = np.zeros(pts.shape[1])
        d[0] = 1.0
        return c, d
    _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
    return c, vt[0] / np.linalg.norm(vt[0])


def orientation_diff_deg(a: float, b: float) -> float:
    """Smallest difference between two line orientations in degrees (modulo 180)."""
    d = abs(a - b) % 180.0
    return float(min(d, 180.0 - d))
