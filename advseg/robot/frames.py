"""Frames and calibration: robot base {b}, flange, probe {p} and image pixels.

Probe frame (the paper's): origin at the centre of the transducer face, x along the footprint,
y along the short axis (elevation), z into the tissue; the image plane is y = 0. The chain for a
pixel is ``T_base_image = T_base_flange (robot pose at the image's time stamp) . T_flange_probe
(hand-eye calibration) . T_probe_image (pixel spacing and image-to-probe calibration)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..transforms import ImageGrid, apply, invert


@dataclass
class ProbeCalibration:
    """Hand-eye transform and the image-to-probe pixel grid."""

    grid: ImageGrid
    T_flange_probe: np.ndarray = field(default_factory=lambda: np.eye(4))

    def base_from_probe(self, T_base_flange: np.ndarray) -> np.ndarray:
        return T_base_flange @ self.T_flange_probe

    def flange_for_probe(self, T_base_probe: np.ndarray) -> np.ndarray:
        """Flange pose that puts the probe at ``T_base_probe``."""
        return T_base_probe @ invert(self.T_flange_probe)

    def pixels_to_base(self, rows, cols, T_base_flange: np.ndarray) -> np.ndarray:
        """Pixel coordinates -> points in {b} (mm), shape (..., 3)."""
        return apply(self.base_from_probe(T_base_flange), self.grid.to_probe(rows, cols))

    def base_to_pixels(self, points: np.ndarray, T_base_flange: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points in {b} -> (row, col, y_mm): the pixel they project to and their distance from the plane."""
        p = apply(invert(self.base_from_probe(T_base_flange)), points)
        row, col = self.grid.to_pixel(p[..., 0], p[..., 2])
        return row, col, p[..., 1]
