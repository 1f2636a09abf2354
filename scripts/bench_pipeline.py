"""Frame-pipeline benchmark: needle determination + monitor per frame, and the whole pipeline
(pre-processing, network, mapping back, determination, monitor) against the network forward
alone, side by side in one process on one CPU thread.

Without ``--ckpt`` the network has random weights, so its mask would be noise: the determination
then runs on the frame's ground-truth mask (what a well-trained model predicts). With ``--ckpt``
the model's own prediction is used.

    python scripts/bench_pipeline.py [--ckpt RUN/checkpoints/best.ckpt] [--frames 30]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from advseg.data.letterbox import Letterbox
from advseg.inference import Segmenter
from advseg.models import build_generator
from advseg.needle import MisalignmentMonitor, find_needle
from advseg.report.benchmark import produced_by, provenance, write_report
from advseg.sim import Renderer, SimConfig, plan_insertion, render_sweep

ROOT = Path(__file__).resolve().parents[1]


def frames(size: tuple[int, int], n: int, seed: int = 0):
    cfg = SimConfig.from_dict({"insertion": {"no_needle_fraction": 0.0, "misaligned_fraction": 0.0}})
    r = Renderer(cfg, *size)
    out, k = [], 0
    while len(out) < n:
        rng = np.random.default_rng(seed + k)
        out += [f for f in render_sweep(plan_insertion(rng, cfg, "b", 10), r, rng) if f.mask.any()]
        k += 1
    return out[:n], r.grid.spacing


def median_ms(ts: list[float]) -> float:
    return 1000 * float(np.median(ts))


def bench(size, n, segmenter: Segmenter, use_pred: bool) -> dict:
    fr, spacing = frames(size, n)
    mon = MisalignmentMonitor(spacing=spacing)
    det = []
    for f in fr:  # determination + monitor alone
        t = time.perf_counter()
        mon.update(needle=find_needle(f.mask, spacing))
        det.append(time.perf_counter() - t)
    net, pipe = [], []
    g, dev = segmenter.generator, segmenter.device
    for f in fr:
        # Network forward alone on the already prepared input ...
        x = segmenter.letterbox.params(f.image.shape)
        xt = torch.rand(1, 1, *x.padded_shape, device=dev)
        with torch.inference_mode():
            t = time.perf_counter()
            g(xt)
            net.append(time.perf_counter() - t)
        # ... and the whole frame pipeline.
        t = time.perf_counter()
        p = segmenter.predict(f.image)
        mon.update(needle=find_needle(p.mask if use_pred else f.mask, spacing))
        pipe.append(time.perf_counter() - t)
    skip = 2
    return {"determination_monitor_ms": median_ms(det), "network_ms": median_ms(net[skip:]),
            "pipeline_ms": median_ms(pipe[skip:]), "pipeline_over_network": float(np.median(pipe[skip:]) / np.median(net[skip:]))}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", default=None)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--net-size", type=int, default=256, help="network input side without --ckpt")
    ap.add_argument("--out", default=str(ROOT / "benchmarks"))
    args = ap.parse_args()
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    if args.ckpt:
        seg = Segmenter.from_checkpoint(args.ckpt)
    else:
        torch.manual_seed(0)
        seg = Segmenter(build_generator("unet", "resnet18"), Letterbox((args.net_size, args.net_size), 32))
    res = {**provenance("scripts/bench_pipeline.py", threads=1), "threads": 1, "ckpt": args.ckpt,
           "network": "checkpoint" if args.ckpt else f"unet/resnet18 (random weights) at {args.net_size}"}
    for size in ((657, 671), (256, 256)):
        res[f"{size[0]}x{size[1]}"] = bench(size, args.frames, seg, use_pred=bool(args.ckpt))
    lines = ["# Frame-pipeline benchmark", "", f"One CPU thread; network: {res['network']}. {produced_by(res)}", "",
             "| native frame | determination + monitor (ms) | network forward (ms) | whole pipeline (ms) | pipeline / network |",
             "|---|---|---|---|---|"]
    for k in ("657x671", "256x256"):
        r = res[k]
        lines.append(f"| {k} | {r['determination_monitor_ms']:.2f} | {r['network_ms']:.1f} | {r['pipeline_ms']:.1f} | "
                     f"{r['pipeline_over_network']:.3f} |")
    lines += ["", "Targets: determination + monitor <= 3 ms per native frame; whole pipeline <= 1.1x the network forward."]
    write_report(Path(args.out), "pipeline", "\n".join(lines), res)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
