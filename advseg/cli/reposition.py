"""``scripts/reposition.py``: the paper's Table II on simulated trajectories, and a noise sensitivity study."""

from __future__ import annotations

import csv
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from ..config import to_dict
from ..jsonio import write_json
from ..robot.trial import (
    NoiseConfig,
    SearchConfig,
    TrialConfig,
    evaluate_trial,
    prepare_trial,
)
from ..sim import Renderer, SimConfig
from ..stats import mean_std


def summarise_trials(rows: list[dict]) -> dict:
    cells = {}
    for key in sorted({(r["theta_deg"], r["dp_mm"]) for r in rows}):
        sub = [r for r in rows if (r["theta_deg"], r["dp_mm"]) == key]
        cells[f"theta{key[0]:g}_dp{key[1]:g}"] = {
            "theta_deg": key[0], "dp_mm": key[1], "n_trials": len(sub), "n_success": sum(r["success"] for r in sub),
            "e_p_mm": mean_std(r["e_p_mm"] for r in sub), "e_theta_deg": mean_std(r["e_theta_deg"] for r in sub)}
    return {"n_trials": len(rows), "n_success": int(sum(r["success"] for r in rows)),
            "n_detected_by_monitor": int(sum(r["monitor_flagged"] for r in rows)),
            "e_p_mm": mean_std(r["e_p_mm"] for r in rows), "e_theta_deg": mean_std(r["e_theta_deg"] for r in rows),
            "cells": cells}


def table2_markdown(summary: dict, thetas, dps) -> str:
    head = "| dTheta \\ dP | " + " | ".join(f"{p:g} mm" for p in dps) + " |"
    lines = ["Repositioning errors e_p (mm) / e_theta (deg), mean +- std over the trials of each cell.", "", head,
             "|---|" + "---|" * len(dps)]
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
    return "\n".join(lines) + "\n"


def _plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = sorted({(r["theta_deg"], r["dp_mm"]) for r in rows})
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
    for ax, metric, label in ((axes[0], "e_p_mm", "e_p (mm)"), (axes[1], "e_theta_deg", "e_theta (deg)")):
        data = [[r[metric] for r in rows if (r["theta_deg"], r["dp_mm"]) == k and np.isfinite(r[metric])] for k in keys]
        ax.boxplot(data)
        ax.set_xticks(range(1, len(keys) + 1), [f"{t:g}/{p:g}" for t, p in keys], rotation=45, fontsize=7)
        ax.set_xlabel("dTheta (deg) / dP (mm)")
        ax.set_ylabel(label)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_reposition(cfg: DictConfig) -> dict:
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    sim = SimConfig.from_dict(to_dict(cfg.sim))
    trial = TrialConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in to_dict(cfg.trial).items()})
    search = SearchConfig(**to_dict(cfg.search))
    noise = NoiseConfig(**to_dict(cfg.noise))
    renderer = Renderer(sim, *trial.image_size)
    segment = None
    if cfg.get("ckpt_path") and cfg.get("model"):
        raise ValueError("give one of ckpt_path=RUN/checkpoints/best.ckpt or model=EXPORT/model.json, not both")
    if cfg.get("ckpt_path") or cfg.get("model"):
        from ..inference import Segmenter

        seg = Segmenter.from_model(cfg.get("model") or cfg.ckpt_path, device=str(cfg.get("device", "cpu")))
        segment = lambda image: seg.predict(image).mask  # noqa: E731
    thetas, dps = list(cfg.grid.theta_deg), list(cfg.grid.dp_mm)
    seed = int(cfg.seed)
    prepared = []
    for i, t in enumerate(thetas):
        for j, p in enumerate(dps):
            for k in range(int(cfg.grid.trials)):
                s = int(np.random.SeedSequence([seed, i, j, k]).generate_state(1)[0])
                prepared.append(prepare_trial(s, float(t), float(p), sim, renderer, trial, search, segment))
    rows = [evaluate_trial(d, noise, search, trial, renderer, noise_seed=d.seed + 1) for d in prepared]
    summary = summarise_trials(rows)
    summary["config"] = {"noise": asdict(noise), "search": asdict(search), "trial": asdict(trial), "seed": seed,
                         "segmentation": str(cfg.get("model") or cfg.get("ckpt_path")) if segment
                         else "ground-truth masks + noise"}
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with (out / "trials.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, restval="")
        w.writeheader()
        w.writerows(rows)
    with (out / "table2.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["theta_deg", "dp_mm", "n_trials", "n_success", "e_p_mean", "e_p_std", "e_theta_mean", "e_theta_std"])
        for c in summary["cells"].values():
            w.writerow([c["theta_deg"], c["dp_mm"], c["n_trials"], c["n_success"], c["e_p_mm"]["mean"],
                        c["e_p_mm"]["std"], c["e_theta_deg"]["mean"], c["e_theta_deg"]["std"]])
    (out / "table2.md").write_text(table2_markdown(summary, thetas, dps))
    _plot(rows, out / "errors.png")
    if cfg.sensitivity.enabled:
        summary["sensitivity"] = sensitivity(prepared, noise, search, trial, renderer, list(cfg.sensitivity.scales), out)
    write_json(out / "results.json", summary)
    print((out / "table2.md").read_text())
    return summary


SOURCES = {
    "tracking": ("tracking_mm", "tracking_deg"),
    "calibration": ("calibration_mm", "calibration_deg"),
    "latency": ("latency_ms",),
    "segmentation": ("segmentation_jitter_mm",),
    "outliers": ("outlier_rate",),
    "deformation": ("deformation_per_mm",),
}


def sensitivity(prepared, noise: NoiseConfig, search, trial, renderer, scales, out: Path) -> dict:
    """Each noise source alone, at ``scale x`` its configured level (the others off), over the same trials."""
    zero = NoiseConfig(**{k: 0.0 for k in asdict(noise)})
    res = {}
    for name, fields in SOURCES.items():
        res[name] = {}
        for sc in scales:
            nz = replace(zero, **{f: getattr(noise, f) * sc for f in fields})
            rows = [evaluate_trial(d, nz, search, trial, renderer, noise_seed=d.seed + 1) for d in prepared]
            s = summarise_trials(rows)
            res[name][f"x{sc:g}"] = {"e_p_mm": s["e_p_mm"], "e_theta_deg": s["e_theta_deg"], "n_success": s["n_success"]}
    lines = ["| source alone | " + " | ".join(f"x{s:g}: e_p / e_theta" for s in scales) + " |",
             "|---|" + "---|" * len(scales)]
    for name, by_scale in res.items():
        lines.append(f"| {name} | " + " | ".join(
            f"{v['e_p_mm']['mean']:.2f} / {v['e_theta_deg']['mean']:.2f}" for v in by_scale.values()) + " |")
    (out / "sensitivity.md").write_text("Mean repositioning errors (mm / deg) with one noise source at a time.\n\n"
                                        + "\n".join(lines) + "\n")
    return res
