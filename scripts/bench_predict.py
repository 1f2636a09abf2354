"""``scripts/predict.py`` end to end against a bare script doing the same job, side by side.

Both are fresh processes on the same MP4 recording (simulated, with a needle) and the same
checkpoint; both decode every frame, run the network, threshold and fit the needle line, and
write one CSV row and one overlay frame per frame. The bare script is plain OpenCV + PyTorch +
NumPy (no Hydra, no Lightning, no AdvSeg classes beyond loading the weights). Reported: wall time
of each whole command (start-up included), its per-frame part, and the ratio.

    python scripts/bench_predict.py [--ckpt CKPT] [--frames 60] [--size 657 671] [--threads 1]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

BARE = textwrap.dedent('''
    import csv, sys, time
    import cv2, numpy as np, torch
    import segmentation_models_pytorch as smp
    t0 = time.perf_counter()
    ckpt, video, out, threads = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    torch.set_num_threads(threads)
    c = torch.load(ckpt, map_location="cpu", weights_only=True)
    g = c["hyper_parameters"]["generator"]
    net = smp.create_model(g["arch"], encoder_name=g["encoder"], encoder_weights=None, in_channels=1, classes=1)
    net.load_state_dict({k[10:]: v for k, v in c["state_dict"].items() if k.startswith("generator.")})
    net.eval()
    size = c["hyper_parameters"]["preprocess"]["image_size"]
    cap = cv2.VideoCapture(video)
    rows, writer, t_frames = [], None, time.perf_counter()
    with open(out + "/bare.csv", "w", newline="") as f:
        w = csv.writer(f)
        i = 0
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            img = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY).astype(np.float32)
            img = (img - img.min()) / max(img.max() - img.min(), 1e-6)
            h, wd = img.shape
            s = min(size[0] / h, size[1] / wd)
            nh, nw = round(h * s), round(wd * s)
            x = np.zeros(size, np.float32)
            x[:nh, :nw] = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_AREA)
            with torch.inference_mode():
                p = torch.sigmoid(net(torch.from_numpy(x)[None, None]))[0, 0].numpy()
            p = cv2.resize(p[:nh, :nw], (wd, h), interpolation=cv2.INTER_LINEAR)
            m = p > 0.5
            ys, xs = np.nonzero(m)
            row = [i, int(len(ys) > 0)]
            if len(ys) > 1:
                pts = np.column_stack([ys, xs]).astype(float)
                cen = pts.mean(0)
                d = np.linalg.svd(pts - cen, full_matrices=False)[2][0]
                t = (pts - cen) @ d
                tip = cen + t.max() * d
                row += [tip[0], tip[1], float(np.degrees(np.arctan2(d[0], d[1])) % 180)]
            w.writerow(row)
            ov = cv2.cvtColor((img * 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)
            ov[m] = (0.5 * ov[m] + np.array([0, 0, 127])).astype(np.uint8)
            if writer is None:
                writer = cv2.VideoWriter(out + "/bare.mp4", cv2.VideoWriter_fourcc(*"mp4v"), 10, (wd, h))
            writer.write(ov)
            i += 1
    writer.release()
    print("FRAMES_S", time.perf_counter() - t_frames, "N", i)
''')


def make_video(path: Path, n: int, size: tuple[int, int]) -> None:
    from advseg.sim import Renderer, SimConfig, plan_insertion, render_sweep

    cfg = SimConfig.from_dict({"insertion": {"no_needle_fraction": 0.0, "misaligned_fraction": 0.0}})
    r = Renderer(cfg, *size)
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10, (size[1], size[0]))
    rng = np.random.default_rng(0)
    for f in render_sweep(plan_insertion(rng, cfg, "bench", n), r, rng):
        w.write(cv2.cvtColor(f.image, cv2.COLOR_GRAY2BGR))
    w.release()


def tiny_checkpoint(work: Path) -> Path:
    """A quickstart-architecture checkpoint (one batch per phase): speed does not depend on its weights."""
    ckpt = work / "run" / "checkpoints" / "last.ckpt"
    if not ckpt.exists():
        subprocess.run([sys.executable, "scripts/train.py", "experiment=quickstart", "debug=fast", "logger=none",
                        "data.simulate.composite_fraction=0.0", f"paths.output_dir={work / 'run'}",
                        f"paths.data_dir={work / 'data'}", "trainer.enable_progress_bar=false"], cwd=ROOT, check=True,
                       capture_output=True, env={**os.environ, "NO_ALBUMENTATIONS_UPDATE": "1"})
    return ckpt


def timed(cmd: list[str], env: dict) -> tuple[float, str]:
    t = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env, check=False)
    if proc.returncode:
        raise RuntimeError(f"{cmd[:3]} failed: {proc.stderr[-800:]}")
    return time.perf_counter() - t, proc.stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ckpt", type=Path)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--size", type=int, nargs=2, default=[657, 671])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--work", type=Path, default=ROOT / "outputs" / "bench_predict")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks")
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    video = args.work / "recording.mp4"
    if not video.exists():
        make_video(video, args.frames, tuple(args.size))
    ckpt = args.ckpt or tiny_checkpoint(args.work)
    env = {**os.environ, "NO_ALBUMENTATIONS_UPDATE": "1", "OMP_NUM_THREADS": str(args.threads),
           "MKL_NUM_THREADS": str(args.threads)}
    (args.work / "bare.py").write_text(BARE)
    results = {"advseg": [], "bare": []}
    for _ in range(args.repeats):  # interleaved, so drift hits both alike
        out = args.work / "pred"
        wall, _ = timed([sys.executable, "scripts/predict.py", f"ckpt_path={ckpt}", f"src={video}", "format=video",
                         "pixel_spacing_mm=[0.0761,0.0765]", f"paths.output_dir={out}", "overwrite=true"], env)
        summ = json.loads((out / "summary.json").read_text())
        results["advseg"].append({"wall_s": wall, "frames_s": summ["wall_s"], "n": summ["n_frames"]})
        wall, stdout = timed([sys.executable, str(args.work / "bare.py"), str(ckpt), str(video), str(args.work),
                              str(args.threads)], env)
        line = [ln for ln in stdout.splitlines() if ln.startswith("FRAMES_S")][0].split()
        results["bare"].append({"wall_s": wall, "frames_s": float(line[1]), "n": int(line[3])})
    med = {k: {m: float(np.median([r[m] for r in v])) for m in ("wall_s", "frames_s")} for k, v in results.items()}
    from advseg.training.meta import git_commit, hardware

    report = {"runs": results, "median": med, "frames": results["advseg"][0]["n"], "size": args.size,
              "threads": args.threads, "commit": git_commit(), "hardware": hardware(), "ckpt": str(ckpt)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "predict.json").write_text(json.dumps(report, indent=1))
    n = report["frames"]
    a, b = med["advseg"], med["bare"]
    lines = [
        "# predict.py end to end vs a bare script",
        "",
        f"Produced by `python scripts/bench_predict.py` at commit `{report['commit']}`; "
        f"{report['hardware'].get('processor')}, {args.threads} thread(s), no GPU. A {n}-frame MP4 recording at "
        f"{args.size[0]} x {args.size[1]} (simulated, needle visible), quickstart architecture (U-Net/resnet18 at "
        f"128 x 128). Both commands decode, segment, fit the needle and write a CSV row and an overlay frame per "
        f"frame; median of {args.repeats} interleaved runs.",
        "",
        "| command | whole command (s) | frame loop (s) | per frame (ms) |",
        "|---|---|---|---|",
        f"| `scripts/predict.py` | {a['wall_s']:.2f} | {a['frames_s']:.2f} | {1000 * a['frames_s'] / n:.1f} |",
        f"| bare OpenCV + PyTorch script | {b['wall_s']:.2f} | {b['frames_s']:.2f} | {1000 * b['frames_s'] / n:.1f} |",
        f"| ratio | {a['wall_s'] / b['wall_s']:.3f} | {a['frames_s'] / b['frames_s']:.3f} | |",
        "",
        "Target (issue #11): the whole pipeline at most 1.1x the bare network loop. The whole-command ratio "
        "includes start-up (Hydra composition, imports, checkpoint loading).",
    ]
    (args.out / "predict.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
