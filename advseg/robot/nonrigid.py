"""Non-rigid effects of a trial, each with a physical parameter (see :class:`~advseg.robot.trial.NoiseConfig`).

- Needle bending: an end-loaded cantilever clamped at the skin entry. Its deflection at arclength
  ``s`` of a shaft inserted ``L`` deep is ``w(s) = delta (s/L)^2 (3 - s/L) / 2``, with the tip
  deflection ``delta`` growing as ``L^3`` (``delta = bend_mm (L / 50 mm)^3``). A straight line
  fitted through points of a bent shaft is biased; :func:`straight_fit_slope` is that bias in
  closed form.
- Tissue compression: the probe pressed on the skin during the transverse search shortens depths
  by a constant axial strain.
- Tissue drag while repositioning (a lateral needle displacement per mm of probe motion) lives in
  :func:`advseg.robot.trial.evaluate_trial`.
"""

from __future__ import annotations

import numpy as np

REFERENCE_LENGTH_MM = 50.0


def tip_deflection_mm(bend_mm: float, length_mm: float) -> float:
    """Tip deflection of a shaft inserted ``length_mm`` deep: ``bend_mm`` at 50 mm, growing as the cube."""
    return float(bend_mm) * (float(length_mm) / REFERENCE_LENGTH_MM) ** 3


def cantilever_deflection(s: np.ndarray | float, length_mm: float, tip_mm: float) -> np.ndarray:
    """Deflection (mm) at arclength ``s`` from the entry of a cantilever with tip deflection ``tip_mm``."""
    x = np.clip(np.asarray(s, float) / float(length_mm), 0.0, 1.0)
    return float(tip_mm) * x ** 2 * (3.0 - x) / 2.0


def straight_fit_slope(length_mm: float, tip_mm: float, s0: float, s1: float) -> float:
    """Least-squares slope dw/ds of a straight line through the bent shaft, sampled uniformly on [s0, s1].

    ``w = a2 s^2 + a3 s^3`` with ``a2 = 3 delta / (2 L^2)`` and ``a3 = -delta / (2 L^3)``; the slope is
    ``cov(s, w) / var(s)`` from the moments of the uniform distribution (0 <= s0 < s1 <= L).
    """
    L, d = float(length_mm), float(tip_mm)
    a2, a3 = 1.5 * d / L ** 2, -0.5 * d / L ** 3

    def moment(k: int) -> float:
        return (s1 ** (k + 1) - s0 ** (k + 1)) / ((k + 1) * (s1 - s0))

    e1, e2, e3, e4 = (moment(k) for k in (1, 2, 3, 4))
    cov = a2 * (e3 - e1 * e2) + a3 * (e4 - e1 * e3)
    return float(cov / (e2 - e1 ** 2))


def bend_direction(rng: np.random.Generator, axis: np.ndarray) -> np.ndarray:
    """A random unit vector perpendicular to the needle's axis: the plane the shaft bends in."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    v = rng.normal(size=3)
    v -= (v @ axis) * axis
    return v / np.linalg.norm(v)
