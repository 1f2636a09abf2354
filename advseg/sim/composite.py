"""Composite scenes: the simulated needle on real needle-free tissue, in the linear envelope domain.

A background frame is log-compressed; with a dynamic range ``DR`` drawn per frame, grey ``g``
maps back to the envelope ``A = 10^((g/255 - 1) DR / 20)``. The needle's coherent echo (the same
3-D geometry, beam profile, specular shaft, tip and reverberation as pure simulation), blurred by
the PSF, is added with a random speckle phase, the tissue below it is multiplied by its shadow,
and the sum is compressed again with the same ``DR``. Pixels the needle does not touch keep their
grey value exactly; the mask comes from the geometry, never from the image.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from ..geometry import fit_line
from ..transforms import compose, misaligned_pose, rot_z, translation
from .backgrounds import Background
from .config import SimConfig, draw
from .render import Frame, Renderer
from .scene import SceneNeedle, sample_imaging, sample_needle
from .speckle import gaussian_blur

NEEDLE_TEXTURE = 0.3  # relative complex fluctuation of the needle echo (steel surface, not a mirror)


def _window(bg: Background, rng: np.random.Generator, scale: float, aspect: float) -> tuple[int, int, int, int]:
    """A random sub-window (top, left, height, width) of the field with the output's aspect ratio."""
    H, W = bg.image.shape
    hmax, wmax = _largest(H, W, aspect)
    h, w = max(int(round(hmax * scale)), 8), max(int(round(wmax * scale)), 8)
    h, w = min(h, H), min(w, W)
    top = int(rng.integers(0, H - h + 1))
    left = int(rng.integers(0, W - w + 1))
    return top, left, h, w


def _largest(H: int, W: int, aspect: float) -> tuple[float, float]:
    """The height and width of the largest window of ``aspect`` (width / height) in an H x W field."""
    return (H, H * aspect) if W / H >= aspect else (W / aspect, W)


def turned_window(field: tuple[int, int], rng: np.random.Generator, scale: float, aspect: float,
                  angle_deg: float) -> tuple[tuple[int, int, int, int], np.ndarray]:
    """A random window (top, left, height, width) of the field with the output's aspect ratio, turned by
    ``angle_deg`` about its centre, and the matrix that samples it: the turned window's bounding box lies
    inside the field (the window shrinks until it does), so no pixel comes from beyond the field's edge.
    ``field``: (rows, cols); the matrix is ``cv2.warpAffine``'s, to an output of (width, height)."""
    H, W = field
    hmax, wmax = _largest(H, W, aspect)
    h, w = hmax * scale, wmax * scale
    c, s = abs(np.cos(np.radians(angle_deg))), abs(np.sin(np.radians(angle_deg)))
    fit = min(1.0, (H - 1) / (h * c + w * s), (W - 1) / (w * c + h * s))
    h, w = max(int(h * fit), 8), max(int(w * fit), 8)
    bh, bw = h * c + w * s, w * c + h * s  # the turned window's bounding box
    # centres in pixel coordinates (0 .. H-1), where cv2 puts its samples
    cy = float(rng.uniform(bh / 2, max(H - 1 - bh / 2, bh / 2)))
    cx = float(rng.uniform(bw / 2, max(W - 1 - bw / 2, bw / 2)))
    m = cv2.getRotationMatrix2D((cx, cy), angle_deg, 1.0)
    m[:, 2] += np.array([(w - 1) / 2 - cx, (h - 1) / 2 - cy])  # the window's centre to the output's centre
    return (int(round(cy - (h - 1) / 2)), int(round(cx - (w - 1) / 2)), h, w), m


def sample_turned(a: np.ndarray, m: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """The turned window (``hw``: height, width) that :func:`turned_window`'s matrix ``m`` samples from ``a``.
    Every sample lies inside ``a``; the replicated border only meets bilinear weights at its last pixel."""
    return cv2.warpAffine(a, m, (hw[1], hw[0]), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def _tissue(bg: Background, rng: np.random.Generator, scale: float, shape: tuple[int, int],
            angle_deg: float | None) -> tuple[tuple[int, int, int, int], np.ndarray, np.ndarray | None]:
    """The window (top, left, h, w) of the background's field, its tissue resized to ``shape`` (float) and
    its hard-negative mask (bool) when it has one; ``angle_deg`` turns the window (None: as it is)."""
    rows, cols = shape
    if angle_deg is None:
        top, left, h, w = _window(bg, rng, scale, cols / rows)
        tissue = bg.image[top:top + h, left:left + w]
        hard = None if bg.hard_negative is None else bg.hard_negative[top:top + h, left:left + w].astype(np.float32)
    else:
        (top, left, h, w), m = turned_window(bg.image.shape, rng, scale, cols / rows, angle_deg)
        tissue = sample_turned(bg.image, m, (h, w))
        hard = None if bg.hard_negative is None else sample_turned(bg.hard_negative.astype(np.float32), m, (h, w))
    hard_mask = None if hard is None else _resize(hard, shape) >= 0.5
    return (top, left, h, w), _resize(tissue, shape).astype(np.float64), hard_mask


def _resize(a: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    rows, cols = shape
    interp = cv2.INTER_AREA if a.shape[0] >= rows else cv2.INTER_LINEAR
    return cv2.resize(a, (cols, rows), interpolation=interp)


def _place_parallel(nd: SceneNeedle, hard: np.ndarray, spacing: tuple[float, float], depth: float,
                    width: float, rng: np.random.Generator) -> SceneNeedle | None:
    """The needle laid parallel to the largest real bright line, 1.5-5 mm above or below it."""
    n, labels, stats, _ = cv2.connectedComponentsWithStats(hard.astype(np.uint8), connectivity=8)
    if n < 2:
        return None
    rows, cols = np.nonzero(labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA])))
    if rows.size < 20:
        return None
    pts = np.column_stack([cols * spacing[1] - width / 2, rows * spacing[0]])  # (x, z) mm
    centre, direction = fit_line(pts)
    dx, dz = (direction if direction[0] >= 0 else -direction)
    angle = float(np.degrees(np.arctan2(abs(dz), dx)))
    if not 5.0 <= angle <= 60.0:
        return None
    side = -1.0 if dz >= 0 else 1.0  # entering on the side where the line is shallower
    a = np.radians(angle)
    entry_x = side * (width / 2 + rng.uniform(0.0, 3.0))
    offset = rng.choice([-1.0, 1.0]) * rng.uniform(1.5, 5.0)
    entry_z = centre[1] + (entry_x - centre[0]) * dz / dx + offset
    if not 0.0 <= entry_z <= depth - 6.0:
        return None
    direction3 = np.array([-side * np.cos(a), 0.0, np.sin(a)])
    max_len = min((depth - 2.0 - entry_z) / np.sin(a), (abs(entry_x) + 0.85 * width / 2) / np.cos(a))
    return replace(nd, entry=np.array([entry_x, 0.0, entry_z]), direction=direction3, insertion_angle_deg=angle,
                   max_length=float(max_len))


def cut_gaps(coherent: np.ndarray, mask: np.ndarray, spacing: tuple[float, float], n: int, gap_mm,
             rng: np.random.Generator) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """The echo with ``n`` stretches of the shaft (``gap_mm`` long each, along its axis) silenced.

    Everything whose projection on the shaft's axis falls in a gap goes, its reverberation below too;
    returns the echo and the gaps as (start, end) mm along the axis from the mask's first pixel.
    """
    rows, cols = np.nonzero(mask)
    if n <= 0 or rows.size < 2:
        return coherent, []
    sz, sx = spacing
    c, d = fit_line(np.column_stack([cols * sx, rows * sz]))
    rr, cc = np.mgrid[: mask.shape[0], : mask.shape[1]]
    t = (cc * sx - c[0]) * d[0] + (rr * sz - c[1]) * d[1]
    t_mask = t[rows, cols]
    lo, hi = float(t_mask.min()), float(t_mask.max())
    out, gaps = coherent.copy(), []
    for _ in range(n):
        length = draw(rng, gap_mm)
        if length >= hi - lo:  # the whole shaft (a half-open stretch could keep an end pixel by rounding)
            start, length = lo, hi - lo
            out[(t >= lo) & (t <= hi)] = 0
        else:
            start = float(rng.uniform(lo, hi - length))
            out[(t >= start) & (t < start + length)] = 0
        gaps.append((start - lo, start - lo + length))
    return out, gaps


def _grey(x: np.ndarray, dr: float) -> np.ndarray:
    """Envelope to 8-bit grey by log compression over ``dr`` dB (unclipped)."""
    return 255.0 * (1.0 + 20.0 * np.log10(x + 1e-12) / dr)


def composite_frame(bg: Background, cfg: SimConfig, rng: np.random.Generator, shape: tuple[int, int]) -> Frame:
    """One composite frame of ``shape`` (rows, cols) on background ``bg``."""
    bc = cfg.background
    rows, cols = shape
    scale = draw(rng, bc.window_scale)
    # Drawn only when enabled, so the default (0) leaves every other frame's random stream as it was.
    turn = draw(rng, bc.tissue_rotation_deg) if bc.tissue_rotation_deg != 0 else None
    (top, left, h, w), tissue, hard = _tissue(bg, rng, scale, shape, turn)

    depth = draw(rng, bc.field_depth_mm)
    width = depth * cols / rows  # square pixels
    ef = bc.entry_depth_fraction
    entry = [ef * depth] if isinstance(ef, (int, float)) else [ef[0] * depth, ef[1] * depth]
    fcfg = replace(cfg, probe=replace(cfg.probe, width_mm=width, depth_mm=depth),
                   needle=replace(cfg.needle, insertion_angle_deg=bc.needle_angle_deg, max_tip_depth_mm=depth - 2.0,
                                  entry_depth_mm=entry if len(entry) == 2 else entry[0]))
    renderer = Renderer(fcfg, rows, cols)
    imaging = sample_imaging(rng, fcfg)

    needle = None
    if rng.uniform() >= bc.no_needle_fraction:
        needle = sample_needle(rng, fcfg, float(rng.choice([-1.0, 1.0])))
        if hard is not None and hard.any() and rng.uniform() < bc.hard_negative_fraction:
            needle = _place_parallel(needle, hard, renderer.grid.spacing, depth, width, rng) or needle
        reach = max(abs(needle.entry[0]) - width / 2, 0.0) / max(abs(needle.direction[0]), 1e-6)
        needle.length = float(rng.uniform(min(reach + 2.0, needle.max_length), needle.max_length))
    pose = np.eye(4)
    out_of_plane = needle is not None and rng.uniform() < bc.out_of_plane_fraction
    if out_of_plane:
        pose = misaligned_pose(rng.choice([-1.0, 1.0]) * draw(rng, bc.out_of_plane_deg),
                               rng.choice([-1.0, 1.0]) * draw(rng, bc.out_of_plane_mm))
    # Drawn only when enabled, so the default (0) leaves every other frame's random stream as it was.
    transverse = (needle is not None and not out_of_plane and bc.transverse_fraction > 0
                  and rng.uniform() < bc.transverse_fraction)
    if transverse:  # the probe turned about its centre line, placed over the inserted part of the shaft
        lo, hi = sorted([float(needle.entry[0]), float(needle.tip[0])])
        lo, hi = max(lo, -width / 2), min(hi, width / 2)
        pose = compose(translation(x=float(rng.uniform(lo, max(hi, lo)))), rot_z(draw(rng, fcfg.transverse.angle_deg)))

    coherent, shadow, mask, record = renderer.needle_layers(needle, pose, imaging)
    gaps: list = []
    if bc.shaft_gaps != 0:  # drawn only when enabled: the default keeps every frame's random stream
        coherent, gaps = cut_gaps(coherent, mask, renderer.grid.spacing, int(round(draw(rng, bc.shaft_gaps))),
                                  bc.gap_mm, rng)
    gain = 10.0 ** (draw(rng, bc.needle_gain_db) / 20.0)
    texture = 1.0 + NEEDLE_TEXTURE * (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / np.sqrt(2)
    if bc.needle_psf == "speckle":  # the background's own grain, scaled from its field to this window
        fr, fc = bg.psf_fwhm_px
        psf = (fr * rows / h, fc * cols / w)
        echo, shadow = gaussian_blur(gain * coherent * texture, psf), gaussian_blur(shadow, psf)
        record.update(needle_psf_fwhm_px=[float(psf[0]), float(psf[1])])
    else:
        echo = renderer.blur(gain * coherent * texture, imaging)
        shadow = renderer.blur(shadow, imaging)
    phase = np.exp(2j * np.pi * rng.uniform(size=shape))

    dr = draw(rng, bc.dynamic_range_db)
    envelope = 10.0 ** ((tissue / 255.0 - 1.0) * dr / 20.0)
    lit = tissue > 5
    ref = float(np.median(envelope[lit])) if lit.any() else float(np.median(envelope))
    touched = (np.abs(echo) > 1e-9) | (shadow < 1.0 - 1e-9)
    blend = bc.blend[0] if len(bc.blend) == 1 else str(rng.choice(bc.blend))
    if blend == "envelope":  # coherent sum with the tissue's echo, then log compression
        grey = _grey(np.abs(envelope * shadow * phase + ref * echo), dr)
    else:  # the shadowed tissue and the needle compressed apart, then combined in grey levels
        t_g = np.clip(_grey(envelope * shadow, dr), 0, 255)
        n_g = np.clip(_grey(ref * np.abs(echo), dr), 0, 255)
        grey = np.maximum(t_g, n_g) if blend == "max" else 255.0 - (255.0 - t_g) * (255.0 - n_g) / 255.0
    grey = np.where(touched, grey, tissue)
    image = np.clip(np.rint(grey), 0, 255).astype(np.uint8)
    record.update(blend=blend, shaft_gaps=len(gaps))

    sz, sx = renderer.grid.spacing
    record.update(kind="composite", background=bg.key, pixel_spacing_row_mm=float(sz), pixel_spacing_col_mm=float(sx),
                  assumed_dynamic_range_db=float(dr), field_crop=_box(bg.crop.top, bg.crop.left, bg.crop.height,
                                                                       bg.crop.width),
                  field_window=_box(top, left, h, w), tissue_rotation_deg=float(turn or 0.0), out_of_plane=bool(out_of_plane), transverse=bool(transverse),
                  hard_negative_px=int(hard.sum()) if hard is not None else 0,
                  beam_width_focus_mm=imaging["beam_width_focus_mm"])
    # The look-alike target: the real bright lines of the window, minus any pixel the needle covers.
    lookalike = None if hard is None else hard & ~mask.astype(bool)
    return Frame(image, mask, record, lookalike)


def _box(top: int, left: int, h: int, w: int) -> str:
    return f"{top} {left} {h} {w}"
