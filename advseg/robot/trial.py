"""Simulated repositioning trials (paper Table II): misalign, detect, search, fit, reposition.

A trial: a needle in simulated tissue; the probe starts in plane, is shifted by ``dP`` along its
short axis and turned by ``dtheta`` about its centre line; the monitor watches the needle shrink;
a transverse search (probe turned 90 degrees, stepping along its short axis) gives one crossing
point per frame; DBSCAN + RANSAC fit the needle in {b}; Eq. (6) repositions the probe.

The expensive part (rendering and segmenting the frames) is done once per trial
(:func:`prepare_trial`); noise models are applied afterwards (:func:`evaluate_trial`), so a
sensitivity study over noise levels re-uses the same frames.

Noise sources (all from config, :class:`NoiseConfig`):
- robot tracking noise: a random rigid error on every frame's reported pose;
- hand-eye calibration error: one rigid error per trial, between true and believed probe poses,
  also corrupting the executed motion (it is commanded through the believed calibration);
- latency: image/pose time-stamp offset, a shift of ``speed * latency`` along the sweep;
- segmentation jitter (mm, in the image plane), outlier detections (random points) and dropouts;
- tissue deformation: the needle moves with the tissue the probe drags while it is repositioned,
  ``deformation_per_mm`` per mm of probe motion (translation + footprint half-length x rotation),
  sideways at the middle of the inserted shaft, so it pivots about the skin entry (which stays);
  the tissue also turns it, ``drag_rotation_per_deg`` degrees per degree of probe rotation;
- needle bending (``bend_mm``): a cantilever shaft (:mod:`advseg.robot.nonrigid`) whose tip
  deflection at 50 mm inserted length is ``bend_mm`` and grows as the cube of the length, bent in a
  random direction per trial. The transverse points lie on the bent shaft, and the errors are
  measured against its entry-to-tip chord (the straight line the new plane should hold);
- tissue compression (``compression``): the probe pressed on the skin during the search shortens
  the depths of the detected points by this axial strain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from ..needle import DetectionConfig, MisalignmentMonitor, MonitorConfig
from ..sim import Renderer, SimConfig, misaligned_pose, sample_scene
from ..sim.render import needle_visibility
from ..transforms import apply, compose, invert, make_transform, rot_z, translation
from .config import NoiseConfig, SearchConfig, TrialConfig
from .localize import NeedleNotFound, fit_needle_3d, short_line_point
from .nonrigid import bend_direction, cantilever_deflection, tip_deflection_mm
from .reposition import plane_errors, reposition


@dataclass
class TrialData:
    """What one trial saw before any noise: true poses, detected crossing pixels, monitor result."""

    scene: object
    theta_deg: float
    dp_mm: float
    T_mis: np.ndarray
    search_poses: list[np.ndarray]
    detections: list[tuple[float, float] | None]
    reference_length_mm: float
    monitor_flagged: bool
    seed: int


def _random_rigid(rng: np.random.Generator, sigma_mm: float, sigma_deg: float) -> np.ndarray:
    rot = Rotation.from_rotvec(np.radians(rng.normal(0.0, sigma_deg, 3))) if sigma_deg > 0 else None
    return make_transform(rot, rng.normal(0.0, sigma_mm, 3) if sigma_mm > 0 else (0.0, 0.0, 0.0))


def visible_length(scene, T_world_probe: np.ndarray, renderer: Renderer) -> float:
    s, p, vis, a, d = needle_visibility(scene.needle, invert(T_world_probe), renderer.grid, scene.imaging)
    return float(vis.sum() * (s[1] - s[0]) * math.hypot(d[0], d[2]))


def prepare_trial(seed: int, theta_deg: float, dp_mm: float, sim: SimConfig, renderer: Renderer, trial: TrialConfig,
                  search: SearchConfig, segment=None, monitor_cfg: MonitorConfig | None = None) -> TrialData:
    """Render (masks, or images for ``segment``) for one trial.

    ``segment(image)`` returns a mask, or ``(mask, probability)`` for sub-pixel short-line centres.
    """
    rng = np.random.default_rng(seed)
    cfg = SimConfig.from_dict({**sim.to_dict(), "needle": {**sim.to_dict()["needle"],
                                                          "insertion_angle_deg": list(trial.insertion_angle_deg)}})
    scene = sample_scene(rng, cfg, with_needle=True)
    scene.needle.length = scene.needle.max_length
    spacing = renderer.grid.spacing

    def seen_at(T) -> tuple[np.ndarray, np.ndarray | None]:
        if segment is None:
            return renderer.needle_mask(scene, T)[0], None
        out = segment(renderer.render(scene, T, rng).image)
        return out if isinstance(out, tuple) else (out, None)

    def mask_at(T) -> np.ndarray:
        return seen_at(T)[0]

    T0 = np.eye(4)
    T_mis = misaligned_pose(theta_deg, dp_mm, T0)
    mon = MisalignmentMonitor(monitor_cfg or MonitorConfig(min_history=min(5, trial.monitor_frames)), spacing=spacing)
    for _ in range(trial.monitor_frames):
        mon.update(mask_at(T0))
    flagged = any(mon.update(mask_at(T_mis)).misaligned for _ in range(3))

    ys = np.arange(-search.range_mm / 2, search.range_mm / 2 + 1e-9, search.step_mm)
    poses = [compose(T_mis, rot_z(search.turn_deg), translation(y=float(y))) for y in ys]
    nd_cfg = DetectionConfig(tip_rule="deepest", min_area_px=2)
    detections = [short_line_point(mask, spacing, search.correction, nd_cfg, search.short_line_max_mm, prob)
                  for mask, prob in map(seen_at, poses)]
    return TrialData(scene, theta_deg, dp_mm, T_mis, poses, detections, visible_length(scene, T0, renderer), flagged, seed)


def evaluate_trial(data: TrialData, noise: NoiseConfig, search: SearchConfig, trial: TrialConfig,
                   renderer: Renderer, noise_seed: int, details: dict | None = None) -> dict:
    """Apply the noise models to a prepared trial, fit the needle, reposition, and score.

    A failed trial's ``failure`` is one of :data:`~advseg.robot.localize.FAILURES`. ``details``, when
    given, receives the points, the fit and the poses (for the 3-D figure).
    """
    rng = np.random.default_rng(noise_seed)
    grid = renderer.grid
    nd = data.scene.needle
    # Bending draws from its own stream, so switching it on leaves every other noise draw as it was.
    bend_tip = tip_deflection_mm(noise.bend_mm, nd.length) if noise.bend_mm > 0 else 0.0
    bend_dir = bend_direction(np.random.default_rng([noise_seed, 7]), nd.direction) if bend_tip else np.zeros(3)
    E = _random_rigid(rng, noise.calibration_mm, noise.calibration_deg)  # believed = true . E
    lag = search.speed_mm_s * noise.latency_ms / 1000.0
    points = []
    depth = grid.depth_mm
    for T, det in zip(data.search_poses, data.detections):
        if rng.uniform() < noise.dropout_rate:
            continue
        outlier = rng.uniform() < noise.outlier_rate
        if outlier:
            det = (rng.uniform(0, grid.rows - 1), rng.uniform(0, grid.cols - 1))
        elif det is None:
            continue
        p = grid.to_probe(*det)
        on_shaft = apply(T, p)
        if noise.segmentation_jitter_mm > 0:
            p = p + np.array([rng.normal(0, noise.segmentation_jitter_mm), 0.0, rng.normal(0, noise.segmentation_jitter_mm)])
        p[2] = min(max(p[2] * (1.0 - noise.compression), 0.0), depth)
        believed = T @ E @ _random_rigid(rng, noise.tracking_mm, noise.tracking_deg) @ translation(y=lag)
        bent = 0.0 if outlier or not bend_tip else cantilever_deflection((on_shaft - nd.entry) @ nd.direction,
                                                                          nd.length, bend_tip)
        points.append(apply(believed, p) + bent * bend_dir)
    out = {"theta_deg": data.theta_deg, "dp_mm": data.dp_mm, "seed": data.seed, "n_points": len(points),
           "monitor_flagged": data.monitor_flagged, "n_short_lines": sum(d is not None for d in data.detections)}
    if details is not None:
        details.update(points=np.array(points).reshape(-1, 3), T_mis=data.T_mis, scene=data.scene)
    try:
        line = fit_needle_3d(np.array(points), search.dbscan_eps_mm, search.dbscan_min_samples,
                             search.ransac_residual_mm, search.ransac_max_trials, search.min_points, seed=noise_seed)
    except NeedleNotFound as e:
        kind = "no_short_line" if out["n_short_lines"] == 0 else e.kind
        return {**out, "found": False, "success": False, "e_p_mm": math.nan, "e_theta_deg": math.nan,
                "failure": kind, "reason": str(e)}
    believed_mis = data.T_mis @ E @ _random_rigid(rng, noise.tracking_mm, noise.tracking_deg)
    adj = reposition(line.point, line.direction, believed_mis)
    delta = compose(translation(y=adj.dp_mm), rot_z(adj.dtheta_deg))
    T_new = data.T_mis @ E @ delta @ invert(E)  # the motion is commanded through the believed calibration

    moved = abs(adj.dp_mm) + trial.footprint_half_mm * math.radians(abs(adj.dtheta_deg))
    searched = nd.length * np.asarray(nd.direction) + bend_tip * bend_dir  # entry to tip of the shaft the search saw
    fit_angle = math.degrees(math.acos(min(1.0, abs(float(line.direction @ searched)) / np.linalg.norm(searched))))
    drag = np.zeros(3)
    if noise.deformation_per_mm > 0:
        lateral = np.cross([0.0, 0.0, 1.0], nd.direction)
        lateral /= max(np.linalg.norm(lateral), 1e-12)
        drag = rng.normal(0.0, noise.deformation_per_mm * moved) * lateral
    # The inserted shaft follows the dragged tissue at its middle while the skin entry stays (the hub
    # is held): the needle turns about its entry, so drag costs e_theta as well as e_p.
    half = 0.5 * nd.length * np.asarray(nd.direction, float)
    moved_needle = replace(nd, direction=(half + drag) / np.linalg.norm(half + drag))
    if noise.drag_rotation_per_deg > 0:  # the tissue turns the needle (and its bend) about the vertical at the entry
        turn = Rotation.from_rotvec(np.radians(rng.normal(0.0, noise.drag_rotation_per_deg * abs(adj.dtheta_deg)))
                                    * np.array([0.0, 0.0, 1.0]))
        moved_needle = replace(moved_needle, direction=turn.apply(moved_needle.direction))
        bend_dir = turn.apply(bend_dir)
    if bend_tip:  # the bent shaft's entry-to-tip chord is the line the new plane should hold
        chord = moved_needle.length * np.asarray(moved_needle.direction) + bend_tip * bend_dir
        moved_needle = replace(moved_needle, direction=chord / np.linalg.norm(chord), length=float(np.linalg.norm(chord)))
    e_p, e_th = plane_errors(moved_needle.entry + 0.5 * moved_needle.length * moved_needle.direction,
                             moved_needle.direction, T_new)
    scene_after = replace(data.scene, needle=moved_needle)
    vis = visible_length(scene_after, T_new, renderer)
    success = bool(vis >= trial.success_fraction * data.reference_length_mm)
    if details is not None:
        details.update(line=line, T_new=T_new, needle_after=moved_needle)
    return {**out, "found": True, "success": success, "failure": "" if success else "not_visible_after",
            "reason": "" if success else (f"needle visible over {vis:.1f} mm after repositioning, under "
                                          f"{trial.success_fraction:g} x {data.reference_length_mm:.1f} mm in plane"),
            "e_p_mm": e_p, "e_theta_deg": e_th, "dp_applied_mm": adj.dp_mm, "dtheta_applied_deg": adj.dtheta_deg,
            "fit_rms_mm": line.rms_mm, "fit_angle_error_deg": fit_angle, "n_inliers": int(line.inliers.sum()),
            "visible_after_mm": vis,
            "visible_in_plane_mm": data.reference_length_mm}
