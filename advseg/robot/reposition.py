"""Probe repositioning, the paper's Eq. (6), with its sign fixed.

Two points of the fitted needle, projected into the current probe frame {p}, give:
- ``dP = [0, y-intercept of the projected needle at x = 0, 0]``: a move along the probe's short
  axis only (so the probe stays clear of the needle's part outside the skin);
- ``dTheta`` about the probe's z axis. As printed, ``atan2(||X x v||, X . v)`` is never negative,
  so a +10 degree misalignment would be "corrected" into a 20 degree one; the signed angle uses
  the z component of the cross product, ``atan2((X x v) . Z, X . v) = atan2(v_y, v_x)``, with the
  points ordered so that ``P1'`` has the smaller x (as the paper requires).
Applied in the probe frame, translation then rotation: ``T_new = T_probe . Trans(0, dP_y, 0) . Rot_z(dTheta)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..transforms import apply, compose, invert, rot_z, translation


@dataclass(frozen=True)
class Adjustment:
    dp_mm: float  # along the probe's short axis (y)
    dtheta_deg: float  # about the probe's z axis
    T_new: np.ndarray  # the new probe pose in {b}


def eq6(p1: np.ndarray, p2: np.ndarray) -> tuple[float, float]:
    """Signed ``(dP_y, dTheta_deg)`` from two needle points in the probe frame (x, y used)."""
    p1, p2 = np.asarray(p1, float), np.asarray(p2, float)
    if p1[0] > p2[0]:
        p1, p2 = p2, p1
    dx, dy = p2[0] - p1[0], p2[1] - p1[1]
    if abs(dx) < 1e-9:
        raise ValueError("the needle's projection is parallel to the probe's short axis: no in-plane pose along it")
    dp = p2[1] - p2[0] * (p1[1] - p2[1]) / (p1[0] - p2[0])
    return float(dp), math.degrees(math.atan2(dy, dx))


def eq6_as_printed(p1: np.ndarray, p2: np.ndarray) -> float:
    """The printed, unsigned angle ``atan2(||X x v||, X . v)`` (degrees), for comparison only."""
    p1, p2 = np.asarray(p1, float), np.asarray(p2, float)
    if p1[0] > p2[0]:
        p1, p2 = p2, p1
    v = np.array([p2[0] - p1[0], p2[1] - p1[1], 0.0])
    return math.degrees(math.atan2(np.linalg.norm(np.cross([1.0, 0.0, 0.0], v)), v[0]))


def eq6_for_line(point: np.ndarray, direction: np.ndarray, T_base_probe: np.ndarray,
                 half_span_mm: float = 10.0) -> tuple[float, float]:
    """Eq. (6) for a needle line in {b}: two of its points projected into the probe frame."""
    pts_b = np.stack([point - half_span_mm * direction, point + half_span_mm * direction])
    return eq6(*apply(invert(T_base_probe), pts_b))


def reposition(point: np.ndarray, direction: np.ndarray, T_base_probe: np.ndarray, half_span_mm: float = 10.0) -> Adjustment:
    """Adjustment that brings the needle line (in {b}) into the image plane of the probe."""
    dp, dth = eq6_for_line(point, direction, T_base_probe, half_span_mm)
    return Adjustment(dp, dth, compose(T_base_probe, translation(y=dp), rot_z(dth)))


def plane_errors(point: np.ndarray, direction: np.ndarray, T_base_probe: np.ndarray) -> tuple[float, float]:
    """Residual between a needle line and a probe's image plane: (e_p mm, e_theta degrees).

    In the probe frame: ``e_p`` is the needle's distance from the plane along the short axis at
    the probe's centre line (x = 0), ``e_theta`` the angle of its projection on the x-y plane from
    the x axis; both zero when the needle lies in the image plane.
    """
    dp, dth = eq6_for_line(point, direction, T_base_probe)
    return abs(dp), abs(dth)
