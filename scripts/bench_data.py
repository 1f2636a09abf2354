"""Data benchmarks: simulator frames/s and DataLoader + augmentation throughput.

Speeds are reported as ratios against a baseline measured side by side in the same process:
the simulator against its own 256 x 256 rate, augmentation against a loop that only reads the
PNGs. Results go to benchmarks/data.md (linked from the README) and benchmarks/data.json.

    python scripts/bench_data.py [--frames 40] [--out benchmarks]
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402
import yaml  # noqa: E402

from advseg.data.augment import build_augmentation  # noqa: E402
from advseg.data.datamodule import NeedleDataset  # noqa: E402
from advseg.data.format import IMAGE_DIR, MASK_DIR, list_stems, read_png  # noqa: E402
from advseg.data.letterbox import Letterbox  # noqa: E402
from advseg.report.benchmark import produced_by, provenance, write_report  # noqa: E402
from advseg.sim import (  # noqa: E402
    Renderer,
    SimConfig,
    plan_insertion,
    plan_transverse,
    render_sweep,
    simulate_dataset,
)

ROOT = Path(__file__).resolve().parents[1]


def sim_rate(size: tuple[int, int], n_frames: int, planner) -> float:
    cfg = SimConfig()
    r = Renderer(cfg, *size)
    done, t0 = 0, time.perf_counter()
    seed = 0
    while done < n_frames:
        rng = np.random.default_rng(seed)
        plan = planner(rng, cfg, "b", 10)
        for _ in render_sweep(plan, r, rng):
            done += 1
        seed += 1
    return done / (time.perf_counter() - t0)


def loader_rates(root: Path, size: tuple[int, int], repeats: int = 3) -> dict[str, float]:
    ids = sorted(list_stems(root / IMAGE_DIR))
    spec = yaml.safe_load((ROOT / "configs" / "augment" / "paper.yaml").read_text())["transforms"]

    def plain():
        for i in ids:
            read_png(root / IMAGE_DIR / f"{i}.png")
            read_png(root / MASK_DIR / f"{i}.png")

    lb = Letterbox(size, 32)
    ds_plain = NeedleDataset(root, ids, lb, None)
    ds_aug = NeedleDataset(root, ids, lb, build_augmentation(spec, seed=0))
    always = NeedleDataset(root, ids, lb, build_augmentation([dict(s, p=1.0) for s in spec], seed=0))

    def through(ds):
        for b in torch.utils.data.DataLoader(ds, batch_size=8, num_workers=0):
            pass

    out = {}
    for name, fn in (("plain_png_read", plain), ("pipeline_no_aug", lambda: through(ds_plain)),
                     ("pipeline_paper_aug", lambda: through(ds_aug)), ("pipeline_all_aug_p1", lambda: through(always))):
        best = min(_timed(fn) for _ in range(repeats))
        out[name] = len(ids) / best
    return out


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--out", default=str(ROOT / "benchmarks"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    res: dict = {**provenance("scripts/bench_data.py", threads=1), "python": platform.python_version(),
                 "torch": torch.__version__}
    sims = {}
    for size in ((256, 256), (657, 671)):
        for name, planner in (("insertion", plan_insertion), ("transverse", plan_transverse)):
            n = args.frames if size[0] <= 256 else max(args.frames // 4, 10)
            sims[f"{size[0]}x{size[1]}_{name}"] = sim_rate(size, n, planner)
    res["simulator_fps"] = sims
    with tempfile.TemporaryDirectory() as tmp:
        for native, net in (((256, 256), (256, 256)), ((657, 671), (256, 256))):
            root = simulate_dataset(Path(tmp) / f"d{native[0]}", SimConfig(), n_sweeps=4, frames_per_sweep=16,
                                    image_size=native, seed=0)
            rates = loader_rates(root, net)
            key = f"native{native[0]}x{native[1]}_net{net[0]}x{net[1]}"
            res[f"loader_samples_per_s_{key}"] = rates
            res[f"aug_cost_ratio_{key}"] = rates["plain_png_read"] / rates["pipeline_paper_aug"]
    lines = ["# Data benchmarks", "", f"{produced_by(res)} Python {res['python']}, torch {res['torch']}.", "",
             "## Simulator (frames/s, one process)", "", "| size and mode | frames/s | target |", "|---|---|---|"]
    for k, v in sims.items():
        target = ">= 50" if k.startswith("256") else ">= 5"
        lines.append(f"| {k} | {v:.1f} | {target} |")
    for key in [k for k in res if k.startswith("loader_")]:
        tag = key.removeprefix("loader_samples_per_s_")
        lines += ["", f"## DataLoader ({tag}), samples/s", "", "| loop | samples/s | cost vs plain PNG read |", "|---|---|---|"]
        base = res[key]["plain_png_read"]
        for name, v in res[key].items():
            lines.append(f"| {name} | {v:.0f} | {base / v:.2f}x |")
        lines.append("")
        lines.append(f"Paper augmentation cost: {res['aug_cost_ratio_' + tag]:.2f}x a plain PNG read (target <= 2x).")
    write_report(Path(args.out), "data", "\n".join(lines), res)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
