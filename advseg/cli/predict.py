"""``scripts/predict.py``: a trained model on a recording (DICOM, video or PNG folder), streamed.

The work is :func:`advseg.prediction.predict_recordings`; this verb reads the config, writes
``length.png`` (visible length over time with the monitor's flags) and ``summary.json``, and prints.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from ..adaptation import spread_stream
from ..config import to_dict, to_plain
from ..data.importers.sources import find_recordings, open_recording, recording_spacing, selected
from ..jsonio import write_json
from ..needle import DetectionConfig, MonitorConfig
from ..needle.monitor import plot_monitor
from ..prediction import FrameSelection, NoFramesSelected, predict_recordings


def predict(cfg: DictConfig) -> dict:
    from ..inference import SegmenterOptions

    out = Path(cfg.paths.output_dir)
    if (out / "needle.csv").exists() and not cfg.get("overwrite", False):
        raise FileExistsError(f"{out / 'needle.csv'} exists; pass overwrite=true or another paths.output_dir")
    options = SegmenterOptions.from_config(cfg)
    workers = cfg.get("workers", 1)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers={workers!r}: must be an integer >= 1 (frames segmented at once)")
    kind = str(cfg.format)
    recs = [open_recording(p, kind) for p in find_recordings(cfg.src, kind)]
    spacing = recording_spacing(to_plain(cfg.get("pixel_spacing_mm")), recs)
    seg = options.build()
    sel = FrameSelection(int(cfg.stride), cfg.get("start_s"), cfg.get("end_s"))
    if options.adapt == "bn":  # the recordings' own statistics: frames spread over all of them, decoded once more
        seg.adapt_batchnorm(spread_stream((fr.image for rec in recs for fr in rec.frames()
                                           if selected(fr, sel.stride, sel.start_s, sel.end_s)), options.adapt_frames))
    try:
        rows, wall = predict_recordings(recs, seg, spacing, out, DetectionConfig(**to_dict(cfg.needle)),
                                        MonitorConfig(**to_dict(cfg.misalignment)), sel, bool(cfg.get("video", True)),
                                        float(cfg.fps), workers)
    except NoFramesSelected as e:
        raise ValueError(f"src={cfg.src}: {e}") from None
    plot_monitor([{"frame": i, "length_mm": r["visible_length_mm"], "reference_mm": r["reference_mm"],
                   "misaligned": r["misaligned"]} for i, r in enumerate(rows)], {}, out / "length.png")
    summary = {"n_frames": len(rows), "found_frames": int(sum(1 for r in rows if r["visible_length_mm"] > 0)),
               "flagged_frames": int(sum(r["misaligned"] for r in rows)), "wall_s": wall,
               "frames_per_s": len(rows) / wall if wall > 0 else None, "pixel_spacing_mm": list(spacing),
               "model": str(cfg.get("model") or cfg.ckpt_path), "sources": [r.path.name for r in recs],
               "adapt": options.adapt, "adapted_frames": seg.adapted_frames, "workers": workers}
    write_json(out / "summary.json", summary)
    print(f"{len(rows)} frames, needle found in {summary['found_frames']}, flagged {summary['flagged_frames']} "
          f"({summary['frames_per_s']:.1f} frames/s): {out / 'needle.csv'}, {out}/overlay_*.mp4, {out / 'length.png'}")
    return summary
