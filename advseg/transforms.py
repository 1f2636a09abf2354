"""Homogeneous rigid transforms (4 x 4) shared by the simulator and the robot geometry.

Convention: ``T_a_b`` maps coordinates in frame ``b`` to frame ``a`` (``p_a = T_a_b @ p_b``).
Rotations are built with :mod:`scipy.spatial.transform` rather than hand-written Euler code.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["make_transform", "invert", "apply", "translation", "rot_z", "compose"]


def make_transform(rotation: np.ndarray | Rotation | None = None, translation_xyz=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Build ``T`` from a rotation (matrix or :class:`Rotation`) and a translation."""
    T = np.eye(4)
    if rotation is not None:
        T[:3, :3] = rotation.as_matrix() if isinstance(rotation, Rotation) else np.asarray(rotation, float)
    T[:3, 3] = np.asarray(translation_xyz, float)
    return T


def translation(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    """Pure translation."""
    return make_transform(None, (x, y, z))


def rot_z(angle_deg: float) -> np.ndarray:
    """Rotation about the local z axis (the probe's centre line), in degrees."""
    return make_transform(Rotation.from_euler("z", angle_deg, degrees=True))


def compose(*transforms: np.ndarray) -> np.ndarray:
    """Left-to-right product ``T1 @ T2 @ ...``."""
    out = np.eye(4)
    for T in transforms:
        out = out @ T
    return out


def invert(T: np.ndarray) -> np.ndarray:
    """Exact inverse of a rigid transform (``R^T``, ``-R^T t``)."""
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def apply(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply ``T`` to points of shape (..., 3)."""
    pts = np.asarray(points, float)
    return pts @ T[:3, :3].T + T[:3, 3]
