"""Slice-thickness study (paper Fig. 4f): python scripts/slice_thickness.py [--beam-width 1.2] [--out DIR]"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from advseg.sim.slice_thickness import slice_thickness_study


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--beam-width", type=float, nargs="+", default=[1.2, 2.5], help="elevation FWHM at the needle (mm)")
    ap.add_argument("--angle", type=float, default=30.0, help="needle insertion angle (deg)")
    ap.add_argument("--step", type=float, default=1.0)
    ap.add_argument("--out", default="experiments/slice_thickness")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    thetas = np.arange(0.0, 90.0 + 1e-9, args.step)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    summary = {}
    for w in args.beam_width:
        rows = slice_thickness_study(thetas, args.angle, beam_width_mm=w)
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
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
