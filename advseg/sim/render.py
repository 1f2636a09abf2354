"""Render one B-mode frame and its exact needle mask for a probe pose (convolution model).

Pipeline (Bamber & Dickinson; Gao et al. 2009): echogenicity map x complex Gaussian scatterers
(speckle, Rayleigh envelope) + coherent specular reflectors (fascia, rods, needle shaft and tip,
reverberation) -> separable PSF blur (lateral width depends on depth) -> attenuation and focal
gain -> receiver noise -> envelope -> TGC -> log compression to 8 bits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import correlate1d

from ..transforms import ImageGrid, apply, invert
from .config import SimConfig
from .scene import Fascia, Hypoechoic, Scene, SceneNeedle

FOUR_LN2 = 4.0 * np.log(2.0)
LOG_RAYLEIGH_MEAN_DB = -2.51  # E[20 log10 |S|] for a unit-power complex Gaussian S


@dataclass
class Frame:
    """A rendered frame: 8-bit image, boolean needle mask and the ground-truth record; ``lookalike``
    (boolean, composites on a background with hard-negative masks only) marks real needle-like lines."""

    image: np.ndarray
    mask: np.ndarray
    record: dict
    lookalike: np.ndarray | None = None


def beam_width(z: np.ndarray, imaging: dict) -> np.ndarray:
    """Elevational FWHM ``W(z)`` (mm): Gaussian-beam widening away from the elevation focus."""
    zf, w0, ws = imaging["elevation_focus_mm"], imaging["beam_width_focus_mm"], imaging["beam_width_skin_mm"]
    zr = zf / np.sqrt((ws / w0) ** 2 - 1.0)
    return w0 * np.sqrt(1.0 + ((np.asarray(z) - zf) / zr) ** 2)


def elevation_weight(y: np.ndarray, z: np.ndarray, imaging: dict) -> np.ndarray:
    """Two-way elevation profile ``exp(-4 ln2 y^2 / W(z)^2)`` (0.5 at |y| = W/2)."""
    return np.exp(-FOUR_LN2 * np.asarray(y) ** 2 / beam_width(z, imaging) ** 2)


def specular_brightness(beta_deg: float, s_min: float, beta0_deg: float) -> float:
    """Shaft echo ``S(beta) = s_min + (1 - s_min) exp(-beta^2 / 2 beta0^2)``, beta off normal incidence."""
    return s_min + (1.0 - s_min) * np.exp(-(beta_deg**2) / (2.0 * beta0_deg**2))


def _gaussian_kernel(sigma_px: float) -> np.ndarray:
    sigma_px = max(sigma_px, 1e-3)
    radius = max(int(4.0 * sigma_px + 0.5), 1)
    x = np.arange(-radius, radius + 1)
    k = np.exp(-0.5 * (x / sigma_px) ** 2)
    return k / k.sum()


def _pad_to(k: np.ndarray, n: int) -> np.ndarray:
    p = (n - len(k)) // 2
    return np.pad(k, (p, p))


class _RodGeometry:
    """Per-pixel closest point of a rod's image-plane projection, in the probe frame."""

    def __init__(self, a: np.ndarray, d: np.ndarray, length: float, X: np.ndarray, Z: np.ndarray):
        dx, dz = d[0], d[2]
        p2 = dx * dx + dz * dz
        if p2 > 1e-12:
            pn = np.sqrt(p2)
            s = ((X - a[0]) * dx + (Z - a[2]) * dz) / p2
            s = np.clip(s, 0.0, length)
            n = np.array([-dz, dx]) / pn
            if n[1] > 0:  # normal pointing towards the probe (smaller z)
                n = -n
            cx, cz = a[0] + s * dx, a[2] + s * dz
            self.offset = (X - cx) * n[0] + (Z - cz) * n[1]
            self.along = ((X - cx) * dx + (Z - cz) * dz) / pn
        else:  # the rod runs along the elevation axis: it crosses the plane as a point
            s = np.clip(-a[1] / d[1], 0.0, length) if abs(d[1]) > 1e-12 else 0.0
            s = np.full_like(X, s)
            cx, cz = a[0] + s * dx, a[2] + s * dz
            self.offset = -(Z - cz)
            self.along = X - cx
        self.s = s
        self.y = a[1] + s * d[1]
        self.cz = cz


def _rod_echo(
    geo: _RodGeometry, diameter: float, amplitude: float, brightness: float, imaging: dict, px: float
) -> np.ndarray:
    """Coherent echo of a specular rod: bright upper wall, weaker lower wall, faint lumen."""
    r = diameter / 2
    sig = max(0.6 * px, 0.08)
    o, al = geo.offset, geo.along
    wall = np.exp(-((o - r) ** 2) / (2 * sig**2)) + 0.45 * np.exp(-((o + r) ** 2) / (2 * sig**2))
    wall += 0.15 * (np.abs(o) < r)
    cap = np.exp(-(al**2) / (2 * sig**2))
    return amplitude * brightness * wall * cap * elevation_weight(geo.y, geo.cz, imaging)


def _rod_window(a: np.ndarray, d: np.ndarray, length: float, diameter: float, grid: ImageGrid):
    """Pixel window (row, col slices) around a rod's projection, or None when out of view."""
    sz, sx = grid.spacing
    margin = diameter + 4 * max(0.6 * min(sz, sx), 0.08) + 2 * max(sz, sx)
    xs, zs = np.array([a[0], a[0] + length * d[0]]), np.array([a[2], a[2] + length * d[2]])
    r0, c0 = grid.to_pixel(xs.min() - margin, zs.min() - margin)
    r1, c1 = grid.to_pixel(xs.max() + margin, zs.max() + margin)
    r0, c0 = max(int(np.floor(r0)), 0), max(int(np.floor(c0)), 0)
    r1, c1 = min(int(np.ceil(r1)) + 1, grid.rows), min(int(np.ceil(c1)) + 1, grid.cols)
    if r0 >= r1 or c0 >= c1:
        return None
    return slice(r0, r1), slice(c0, c1)


def _probe_frame_line(T_probe_world: np.ndarray, start: np.ndarray, direction: np.ndarray):
    return apply(T_probe_world, start), T_probe_world[:3, :3] @ direction


def needle_visibility(needle: SceneNeedle, T_probe_world: np.ndarray, grid: ImageGrid, imaging: dict, n: int = 4001):
    """Sample the inserted needle: arc length s, probe-frame points and whether each is imaged.

    A point is imaged when it lies within the beam's half-thickness (|y| <= W(z)/2) and in view.
    """
    a, d = _probe_frame_line(T_probe_world, needle.entry, needle.direction)
    s = np.linspace(0.0, needle.length, n)
    p = a[None, :] + s[:, None] * d[None, :]
    visible = (np.abs(p[:, 1]) <= beam_width(p[:, 2], imaging) / 2) & grid.in_view(p[:, 0], p[:, 2])
    visible &= needle.length > 0
    return s, p, visible, a, d


def _column_profile(p: np.ndarray, w: np.ndarray, radius: float, grid: ImageGrid):
    """Shallowest depth and strongest elevation weight of the needle per image column."""
    sz, sx = grid.spacing
    top = np.full(grid.cols, np.inf)
    wcol = np.zeros(grid.cols)
    keep = w > 0.02
    if not keep.any():
        return top, wcol
    _, col = grid.to_pixel(p[keep, 0], p[keep, 2])
    col = np.rint(col).astype(int)
    zk, wk = p[keep, 2], w[keep]
    reach = max(int(np.ceil(radius / sx)), 0)
    for k in range(-reach, reach + 1):
        c = col + k
        ok = (c >= 0) & (c < grid.cols)
        np.minimum.at(top, c[ok], zk[ok] - radius)
        np.maximum.at(wcol, c[ok], wk[ok])
    return top, wcol


class Renderer:
    """Renders frames of a scene for arbitrary probe poses ``T_world_probe``."""

    def __init__(self, cfg: SimConfig, rows: int, cols: int):
        self.cfg = cfg
        p = cfg.probe
        self.grid = ImageGrid(rows, cols, p.width_mm, p.depth_mm, p.lens_offset_mm)
        self.X, self.Z = np.meshgrid(self.grid.x_mm(), self.grid.z_mm())
        self._cache: tuple | None = None  # tissue maps of the last (scene, pose)

    def new_scatterers(self, rng: np.random.Generator) -> np.ndarray:
        """A unit-power complex Gaussian scatterer field on the pixel grid."""
        g = self.grid
        return (rng.standard_normal((g.rows, g.cols)) + 1j * rng.standard_normal((g.rows, g.cols))) / np.sqrt(2)

    # -- tissue --------------------------------------------------------------------------------
    def _plane_world(self, T_world_probe: np.ndarray):
        """World coordinates of the image plane's pixels, broadcastable to (rows, cols).

        When the probe's z axis is the world's (the probe only turns about its centre line and
        slides on the skin), world x and y depend on the column only and world z on the row only,
        so surfaces are evaluated once per column instead of once per pixel.
        """
        T = T_world_probe
        x, z = self.grid.x_mm()[None, :], self.grid.z_mm()[:, None]
        if abs(T[2, 2] - 1.0) < 1e-12:
            return T[0, 0] * x + T[0, 3], T[1, 0] * x + T[1, 3], z + T[2, 3]
        plane = np.stack([self.X, np.zeros_like(self.X), self.Z], axis=-1)
        W = apply(T, plane)
        return W[..., 0], W[..., 1], W[..., 2]

    def _tissue(self, scene: Scene, xw, yw, zw) -> tuple[np.ndarray, np.ndarray]:
        """Incoherent echogenicity (linear amplitude) and the coherent fascia echo at world points."""
        shape = (self.grid.rows, self.grid.cols)
        layer = np.zeros(shape, dtype=int)
        for b in scene.boundaries:
            layer += zw > b.height(xw, yw)
        echo = 10.0 ** (scene.layer_db[layer] / 20.0)
        coherent = np.zeros(shape)
        px = min(self.grid.spacing)
        for f in scene.fascia:
            sheet = self._fascia(f, xw, yw, zw, px)
            echo = echo + 0.4 * sheet
            coherent += 0.6 * sheet
        for h in scene.hypoechoic:
            echo = echo * self._hypoechoic(h, xw, yw, zw)
        clutter = scene.imaging["near_field_clutter"]
        if clutter > 0:
            z = self.Z
            echo = echo + clutter * np.exp(-z / 1.2) * (1.0 + 0.6 * np.sin(2 * np.pi * z / 0.9))
        return echo, coherent

    @staticmethod
    def _fascia(f: Fascia, xw, yw, zw, px: float) -> np.ndarray:
        b = f.surface
        cos_tilt = 1.0 / np.sqrt(1.0 + b.gx**2 + b.gy**2)
        tilt_deg = np.degrees(np.arccos(cos_tilt))
        dist = (zw - b.height(xw, yw)) * cos_tilt
        sig = max(f.thickness / 2.355, 0.6 * px)
        profile = np.exp(-(dist**2) / (2 * sig**2))
        edge = 1.5
        extent = np.clip((xw - f.x0) / edge, 0, 1) * np.clip((f.x1 - xw) / edge, 0, 1)
        gaps = np.mean([np.sin(k[0] * xw + k[1] * yw + ph) for k, ph in zip(f.gap_k, f.gap_phase)], axis=0)
        gate = np.clip((gaps - f.gap_threshold) / 0.15 + 0.5, 0, 1)
        return f.amplitude * specular_brightness(tilt_deg, 0.3, 12.0) * profile * extent * gate

    @staticmethod
    def _hypoechoic(h: Hypoechoic, xw, yw, zw) -> np.ndarray:
        rx, ry, rz = xw - h.center[0], yw - h.center[1], zw - h.center[2]
        if h.axis is None:
            dist = np.sqrt(rx**2 + ry**2 + rz**2)
            lateral = np.hypot(rx, ry)
        else:
            along = rx * h.axis[0] + ry * h.axis[1]
            dist = np.sqrt((rx - along * h.axis[0]) ** 2 + (ry - along * h.axis[1]) ** 2 + rz**2)
            lateral = np.abs(rx * h.axis[1] - ry * h.axis[0])
        inside = np.clip((h.radius - dist) / 0.3 + 0.5, 0, 1)
        factor = 1.0 - (1.0 - h.echogenicity) * inside
        below = (rz > 0) & (dist > h.radius) & (lateral < h.radius)
        return factor * (1.0 + 0.3 * below)

    # -- frame ---------------------------------------------------------------------------------
    def render(
        self, scene: Scene, T_world_probe: np.ndarray, rng: np.random.Generator, scatterers: np.ndarray | None = None
    ) -> Frame:
        """Render the frame seen by a probe at ``T_world_probe`` (maps probe mm to world mm)."""
        g, im = self.grid, scene.imaging
        sz, sx = g.spacing
        px = min(sz, sx)
        T_pw = invert(T_world_probe)
        key = (id(scene), T_world_probe.tobytes())
        if self._cache is not None and self._cache[0] == key:
            echo, coherent = self._cache[1], self._cache[2]
        else:
            echo, coherent = self._tissue(scene, *self._plane_world(T_world_probe))
            for rod in scene.distractors:
                a, d = _probe_frame_line(T_pw, rod.start, rod.direction)
                beta = np.degrees(np.arcsin(min(abs(d[2]), 1.0)))
                bright = specular_brightness(beta, 0.3, 8.0)
                sub = _rod_window(a, d, rod.length, rod.diameter, g)
                if sub is not None:
                    geo = _RodGeometry(a, d, rod.length, self.X[sub], self.Z[sub])
                    coherent[sub] += _rod_echo(geo, rod.diameter, rod.amplitude, bright, im, px)
            self._cache = (key, echo, coherent)
        echo, coherent = echo.copy(), coherent.copy()
        mask = np.zeros((g.rows, g.cols), dtype=bool)
        record = {"has_needle": False}

        nd = scene.needle
        if nd is not None and nd.length > 0:
            echo, coherent, mask, record = self._needle(nd, T_pw, echo, coherent, im, px)

        if scatterers is None:
            scatterers = self.new_scatterers(rng)
        image = self._bmode(echo, coherent, scatterers, im, rng)
        return Frame(image, mask, record)

    def needle_mask(self, scene: Scene, T_world_probe: np.ndarray) -> tuple[np.ndarray, dict]:
        """Ground-truth mask and record only, without rendering the B-mode image (fast)."""
        nd = scene.needle
        if nd is None or nd.length <= 0:
            return np.zeros((self.grid.rows, self.grid.cols), dtype=bool), {"has_needle": False}
        T_pw = invert(T_world_probe)
        s, p, visible, a, d = needle_visibility(nd, T_pw, self.grid, scene.imaging)
        mask, _, _ = self._shaft(nd, a, d, scene.imaging)
        return mask, self._needle_record(nd, s, p, visible, a + nd.length * d, d, mask)

    def _shaft(self, nd: SceneNeedle, a: np.ndarray, d: np.ndarray, im: dict):
        """Mask (visible part, one diameter wide) and the projected shaft geometry in its window."""
        g = self.grid
        mask = np.zeros((g.rows, g.cols), dtype=bool)
        sub = _rod_window(a, d, nd.length, nd.diameter, g)
        geo = None
        if sub is not None:
            geo = _RodGeometry(a, d, nd.length, self.X[sub], self.Z[sub])
            r = nd.diameter / 2
            in_beam = np.abs(geo.y) <= beam_width(geo.cz, im) / 2
            mask[sub] = (geo.offset**2 + geo.along**2 <= r * r) & in_beam
        return mask, sub, geo

    def _needle(self, nd: SceneNeedle, T_pw: np.ndarray, echo, coherent, im: dict, px: float):
        g = self.grid
        s, p, visible, a, d = needle_visibility(nd, T_pw, g, im)
        beta = np.degrees(np.arcsin(min(abs(d[2]), 1.0)))
        shaft = specular_brightness(beta, nd.shaft_min_fraction, nd.shaft_beta0_deg)
        mask, sub, geo = self._shaft(nd, a, d, im)
        if sub is not None:
            coherent[sub] += _rod_echo(geo, nd.diameter, nd.shaft_amplitude, shaft, im, px)

        tip = a + nd.length * d
        tip_w = float(elevation_weight(tip[1], tip[2], im))
        tip_r = max(0.6 * nd.diameter, px)
        tip_sub = _rod_window(tip, d, 0.0, 6 * tip_r, g) if tip_w > 1e-3 else None
        if tip_sub is not None:
            dx2 = (self.X[tip_sub] - tip[0]) ** 2 + (self.Z[tip_sub] - tip[2]) ** 2
            coherent[tip_sub] += nd.tip_amplitude * tip_w * np.exp(-dx2 / (2 * tip_r**2))

        # Comet tail and shadow are cast along the beam (image columns), below the upper wall.
        w = elevation_weight(p[:, 1], p[:, 2], im)
        top, wcol = _column_profile(p, w, nd.diameter / 2, g)
        cols = np.flatnonzero(wcol > 0)
        if cols.size:
            below = self.Z[:, cols] - top[None, cols]
            sig = max(0.6 * px, 0.08)
            tail = sum(
                nd.reverb_ratio**k * np.exp(-((below - k * nd.diameter) ** 2) / (2 * sig**2))
                for k in range(1, nd.reverb_count + 1)
            )
            wc = wcol[None, cols]
            coherent[:, cols] += nd.shaft_amplitude * shaft * wc * tail
            echo[:, cols] *= np.where(below > nd.diameter, 1.0 - (1.0 - nd.shadow_factor) * wc, 1.0)

        record = self._needle_record(nd, s, p, visible, tip, d, mask)
        return echo, coherent, mask, record

    def _needle_record(self, nd: SceneNeedle, s, p, visible, tip, d, mask) -> dict:
        g = self.grid
        tip_row, tip_col = g.to_pixel(tip[0], tip[2])
        pn = float(np.hypot(d[0], d[2]))
        ds = s[1] - s[0] if len(s) > 1 else 0.0
        rec = {
            "has_needle": bool(mask.any()),
            "tip_row": float(tip_row),
            "tip_col": float(tip_col),
            "tip_x_mm": float(tip[0]),
            "tip_z_mm": float(tip[2]),
            "tip_visible": bool(visible[-1]),
            "angle_deg": float(np.degrees(np.arctan2(d[2], d[0])) % 180.0) if pn > 1e-9 else float("nan"),
            "visible_length_mm": float(visible.sum() * ds * pn),
            "inserted_length_mm": float(nd.length),
            "insertion_angle_deg": float(nd.insertion_angle_deg),
            "gauge": int(nd.gauge),
            "needle_diameter_mm": float(nd.diameter),
        }
        if visible.any():
            i0, i1 = np.flatnonzero(visible)[[0, -1]]
            for name, i in (("vis_start", i0), ("vis_end", i1)):
                r_, c_ = g.to_pixel(p[i, 0], p[i, 2])
                rec[f"{name}_row"], rec[f"{name}_col"] = float(r_), float(c_)
        return rec

    def _psf(self, im: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Axial kernel, lateral kernels at the focus and far from it, and each row's share of the far one."""
        g = self.grid
        sz, sx = g.spacing
        k_ax = _gaussian_kernel(im["axial_fwhm_mm"] / 2.355 / sz)
        k_f = _gaussian_kernel(im["lateral_fwhm_focus_mm"] / 2.355 / sx)
        k_w = _gaussian_kernel(im["lateral_fwhm_far_mm"] / 2.355 / sx)
        n = max(len(k_f), len(k_w))
        wide = np.clip(np.abs(g.z_mm() - im["focal_depth_mm"]) / (g.depth_mm / 2), 0, 1)[:, None]
        return k_ax, _pad_to(k_f, n), _pad_to(k_w, n), wide

    def blur(self, field: np.ndarray, im: dict) -> np.ndarray:
        """Separable PSF blur of a real or complex field; the lateral width grows away from the focus."""
        k_ax, k_f, k_w, wide = self._psf(im)

        def one(part: np.ndarray) -> np.ndarray:
            b = correlate1d(part, k_ax, axis=0, mode="nearest")
            return (1 - wide) * correlate1d(b, k_f, axis=1, mode="nearest") + wide * correlate1d(b, k_w, axis=1, mode="nearest")

        if np.iscomplexobj(field):
            return one(field.real) + 1j * one(field.imag)
        return one(field)

    def needle_layers(self, nd: SceneNeedle, T_world_probe: np.ndarray, im: dict):
        """The needle alone: coherent echo (before the PSF), shadow factor, exact mask and record.

        Tissue has unit echo here, so the shadow map is the factor by which the needle darkens the
        tissue below it (1 elsewhere). Used for composites on real backgrounds.
        """
        g = self.grid
        echo, coherent = np.ones((g.rows, g.cols)), np.zeros((g.rows, g.cols))
        if nd is None or nd.length <= 0:
            return coherent, echo, np.zeros((g.rows, g.cols), dtype=bool), {"has_needle": False}
        shadow, coherent, mask, record = self._needle(nd, invert(T_world_probe), echo, coherent, im, min(g.spacing))
        return coherent, shadow, mask, record

    def _bmode(self, echo, coherent, scatterers, im: dict, rng: np.random.Generator) -> np.ndarray:
        g = self.grid
        z = g.z_mm()
        k_ax, k_f, k_w, wide = self._psf(im)
        # Speckle power after blurring drops with the kernels' energy: pre-scale it back to unit power.
        lat_energy = ((1 - wide) ** 2) * (k_f @ k_f) + 2 * (1 - wide) * wide * (k_f @ k_w) + wide**2 * (k_w @ k_w)
        norm = 1.0 / np.sqrt((k_ax @ k_ax) * lat_energy)
        out = self.blur(scatterers * echo * norm + coherent, im)

        f_mhz = self.cfg.probe.center_frequency_mhz
        att_db = im["alpha_db_cm_mhz"] * f_mhz * 2.0 * (z / 10.0)
        focal_db = im["focal_gain_db"] * np.exp(-(((z - im["focal_depth_mm"]) / self.cfg.focal_zone.width_mm) ** 2))
        rx = 10.0 ** ((focal_db - att_db) / 20.0)[:, None]
        noise = self.cfg.speckle.electronic_noise
        noise_field = (rng.standard_normal(out.shape) + 1j * rng.standard_normal(out.shape)) * (noise / np.sqrt(2))
        envelope = np.abs(out * rx + noise_field)
        residual_db = im["tgc_residual_db"] * np.sin(2 * np.pi * z / (1.6 * g.depth_mm) + im["tgc_phase"])
        envelope *= 10.0 ** ((att_db + residual_db) / 20.0)[:, None]

        dr = im["dynamic_range_db"]
        db = 20.0 * np.log10(envelope + 1e-12) - LOG_RAYLEIGH_MEAN_DB
        grey = im["tissue_grey"] + 255.0 / dr * db
        return np.clip(np.rint(grey), 0, 255).astype(np.uint8)
