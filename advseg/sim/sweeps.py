"""Sweeps: sequences of probe poses over one scene, and the dataset writer.

Insertion mode and transverse mode are two ways of choosing poses for the same renderer:
- insertion: a static probe (in plane, or rotated by ``misalign_deg`` about its centre line and
  shifted by ``offset_mm`` along its short axis), the needle advancing frame by frame;
- transverse: the probe turned about 90 degrees, stepping along its short axis across the needle.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from ..data.format import write_dataset
from ..transforms import compose, misaligned_pose, rot_z, translation
from .backgrounds import load_backgrounds
from .composite import composite_frame
from .config import SimConfig, draw
from .render import Frame, Renderer
from .scene import Scene, sample_scene

MODES = ("insertion", "transverse")


@dataclass
class SweepPlan:
    """What one sweep renders: scene, per-frame poses and needle lengths."""

    sweep: str
    mode: str
    scene: Scene
    poses: list[np.ndarray]
    lengths: list[float]
    misalign_deg: list[float]
    offset_mm: list[float]
    static_probe: bool


def plan_insertion(rng: np.random.Generator, cfg: SimConfig, sweep: str, n_frames: int) -> SweepPlan:
    ic = cfg.insertion
    scene = sample_scene(rng, cfg, with_needle=rng.uniform() >= ic.no_needle_fraction)
    theta0 = off0 = 0.0
    drift = False
    if rng.uniform() < ic.misaligned_fraction:
        theta0 = rng.choice([-1.0, 1.0]) * draw(rng, ic.misalign_deg)
        off0 = rng.choice([-1.0, 1.0]) * draw(rng, ic.offset_mm)
        drift = bool(rng.uniform() < ic.drift_fraction)  # starts in plane, drifts to the misaligned pose
    t = np.linspace(0.0, 1.0, n_frames)
    ramp = t if drift else np.ones_like(t)
    thetas, offsets = list(theta0 * ramp), list(off0 * ramp)
    lengths = np.zeros(n_frames)
    if scene.needle is not None:
        nd = scene.needle
        # Arc length at which the needle reaches the edge of the field of view.
        reach = max(abs(nd.entry[0]) - cfg.probe.width_mm / 2, 0.0) / abs(nd.direction[0])
        n_pre = int(round(draw(rng, ic.pre_entry_frames) * n_frames))
        lengths[:n_pre] = np.linspace(0.0, 0.95 * reach, n_pre)
        first = min(reach + 2.0, nd.max_length)
        lengths[n_pre:] = np.linspace(first, nd.max_length, n_frames - n_pre)
    poses = [misaligned_pose(a, o) for a, o in zip(thetas, offsets)]
    return SweepPlan(sweep, "insertion", scene, poses, list(lengths), thetas, offsets, static_probe=not drift)


def plan_transverse(rng: np.random.Generator, cfg: SimConfig, sweep: str, n_frames: int) -> SweepPlan:
    tc = cfg.transverse
    scene = sample_scene(rng, cfg, with_needle=True)
    nd = scene.needle
    nd.length = nd.max_length
    angle = draw(rng, tc.angle_deg)
    span = draw(rng, tc.range_mm)
    # Centre the sweep on the inserted part of the needle (its lateral midpoint under the probe).
    lo, hi = sorted([nd.entry[0], nd.tip[0]])
    centre = float(np.clip((lo + hi) / 2, -cfg.probe.width_mm / 2, cfg.probe.width_mm / 2))
    positions = centre + np.linspace(-span / 2, span / 2, n_frames)
    poses = [compose(translation(x=float(x)), rot_z(angle)) for x in positions]
    return SweepPlan(
        sweep, "transverse", scene, poses, [nd.length] * n_frames, [angle] * n_frames, list(positions - centre), False
    )


def render_sweep(plan: SweepPlan, renderer: Renderer, rng: np.random.Generator) -> Iterator[Frame]:
    """Render every frame of a planned sweep; speckle stays correlated while the probe is static."""
    base = renderer.new_scatterers(rng) if plan.static_probe else None
    rho = renderer.cfg.speckle.decorrelation
    for i, (pose, length) in enumerate(zip(plan.poses, plan.lengths)):
        if plan.scene.needle is not None:
            plan.scene.needle.length = float(length)
        scat = None
        if base is not None:
            scat = np.sqrt(1 - rho) * base + np.sqrt(rho) * renderer.new_scatterers(rng)
        frame = renderer.render(plan.scene, pose, rng, scat)
        frame.record.update(
            sweep=plan.sweep,
            frame=i,
            mode=plan.mode,
            misalign_deg=float(plan.misalign_deg[i]),
            offset_mm=float(plan.offset_mm[i]),
            beam_width_focus_mm=plan.scene.imaging["beam_width_focus_mm"],
            dynamic_range_db=plan.scene.imaging["dynamic_range_db"],
        )
        yield frame


def sweep_modes(mode: str, n_sweeps: int) -> list[str]:
    """Mode of each sweep: all one mode, or alternating for ``both``."""
    if mode in MODES:
        return [mode] * n_sweeps
    if mode == "both":
        return [MODES[i % 2] for i in range(n_sweeps)]
    raise ValueError(f"mode must be one of insertion, transverse, both; got '{mode}'")


@dataclass(frozen=True)
class SweepTask:
    """Everything that decides one sweep's frames: its index, kind, seed and (composites) backgrounds."""

    index: int
    mode: str
    seed: np.random.SeedSequence
    n_frames: int
    backgrounds: tuple[int, ...] = ()  # composites: the background of each frame


def _sweep_frames(task: SweepTask, cfg: SimConfig, renderer: Renderer, backgrounds: list) -> list[tuple[str, Frame]]:
    rng = np.random.default_rng(task.seed)
    sweep = f"s{task.index:04d}"
    if task.mode == "composite":
        out = []
        for i, b in enumerate(task.backgrounds):
            fr = composite_frame(backgrounds[b], cfg, rng, (renderer.grid.rows, renderer.grid.cols))
            fr.record.update(sweep=sweep, frame=i, mode="composite")
            out.append((f"{sweep}_f{i:04d}", fr))
        return out
    planner = plan_insertion if task.mode == "insertion" else plan_transverse
    plan = planner(rng, cfg, sweep, task.n_frames)
    return [(f"{sweep}_f{fr.record['frame']:04d}", fr) for fr in render_sweep(plan, renderer, rng)]


_WORKER: tuple | None = None  # (cfg, renderer, backgrounds) of a simulation worker process


def _init_worker(cfg_dict: dict, shape: tuple[int, int], with_backgrounds: bool) -> None:
    global _WORKER
    cfg = SimConfig.from_dict(cfg_dict)
    _WORKER = (cfg, Renderer(cfg, *shape), load_backgrounds(cfg.background) if with_backgrounds else [])


def _worker_sweep(task: SweepTask) -> list[tuple[str, Frame]]:
    return _sweep_frames(task, *_WORKER)


PARALLEL_MIN_PIXELS = 25_000_000  # about 10 s of rendering: below it, starting worker processes costs more


def default_workers(n_frames: int, rows: int, cols: int) -> int:
    """Processes for a simulation: one per available core for large jobs, else one. Each spawned worker
    costs about 1-2 s to start (imports, the background library), so the quickstart's 640 frames of
    128 x 128 (4 s in one process) are faster in one; the paper's 657 x 671 frames are not."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return 1 if n_frames * rows * cols < PARALLEL_MIN_PIXELS else max(1, min(cores, 8))


def simulate_dataset(
    out: str | Path,
    cfg: SimConfig,
    n_sweeps: int,
    frames_per_sweep: int,
    image_size: tuple[int, int] = (657, 671),
    seed: int = 0,
    mode: str = "insertion",
    name: str = "advseg-sim",
    overwrite: bool = False,
    composite_fraction: float = 0.0,
    workers: int | None = None,
) -> Path:
    """Write a dataset in the AdvSeg folder format; the same seed gives identical bytes.

    Each sweep draws from its own child of ``SeedSequence(seed)``, so sweep *k* does not depend on
    how many sweeps are generated, nor on how many ``workers`` processes render them (default:
    :func:`default_workers`). A share ``composite_fraction`` of the sweeps (spread evenly) are
    composites: each of their frames is a different real background (``cfg.background``) with its
    own needle, and no background serves two sweeps while the library lasts. Files are written to
    a temporary folder and moved into place, so an interrupted run never leaves a half-written dataset.
    """
    rows, cols = (int(v) for v in image_size)
    if rows < 16 or cols < 16:
        raise ValueError(f"image_size must be at least 16 x 16, got {list(image_size)}")
    if n_sweeps < 1 or frames_per_sweep < 1:
        raise ValueError(f"n_sweeps and frames_per_sweep must be >= 1, got {n_sweeps}, {frames_per_sweep}")
    if not 0.0 <= composite_fraction <= 1.0:
        raise ValueError(f"composite_fraction must be in [0, 1], got {composite_fraction}")
    renderer = Renderer(cfg, rows, cols)
    children = np.random.SeedSequence(seed).spawn(n_sweeps)
    composite = [int((k + 1) * composite_fraction) > int(k * composite_fraction) for k in range(n_sweeps)]
    # Modes alternate over the simulated sweeps only, so composites never take all of one mode's sweeps.
    pure = iter(sweep_modes(mode, n_sweeps - sum(composite)))
    modes = ["composite" if c else next(pure) for c in composite]
    backgrounds = load_backgrounds(cfg.background) if any(composite) else []
    order = np.random.default_rng([seed, 1]).permutation(len(backgrounds)) if backgrounds else []
    tasks, j = [], 0
    for k, (m, child) in enumerate(zip(modes, children)):
        picks: tuple[int, ...] = ()
        if m == "composite":
            picks = tuple(int(order[(j * frames_per_sweep + i) % len(backgrounds)]) for i in range(frames_per_sweep))
            j += 1
        tasks.append(SweepTask(k, m, child, frames_per_sweep, picks))
    n_frames = n_sweeps * frames_per_sweep
    n_workers = default_workers(n_frames, rows, cols) if workers is None else max(1, int(workers))

    def frames():
        if n_workers == 1 or n_sweeps == 1:
            for task in tasks:
                yield from _sweep_frames(task, cfg, renderer, backgrounds)
            return
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        # spawn, not fork: the caller may hold OpenMP or OpenCV thread pools (a demo simulates after training).
        with ProcessPoolExecutor(min(n_workers, n_sweeps), mp.get_context("spawn"), _init_worker,
                                 (cfg.to_dict(), (rows, cols), bool(backgrounds))) as pool:
            for part in pool.map(_worker_sweep, tasks):  # in sweep order: the same bytes as one process
                yield from part

    info = {
        "name": name,
        "description": f"AdvSeg simulated B-mode needle sweeps ({mode}), seed {seed}",
        "pixel_spacing_mm": list(renderer.grid.spacing),
        "image_size": [rows, cols],
        "simulator": {"seed": seed, "mode": mode, "n_sweeps": n_sweeps, "frames_per_sweep": frames_per_sweep,
                      "composite_fraction": composite_fraction, "config": cfg.to_dict()},
    }
    return write_dataset(Path(out), frames(), info, overwrite=overwrite)


def simulate_spec(root: str | Path, cfg: SimConfig, spec: dict, workers: int | None = None) -> Path:
    """``simulate_dataset`` from a ``data.simulate``-style mapping (n_sweeps, frames_per_sweep, ...)."""
    return simulate_dataset(root, cfg, n_sweeps=int(spec["n_sweeps"]), frames_per_sweep=int(spec["frames_per_sweep"]),
                            image_size=tuple(spec["image_size"]), seed=int(spec["seed"]),
                            mode=str(spec.get("mode", "insertion")),
                            composite_fraction=float(spec.get("composite_fraction", 0.0) or 0.0), workers=workers)


def plan_misalignment_event(
    rng: np.random.Generator,
    cfg: SimConfig,
    n_frames: int,
    onset: int,
    misalign_deg: float,
    offset_mm: float = 0.0,
    ramp_frames: int = 5,
    sweep: str = "event",
) -> SweepPlan:
    """An in-plane insertion whose probe turns by ``misalign_deg`` and shifts by ``offset_mm``
    (about its centre line / along its short axis) over ``ramp_frames`` starting at ``onset``."""
    if not 0 <= onset < n_frames:
        raise ValueError(f"onset must be in [0, {n_frames}), got {onset}")
    aligned = SimConfig.from_dict({**cfg.to_dict(), "insertion": {**cfg.to_dict()["insertion"], "no_needle_fraction": 0.0,
                                                                   "misaligned_fraction": 0.0, "pre_entry_frames": 0.0}})
    plan = plan_insertion(rng, aligned, sweep, n_frames)
    ramp = np.clip((np.arange(n_frames) - onset + 1) / max(ramp_frames, 1), 0.0, 1.0)
    plan.misalign_deg = list(misalign_deg * ramp)
    plan.offset_mm = list(offset_mm * ramp)
    plan.poses = [misaligned_pose(a, o) for a, o in zip(plan.misalign_deg, plan.offset_mm)]
    plan.static_probe = False
    return plan
