"""The slice-thickness study of the paper's Fig. 4f, on the simulator.

A water-tank scene (anechoic medium, one needle crossing the probe's centre line) imaged while
the probe turns about its centre line from in plane (0 degrees) to transverse (90 degrees). The
SSIM between each frame and the 90-degree frame, inside a region around the crossing, traces
how the needle's appearance goes from a long line to the short line of the slice-thickness
artifact. Analytic visible length: ``l(t) = W sqrt(1 - cos^2 a sin^2 t) / (cos a sin t)``.
"""

from __future__ import annotations

import numpy as np
from skimage.metrics import structural_similarity

from ..transforms import rot_z
from .config import SimConfig
from .render import Renderer
from .scene import Scene, sample_needle


def water_tank_scene(cfg: SimConfig, angle_deg: float, crossing_depth_mm: float, beam_width_mm: float,
                     rng: np.random.Generator) -> Scene:
    nd = sample_needle(rng, SimConfig.from_dict({"needle": {"insertion_angle_deg": angle_deg}}), side=-1.0)
    a = np.radians(angle_deg)
    nd.entry = np.array([-crossing_depth_mm / np.tan(a), 0.0, 0.0])
    nd.direction = np.array([np.cos(a), 0.0, np.sin(a)])
    nd.length = 1.6 * crossing_depth_mm / np.sin(a)
    nd.shadow_factor = 1.0
    imaging = {"elevation_focus_mm": crossing_depth_mm, "beam_width_focus_mm": beam_width_mm,
               "beam_width_skin_mm": beam_width_mm * 1.0001, "axial_fwhm_mm": 0.3, "lateral_fwhm_focus_mm": 0.4,
               "lateral_fwhm_far_mm": 0.4, "alpha_db_cm_mhz": 0.0, "tgc_residual_db": 0.0, "tgc_phase": 0.0,
               "focal_depth_mm": crossing_depth_mm, "focal_gain_db": 0.0, "dynamic_range_db": 60.0,
               "tissue_grey": 10.0, "near_field_clutter": 0.0}
    return Scene(np.array([-30.0]), [], [], [], [], nd, imaging)


def analytic_length(theta_deg: np.ndarray, angle_deg: float, beam_width_mm: float) -> np.ndarray:
    t, a = np.radians(np.asarray(theta_deg, float)), np.radians(angle_deg)
    with np.errstate(divide="ignore"):
        return beam_width_mm * np.sqrt(1 - np.cos(a) ** 2 * np.sin(t) ** 2) / (np.cos(a) * np.sin(t))


def slice_thickness_study(thetas: np.ndarray, angle_deg: float = 30.0, crossing_depth_mm: float = 25.0,
                          beam_width_mm: float = 1.2, roi_mm: float = 12.0, image_size: tuple[int, int] = (328, 336),
                          seed: int = 0) -> list[dict]:
    cfg = SimConfig()
    rng = np.random.default_rng(seed)
    scene = water_tank_scene(cfg, angle_deg, crossing_depth_mm, beam_width_mm, rng)
    r = Renderer(cfg, *image_size)
    row, col = r.grid.to_pixel(0.0, crossing_depth_mm)
    hr, hc = roi_mm / 2 / r.grid.spacing[0], roi_mm / 2 / r.grid.spacing[1]
    roi = (slice(int(row - hr), int(row + hr)), slice(int(col - hc), int(col + hc)))
    frames = {}
    for t in list(thetas) + [90.0]:
        fr = r.render(scene, rot_z(float(t)), np.random.default_rng(seed + 1))
        frames[float(t)] = (fr.image[roi], fr.record.get("visible_length_mm", 0.0))
    ref = frames[90.0][0]
    out = []
    for t in thetas:
        img, vis = frames[float(t)]
        out.append({"theta_deg": float(t), "ssim": float(structural_similarity(img, ref, data_range=255)),
                    "visible_length_mm": float(vis),
                    "analytic_length_mm": float(min(analytic_length(t, angle_deg, beam_width_mm), 1e6))})
    return out
