"""``scripts/monitor.py``: the misalignment monitor over a sweep, with detection delay and false alarms."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from ..config import to_dict
from ..data.format import IMAGE_DIR, MASK_DIR, list_stems, parse_info, read_png
from ..jsonio import write_json
from ..needle import DetectionConfig, MonitorConfig
from ..needle.monitor import detection_summary, monitor_frames, plot_monitor
from ..sim import Renderer, SimConfig
from ..sim.sweeps import plan_misalignment_event, render_sweep


def _frames_from_sim(cfg: DictConfig):
    sc = to_dict(cfg.scenario)
    sim = SimConfig.from_dict(to_dict(cfg.sim))
    rng = np.random.default_rng(int(sc["seed"]))
    plan = plan_misalignment_event(rng, sim, int(sc["frames"]), int(sc["onset_frame"]), float(sc["misalign_deg"]),
                                   float(sc["offset_mm"]), int(sc["ramp_frames"]))
    renderer = Renderer(sim, *sc["image_size"])
    spacing = renderer.grid.spacing
    for fr in render_sweep(plan, renderer, rng):
        yield spacing, fr.image, fr.mask, {"misalign_deg": fr.record["misalign_deg"], "offset_mm": fr.record["offset_mm"],
                                           "gt_misaligned": fr.record["frame"] >= int(sc["onset_frame"]),
                                           "gt_visible_length_mm": fr.record.get("visible_length_mm", 0.0)}


def _frames_from_folder(cfg: DictConfig):
    root = Path(cfg.folder)
    spacing = parse_info(root / "dataset.json").pixel_spacing_mm
    masks = list_stems(root / MASK_DIR)
    for fid, path in list_stems(root / IMAGE_DIR).items():  # frames in file-name order
        mask = read_png(masks[fid]) > 0 if fid in masks else None
        yield spacing, read_png(path), mask, {"id": fid}


def run_monitor(cfg: DictConfig) -> dict:
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    segment = None
    if cfg.get("ckpt_path") or cfg.get("model"):
        from ..inference import SegmenterOptions

        segmenter = SegmenterOptions.from_config(cfg).without_adaptation().build()

        def segment(image: np.ndarray) -> np.ndarray:
            return segmenter.predict(image).mask

    frames = _frames_from_sim(cfg) if cfg.source == "sim" else _frames_from_folder(cfg)
    rows = monitor_frames(frames, MonitorConfig(**to_dict(cfg.misalignment)), DetectionConfig(**to_dict(cfg.needle)),
                          segment, "source=sim" if cfg.source == "sim" else str(cfg.get("folder")))
    with (out / "monitor.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
        w.writeheader()
        w.writerows(rows)
    summary = {"n_frames": len(rows), "flagged_frames": int(sum(r["misaligned"] for r in rows)),
               "monitor": to_dict(cfg.misalignment), "source": cfg.source}
    if cfg.source == "sim":
        summary.update(detection_summary(rows, int(cfg.scenario.onset_frame)), scenario=to_dict(cfg.scenario))
    write_json(out / "summary.json", summary)
    plot_monitor(rows, summary, out / "monitor.png")
    print(json.dumps(summary, indent=2))
    return summary
