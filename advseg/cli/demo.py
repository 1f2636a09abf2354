"""``scripts/demo.py`` (``make demo``): train, score the best model on held-out simulated sweeps, summarise."""

from __future__ import annotations

import math
import time
from pathlib import Path

from omegaconf import DictConfig

from ..config import select, to_dict
from ..evaluation import EvalRequest, evaluate
from ..jsonio import write_json
from ..sim import SimConfig
from ..training.progress import clock
from ..training.run import ensure_data, train


def _fmt(summary: dict, key: str, unit: str = "") -> str:
    s = summary.get(key) or {}
    mean, med = s.get("mean"), s.get("median")
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return "n/a"
    return f"{mean:.3f}{unit} (median {med:.3f}{unit}, {s.get('n', 0)} frames)"


def demo(cfg: DictConfig) -> dict:
    out = Path(cfg.paths.output_dir)
    stages: dict[str, float] = {}
    t0 = time.perf_counter()
    if (out / "metrics.json").is_file() and not cfg.get("ckpt_path"):
        print(f"{out} holds a finished run: scoring its best checkpoint again")
    else:
        ensure_data(to_dict(cfg.data), to_dict(cfg.sim))  # timed on its own; train() then finds the data
        stages["simulate_train_data_s"] = time.perf_counter() - t0
        train(cfg)
        stages["train_s"] = time.perf_counter() - t0 - stages["simulate_train_data_s"]
    spec, held = to_dict(cfg.data.simulate), to_dict(cfg.heldout)
    size = list(spec["image_size"])
    frac = float(spec.get("composite_fraction", 0.0))
    root = Path(cfg.paths.data_dir) / (f"sim-heldout-{spec['mode']}-{held['n_sweeps']}x{held['frames_per_sweep']}-"
                                       f"{size[0]}x{size[1]}-composite{frac}-seed{held['seed']}")
    # Composites here use the library's held-out backgrounds: real frames training never saw.
    sim = SimConfig.from_dict(to_dict(cfg.sim))
    sim.background.split = "held_out"
    # The training data's rule: simulated when missing, refused when made with other settings.
    t1 = time.perf_counter()
    ensure_data({"root": str(root), "source": "sim", "simulate": {**spec, **held, "image_size": size}}, sim.to_dict())
    stages["simulate_heldout_s"] = time.perf_counter() - t1
    best = out / "checkpoints" / "best.ckpt"
    ev_dir = out / "eval_heldout"
    t1 = time.perf_counter()
    summary = evaluate(EvalRequest(root, ev_dir, ckpt_path=best, n_overlays=int(held["n_overlays"])))
    stages["evaluate_s"] = time.perf_counter() - t1
    stages["total_s"] = time.perf_counter() - t0
    lines = [
        "",
        "== AdvSeg demo ==",
        f"run folder:            {out}",
        f"best checkpoint:       {best} ({select(cfg, 'monitor')})",
        f"held-out sweeps:       {root} ({summary.get('n_frames')} frames, seed {held['seed']}"
        + (f"; {frac:.0%} composites on held-out real backgrounds)" if frac else ")"),
        f"IoU:                   {_fmt(summary, 'iou')}",
        *(f"  {m + ':':<20} {_fmt(s, 'iou')}" for m, s in summary.get("by_mode", {}).items()),
        f"tip error:             {_fmt(summary, 'tip_error_mm', ' mm')}",
        f"angle error:           {_fmt(summary, 'angle_error_deg', ' deg')}",
        f"missed / false frames: {summary.get('missed_frames')} / {summary.get('false_positive_frames')}",
        f"per-frame results:     {ev_dir}/per_image.csv, overlays in {ev_dir}/overlays",
        f"training curves:       tensorboard --logdir {out}/tensorboard",
        f"your own data:         python scripts/eval.py ckpt_path={best} data.root=DIR paths.output_dir=OUT",
        "time:                  " + ", ".join(f"{k[:-2].replace('_', ' ')} {clock(v)}" for k, v in stages.items()
                                               if k != "total_s"),
        f"total time:            {clock(stages['total_s'])}",
    ]
    write_json(out / "demo_summary.json", {"heldout": summary, "stages": stages, "heldout_root": str(root)})
    print("\n".join(lines))
    return summary
