"""``scripts/predict.py``: a trained model on a recording (DICOM, video or PNG folder), streamed.

Per frame: the network (``Segmenter``, the run's pre-processing), needle determination and the
misalignment monitor, the same code ``eval.py`` and ``monitor.py`` use. Writes ``needle.csv``
(found, tip in px and mm, angle, visible length, monitor flag, timings) and
``length.png`` (visible length over time with the monitor's flags), one ``overlay_<recording>.mp4``
per recording. Memory stays constant: one
frame is decoded, segmented, written and dropped at a time.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

import cv2
import numpy as np
from omegaconf import DictConfig

from ..config import to_dict
from ..data.importers.sources import find_recordings, open_recording, selected
from ..jsonio import write_json
from ..needle import DetectionConfig, MisalignmentMonitor, MonitorConfig, find_needle
from .import_data import recording_spacing
from .monitor import plot_monitor

FIELDS = ("recording", "frame", "time_s", "found", "tip_row", "tip_col", "tip_x_mm", "tip_z_mm", "angle_deg",
          "visible_length_mm", "reference_mm", "deviation", "misaligned", "net_ms", "pipeline_ms")


def overlay(image: np.ndarray, mask: np.ndarray, needle, flagged: bool) -> np.ndarray:
    """The frame with the predicted mask (red), the fitted needle (cyan), its tip and the monitor's flag."""
    out = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    out[mask] = (0.5 * out[mask] + np.array([0, 0, 127])).astype(np.uint8)
    if needle is not None:
        tail = (int(round(needle.tail[1])), int(round(needle.tail[0])))
        tip = (int(round(needle.tip[1])), int(round(needle.tip[0])))
        cv2.line(out, tail, tip, (255, 255, 0), 1, cv2.LINE_AA)
        cv2.circle(out, tip, 4, (0, 255, 255), 1, cv2.LINE_AA)
    if flagged:
        cv2.putText(out, "MISALIGNED", (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 255), 2, cv2.LINE_AA)
    return out


def predict(cfg: DictConfig) -> dict:
    from ..inference import Segmenter

    out = Path(cfg.paths.output_dir)
    if (out / "needle.csv").exists() and not cfg.get("overwrite", False):
        raise FileExistsError(f"{out / 'needle.csv'} exists; pass overwrite=true or another paths.output_dir")
    if not (cfg.get("model") or cfg.get("ckpt_path")):
        raise ValueError("give ckpt_path=RUN/checkpoints/best.ckpt or model=EXPORT/model.json")
    kind = str(cfg.format)
    recs = [open_recording(p, kind) for p in find_recordings(cfg.src, kind)]
    spacing = recording_spacing(cfg, recs)
    seg = Segmenter.from_model(cfg.get("model") or cfg.ckpt_path, device=str(cfg.get("device", "cpu")),
                               threshold=cfg.get("threshold"), crop=cfg.get("crop"), tta=str(cfg.get("tta", "none")))
    needle_cfg = DetectionConfig(**to_dict(cfg.needle))
    mon_cfg = MonitorConfig(**to_dict(cfg.misalignment))
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    t_all = time.perf_counter()
    with (out / "needle.csv").open("w", newline="") as f:
        table = csv.DictWriter(f, fieldnames=FIELDS, restval="")
        table.writeheader()
        for rec in recs:
            mon = MisalignmentMonitor(mon_cfg, needle_cfg, spacing)  # one history per recording
            writer = None
            for fr in rec.frames():
                if not selected(fr, int(cfg.stride), cfg.get("start_s"), cfg.get("end_s")):
                    continue
                t0 = time.perf_counter()
                pred = seg.predict(fr.image)
                needle = find_needle(pred.mask, spacing, needle_cfg)
                st = mon.update(needle=needle)
                row = {"recording": rec.path.name, "frame": fr.index, "time_s": fr.time_s, "found": int(needle is not None),
                       "visible_length_mm": st.length_mm, "reference_mm": st.reference_mm, "deviation": st.deviation,
                       "misaligned": int(st.misaligned), "net_ms": pred.net_ms,
                       "pipeline_ms": 1000 * (time.perf_counter() - t0)}
                if needle is not None:
                    row.update(tip_row=needle.tip[0], tip_col=needle.tip[1], tip_x_mm=needle.tip[1] * spacing[1],
                               tip_z_mm=needle.tip[0] * spacing[0], angle_deg=needle.angle_deg)
                table.writerow(row)
                rows.append({k: row[k] for k in ("frame", "visible_length_mm", "reference_mm", "misaligned")})
                if cfg.get("video", True):
                    frame = overlay(fr.image, pred.mask, needle, st.misaligned)
                    if writer is None:
                        writer = cv2.VideoWriter(str(out / f"overlay_{rec.path.stem}.mp4"),
                                                 cv2.VideoWriter_fourcc(*"mp4v"), float(cfg.fps),
                                                 (frame.shape[1], frame.shape[0]))
                    writer.write(frame)
            if writer is not None:
                writer.release()
    if not rows:
        raise ValueError(f"src={cfg.src}: no frames selected (stride={cfg.stride}, start_s={cfg.get('start_s')}, "
                         f"end_s={cfg.get('end_s')})")
    wall = time.perf_counter() - t_all
    plot_monitor([{"frame": i, "length_mm": r["visible_length_mm"], "reference_mm": r["reference_mm"],
                   "misaligned": r["misaligned"]} for i, r in enumerate(rows)], {}, out / "length.png")
    summary = {"n_frames": len(rows), "found_frames": int(sum(1 for r in rows if r["visible_length_mm"] > 0)),
               "flagged_frames": int(sum(r["misaligned"] for r in rows)), "wall_s": wall,
               "frames_per_s": len(rows) / wall if wall > 0 else None, "pixel_spacing_mm": list(spacing),
               "model": str(cfg.get("model") or cfg.ckpt_path), "sources": [r.path.name for r in recs]}
    write_json(out / "summary.json", summary)
    print(f"{len(rows)} frames, needle found in {summary['found_frames']}, flagged {summary['flagged_frames']}: "
          f"{out / 'needle.csv'}, {out}/overlay_*.mp4, {out / 'length.png'}")
    return summary
