"""Inference backends side by side: eager PyTorch, torch.compile, ONNX Runtime, OpenVINO (fp32, fp16).

For each network and thread count: per-frame latency at batch 1 (median) and throughput at batch
8, plus agreement with eager on simulated frames (max probability difference, IoU of the masks
at 0.5). Weights are random (speed does not depend on them); every backend runs the same graph,
exported from the same module. ``--device cuda`` compares TensorRT-free GPU options: eager fp32,
eager fp16 autocast, torch.compile, and ONNX Runtime's CUDA provider when it is installed.

    python scripts/bench_infer.py [--threads 1 2] [--repeats 20] [--quick] [--device cpu|cuda]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

NETS = [("unet", "resnet18", 256), ("unetplusplus", "resnet34", 512)]


def timeit(fn, x, repeats: int) -> float:
    """Median seconds of ``fn(x)`` after two warm-up calls; every backend returns a NumPy array, so GPU work is finished."""
    from advseg.report.benchmark import median_seconds

    return median_seconds(lambda: fn(x), repeats, warmup=2)


def export_onnx(model: torch.nn.Module, size: int, work: Path) -> Path:
    onnx_path = work / f"m{size}.onnx"
    if not onnx_path.exists():
        torch.onnx.export(model.cpu(), (torch.zeros(1, 1, size, size),), str(onnx_path), input_names=["image"],
                          output_names=["logits"], dynamic_axes={"image": {0: "batch"}, "logits": {0: "batch"}},
                          opset_version=17, dynamo=False)
    return onnx_path


def cuda_backends(model: torch.nn.Module, size: int, work: Path) -> dict:
    """GPU options without TensorRT: eager fp32 / fp16 autocast, torch.compile, ONNX Runtime CUDA."""
    onnx_path = export_onnx(model, size, work)
    model = model.cuda()
    out = {}

    def run(m, autocast=False):
        def f(a):
            with torch.inference_mode(), torch.autocast("cuda", dtype=torch.float16, enabled=autocast):
                return m(torch.from_numpy(a).cuda()).float().cpu().numpy()
        return f

    out["eager"] = run(model)
    out["eager-fp16-autocast"] = run(model, autocast=True)
    try:
        compiled = torch.compile(model)
        out["torch.compile"] = run(compiled)
        out["torch.compile"](np.zeros((1, 1, size, size), np.float32))
    except Exception as e:
        out.pop("torch.compile", None)
        print(f"torch.compile unavailable: {type(e).__name__}: {str(e)[:120]}")
    try:
        import onnxruntime as ort

        if "CUDAExecutionProvider" in ort.get_available_providers():
            sess = ort.InferenceSession(str(onnx_path), providers=["CUDAExecutionProvider"])
            out["onnxruntime-cuda"] = lambda a: sess.run(None, {"image": a})[0]
        else:
            print("onnxruntime-cuda unavailable: install onnxruntime-gpu")
    except ImportError:
        print("onnxruntime not installed")
    return out


def backends(model: torch.nn.Module, size: int, threads: int, work: Path) -> dict:
    """name -> callable(np.ndarray (N,1,H,W) float32) -> logits (np.ndarray)."""
    import onnxruntime as ort
    import openvino as ov

    onnx_path = export_onnx(model, size, work)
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
    try:  # static int8 as scripts/export.py int8=true makes it, calibrated on simulated frames
        from advseg.export import quantize_int8, sample_frames

        q_path = onnx_path.with_name(f"m{size}_int8.onnx")
        if not q_path.exists():
            q_path.write_bytes(onnx_path.read_bytes())
            quantize_int8(q_path, [(f.astype(np.float32) / 255.0)[None, None] for f in sample_frames((size, size), 16, 2)])
        qsess = ort.InferenceSession(str(q_path), opts, providers=["CPUExecutionProvider"])
        out["onnxruntime-int8"] = lambda a: qsess.run(None, {"image": a})[0]
    except Exception as e:
        print(f"onnxruntime-int8 unavailable: {type(e).__name__}: {str(e)[:120]}")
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
    from advseg.metrics.pixel import mask_iou

    frames = [f.astype(np.float32) / 255.0 for f in sample_frames((size, size), n=3, seed=1)]
    x = np.stack(frames)[:, None]
    ref = 1 / (1 + np.exp(-fns["eager"](x)))
    res = {}
    for name, fn in fns.items():
        p = 1 / (1 + np.exp(-fn(x)))
        res[name] = {"max_abs_prob_diff": float(np.abs(p - ref).max()), "mask_iou": mask_iou(ref > 0.5, p > 0.5)}
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--quick", action="store_true", help="U-Net/resnet18 at 256 only, 5 repeats")
    ap.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks")
    args = ap.parse_args()
    if args.device == "cuda" and not torch.cuda.is_available():
        raise SystemExit("--device cuda: no CUDA device")
    from advseg.models import build_generator
    from advseg.report.benchmark import produced_by, provenance, write_report

    nets = NETS[:1] if args.quick else NETS
    repeats = 5 if args.quick else args.repeats
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for arch, enc, size in nets:
            torch.manual_seed(0)
            model = build_generator(arch, enc).eval()
            for threads in (args.threads if args.device == "cpu" else [torch.get_num_threads()]):
                torch.set_num_threads(threads)
                fns = (backends(model, size, threads, Path(tmp)) if args.device == "cpu"
                       else cuda_backends(model, size, Path(tmp)))
                agree = agreement(fns, size)
                x1 = np.random.default_rng(0).uniform(size=(1, 1, size, size)).astype(np.float32)
                x8 = np.random.default_rng(1).uniform(size=(8, 1, size, size)).astype(np.float32)
                for name, fn in fns.items():
                    lat = timeit(fn, x1, repeats)
                    thr = 8 / timeit(fn, x8, max(repeats // 4, 2))
                    rows.append({"net": f"{arch}/{enc}@{size}", "threads": threads, "backend": name,
                                 "latency_ms": 1000 * lat, "throughput_fps": thr, **agree[name]})
                    print(json.dumps(rows[-1]), flush=True)
    report = {**provenance("scripts/bench_infer.py"), "rows": rows, "torch": torch.__version__, "device": args.device}
    stem = "inference" if args.device == "cpu" else "inference_cuda"
    lines = [f"# Inference backends on {args.device.upper()}", "",
             f"{produced_by(report)} Torch {torch.__version__}. Threads per row as listed. Random weights; agreement with eager on simulated frames (probability difference, IoU of the "
             "masks at 0.5). `openvino-fp16` computes in bf16 where the CPU has AVX-512 BF16 or AMX, in fp32 "
             "elsewhere; `onnxruntime-int8` is static int8 (QDQ, per-channel), calibrated on simulated frames, fastest "
             "where the CPU has VNNI.", "",
             "| network | threads | backend | latency, batch 1 (ms) | throughput, batch 8 (frames/s) | speed-up vs eager | max abs prob diff | mask IoU |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        eager = next(e for e in rows if e["net"] == r["net"] and e["threads"] == r["threads"] and e["backend"] == "eager")
        lines.append(f"| {r['net']} | {r['threads']} | {r['backend']} | {r['latency_ms']:.1f} | {r['throughput_fps']:.1f} | "
                     f"{eager['latency_ms'] / r['latency_ms']:.2f}x | {r['max_abs_prob_diff']:.1e} | {r['mask_iou']:.4f} |")
    lines += ["", "Target (issue #13): the best CPU backend at least 2x faster than eager at batch 1, mask IoU >= 0.99 "
              "against eager for fp32."]
    write_report(args.out, stem, "\n".join(lines), report)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
