"""Predicting the needle on recordings: the engine of ``scripts/predict.py``.

Per frame: the network (:class:`~advseg.inference.Segmenter`), needle determination and the
misalignment monitor, the same code ``eval.py`` and ``monitor.py`` use. Writes ``needle.csv``
(found, tip in px and mm, angle, visible length, monitor flag, timings) and one
``overlay_<recording>.mp4`` per recording. Memory stays constant: frames are decoded one ahead in
a thread, segmented, and their overlays encoded in another thread. Outputs are staged and moved
into place only when every recording is done, so an error or Ctrl-C leaves the folder as it was.
"""

from __future__ import annotations

import csv
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from .data.importers.sources import Recording, selected
from .needle import DetectionConfig, MisalignmentMonitor, MonitorConfig, find_needle
from .streaming import BackgroundWriter, Prefetch

FIELDS = ("recording", "frame", "time_s", "found", "tip_row", "tip_col", "tip_x_mm", "tip_z_mm", "angle_deg",
          "visible_length_mm", "reference_mm", "deviation", "misaligned", "net_ms", "pipeline_ms")


class NoFramesSelected(ValueError):
    """The selection left no frame to segment."""


@dataclass
class FrameSelection:
    """Which frames of each recording are segmented: every ``stride``-th inside [start_s, end_s]."""

    stride: int = 1
    start_s: float | None = None
    end_s: float | None = None


def overlay(image: np.ndarray, mask: np.ndarray, needle, flagged: bool) -> np.ndarray:
    """The frame with the predicted mask (red), the fitted needle (cyan), its tip and the monitor's flag."""
    out = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size:  # the mask's bounding box only: boolean indexing over the whole frame cost 6 ms at 1080 x 860 px
        cols = np.flatnonzero(mask.any(axis=0))
        box = slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1)
        roi, m = out[box], mask[box]
        roi[m] = (0.5 * roi[m] + np.array([0, 0, 127])).astype(np.uint8)
    if needle is not None:
        tail = (int(round(needle.tail[1])), int(round(needle.tail[0])))
        tip = (int(round(needle.tip[1])), int(round(needle.tip[0])))
        cv2.line(out, tail, tip, (255, 255, 0), 1, cv2.LINE_AA)
        cv2.circle(out, tip, 4, (0, 255, 255), 1, cv2.LINE_AA)
    if flagged:
        cv2.putText(out, "MISALIGNED", (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 255), 2, cv2.LINE_AA)
    return out


class OverlaySink:
    """The overlay video of one recording, written frame by frame (one frame size per video)."""

    def __init__(self, path: Path, fps: float, source: str):
        self.path, self.fps, self.source = path, float(fps), source
        self.writer = None
        self.size: tuple[int, int] | None = None

    def write(self, image: np.ndarray, mask: np.ndarray, needle, flagged: bool, index: int) -> None:
        frame = overlay(image, mask, needle, flagged)
        size = (frame.shape[1], frame.shape[0])
        if self.writer is None:
            self.size = size
            self.writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, size)
        elif size != self.size:
            raise ValueError(f"src={self.source}: frame {index} is {size[0]} x {size[1]} px but the earlier frames are "
                             f"{self.size[0]} x {self.size[1]}; one overlay video needs one frame size (video=false "
                             "skips it)")
        self.writer.write(frame)

    def release(self) -> None:
        if self.writer is not None:
            self.writer.release()


def _staged(path: Path) -> Path:
    """Where ``path`` is written until the whole command has succeeded (same suffix: OpenCV picks the container by it)."""
    return path.with_name(f".partial.{path.name}")


def predict_recordings(recs: Sequence[Recording], seg, spacing: tuple[float, float], out: Path,
                       needle_cfg: DetectionConfig | None = None, mon_cfg: MonitorConfig | None = None,
                       sel: FrameSelection | None = None, video: bool = True, fps: float = 10.0,
                       workers: int = 1) -> tuple[list[dict], float]:
    """Segment every selected frame of ``recs`` with ``seg`` into ``out``; returns one row per frame
    (frame, visible length, reference, misaligned) and the wall time of the frame loop in seconds.
    ``workers``: frames segmented at once (:meth:`~advseg.inference.Segmenter.predict_stream`); the
    rows, the monitor and the overlays stay in frame order and equal to one worker's."""
    needle_cfg, mon_cfg, sel = needle_cfg or DetectionConfig(), mon_cfg or MonitorConfig(), sel or FrameSelection()
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    finals = [out / "needle.csv"] + ([out / f"overlay_{r.path.stem}.mp4" for r in recs] if video else [])
    try:
        wall = _run(recs, seg, spacing, needle_cfg, mon_cfg, out, rows, sel, video, fps, workers)
        if not rows:
            raise NoFramesSelected(f"no frames selected (stride={sel.stride}, start_s={sel.start_s}, end_s={sel.end_s})")
        for final in finals:
            if _staged(final).exists():
                _staged(final).replace(final)
    finally:
        for final in finals:
            _staged(final).unlink(missing_ok=True)
    return rows, wall


def _run(recs: Sequence[Recording], seg, spacing: tuple[float, float], needle_cfg: DetectionConfig,
         mon_cfg: MonitorConfig, out: Path, rows: list[dict], sel: FrameSelection, video: bool, fps: float,
         workers: int) -> float:
    """Every selected frame of every recording: decoded ahead in one thread, segmented in ``workers``, overlays
    encoded in another."""
    t_all = time.perf_counter()
    with _staged(out / "needle.csv").open("w", newline="") as f:
        table = csv.DictWriter(f, fieldnames=FIELDS, restval="")
        table.writeheader()
        for rec in recs:
            mon = MisalignmentMonitor(mon_cfg, needle_cfg, spacing)  # one history per recording
            frames = Prefetch(fr for fr in rec.frames() if selected(fr, sel.stride, sel.start_s, sel.end_s))
            sink = OverlaySink(_staged(out / f"overlay_{rec.path.stem}.mp4"), fps, str(rec.path)) if video else None
            writer = BackgroundWriter(sink.write) if sink is not None else None
            try:
                for fr, pred in seg.predict_stream(frames, lambda fr: fr.image, workers):
                    t0 = time.perf_counter()
                    needle = find_needle(pred.mask, spacing, needle_cfg)
                    st = mon.update(needle=needle)
                    row = {"recording": rec.path.name, "frame": fr.index, "time_s": fr.time_s,
                           "found": int(needle is not None), "visible_length_mm": st.length_mm,
                           "reference_mm": st.reference_mm, "deviation": st.deviation,
                           "misaligned": int(st.misaligned), "net_ms": pred.net_ms,
                           "pipeline_ms": pred.pre_ms + pred.net_ms + pred.post_ms + 1000 * (time.perf_counter() - t0)}
                    if needle is not None:
                        row.update(tip_row=needle.tip[0], tip_col=needle.tip[1], tip_x_mm=needle.tip[1] * spacing[1],
                                   tip_z_mm=needle.tip[0] * spacing[0], angle_deg=needle.angle_deg)
                    table.writerow(row)
                    rows.append({k: row[k] for k in ("frame", "visible_length_mm", "reference_mm", "misaligned")})
                    if writer is not None:
                        writer.submit(fr.image, pred.mask, needle, st.misaligned, fr.index)
                if writer is not None:
                    writer.close()
                    writer = None
            finally:
                frames.close()
                if writer is not None:
                    try:
                        writer.close()
                    except Exception:  # the error that brought us here is the one to report
                        pass
                if sink is not None:
                    sink.release()
    return time.perf_counter() - t_all
