"""``scripts/eval.py``: the paper's metrics for a checkpoint (or for masks from another tool) on a folder."""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import yaml
from omegaconf import DictConfig

from ..adaptation import spread
from ..config import mix_roots, to_dict
from ..data.check import check_dataset
from ..data.format import (
    IMAGE_DIR,
    MASK_DIR,
    frame_file,
    list_stems,
    read_manifest,
    read_png,
)
from ..data.splits import load_splits
from ..jsonio import write_json
from ..needle import DetectedNeedle, DetectionConfig, find_needle
from ..needle.metrics import evaluate_frame, format_table, summarise

if TYPE_CHECKING:
    from ..inference import SegmenterOptions


def frame_spacing(record: dict, default: tuple[float, float]) -> tuple[float, float]:
    """A frame's own pixel spacing from the manifest (composites on real backgrounds), else the dataset's."""
    try:
        sp = (float(record["pixel_spacing_row_mm"]), float(record["pixel_spacing_col_mm"]))
    except (KeyError, TypeError, ValueError):
        return default
    return sp if all(math.isfinite(v) and v > 0 for v in sp) else default


def training_roots(model: str | Path) -> list[Path]:
    """The data folders the model was trained on (``data.root`` and every ``data.mix`` folder): its run's
    ``config.yaml`` (checkpoint) or ``model.json`` (export)."""
    from ..inference import export_sidecar

    sidecar = export_sidecar(model)
    if sidecar is not None:
        try:
            info = json.loads(sidecar.read_text()) if sidecar.is_file() else {}
            roots = [info.get("training_data_root"), *(info.get("training_mix_roots") or [])]
        except (json.JSONDecodeError, AttributeError, TypeError):
            return []
    else:
        cfg = Path(str(model)).resolve().parent.parent / "config.yaml"
        data = ((yaml.safe_load(cfg.read_text()) or {}).get("data") or {}) if cfg.is_file() else {}
        roots = [data.get("root"), *mix_roots(data)]
    return [Path(str(r)).resolve() for r in roots if r]


def refuse_training_frames(model: str | Path, root: Path, split: str, allowed: bool) -> None:
    """``split=all`` on the folder a model trained on would score its training frames: refused unless allowed."""
    if split != "all" or allowed:
        return
    if Path(root).resolve() in training_roots(model):
        raise ValueError(f"data.root={root}: {model} was trained on this folder, so data.split=all would score its "
                         f"training frames; use data.split=test or val (the run's splits.json), a held-out folder, "
                         f"or allow_train_frames=true")


def select_ids(root: Path, split: str, splits_file: Path | None) -> list[str]:
    ids = sorted(list_stems(root / IMAGE_DIR))
    if split == "all":
        return ids
    if splits_file is None or not Path(splits_file).exists():
        raise FileNotFoundError(f"data.split={split} needs a splits file (data.splits_file=...), none at {splits_file}")
    chosen = set(load_splits(splits_file)[split])
    return [i for i in ids if i in chosen]


def draw_overlay(image: np.ndarray, gt: np.ndarray, pred: np.ndarray, gt_n: DetectedNeedle | None, pr_n: DetectedNeedle | None) -> np.ndarray:
    """Image | ground truth (green) | prediction (red) with the fitted needles and tips."""
    img = cv2.cvtColor(cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8), cv2.COLOR_GRAY2BGR)
    panels = [img.copy()]
    for m, colour, n in ((gt, (0, 200, 0), gt_n), (pred, (0, 0, 255), pr_n)):
        p = img.copy()
        p[m] = (0.5 * p[m] + 0.5 * np.array(colour)).astype(np.uint8)
        if n is not None:
            tail = (int(round(n.tail[1])), int(round(n.tail[0])))
            tip = (int(round(n.tip[1])), int(round(n.tip[0])))
            cv2.line(p, tail, tip, (255, 255, 0), 1, cv2.LINE_AA)
            cv2.circle(p, tip, 4, (0, 255, 255), 1, cv2.LINE_AA)
        panels.append(p)
    return np.hstack(panels)


@dataclass
class EvalRequest:
    """What ``scripts/eval.py`` scores, typed: the Python API (``evaluate(EvalRequest(root, out, ckpt_path=...))``).

    Exactly one of ``ckpt_path``, ``model`` (an export) and ``predictions_dir`` (masks from another
    tool, same file names). The fields mirror ``configs/eval.yaml``.
    """

    root: Path
    out: Path
    ckpt_path: str | Path | None = None
    model: str | Path | None = None
    predictions_dir: str | Path | None = None
    split: str = "all"
    splits_file: str | Path | None = None  # default: splits.json of the checkpoint's run folder
    allow_train_frames: bool = False
    threshold: float | None = None
    device: str = "cpu"
    crop: str | None = None
    tta: str = "none"
    adapt: str = "none"
    adapt_frames: int = 64
    n_overlays: int = 8
    needle: DetectionConfig = field(default_factory=DetectionConfig)
    continuity_threshold: float = 0.7
    trust_torchscript: bool = False
    shape_gate: bool = False  # per_image.csv's shape_ok: the prediction passes advseg.needle.shape (self-training's gate)

    def segmenter_options(self) -> "SegmenterOptions":
        """The network to score (with ``ckpt_path`` or ``model``), by the rule every verb uses."""
        from ..inference import SegmenterOptions

        return SegmenterOptions.from_config({}, **{f.name: getattr(self, f.name) for f in fields(SegmenterOptions)})

    @classmethod
    def from_config(cls, cfg: DictConfig) -> "EvalRequest":
        data = to_dict(cfg.data)
        names = {f.name for f in fields(cls)} - {"root", "out", "needle", "split", "splits_file"}
        return cls(root=Path(data["root"]), out=Path(cfg.paths.output_dir), split=data.get("split", "all"),
                   splits_file=data.get("splits_file"), needle=DetectionConfig(**to_dict(cfg.needle)),
                   **{k: cfg.get(k) for k in names if k in cfg})


def evaluate(request: EvalRequest | DictConfig) -> dict:
    """Evaluate and write ``per_image.csv``, ``metrics.json`` and optional overlays to ``request.out``.

    The verb passes its config; library code passes an :class:`EvalRequest`."""
    req = request if isinstance(request, EvalRequest) else EvalRequest.from_config(request)
    root, out, needle_cfg, split = Path(req.root), Path(req.out), req.needle, req.split
    rep = check_dataset(root)
    rep.raise_if_failed()
    ckpt = req.model or req.ckpt_path
    pred_dir = req.predictions_dir
    if sum(bool(v) for v in (req.model, req.ckpt_path, pred_dir)) != 1:
        raise ValueError("give exactly one of ckpt_path=RUN/checkpoints/best.ckpt, model=EXPORT/model.json or "
                         "predictions_dir=DIR")
    if req.adapt != "none" and not ckpt:
        raise ValueError(f"adapt={req.adapt} adapts a network: give ckpt_path=..., not predictions_dir=")
    options = req.segmenter_options() if ckpt else None
    if ckpt:
        refuse_training_frames(ckpt, root, split, bool(req.allow_train_frames))
    splits_file = req.splits_file
    if splits_file is None and ckpt and str(ckpt).endswith(".ckpt"):
        candidate = Path(ckpt).resolve().parent.parent / "splits.json"
        splits_file = candidate if candidate.exists() else None
    ids = select_ids(root, split, Path(splits_file) if splits_file else None)
    if not ids:
        raise ValueError(f"no frames to evaluate in {root} (split={split})")
    segmenter = None
    if ckpt:
        segmenter = options.build()
        if options.adapt == "bn":  # transductive: the statistics of the frames being scored, never their masks
            segmenter.adapt_batchnorm(read_png(frame_file(root / IMAGE_DIR, fid))
                                      for fid in spread(ids, options.adapt_frames))
    else:
        preds = list_stems(Path(pred_dir))
        missing = [i for i in ids if i not in preds]
        if missing:
            raise FileNotFoundError(f"predictions_dir={pred_dir}: no prediction for {len(missing)} frame(s), "
                                    f"e.g. {missing[:3]}")
    out.mkdir(parents=True, exist_ok=True)
    manifest = {r["id"]: r for r in (read_manifest(root) or [])}
    n_overlays = int(req.n_overlays or 0)
    if n_overlays:
        (out / "overlays").mkdir(exist_ok=True)
    t_con = float(req.continuity_threshold)

    rows = []
    for k, fid in enumerate(ids):
        spacing = frame_spacing(manifest.get(fid, {}), rep.info.pixel_spacing_mm)
        image = read_png(frame_file(root / IMAGE_DIR, fid))
        gt = read_png(frame_file(root / MASK_DIR, fid)) > 0
        timing = {"time_ms": math.nan, "pipeline_time_ms": math.nan}
        if segmenter is not None:
            t0 = time.perf_counter()
            pred = segmenter.predict(image)
            pr_n = find_needle(pred.mask, spacing, needle_cfg)
            timing = {"time_ms": pred.net_ms, "pipeline_time_ms": 1000 * (time.perf_counter() - t0)}
            if segmenter.crop == "auto":
                timing["crop"] = f"{pred.crop.top} {pred.crop.left} {pred.crop.height} {pred.crop.width}"
            mask = pred.mask
        else:
            mask = read_png(frame_file(Path(pred_dir), fid))
            if mask.shape[:2] != gt.shape:
                raise ValueError(f"{Path(pred_dir) / (fid + '.png')}: size {mask.shape[:2]} differs from the ground "
                                 f"truth {gt.shape}; save predictions at native resolution")
            mask = (mask > 0) if mask.ndim == 2 else (mask[..., 0] > 0)
            pr_n = find_needle(mask, spacing, needle_cfg)
        res = evaluate_frame(mask, gt, spacing, needle_cfg, t_con, pred_needle=pr_n)
        rec = manifest.get(fid, {})
        row = {"id": fid, "sweep": rec.get("sweep", fid), "frame": rec.get("frame", 0),
               **({"mode": rec["mode"]} if rec.get("mode") else {}), **res.metrics, **timing}
        if pr_n is not None:
            row.update(pred_tip_row=pr_n.tip[0], pred_tip_col=pr_n.tip[1], pred_angle_deg=pr_n.angle_deg)
        if req.shape_gate:
            from ..needle.shape import check_needle_shape

            row["shape_ok"] = float(check_needle_shape(mask, image, spacing).ok)
        rows.append(row)
        if k < n_overlays:
            cv2.imwrite(str(out / "overlays" / f"{fid}.png"), draw_overlay(image, gt, mask, res.gt_needle, pr_n))

    keys = list(dict.fromkeys(k for r in rows for k in r))
    with (out / "per_image.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, restval="")
        w.writeheader()
        w.writerows(rows)
    summary = summarise(rows)
    modes = sorted({r["mode"] for r in rows if r.get("mode")})
    if modes:  # simulated folders: insertion, transverse and composite frames scored apart as well
        summary["by_mode"] = {m: summarise([r for r in rows if r.get("mode") == m]) for m in modes}
    summary["source"] = {"ckpt_path": str(ckpt) if ckpt else None, "predictions_dir": str(pred_dir) if pred_dir else None,
                         "checkpoint_phase": segmenter.phase if segmenter else None,
                         "adapt": req.adapt, "adapted_frames": segmenter.adapted_frames if segmenter else 0,
                         "data_root": str(root), "split": split,
                         "pixel_spacing_mm": list(rep.info.pixel_spacing_mm),
                         "needle": asdict(needle_cfg), "continuity_threshold": t_con}
    write_json(out / "metrics.json", summary)
    print(format_table(summary))
    return summary
