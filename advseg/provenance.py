"""Provenance of a run or a timing: package versions, git commit and hardware (CPU model, SIMD flags, threads)."""

from __future__ import annotations

import platform
import subprocess
from importlib import metadata
from pathlib import Path

import torch

PACKAGES = ("advseg", "torch", "torchvision", "lightning", "segmentation-models-pytorch", "albumentations",
            "hydra-core", "optuna", "numpy", "opencv-python-headless", "scikit-learn", "scikit-image")


def package_versions() -> dict[str, str]:
    out = {}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = "not installed"
    out["python"] = platform.python_version()
    return out


def git_commit(root: Path | None = None, ignore: tuple[str, ...] = ()) -> str:
    """HEAD's hash, ``+dirty`` when a tracked file differs from it (paths starting with ``ignore`` aside)."""
    root = root or Path(__file__).resolve().parents[1]
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5)
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                                capture_output=True, text=True, timeout=5)
        if sha.returncode != 0:
            return "unknown"
        changed = [line[3:] for line in status.stdout.splitlines() if line.strip()]
        dirty = any(not path.startswith(ignore) for path in changed)
        return sha.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"


SIMD_FLAGS = ("sse4_2", "avx", "fma", "avx2", "avx512f", "avx512bw", "avx512_vnni", "avx512_bf16", "avx_vnni",
              "amx_bf16", "amx_int8")  # the ones that decide which CPU kernels torch, oneDNN and OpenVINO use


def cpu_model() -> tuple[str, list[str]]:
    """The CPU's model name (as ``lscpu`` prints it) and which of :data:`SIMD_FLAGS` it has (Linux; else empty)."""
    name, flags = platform.processor() or platform.machine(), []
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return name, flags
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "model name" and value.strip():
            name = value.strip()
        elif key.strip() == "flags":
            have = set(value.split())
            flags = [f for f in SIMD_FLAGS if f in have]
            break
    return name, flags


def hardware() -> dict[str, object]:
    """The machine a timing was taken on: CPU model and SIMD flags, torch's threads and kernel level, GPUs."""
    model, flags = cpu_model()
    info: dict[str, object] = {"platform": platform.platform(), "processor": model, "cpu_flags": flags,
                               "cpu_capability": torch.backends.cpu.get_cpu_capability(),
                               "cpu_threads": torch.get_num_threads(), "cuda": torch.cuda.is_available()}
    if torch.cuda.is_available():
        info["gpus"] = [torch.cuda.get_device_name(i) for i in range(torch.cuda.device_count())]
    return info


def describe_hardware(hw: dict[str, object] | None = None) -> str:
    """One line for a benchmark's header: ``AMD EPYC (avx2, avx512f, ...), torch kernels AVX512, 2 threads``."""
    hw = hw or hardware()
    flags = ", ".join(hw.get("cpu_flags") or []) or "flags unknown"
    gpu = f"; GPU {', '.join(hw['gpus'])}" if hw.get("gpus") else "; no GPU"
    return (f"{hw.get('processor')} ({flags}), torch CPU kernels {hw.get('cpu_capability')}, "
            f"{hw.get('cpu_threads')} thread{'' if hw.get('cpu_threads') == 1 else 's'}{gpu}")
