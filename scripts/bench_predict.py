"""``scripts/predict.py`` end to end on a recording, per backend, against a bare script doing the same job.

All are fresh processes on the same recording (by default the shared real Clarius recording,
448 frames at 1080 x 860; a simulated MP4 when it is absent) and the same checkpoint. Each decodes
every frame, runs the network, thresholds, fits the needle and writes one CSV row and one overlay
frame per frame; ``predict.py`` also runs the misalignment monitor. Rows: ``predict.py`` with the
checkpoint (PyTorch), and with its ONNX Runtime and OpenVINO exports (``scripts/export.py``), each
with its masks' agreement with the checkpoint's on the recording's frames (mean IoU; frames where
both are empty count as 1); the bare script is plain OpenCV + PyTorch + NumPy, one thread of work.
Reported: frames per second of the frame loop, the whole command (start-up included), per-frame
time. Target: >= 30 frames/s end to end.

    python scripts/bench_predict.py [--ckpt CKPT] [--video MP4] [--threads 2] [--repeats 3]
"""

from __future__ import annotations

import argparse
import hashlib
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
    extra = {"decoder_channels": list(g["decoder_channels"])} if g.get("decoder_channels") else {}
    net = smp.create_model(g["arch"], encoder_name=g["encoder"], encoder_weights=None, in_channels=1, classes=1,
                           encoder_depth=int(g.get("encoder_depth", 5)), **extra)
    state = {k[10:]: v for k, v in c["state_dict"].items() if k.startswith("generator.")}
    res = torch.nn.Module.load_state_dict(net, state, strict=False)  # smp keeps the stages a shallow encoder never runs
    assert not res.unexpected_keys and all(k.startswith("encoder.layer") for k in res.missing_keys), res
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


REAL = ROOT.parent / "shared" / "real" / "clarius_needle_raw.mp4"
REAL_SPACING = 30.0 / 860  # the depth label: 3 cm over the frame's 860 rows (the imaging field fills the frame)


def timed(cmd: list[str], env: dict) -> tuple[float, str]:
    t = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env, check=False)
    if proc.returncode:
        raise RuntimeError(f"{cmd[:3]} failed: {proc.stderr[-800:]}")
    return time.perf_counter() - t, proc.stdout


EXPORTS = {"onnx": ["format=onnx"], "onnx-int8": ["format=onnx", "int8=true"], "openvino": ["format=openvino"],
           "openvino-fp16": ["format=openvino", "fp16=true"]}


def export_folder(ckpt: Path, backend: str, work: Path) -> Path:
    """Where ``backend``'s export of ``ckpt`` is kept: named by the checkpoint's content, so an export of another
    (or a retrained) checkpoint is never reused for it (a folder per backend alone timed a stale model)."""
    digest = hashlib.sha256(Path(ckpt).read_bytes()).hexdigest()[:12]
    return work / f"export_{backend}_{digest}"


def export(ckpt: Path, backend: str, work: Path, env: dict) -> Path:
    out = export_folder(ckpt, backend, work)
    if not (out / "model.json").is_file():
        timed([sys.executable, "scripts/export.py", f"ckpt_path={ckpt}", *EXPORTS[backend], f"paths.output_dir={out}"],
              env)
    return out / "model.json"


def agreement(ckpt: Path, model: Path, video: Path, every: int = 4) -> dict:
    """Mask IoU of an export against the checkpoint on every ``every``-th frame of the recording."""
    from advseg.data.importers.sources import open_recording
    from advseg.inference import Segmenter
    from advseg.metrics.pixel import mask_iou

    ref, other = Segmenter.from_model(ckpt), Segmenter.from_model(model)
    ious, diffs = [], []
    for fr in open_recording(video, "video").frames():
        if fr.index % every:
            continue
        a, b = ref.predict(fr.image), other.predict(fr.image)
        ious.append(mask_iou(a.mask, b.mask))
        diffs.append(float(np.abs(a.prob - b.prob).max()))
    return {"frames": len(ious), "mean_iou": float(np.mean(ious)), "min_iou": float(np.min(ious)),
            "max_prob_diff": float(np.max(diffs))}


def default_workers() -> int:
    """``predict.py``'s default ``workers`` (its config file)."""
    from omegaconf import OmegaConf

    return int(OmegaConf.load(ROOT / "advseg" / "configs" / "predict.yaml").workers)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ckpt", type=Path)
    ap.add_argument("--video", type=Path, default=REAL if REAL.is_file() else None)
    ap.add_argument("--frames", type=int, default=60, help="frames of the simulated recording (no --video)")
    ap.add_argument("--size", type=int, nargs=2, default=[657, 671], help="its size (no --video)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--backends", default="checkpoint,onnx,onnx-int8,openvino,openvino-fp16")
    ap.add_argument("--worker-rows", default="",
                    help="extra rows BACKEND@N: that backend with workers=N beside predict.py's default (comma list, "
                         "e.g. openvino@1,openvino@3)")
    ap.add_argument("--work", type=Path, default=ROOT / "outputs" / "bench_predict")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks")
    args = ap.parse_args()
    from advseg.provenance import git_commit

    commit = git_commit(ignore=("benchmarks/",))  # the code as the runs start (an edit meanwhile is not what ran)
    args.work.mkdir(parents=True, exist_ok=True)
    if args.video is None:
        video, spacing, what = args.work / "recording.mp4", (0.0761, 0.0765), "simulated, needle visible"
        if not video.exists():
            make_video(video, args.frames, tuple(args.size))
    else:
        video, spacing = args.video, (REAL_SPACING, REAL_SPACING)
        what = "the shared real Clarius recording" if args.video == REAL else str(args.video)
    cap = cv2.VideoCapture(str(video))
    shape = (int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)), int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)))
    cap.release()
    demo_model = ROOT / "outputs" / "quickstart" / "checkpoints" / "best.ckpt"  # make demo's, when there is one
    ckpt = args.ckpt or (demo_model if demo_model.is_file() else tiny_checkpoint(args.work))
    env = {**os.environ, "NO_ALBUMENTATIONS_UPDATE": "1", "OMP_NUM_THREADS": str(args.threads),
           "MKL_NUM_THREADS": str(args.threads)}
    (args.work / "bare.py").write_text(BARE)
    backends, models, refused = args.backends.split(","), {}, {}
    for b in backends:
        try:
            models[b] = ckpt if b == "checkpoint" else export(ckpt, b, args.work, env)
        except RuntimeError as e:  # the export's own check refused it: reported, not timed
            refused[b] = str(e).split("error: ")[-1].strip().splitlines()[0]
    backends = [b for b in backends if b in models]
    agree = {b: agreement(ckpt, m, video) for b, m in models.items() if b != "checkpoint"}
    extra = [tuple(r.split("@")) for r in args.worker_rows.split(",") if r]
    if any(len(r) != 2 or not r[1].isdigit() or int(r[1]) < 1 for r in extra):
        raise SystemExit(f"--worker-rows={args.worker_rows}: each entry must be BACKEND@N with N >= 1")
    runs = [(b, None) for b in backends] + [(b, int(n)) for b, n in extra if b in models]
    rowkey = {(b, w): b if w is None else f"{b}@workers={w}" for b, w in runs}
    results: dict[str, list] = {rowkey[r]: [] for r in runs} | {"bare": []}
    for _ in range(args.repeats):  # interleaved, so drift hits every row alike
        for b, w in runs:
            out = args.work / (f"pred_{b}" if w is None else f"pred_{b}_workers{w}")  # no '=' in a Hydra override
            key = "ckpt_path" if b == "checkpoint" else "model"
            wall, _ = timed([sys.executable, "scripts/predict.py", f"{key}={models[b]}", f"src={video}", "format=video",
                             f"pixel_spacing_mm=[{spacing[0]},{spacing[1]}]", f"paths.output_dir={out}",
                             "overwrite=true", *([f"workers={w}"] if w else [])], env)
            summ = json.loads((out / "summary.json").read_text())
            results[rowkey[b, w]].append({"wall_s": wall, "frames_s": summ["wall_s"], "n": summ["n_frames"],
                                          "workers": summ.get("workers")})
        wall, stdout = timed([sys.executable, str(args.work / "bare.py"), str(ckpt), str(video), str(args.work),
                              str(args.threads)], env)
        line = [ln for ln in stdout.splitlines() if ln.startswith("FRAMES_S")][0].split()
        results["bare"].append({"wall_s": wall, "frames_s": float(line[1]), "n": int(line[3])})
    med = {k: {m: float(np.median([r[m] for r in v])) for m in ("wall_s", "frames_s")} for k, v in results.items()}
    from advseg.report.benchmark import md_table, write_report
    from advseg.provenance import describe_hardware, hardware

    n = results["bare"][0]["n"]
    report = {"refused": refused, "runs": results, "median": med, "frames": n, "video": str(video), "shape": list(shape),
              "threads": args.threads, "agreement": agree, "commit": commit, "hardware": hardware(),
              "ckpt": str(ckpt), "target_fps": 30}
    labels = {"checkpoint": "`predict.py ckpt_path=` (PyTorch, checkpoint)",
              "onnx": "`predict.py model=` ONNX Runtime export (fp32)",
              "onnx-int8": "`predict.py model=` ONNX Runtime export, `int8=true`",
              "openvino": "`predict.py model=` OpenVINO export (fp32)",
              "openvino-fp16": "`predict.py model=` OpenVINO export, `fp16=true`",
              "bare": "bare OpenCV + PyTorch script"}
    labels.update({rowkey[b, w]: labels[b] + f", `workers={w}`" for b, w in runs if w is not None})
    rows = []
    for k in [*results]:
        a = med[k]
        base = k.split("@")[0]
        ag = agree.get(base)
        rows.append([labels[k], f"{n / a['frames_s']:.1f}", f"{1000 * a['frames_s'] / n:.1f}", f"{a['wall_s']:.2f}",
                     f"{n / a['wall_s']:.1f}", f"{ag['mean_iou']:.4f} (min {ag['min_iou']:.3f})" if ag else "reference"
                     if base == "checkpoint" else "n/a"])
    hw = report["hardware"]
    lines = [
        "# predict.py end to end on a recording", "",
        f"Produced by `python scripts/bench_predict.py --threads {args.threads} --repeats {args.repeats} --backends "
        f"{args.backends}{f' --worker-rows {args.worker_rows}' if args.worker_rows else ''}` at commit `{report['commit']}`; CPU: {describe_hardware({**hw, 'cpu_threads': args.threads})}.",
        "",
        f"Recording: {what}, {n} frames at {shape[1]} x {shape[0]} px (H.264); checkpoint `{ckpt}` (U-Net/resnet18 at "
        "128 x 128, the quickstart architecture). Every command decodes, segments, fits the needle and writes a CSV "
        "row and an overlay frame per frame (predict.py also runs the misalignment monitor, decodes ahead in a thread, "
        f"segments `workers` frames at once (its default, {default_workers()}, unless a row names another) and "
        f"encodes the overlay in another thread); median of {args.repeats} interleaved runs. Agreement: mask IoU "
        f"against the checkpoint on every 4th frame ({agree[next(iter(agree))]['frames'] if agree else 0} frames).", "",
        *md_table(["command", "frames/s (frame loop)", "ms / frame", "whole command (s)", "frames/s (whole command)",
                   "mask agreement with the checkpoint"], rows), "",
        *(["Refused by `scripts/export.py`'s check against the checkpoint (so not timed): "
           + "; ".join(f"`{b}`: {why}" for b, why in refused.items()), ""] if refused else []),
        "Target (issue #25): >= 30 frames/s end to end on 2 cores. The whole command includes start-up (imports, "
        "Hydra, loading the model) and the monitor plot.",
    ]
    md = write_report(args.out, "predict", "\n".join(lines), report)
    print("\n".join(lines))
    print(f"wrote {md}")


if __name__ == "__main__":
    main()
