"""Homogeneous rigid transforms (4 x 4) shared by the simulator and the robot geometry.

Convention: ``T_a_b`` maps coordinates in frame ``b`` to frame ``a`` (``p_a = T_a_b @ p_b``).
Rotations are built with :mod:`scipy.spatial.transform` rather than hand-written Euler code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["make_transform", "invert", "apply", "translation", "rot_z", "compose", "ImageGrid"]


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


@dataclass(frozen=True)
class ImageGrid:
    """Image-to-probe calibration of a linear probe: the pixel grid of the plane y = 0.

    u = column (+x, centred on the footprint), v = row (+z, from the lens offset); a scaled rigid
    map, like PLUS's ``ImageToProbe``.
    """

    rows: int
    cols: int
    width_mm: float
    depth_mm: float
    lens_offset_mm: float = 0.0

    @property
    def spacing(self) -> tuple[float, float]:
        """Pixel spacing (row, col) in mm; the physical field of view is kept for any size."""
        return self.depth_mm / self.rows, self.width_mm / self.cols

    def x_mm(self) -> np.ndarray:
        return (np.arange(self.cols) - (self.cols - 1) / 2) * self.spacing[1]

    def z_mm(self) -> np.ndarray:
        return np.arange(self.rows) * self.spacing[0] + self.lens_offset_mm

    def to_pixel(self, x: np.ndarray | float, z: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Probe-frame (x, z) in mm -> (row, col) as floats."""
        sz, sx = self.spacing
        return (np.asarray(z) - self.lens_offset_mm) / sz, np.asarray(x) / sx + (self.cols - 1) / 2

    def to_probe(self, rows: np.ndarray | float, cols: np.ndarray | float) -> np.ndarray:
        """(row, col) pixels -> probe-frame points (x, 0, z) in mm, shape (..., 3)."""
        sz, sx = self.spacing
        x = (np.asarray(cols, float) - (self.cols - 1) / 2) * sx
        z = np.asarray(rows, float) * sz + self.lens_offset_mm
        return np.stack([x, np.zeros_like(x), z], axis=-1)

    def in_view(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        row, col = self.to_pixel(x, z)
        return (row >= -0.5) & (row <= self.rows - 0.5) & (col >= -0.5) & (col <= self.cols - 0.5)


def misaligned_pose(misalign_deg: float, offset_mm: float, T_ref: np.ndarray | None = None) -> np.ndarray:
    """Probe pose after a shift along its short axis then a rotation about its centre line."""
    T_ref = np.eye(4) if T_ref is None else T_ref
    return compose(T_ref, translation(y=offset_mm), rot_z(misalign_deg))
