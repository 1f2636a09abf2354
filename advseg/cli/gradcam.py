"""``scripts/gradcam.py``: Grad-CAM grids (rows = checkpoints, columns = frames) and mass-in-needle scores."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
from omegaconf import DictConfig

from ..checkpoint import load_training_checkpoint
from ..data.format import IMAGE_DIR, MASK_DIR, frame_file, list_stems, read_png
from ..explain.gradcam import default_target_layer, gradcam_frame, overlay
from ..inference import SegmenterOptions
from ..jsonio import write_json


def _label(ckpt: Path) -> str:
    hp = load_training_checkpoint(ckpt, "ckpts").get("hyper_parameters", {})
    arch = hp.get("generator", {}).get("arch", "?")
    return f"{ckpt.parent.parent.name}/{ckpt.stem} ({arch})"


def run_gradcam(cfg: DictConfig) -> dict:
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    root = Path(cfg.data.root)
    ckpts = [Path(c) for c in cfg.ckpts]
    labels = list(cfg.labels) if cfg.get("labels") else [_label(c) for c in ckpts]
    if len(labels) != len(ckpts):
        raise ValueError(f"labels: {len(labels)} given for {len(ckpts)} checkpoints")
    masks = list_stems(root / MASK_DIR)
    if cfg.get("frames"):
        ids = list(cfg.frames)
        missing = [i for i in ids if i not in masks]
        if missing:
            raise FileNotFoundError(f"frames: not in {root}: {missing}")
    else:
        ids = [i for i in sorted(masks) if (read_png(masks[i]) > 0).any()][:: max(int(cfg.frame_stride), 1)]
        ids = ids[: int(cfg.n_frames)]
    rows, scores, no_pred = [], [], []
    for ckpt, label in zip(ckpts, labels):
        seg = SegmenterOptions.from_config(cfg, ckpt_path=str(ckpt)).build()
        layer = cfg.get("target_layer") or default_target_layer(seg.generator)
        cells = []
        for fid in ids:
            image = read_png(frame_file(root / IMAGE_DIR, fid))
            gt = read_png(masks[fid]) > 0
            res = gradcam_frame(seg, image, gt, layer)
            text = f"{fid}\nin needle {res.mass_in_needle:.2f}" if res.has_prediction else f"{fid}\nno needle predicted"
            cells.append(overlay(image, res.cam, text))
            scores.append({"checkpoint": str(ckpt), "label": label, "layer": layer, "frame": fid,
                           "has_prediction": res.has_prediction, "mass_in_needle": res.mass_in_needle})
            if not res.has_prediction:
                no_pred.append({"label": label, "frame": fid})
        row = np.hstack(cells)
        band = np.zeros((18, row.shape[1], 3), np.uint8)
        cv2.putText(band, label, (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        rows.append(np.vstack([band, row]))
    cv2.imwrite(str(out / "gradcam_grid.png"), np.vstack(rows))
    with (out / "scores.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(scores[0]))
        w.writeheader()
        w.writerows(scores)
    summary = {"frames": ids, "no_prediction": no_pred, "per_checkpoint": {}}
    for label in labels:
        v = [s["mass_in_needle"] for s in scores if s["label"] == label and s["has_prediction"]]
        summary["per_checkpoint"][label] = {"mean_mass_in_needle": float(np.mean(v)) if v else float("nan"),
                                            "n_frames_with_prediction": len(v)}
    write_json(out / "scores.json", summary)
    print(json.dumps(summary, indent=2))
    return summary
