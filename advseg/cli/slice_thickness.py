"""``scripts/slice_thickness.py``: the slice-thickness study (paper Fig. 4f): CSVs, a plot, a summary."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from ..config import check_number, to_plain
from ..jsonio import write_json
from ..sim.slice_thickness import slice_thickness_study


def run_slice_thickness(cfg: DictConfig) -> dict:
    widths = [float(w) for w in (to_plain(cfg.beam_width_mm) or [])]
    if not widths:
        raise ValueError("beam_width_mm: give at least one beam width, e.g. beam_width_mm=[1.2,2.5]")
    for i, w in enumerate(widths):
        check_number(f"beam_width_mm[{i}]", w, low=0.0, low_open=True)
    check_number("angle_deg", cfg.angle_deg, low=0.0, high=90.0, low_open=True)
    check_number("step_deg", cfg.step_deg, low=0.0, high=90.0, low_open=True)
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    thetas = np.arange(0.0, 90.0 + 1e-9, float(cfg.step_deg))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    summary = {}
    for w in widths:
        rows = slice_thickness_study(thetas, float(cfg.angle_deg), beam_width_mm=w)
        with (out / f"ssim_W{w:g}.csv").open("w", newline="") as f:
            wr = csv.DictWriter(f, fieldnames=list(rows[0]))
            wr.writeheader()
            wr.writerows(rows)
        s = np.array([r["ssim"] for r in rows])
        lo, hi = s[0], s.max()
        first_rise = next(r["theta_deg"] for r in rows if r["ssim"] > lo + 0.1 * (hi - lo))
        level = next(r["theta_deg"] for r in rows if r["ssim"] > lo + 0.9 * (hi - lo))
        summary[f"W={w:g}mm"] = {"ssim_at_0": float(lo), "rises_from_deg": first_rise, "levels_off_deg": level}
        ax.plot(thetas, s, label=f"W = {w:g} mm")
    ax.set_xlabel("misalignment angle (deg)")
    ax.set_ylabel("SSIM vs the 90-degree frame")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "ssim.png", dpi=120)
    write_json(out / "summary.json", summary)
    print(json.dumps(summary, indent=2))
    return summary
