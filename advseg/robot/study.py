"""The paper's Table II as a study: a grid of simulated misalignments, each trial repositioned, the
errors summarised per cell; a noise sensitivity study and a calibration of the noise levels against the
paper's table. :func:`run_study` is the one entry point (``scripts/reposition.py`` adapts its config)."""

from __future__ import annotations

import csv
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Callable

import numpy as np

from ..jsonio import write_json
from ..sim import Renderer, SimConfig
from ..stats import mean_std
from .localize import FAILURES
from .plots import plot_errors, plot_trial_3d
from .trial import (
    NoiseConfig,
    SearchConfig,
    TrialConfig,
    TrialData,
    evaluate_trial,
    prepare_trial,
)


def _failures(rows: list[dict]) -> dict[str, int]:
    return {k: n for k in FAILURES if (n := sum(r.get("failure") == k for r in rows))}


def summarise_trials(rows: list[dict]) -> dict:
    cells = {}
    for key in sorted({(r["theta_deg"], r["dp_mm"]) for r in rows}):
        sub = [r for r in rows if (r["theta_deg"], r["dp_mm"]) == key]
        cells[f"theta{key[0]:g}_dp{key[1]:g}"] = {
            "theta_deg": key[0], "dp_mm": key[1], "n_trials": len(sub), "n_success": sum(r["success"] for r in sub),
            "e_p_mm": mean_std(r["e_p_mm"] for r in sub), "e_theta_deg": mean_std(r["e_theta_deg"] for r in sub),
            "failures": _failures(sub)}
    return {"n_trials": len(rows), "n_success": int(sum(r["success"] for r in rows)),
            "n_detected_by_monitor": int(sum(r["monitor_flagged"] for r in rows)),
            "e_p_mm": mean_std(r["e_p_mm"] for r in rows), "e_theta_deg": mean_std(r["e_theta_deg"] for r in rows),
            "failures": _failures(rows), "cells": cells}


def table2_markdown(summary: dict, thetas, dps, title: str | None = None) -> str:
    head = "| dTheta \\ dP | " + " | ".join(f"{p:g} mm" for p in dps) + " |"
    lines = ([f"### {title}", ""] if title else []) + [
        "Repositioning errors e_p (mm) / e_theta (deg), mean +- std over the trials of each cell "
        "(successful trials / trials).", "", head, "|---|" + "---|" * len(dps)]
    for t in thetas:
        cells = []
        for p in dps:
            c = summary["cells"][f"theta{t:g}_dp{p:g}"]
            cells.append(f"{c['e_p_mm']['mean']:.2f} +- {c['e_p_mm']['std']:.2f} / "
                         f"{c['e_theta_deg']['mean']:.2f} +- {c['e_theta_deg']['std']:.2f} ({c['n_success']}/{c['n_trials']})")
        lines.append(f"| {t:g} deg | " + " | ".join(cells) + " |")
    lines += ["", f"All trials: e_p {summary['e_p_mm']['mean']:.2f} +- {summary['e_p_mm']['std']:.2f} mm, e_theta "
              f"{summary['e_theta_deg']['mean']:.2f} +- {summary['e_theta_deg']['std']:.2f} deg; "
              f"{summary['n_success']}/{summary['n_trials']} trials with the needle visible again; "
              f"{summary['n_detected_by_monitor']}/{summary['n_trials']} misalignments flagged by the monitor."]
    if summary.get("failures"):
        lines += ["", "Failures: " + ", ".join(f"{k} {n}" for k, n in summary["failures"].items()) + " ("
                  + "; ".join(f"{c['theta_deg']:g} deg / {c['dp_mm']:g} mm: "
                              + ", ".join(f"{k} {n}" for k, n in c["failures"].items())
                              for c in summary["cells"].values() if c["failures"]) + ")."]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class StudyGrid:
    """The (dTheta, dP) cells of Table II, ``trials`` trials each, and the seed their scenes come from."""

    theta_deg: tuple[float, ...] = (5.0, 10.0, 15.0)
    dp_mm: tuple[float, ...] = (0.0, 3.0, 6.0)
    trials: int = 5
    seed: int = 0


Segment = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]  # image -> (mask, probability)


def prepare_grid(grid: StudyGrid, sim: SimConfig, renderer: Renderer, trial: TrialConfig, search: SearchConfig,
                 segment: Segment | None) -> list[TrialData]:
    """The prepared trials of the grid (rendered and segmented once; noise is applied later)."""
    prepared = []
    for i, t in enumerate(grid.theta_deg):
        for j, p in enumerate(grid.dp_mm):
            for k in range(int(grid.trials)):
                s = int(np.random.SeedSequence([grid.seed, i, j, k]).generate_state(1)[0])
                prepared.append(prepare_trial(s, float(t), float(p), sim, renderer, trial, search, segment))
    return prepared


def _write_rows(rows: list[dict], summary: dict, out: Path, suffix: str = "") -> None:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with (out / f"trials{suffix}.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, restval="")
        w.writeheader()
        w.writerows(rows)
    with (out / f"table2{suffix}.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["theta_deg", "dp_mm", "n_trials", "n_success", "e_p_mean", "e_p_std", "e_theta_mean", "e_theta_std",
                    *FAILURES])
        for c in summary["cells"].values():
            w.writerow([c["theta_deg"], c["dp_mm"], c["n_trials"], c["n_success"], c["e_p_mm"]["mean"],
                        c["e_p_mm"]["std"], c["e_theta_deg"]["mean"], c["e_theta_deg"]["std"],
                        *[c["failures"].get(k, 0) for k in FAILURES]])


def run_study(out: Path, sim: SimConfig, trial: TrialConfig, search: SearchConfig, noise: NoiseConfig,
              grid: StudyGrid, segment: Segment | None = None, source: str = "ground-truth masks + noise",
              compare_ground_truth: bool = True, figures: bool = True, sensitivity: bool = True,
              scales: tuple[float, ...] = (0.0, 1.0, 2.0, 4.0), calibration: dict | None = None) -> tuple[dict, str]:
    """Table II over ``grid`` into ``out``: trials.csv, table2.csv/.md, errors.png, figures/, results.json.

    ``segment`` (a network, named ``source``) segments the transverse frames; with it and
    ``compare_ground_truth``, ground-truth masks + noise run on the same trials beside it. Without it,
    the ground-truth masks + noise alone. ``sensitivity``: each noise source alone at ``scales`` x its
    level (also run at the calibrated levels); ``calibration`` (the ``calibrate`` config): noise levels that match the paper's table.
    Returns the summary and the markdown table.
    """
    if calibration is not None:
        noise_repeats(calibration)  # before anything is rendered or written
    renderer = Renderer(sim, *trial.image_size)
    out.mkdir(parents=True, exist_ok=True)
    thetas, dps = list(grid.theta_deg), list(grid.dp_mm)
    prepared = prepare_grid(grid, sim, renderer, trial, search, segment)
    details: list[dict] = [{} for _ in prepared]
    rows = [evaluate_trial(d, noise, search, trial, renderer, noise_seed=d.seed + 1, details=x)
            for d, x in zip(prepared, details)]
    summary = summarise_trials(rows)
    if segment is None:
        source = "ground-truth masks + noise"
    summary["config"] = {"noise": asdict(noise), "search": asdict(search), "trial": asdict(trial), "seed": grid.seed,
                         "segmentation": source}
    text = table2_markdown(summary, thetas, dps, f"Network in the loop ({source})" if segment else None)
    if segment is not None and compare_ground_truth:
        gt_prepared = prepare_grid(grid, sim, renderer, trial, search, None)
        gt_rows = [evaluate_trial(d, noise, search, trial, renderer, noise_seed=d.seed + 1) for d in gt_prepared]
        for row, net, gt in zip(rows, prepared, gt_prepared):
            row.update(short_line_agreement(net, gt, renderer.grid.spacing))
        summary["short_lines"] = {"recall": mean_std(r["short_line_recall"] for r in rows),
                                  "error_mm": mean_std(r["short_line_error_mm"] for r in rows)}
        summary["ground_truth"] = summarise_trials(gt_rows)
        _write_rows(gt_rows, summary["ground_truth"], out, "_ground_truth")
        sl = summary["short_lines"]
        text += (f"\nThe network found the short line in {100 * sl['recall']['mean']:.0f} % of the search frames that show "
                 f"the needle (mean over trials), {sl['error_mm']['mean']:.2f} mm from the ground truth's centre "
                 "(median per trial, mean over trials).\n")
        text += "\n" + table2_markdown(summary["ground_truth"], thetas, dps, "Ground-truth masks + noise (same trials)")
    _write_rows(rows, summary, out)
    (out / "table2.md").write_text(text)
    plot_errors(rows, out / "errors.png")
    if figures:
        (out / "figures").mkdir(exist_ok=True)
        seen = set()
        for row, x in zip(rows, details):  # the first trial of each cell
            key = (row["theta_deg"], row["dp_mm"])
            if key not in seen:
                seen.add(key)
                plot_trial_3d(x, row, renderer.grid, out / "figures" / f"trial_theta{key[0]:g}_dp{key[1]:g}.png")
    if sensitivity:
        summary["sensitivity"] = noise_sensitivity(prepared, noise, search, trial, renderer, list(scales), out)
    if calibration is not None:
        summary["calibration"] = calibrate(prepared, noise, search, trial, renderer, calibration,
                                           list(scales), out / "calibrated", thetas, dps)
    write_json(out / "results.json", summary)
    return summary, text


def short_line_agreement(net, gt, spacing: tuple[float, float]) -> dict[str, float]:
    """How the network's transverse detections compare with the ground truth's on the same frames:
    the share of the frames with a crossing where it found one, and the median in-plane distance (mm)."""
    pairs = [(n, g) for n, g in zip(net.detections, gt.detections) if g is not None]
    found = [(n, g) for n, g in pairs if n is not None]
    err = [float(np.hypot((n[0] - g[0]) * spacing[0], (n[1] - g[1]) * spacing[1])) for n, g in found]
    return {"short_line_recall": len(found) / len(pairs) if pairs else float("nan"),
            "short_line_error_mm": float(np.median(err)) if err else float("nan")}


def misalignment_size_mm(theta_deg: float, dp_mm: float, footprint_half_mm: float) -> float:
    """One number per cell for trend tests: the probe motion the correction needs (mm at the footprint's end)."""
    return abs(dp_mm) + footprint_half_mm * np.radians(abs(theta_deg))


def trend(summary: dict, footprint_half_mm: float) -> dict[str, float]:
    """Spearman rho between each cell's misalignment size and its mean e_p / e_theta."""
    from scipy.stats import spearmanr

    cells = list(summary["cells"].values())
    size = [misalignment_size_mm(c["theta_deg"], c["dp_mm"], footprint_half_mm) for c in cells]
    out = {}
    for key in ("e_p_mm", "e_theta_deg"):
        means = [c[key]["mean"] for c in cells]
        out[key] = float(spearmanr(size, means).statistic) if len(cells) > 2 and np.all(np.isfinite(means)) else np.nan
    return out


def noise_repeats(ccfg) -> int:
    """``calibrate.noise_repeats``, checked (at least 1)."""
    repeats = ccfg.get("noise_repeats", 1)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ValueError(f"calibrate.noise_repeats={repeats!r}: must be a whole number of at least 1")
    return repeats


def calibrate(prepared, noise: NoiseConfig, search, trial, renderer, ccfg: dict, scales, out: Path, thetas, dps) -> dict:
    """Noise levels at which the simulated Table II matches the paper's in magnitude and trend.

    A grid over the non-rigid levels and the hand-eye calibration error (``calibrate.*``, its
    translation and rotation separately); a level set qualifies when
    the Spearman rho of both errors against the misalignment size exceeds ``min_spearman``; among
    those, the one whose overall means are closest to the paper's (largest relative difference) wins.
    Each trial's noise is drawn ``calibrate.noise_repeats`` times: the cell means (5 trials in the
    paper) are then estimates of their expected values, not of one draw, so the trend test does not
    hinge on one unlucky trial. At the winner: its Table II (success counts) and the sensitivity to
    each source.
    """
    import itertools

    target, repeats = ccfg["target"], noise_repeats(ccfg)
    results = []
    for d, r, cm, cd, b in itertools.product(ccfg["deformation_per_mm"], ccfg["drag_rotation_per_deg"],
                                             ccfg["calibration_mm"], ccfg["calibration_deg"], ccfg["bend_mm"]):
        nz = replace(noise, deformation_per_mm=float(d), drag_rotation_per_deg=float(r), bend_mm=float(b),
                     calibration_mm=float(cm), calibration_deg=float(cd))
        rows = [evaluate_trial(x, nz, search, trial, renderer, noise_seed=x.seed + 1 + k)
                for k in range(repeats) for x in prepared]
        s = summarise_trials(rows)
        rho = trend(s, trial.footprint_half_mm)
        rel = max(abs(s["e_p_mm"]["mean"] - target["e_p_mm"]) / target["e_p_mm"],
                  abs(s["e_theta_deg"]["mean"] - target["e_theta_deg"]) / target["e_theta_deg"])
        results.append({"noise": {"deformation_per_mm": float(d), "drag_rotation_per_deg": float(r),
                                  "calibration_mm": float(cm), "calibration_deg": float(cd), "bend_mm": float(b)},
                         "e_p_mm": s["e_p_mm"], "e_theta_deg": s["e_theta_deg"], "n_success": s["n_success"],
                         "spearman": rho, "max_relative_difference": rel, "_noise": nz, "_summary": s})
    ok = [x for x in results if min(x["spearman"].values()) > float(ccfg["min_spearman"])]
    best = min(ok or results, key=lambda x: x["max_relative_difference"])
    out.mkdir(parents=True, exist_ok=True)
    (out / "table2.md").write_text(table2_markdown(best["_summary"], thetas, dps,
                                                   f"At the calibrated noise levels ({repeats} noise draws per trial)"))
    sens = noise_sensitivity(prepared, best["_noise"], search, trial, renderer, scales, out)
    public = [{k: v for k, v in x.items() if not k.startswith("_")} for x in results]
    report = {"target": target, "min_spearman": float(ccfg["min_spearman"]), "noise_repeats": repeats,
              "n_level_sets": len(results),
              "n_qualifying": len(ok), "best": {k: v for k, v in best.items() if not k.startswith("_")},
              "noise": asdict(best["_noise"]), "grid": public, "sensitivity": sens}
    write_json(out / "calibration.json", report)
    ranked = sorted(ok or results, key=lambda x: x["max_relative_difference"])[:8]
    lines = ["Noise levels against the paper's Table II (e_p 1.51 +- 0.95 mm, e_theta 1.25 +- 0.79 deg, errors growing "
             "with misalignment). Qualifying: Spearman rho of both errors against the misalignment size (dP + "
             f"{trial.footprint_half_mm:g} mm x dTheta) above {ccfg['min_spearman']}; {len(ok)} of {len(results)} level sets "
             f"qualify. Each trial's noise drawn {repeats} time(s); success counts over all draws. Closest first:", "",
             "| deformation (mm/mm) | rotation drag (deg/deg) | hand-eye (mm) | hand-eye (deg) | bend (mm) | e_p (mm) | "
             "e_theta (deg) | rho e_p | rho e_theta | max rel. diff | success |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for x in ranked:
        n = x["noise"]
        lines.append(f"| {n['deformation_per_mm']:g} | {n['drag_rotation_per_deg']:g} | {n['calibration_mm']:g} | "
                     f"{n['calibration_deg']:g} | "
                     f"{n['bend_mm']:g} | {x['e_p_mm']['mean']:.2f} +- {x['e_p_mm']['std']:.2f} | "
                     f"{x['e_theta_deg']['mean']:.2f} +- {x['e_theta_deg']['std']:.2f} | {x['spearman']['e_p_mm']:.2f} | "
                     f"{x['spearman']['e_theta_deg']:.2f} | {100 * x['max_relative_difference']:.0f} % | "
                     f"{x['n_success']}/{repeats * len(prepared)} |")
    (out / "calibration.md").write_text("\n".join(lines) + "\n")
    return report["best"]


SOURCES = {
    "tracking": ("tracking_mm", "tracking_deg"),
    "calibration": ("calibration_mm", "calibration_deg"),
    "latency": ("latency_ms",),
    "segmentation": ("segmentation_jitter_mm",),
    "outliers": ("outlier_rate",),
    "deformation": ("deformation_per_mm",),
    "rotation drag": ("drag_rotation_per_deg",),
    "bending": ("bend_mm",),
    "compression": ("compression",),
}
# Levels a source is scaled from when its configured level is 0 (off by default): a 1 mm tip
# deflection at 50 mm, a 2 % axial strain, 0.1 degree of needle turn per degree of probe rotation.
REFERENCE_LEVELS = {"bend_mm": 1.0, "compression": 0.02, "drag_rotation_per_deg": 0.1}


def noise_sensitivity(prepared, noise: NoiseConfig, search, trial, renderer, scales, out: Path) -> dict:
    """Each noise source alone, at ``scale x`` its configured level (the others off), over the same trials.

    A source that is off by default is scaled from :data:`REFERENCE_LEVELS` instead.
    """
    zero = NoiseConfig(**{k: 0.0 for k in asdict(noise)})
    res = {}
    for name, fields in SOURCES.items():
        res[name] = {}
        for sc in scales:
            nz = replace(zero, **{f: (getattr(noise, f) or REFERENCE_LEVELS.get(f, 0.0)) * sc for f in fields})
            rows = [evaluate_trial(d, nz, search, trial, renderer, noise_seed=d.seed + 1) for d in prepared]
            s = summarise_trials(rows)
            res[name][f"x{sc:g}"] = {"e_p_mm": s["e_p_mm"], "e_theta_deg": s["e_theta_deg"], "n_success": s["n_success"],
                                     "fit_angle_error_deg": mean_std(r.get("fit_angle_error_deg", np.nan) for r in rows)}
    lines = ["| source alone | " + " | ".join(f"x{s:g}: e_p / e_theta / fit" for s in scales) + " |",
             "|---|" + "---|" * len(scales)]
    for name, by_scale in res.items():
        lines.append(f"| {name} | " + " | ".join(
            f"{v['e_p_mm']['mean']:.2f} / {v['e_theta_deg']['mean']:.2f} / {v['fit_angle_error_deg']['mean']:.2f}"
            for v in by_scale.values()) + " |")
    levels = ", ".join(f"{k} {v:g}" for k, v in REFERENCE_LEVELS.items())
    (out / "sensitivity.md").write_text(
        "Mean repositioning errors e_p (mm) / e_theta (deg), and the 3-D angle between the fitted line and the true "
        f"needle (deg), with one noise source at a time (sources off by default scaled from: {levels}).\n\n"
        + "\n".join(lines) + "\n")
    return res
