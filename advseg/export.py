"""Export a trained generator for deployment: ONNX, OpenVINO IR or TorchScript, plus ``model.json``.

``model.json`` holds what inference needs besides the weights (input size, letterbox multiple,
normalisation, threshold, crop mode, the training data's pixel spacing, the run's commit) and the
export check: the exported model and the checkpoint are run on sample frames and the largest
probability difference and the thresholded masks' IoU are recorded. An export that disagrees
with its checkpoint is deleted and refused.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import tempfile
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .checkpoint import load_training_checkpoint
from .jsonio import write_json

FORMATS = {"onnx": "model.onnx", "openvino": "model.xml", "torchscript": "model.pt"}
SIDECAR = "model.json"
TOLERANCE = {False: 1e-3, True: 2e-2}  # max |p_export - p_checkpoint| for fp32 / fp16
INT8_MIN_IOU = 0.9  # int8 moves probabilities by up to ~0.4 at mask edges: it is checked on the masks instead


class ExportError(ValueError):
    """An export that fails or disagrees with its checkpoint; the message names the file."""


def input_shape(pre: dict[str, Any]) -> tuple[int, int]:
    """The network's input (rows, cols): ``image_size`` padded up to ``multiple``."""
    size, m = pre.get("image_size"), int(pre.get("multiple", 32))
    if not size:
        raise ExportError("export needs a run trained with a fixed data.image_size (the letterbox size)")
    return tuple(-(-int(s) // m) * m for s in size)


def _run_info(ckpt_path: Path) -> dict[str, Any]:
    """Training pixel spacing, data folder and commit, from the run folder when it is there."""
    run = ckpt_path.resolve().parent.parent
    info: dict[str, Any] = {"pixel_spacing_mm": None, "commit": None, "training_data_root": None,
                            "training_mix_roots": []}
    meta = run / "meta.json"
    if meta.is_file():
        m = json.loads(meta.read_text())
        info["commit"] = m.get("git_commit") or m.get("commit")
    cfg = run / "config.yaml"
    if cfg.is_file():
        from omegaconf import OmegaConf

        from .config import mix_roots

        data = OmegaConf.to_container(OmegaConf.load(cfg).get("data", {}) or {}, resolve=False)
        root = data.get("root")
        info["training_data_root"] = str(Path(str(root)).resolve()) if root else None
        info["training_mix_roots"] = [str(Path(r).resolve()) for r in mix_roots(data)]
        ds = Path(str(root)) / "dataset.json" if root else None
        if ds is not None and ds.is_file():
            info["pixel_spacing_mm"] = json.loads(ds.read_text()).get("pixel_spacing_mm")
    return info


def sample_frames(shape: tuple[int, int], n: int = 4, seed: int = 0) -> list[np.ndarray]:
    """Simulated frames with a needle, to compare an export with its checkpoint."""
    from .sim import Renderer, SimConfig, plan_insertion, render_sweep

    cfg = SimConfig.from_dict({"insertion": {"no_needle_fraction": 0.0, "misaligned_fraction": 0.0}})
    r = Renderer(cfg, *shape)
    rng = np.random.default_rng(seed)
    return [f.image for f in render_sweep(plan_insertion(rng, cfg, "check", n), r, rng)]


def calibration_inputs(segmenter, shape: tuple[int, int], n: int = 32, seed: int = 11) -> list[np.ndarray]:
    """Network inputs for int8 calibration: half simulated frames, half composites on the library's real tissue."""
    from .sim import SimConfig, composite_frame, load_backgrounds

    frames = sample_frames(shape, n - n // 2, seed)
    cfg = SimConfig()
    rng = np.random.default_rng(seed)
    backgrounds = load_backgrounds(cfg.background)
    frames += [composite_frame(backgrounds[int(i)], cfg, rng, shape).image
               for i in rng.choice(len(backgrounds), n // 2, replace=len(backgrounds) < n // 2)]
    return [segmenter.prepare(f)[0] for f in frames]


def quantize_int8(onnx_path: Path, inputs: list[np.ndarray]) -> None:
    """Static int8 quantisation (ONNX Runtime, QDQ, per-channel weights) in place, calibrated on ``inputs``."""
    try:
        from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static
        from onnxruntime.quantization.shape_inference import quant_pre_process
    except ImportError as e:
        raise ExportError(f"int8=true needs onnxruntime (pip install -e '.[export]'): {e}") from None

    class Reader(CalibrationDataReader):
        def __init__(self):
            self.it = iter(inputs)

        def get_next(self):
            x = next(self.it, None)
            return None if x is None else {"image": x}

    onnx_path = Path(onnx_path).resolve()
    pre = onnx_path.with_name("pre_" + onnx_path.name)
    # ONNX Runtime's tools leave temporary models and external-data files in the working directory
    # when shape inference fails: run them in a scratch directory so none lands in the user's folder.
    with tempfile.TemporaryDirectory(prefix="advseg-int8-") as scratch, contextlib.chdir(scratch):
        try:  # shape inference and graph fusion first, as ONNX Runtime recommends
            quant_pre_process(str(onnx_path), str(pre))
        except Exception:  # its symbolic shape inference fails on some graphs (UNet++): quantise the graph as it is
            pre.write_bytes(onnx_path.read_bytes())
        quantize_static(str(pre), str(onnx_path), Reader(), quant_format=QuantFormat.QDQ, per_channel=True,
                        weight_type=QuantType.QInt8, activation_type=QuantType.QUInt8)
        pre.unlink()


def _export(generator: torch.nn.Module, fmt: str, path: Path, x: torch.Tensor, fp16: bool) -> None:
    if fmt == "torchscript":
        with torch.no_grad():
            traced = torch.jit.trace(generator, x)
        traced.save(str(path))
        return
    onnx_path = path if fmt == "onnx" else path.with_suffix(".onnx")
    try:
        torch.onnx.export(generator, (x,), str(onnx_path), input_names=["image"], output_names=["logits"],
                          dynamic_axes={"image": {0: "batch"}, "logits": {0: "batch"}}, opset_version=17,
                          dynamo=False)
    except ImportError as e:
        raise ExportError(f"format=onnx needs the export extra (pip install -e '.[export]'): {e}") from None
    if fmt == "openvino":
        try:
            import openvino as ov
        except ImportError:
            raise ExportError("format=openvino needs the export extra (pip install -e '.[export]')") from None
        ov.save_model(ov.convert_model(str(onnx_path)), str(path), compress_to_fp16=fp16)
        onnx_path.unlink()


def export_model(ckpt_path: str | Path, fmt: str, out: str | Path, fp16: bool = False, n_check: int = 4,
                 int8: bool = False) -> Path:
    """Export the generator of ``ckpt_path`` to ``out/model.*`` + ``out/model.json``; returns the JSON's path.

    ``int8`` (ONNX only): static int8 quantisation calibrated on simulated and composite frames; its
    check is the masks' IoU against the checkpoint (at least :data:`INT8_MIN_IOU` on every frame)."""
    from .inference import Segmenter
    from .metrics.pixel import mask_iou

    if fmt not in FORMATS:
        raise ExportError(f"format={fmt!r}: must be one of {list(FORMATS)}")
    if fp16 and fmt != "openvino":
        raise ExportError(f"fp16=true is supported for format=openvino (weights compressed to fp16), not {fmt}")
    if int8 and fmt != "onnx":
        raise ExportError(f"int8=true is supported for format=onnx (ONNX Runtime static quantisation), not {fmt}")
    ckpt_path, out = Path(ckpt_path), Path(out)
    ckpt = load_training_checkpoint(ckpt_path)
    hp = ckpt["hyper_parameters"]
    pre = dict(hp.get("preprocess") or {})
    shape = input_shape(pre)
    eager = Segmenter.from_checkpoint(ckpt_path)
    target_name = FORMATS[fmt]
    if (out / target_name).exists() or (out / SIDECAR).exists():
        raise FileExistsError(f"{out} already holds an export ({target_name}); choose another paths.output_dir")
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob(".export-staging-*"):  # what an interrupted export left: never used, safe to drop
        shutil.rmtree(old, ignore_errors=True)
    # Everything is written and checked in a staging folder, then moved into place: a killed export
    # leaves no model.json, and a model.json without its check is never used (Segmenter refuses it).
    stage = out / f".export-staging-{uuid.uuid4().hex[:8]}"
    stage.mkdir()
    target = stage / target_name
    x = torch.zeros(1, 1, *shape)
    try:
        _export(eager.generator.cpu().eval().to(memory_format=torch.contiguous_format), fmt, target, x, fp16)
        frame_shape = tuple(int(s) for s in (pre.get("image_size") or shape))
        if int8:
            quantize_int8(target, calibration_inputs(eager, frame_shape))
        spec = {"format": fmt, "file": target.name, "input_shape": list(shape), "image_size": pre.get("image_size"),
                "multiple": int(pre.get("multiple", 32)), "normalisation": pre.get("normalisation", "minmax"),
                "crop": pre.get("crop") or "none", "threshold": eager.threshold, "fp16": bool(fp16), "int8": bool(int8),
                "generator": {k: v for k, v in hp["generator"].items() if k not in ("encoder_weights", "init")},
                "source_checkpoint": str(ckpt_path), "checkpoint_phase": ckpt.get("advseg_phase"),
                "checkpoint_epoch": ckpt.get("epoch"), **_run_info(ckpt_path)}
        (stage / SIDECAR).write_text(json.dumps(spec))
        # the file this function just wrote: trusted, and not checked yet
        exported = Segmenter.from_model(stage / SIDECAR, trust_torchscript=True, require_check=False)
        diffs, ious = [], []
        for img in sample_frames(frame_shape, n_check):
            a, b = eager.predict(img), exported.predict(img)
            diffs.append(float(np.abs(a.prob - b.prob).max()))
            ious.append(mask_iou(a.mask, b.mask))
        if int8 and min(ious) < INT8_MIN_IOU:
            raise ExportError(f"{out / target_name}: int8 masks agree with {ckpt_path} at IoU {min(ious):.3f} on a check "
                              f"frame (at least {INT8_MIN_IOU} needed); nothing was written")
        if not int8 and max(diffs) > TOLERANCE[bool(fp16)]:
            raise ExportError(f"{out / target_name}: differs from {ckpt_path} by {max(diffs):.2e} in probability "
                              f"(tolerance {TOLERANCE[bool(fp16)]:.0e}); nothing was written")
        spec["check"] = {"frames": len(diffs), "max_abs_prob_diff": max(diffs), "min_mask_iou": min(ious)}
        write_json(stage / SIDECAR, spec)
        for f in sorted(stage.iterdir(), key=lambda p: p.name == SIDECAR):  # model.json last
            f.replace(out / f.name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return out / SIDECAR


def export_cli(cfg) -> Path:
    """``scripts/export.py``: export, check and print where the files are."""
    path = export_model(cfg.ckpt_path, str(cfg.format), cfg.paths.output_dir, bool(cfg.get("fp16", False)),
                        int(cfg.get("n_check", 4)), bool(cfg.get("int8", False)))
    spec = json.loads(path.read_text())
    print(f"exported {spec['file']} ({spec['format']}, input {spec['input_shape']}) to {path.parent}; checked on "
          f"{spec['check']['frames']} frames: max |dp| {spec['check']['max_abs_prob_diff']:.2e}, mask IoU >= "
          f"{spec['check']['min_mask_iou']:.4f}. Run it with model={path}")
    return path
