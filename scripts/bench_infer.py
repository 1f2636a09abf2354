"""Inference backends side by side: eager PyTorch, torch.compile, ONNX Runtime, OpenVINO (fp32, fp16).

For each network and thread count: per-frame latency at batch 1 (median) and throughput at batch
8, plus agreement with eager on simulated frames (max probability difference, IoU of the masks
at 0.5). Weights are random (speed does not depend on them); every backend runs the same graph,
exported from the same module.

    python scripts/bench_infer.py [--threads 1 2] [--repeats 20] [--quick]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

NETS = [("unet", "resnet18", 256), ("unetplusplus", "resnet34", 512)]


def timeit(fn, x, repeats: int) -> float:
    fn(x)
    fn(x)
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn(x)
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def backends(model: torch.nn.Module, size: int, threads: int, work: Path) -> dict:
    """name -> callable(np.ndarray (N,1,H,W) float32) -> logits (np.ndarray)."""
    import onnxruntime as ort
    import openvino as ov

    x = torch.zeros(1, 1, size, size)
    onnx_path = work / f"m{size}.onnx"
    if not onnx_path.exists():
        torch.onnx.export(model, (x,), str(onnx_path), input_names=["image"], output_names=["logits"],
                          dynamic_axes={"image": {0: "batch"}, "logits": {0: "batch"}}, opset_version=17, dynamo=False)
    out = {}

    def eager(a):
        with torch.inference_mode():
            return model(torch.from_numpy(a)).numpy()

    out["eager"] = eager
    try:
        compiled = torch.compile(model)

        def comp(a):
            with torch.inference_mode():
                return compiled(torch.from_numpy(a)).numpy()

        comp(np.zeros((1, 1, size, size), np.float32))
        out["torch.compile"] = comp
    except Exception as e:  # no C++ toolchain, unsupported op, ...
        print(f"torch.compile unavailable: {type(e).__name__}: {str(e)[:120]}")
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    sess = ort.InferenceSession(str(onnx_path), opts, providers=["CPUExecutionProvider"])
    out["onnxruntime"] = lambda a: sess.run(None, {"image": a})[0]
    core = ov.Core()
    core.set_property("CPU", {"INFERENCE_NUM_THREADS": threads})
    ov_model = ov.convert_model(str(onnx_path))
    for name, hint in (("openvino", "f32"), ("openvino-fp16", "f16")):
        try:
            cm = core.compile_model(ov_model, "CPU", {"INFERENCE_PRECISION_HINT": hint})
            out[name] = (lambda c: (lambda a: np.asarray(c(a)[0])))(cm)
        except Exception as e:
            print(f"{name} unavailable: {type(e).__name__}: {str(e)[:120]}")
    return out


def agreement(fns: dict, size: int) -> dict:
    from advseg.export import sample_frames

    frames = [f.astype(np.float32) / 255.0 for f in sample_frames((size, size), n=3, seed=1)]
    x = np.stack(frames)[:, None]
    ref = 1 / (1 + np.exp(-fns["eager"](x)))
    res = {}
    for name, fn in fns.items():
        p = 1 / (1 + np.exp(-fn(x)))
        a, b = ref > 0.5, p > 0.5
        union = np.logical_or(a, b).sum()
        res[name] = {"max_abs_prob_diff": float(np.abs(p - ref).max()),
                     "mask_iou": float(np.logical_and(a, b).sum() / union) if union else 1.0}
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--quick", action="store_true", help="U-Net/resnet18 at 256 only, 5 repeats")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks")
    args = ap.parse_args()
    from advseg.models import build_generator
    from advseg.training.meta import git_commit, hardware

    nets = NETS[:1] if args.quick else NETS
    repeats = 5 if args.quick else args.repeats
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for arch, enc, size in nets:
            torch.manual_seed(0)
            model = build_generator(arch, enc).eval()
            for threads in args.threads:
                torch.set_num_threads(threads)
                fns = backends(model, size, threads, Path(tmp))
                agree = agreement(fns, size)
                x1 = np.random.default_rng(0).uniform(size=(1, 1, size, size)).astype(np.float32)
                x8 = np.random.default_rng(1).uniform(size=(8, 1, size, size)).astype(np.float32)
                for name, fn in fns.items():
                    lat = timeit(fn, x1, repeats)
                    thr = 8 / timeit(fn, x8, max(repeats // 4, 2))
                    rows.append({"net": f"{arch}/{enc}@{size}", "threads": threads, "backend": name,
                                 "latency_ms": 1000 * lat, "throughput_fps": thr, **agree[name]})
                    print(json.dumps(rows[-1]), flush=True)
    report = {"rows": rows, "commit": git_commit(), "hardware": hardware(), "torch": torch.__version__}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "inference.json").write_text(json.dumps(report, indent=1))
    lines = ["# Inference backends on CPU", "",
             f"Produced by `python scripts/bench_infer.py` at commit `{report['commit']}`; "
             f"{report['hardware'].get('processor')}, torch {torch.__version__}, no GPU. Random weights; agreement "
             "with eager on simulated frames (probability difference, IoU of the masks at 0.5).", "",
             "| network | threads | backend | latency, batch 1 (ms) | throughput, batch 8 (frames/s) | speed-up vs eager | max abs prob diff | mask IoU |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        eager = next(e for e in rows if e["net"] == r["net"] and e["threads"] == r["threads"] and e["backend"] == "eager")
        lines.append(f"| {r['net']} | {r['threads']} | {r['backend']} | {r['latency_ms']:.1f} | {r['throughput_fps']:.1f} | "
                     f"{eager['latency_ms'] / r['latency_ms']:.2f}x | {r['max_abs_prob_diff']:.1e} | {r['mask_iou']:.4f} |")
    lines += ["", "Target (issue #13): the best CPU backend at least 2x faster than eager at batch 1, mask IoU >= 0.99 "
              "against eager for fp32."]
    (args.out / "inference.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
