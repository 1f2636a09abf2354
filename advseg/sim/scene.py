"""The 3-D scene in world coordinates (mm): tissue layers, fascia, hypoechoic regions, rods and the needle.

World frame: skin surface at z = 0, z pointing into the tissue; the reference (in-plane) probe
sits at the origin with its image plane y = 0. A frame is rendered for any probe pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .config import SimConfig, draw, draw_int

# Outer diameter (mm) of common needle gauges (ISO 9626).
GAUGE_DIAMETER_MM = {14: 2.11, 16: 1.65, 17: 1.47, 18: 1.27, 19: 1.07, 20: 0.91, 21: 0.82, 22: 0.72, 23: 0.64, 25: 0.51}


@dataclass
class Boundary:
    """Layer boundary ``z = depth + gx x + gy y + amp sin(k . (x, y) + phase)``."""

    depth: float
    gx: float
    gy: float
    amp: float
    k: np.ndarray  # (2,) wave vector (rad/mm)
    phase: float

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return self.depth + self.gx * x + self.gy * y + self.amp * np.sin(self.k[0] * x + self.k[1] * y + self.phase)


@dataclass
class Fascia:
    """A thin specular sheet ``z = surface(x, y)`` limited to ``x0 <= x <= x1``, broken by gaps."""

    surface: Boundary
    x0: float
    x1: float
    thickness: float
    amplitude: float
    gap_k: np.ndarray  # (3, 2) wave vectors of the gap pattern
    gap_phase: np.ndarray  # (3,)
    gap_threshold: float


@dataclass
class Hypoechoic:
    """A cyst (sphere) or a vessel (tube along ``axis`` in the x-y plane)."""

    center: np.ndarray
    radius: float
    echogenicity: float
    axis: np.ndarray | None = None  # None: sphere


@dataclass
class Rod:
    """A straight cylinder from ``start`` along unit ``direction`` for ``length`` mm."""

    start: np.ndarray
    direction: np.ndarray
    length: float
    diameter: float
    amplitude: float

    @property
    def end(self) -> np.ndarray:
        return self.start + self.length * self.direction


@dataclass
class SceneNeedle:
    """The needle: a rod entering at the skin, plus tip, reverberation and shadow parameters."""

    entry: np.ndarray
    direction: np.ndarray
    length: float  # inserted length (mm), changes frame by frame in insertion mode
    diameter: float
    gauge: int
    insertion_angle_deg: float
    shaft_amplitude: float
    shaft_min_fraction: float
    shaft_beta0_deg: float
    tip_amplitude: float
    reverb_ratio: float
    reverb_count: int
    shadow_factor: float
    max_length: float

    @property
    def tip(self) -> np.ndarray:
        return self.entry + self.length * self.direction

    def rod(self) -> Rod:
        return Rod(self.entry, self.direction, self.length, self.diameter, self.shaft_amplitude)


@dataclass
class Scene:
    """Tissue and needle of one sweep, plus the per-sweep imaging settings drawn from the config."""

    layer_db: np.ndarray  # echogenicity (dB) of each layer, len = len(boundaries) + 1
    boundaries: list[Boundary]
    fascia: list[Fascia]
    hypoechoic: list[Hypoechoic]
    distractors: list[Rod]
    needle: SceneNeedle | None
    imaging: dict[str, float] = field(default_factory=dict)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def sample_needle(rng: np.random.Generator, cfg: SimConfig, side: float) -> SceneNeedle:
    """A needle inserted in the reference plane y = 0 from the left (side=-1) or right (side=+1)."""
    n = cfg.needle
    half_w = cfg.probe.width_mm / 2
    angle = draw(rng, n.insertion_angle_deg)
    a = np.radians(angle)
    entry = np.array([side * (half_w + draw(rng, n.entry_margin_mm)), 0.0, 0.0])
    direction = np.array([-side * np.cos(a), 0.0, np.sin(a)])
    # Longest insertion: tip no deeper than max_tip_depth and not beyond the far edge of the view.
    max_depth = min(draw(rng, n.max_tip_depth_mm), cfg.probe.depth_mm - 2.0)
    entry[2] = min(draw(rng, n.entry_depth_mm), max_depth - 2.0) if n.entry_depth_mm else 0.0
    max_len_depth = (max_depth - entry[2]) / np.sin(a)
    max_len_lateral = (abs(entry[0]) + half_w * 0.85) / np.cos(a)
    gauge = draw_int(rng, n.gauge)
    gauge = min(GAUGE_DIAMETER_MM, key=lambda g: abs(g - gauge))
    return SceneNeedle(
        entry=entry,
        direction=direction,
        length=0.0,
        diameter=GAUGE_DIAMETER_MM[gauge],
        gauge=gauge,
        insertion_angle_deg=angle,
        shaft_amplitude=draw(rng, n.shaft_amplitude),
        shaft_min_fraction=draw(rng, n.shaft_min_fraction),
        shaft_beta0_deg=draw(rng, n.shaft_beta0_deg),
        tip_amplitude=draw(rng, n.tip_amplitude),
        reverb_ratio=draw(rng, n.reverb_ratio),
        reverb_count=int(n.reverb_count),
        shadow_factor=draw(rng, n.shadow_factor),
        max_length=float(min(max_len_depth, max_len_lateral)),
    )


def _boundary(rng: np.random.Generator, depth: float, tilt_deg: float, heading: float, waviness: float) -> Boundary:
    g = np.tan(np.radians(tilt_deg))
    wavelength = rng.uniform(15.0, 60.0)
    wdir = rng.uniform(0, 2 * np.pi)
    k = 2 * np.pi / wavelength * np.array([np.cos(wdir), np.sin(wdir)])
    return Boundary(depth, g * np.cos(heading), g * np.sin(heading), waviness * rng.uniform(0, 1), k, rng.uniform(0, 2 * np.pi))


def sample_scene(rng: np.random.Generator, cfg: SimConfig, with_needle: bool = True) -> Scene:
    """Draw a random scene (tissue, fascia, cysts, distractors, needle) and its imaging settings."""
    depth, width = cfg.probe.depth_mm, cfg.probe.width_mm
    t = cfg.tissue
    n_layers = draw_int(rng, t.n_layers)
    depths = np.sort(rng.uniform(2.0, depth, size=n_layers - 1))
    waviness = draw(rng, t.boundary_waviness_mm)
    boundaries = [
        _boundary(rng, d, rng.normal(0, t.boundary_tilt_deg), rng.uniform(0, 2 * np.pi), waviness) for d in depths
    ]
    layer_db = rng.normal(0.0, t.layer_contrast_db, size=n_layers)

    side = float(rng.choice([-1.0, 1.0]))
    needle = sample_needle(rng, cfg, side) if with_needle else None
    needle_tilt = needle.insertion_angle_deg * -side if needle is not None else None

    f = cfg.fascia
    fascia = []
    for _ in range(draw_int(rng, f.count)):
        parallel = needle_tilt is not None and rng.uniform() < f.needle_parallel_fraction
        if parallel:
            tilt = needle_tilt + rng.normal(0, 4.0)  # hard negative: tilted like the needle
        else:
            tilt = rng.normal(0, f.tilt_deg_std)
        sheet_depth = rng.uniform(3.0, depth - 3.0)
        heading = rng.normal(0, 0.2)  # 0 tilts the sheet in the x-z plane, the plane the needle lies in
        # Drawn only when switched on, so that the default scenes stay what they were.
        near = parallel and f.near_needle_fraction > 0 and rng.uniform() < f.near_needle_fraction
        if near:  # along the shaft: at the middle of the longest shaft, shifted up or down
            mid = needle.entry + 0.5 * needle.max_length * needle.direction
            offset = float(rng.choice([-1.0, 1.0])) * draw(rng, f.near_needle_mm)
            slope = np.tan(np.radians(tilt)) * np.cos(heading)  # Boundary.gx; its depth is the height at x = y = 0
            sheet_depth = float(mid[2] + offset - slope * mid[0])
        surface = _boundary(rng, sheet_depth, tilt, heading, waviness * 0.5)
        length = draw(rng, f.length_mm)
        x0 = rng.uniform(-width / 2 - 5, width / 2 + 5 - length)
        if near:  # over the middle of the longest shaft
            x0 = float(mid[0]) - rng.uniform(0.2, 0.8) * length
        fascia.append(
            Fascia(
                surface=surface,
                x0=x0,
                x1=x0 + length,
                thickness=draw(rng, f.thickness_mm),
                amplitude=draw(rng, f.amplitude),
                gap_k=rng.uniform(-1.0, 1.0, size=(3, 2)) * 2 * np.pi / rng.uniform(3.0, 12.0),
                gap_phase=rng.uniform(0, 2 * np.pi, size=3),
                gap_threshold=np.quantile(np.sin(np.linspace(0, 2 * np.pi, 64)), draw(rng, f.gap_fraction)),
            )
        )

    h = cfg.hypoechoic
    hypo = []
    for _ in range(draw_int(rng, h.count)):
        r = draw(rng, h.radius_mm)
        c = np.array([rng.uniform(-width / 2, width / 2), rng.uniform(-10, 10), rng.uniform(r + 2, depth - 2)])
        axis = None
        if rng.uniform() < h.vessel_fraction:
            ang = rng.uniform(0, np.pi)
            axis = np.array([np.cos(ang), np.sin(ang), 0.0])
        hypo.append(Hypoechoic(c, r, draw(rng, h.echogenicity), axis))

    d = cfg.distractors
    rods = []
    for _ in range(draw_int(rng, d.count)):
        tilt = np.radians(needle_tilt + rng.normal(0, 6.0) if needle_tilt is not None else rng.normal(0, 25.0))
        heading = rng.normal(0, 0.15)
        direction = _unit([np.cos(tilt) * np.cos(heading), np.cos(tilt) * np.sin(heading), np.sin(tilt)])
        start = np.array([rng.uniform(-width / 2, width / 2), rng.normal(0, 0.5), rng.uniform(4.0, depth - 8.0)])
        rods.append(Rod(start, direction, draw(rng, d.length_mm), draw(rng, d.diameter_mm), draw(rng, d.amplitude)))

    return Scene(layer_db, boundaries, fascia, hypo, rods, needle, sample_imaging(rng, cfg))


def sample_imaging(rng: np.random.Generator, cfg: SimConfig) -> dict[str, float]:
    """Per-sweep imaging settings: beam profile, PSF, attenuation, focal zone, log compression."""
    el, psf, att, fz, lc, t = cfg.elevation, cfg.psf, cfg.attenuation, cfg.focal_zone, cfg.log_compression, cfg.tissue
    imaging = {
        "elevation_focus_mm": draw(rng, el.focus_depth_mm),
        "beam_width_focus_mm": draw(rng, el.width_at_focus_mm),
        "beam_width_skin_mm": draw(rng, el.width_at_skin_mm),
        "axial_fwhm_mm": draw(rng, psf.axial_fwhm_mm),
        "lateral_fwhm_focus_mm": draw(rng, psf.lateral_fwhm_focus_mm),
        "lateral_fwhm_far_mm": draw(rng, psf.lateral_fwhm_far_mm),
        "alpha_db_cm_mhz": draw(rng, att.alpha_db_cm_mhz),
        "tgc_residual_db": draw(rng, att.tgc_residual_db),
        "tgc_phase": rng.uniform(0, 2 * np.pi),
        "focal_depth_mm": draw(rng, fz.depth_mm),
        "focal_gain_db": draw(rng, fz.gain_db),
        "dynamic_range_db": draw(rng, lc.dynamic_range_db),
        "tissue_grey": draw(rng, lc.tissue_grey),
        "near_field_clutter": draw(rng, t.near_field_clutter),
    }
    imaging["beam_width_skin_mm"] = max(imaging["beam_width_skin_mm"], imaging["beam_width_focus_mm"] * 1.05)
    return imaging
