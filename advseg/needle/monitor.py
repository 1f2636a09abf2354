"""Real-time misalignment monitor (paper Section III-A-2).

The needle's shaft length is kept in a ring buffer; when the current length deviates from the
mean of the last ``n_ring`` lengths by more than ``t_mis`` (paper: 25 frames, 40 %), the probe is
flagged as misaligned. Two choices the paper leaves open, made explicit here:
- ``direction='decrease'`` (default) flags only a shrinking needle: during insertion the shaft
  grows, which is not misalignment; ``'both'`` is the literal reading;
- ``freeze_when_flagged`` keeps flagged lengths out of the buffer, so the flag stays up until the
  needle is restored instead of fading as the buffer fills with short lengths.
A frame with no needle has length 0.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import config_node
from .determination import DetectedNeedle, DetectionConfig, find_needle


@config_node("misalignment")
@dataclass
class MonitorConfig:
    """Monitor settings: the structured config ``misalignment=default`` (the paper: N_ring = 25, T_mis = 40 %)."""

    n_ring: int = 25
    t_mis: float = 0.4
    min_history: int = 5  # lengths needed before any flag
    direction: str = "decrease"  # decrease | both
    freeze_when_flagged: bool = True

    def __post_init__(self):
        if self.direction not in ("decrease", "both"):
            raise ValueError(f"monitor.direction must be 'decrease' or 'both', got '{self.direction}'")
        if self.n_ring < 1 or not 0 < self.t_mis < 1:
            raise ValueError(f"monitor needs n_ring >= 1 and 0 < t_mis < 1, got {self.n_ring}, {self.t_mis}")


@dataclass(frozen=True)
class MonitorState:
    frame: int
    needle: DetectedNeedle | None
    length_mm: float
    reference_mm: float  # mean of the buffer before this frame (nan while it is too short)
    deviation: float  # (length - reference) / reference
    misaligned: bool


class MisalignmentMonitor:
    """Feed one mask (or an already fitted needle) per frame with :meth:`update`."""

    def __init__(self, cfg: MonitorConfig | None = None, needle_cfg: DetectionConfig | None = None,
                 spacing: tuple[float, float] = (1.0, 1.0)):
        self.cfg, self.needle_cfg, self.spacing = cfg or MonitorConfig(), needle_cfg or DetectionConfig(), spacing
        self.reset()

    def reset(self) -> None:
        self.buffer: deque[float] = deque(maxlen=self.cfg.n_ring)
        self.frame = 0

    def update(self, mask: np.ndarray | None = None, needle: DetectedNeedle | None = None) -> MonitorState:
        if needle is None and mask is not None:
            needle = find_needle(mask, self.spacing, self.needle_cfg)
        length = needle.length_mm if needle is not None else 0.0
        c = self.cfg
        ref = float(np.mean(self.buffer)) if len(self.buffer) >= c.min_history else float("nan")
        dev = (length - ref) / ref if ref > 0 else float("nan")
        flag = bool(np.isfinite(dev) and (-dev > c.t_mis if c.direction == "decrease" else abs(dev) > c.t_mis))
        if not (flag and c.freeze_when_flagged):
            self.buffer.append(length)
        state = MonitorState(self.frame, needle, length, ref, dev, flag)
        self.frame += 1
        return state


Frame = tuple[tuple[float, float], np.ndarray, "np.ndarray | None", dict]  # spacing, image, mask, extra columns


def monitor_frames(frames: Iterable[Frame], cfg: MonitorConfig, needle_cfg: DetectionConfig,
                   segment: Callable[[np.ndarray], np.ndarray] | None = None, source: str = "frames") -> list[dict]:
    """One row per frame (length, reference, deviation, flag, the frame's own columns); the first frame's
    spacing is the monitor's. ``segment`` (image -> mask) replaces the frames' own masks; ``source``
    names where the frames come from in error messages."""
    mon, rows = None, []
    for spacing, image, mask, info in frames:
        if mon is None:
            mon = MisalignmentMonitor(cfg, needle_cfg, spacing)
        if segment is not None:
            mask = segment(image)
        elif mask is None:
            raise ValueError(f"{source}: frame {info.get('id')} has no mask; pass ckpt_path= to segment the frames")
        st = mon.update(mask)
        rows.append({"frame": st.frame, "length_mm": st.length_mm, "reference_mm": st.reference_mm,
                     "deviation": st.deviation, "misaligned": int(st.misaligned), **info})
    if not rows:
        raise ValueError(f"{source}: no frames to monitor")
    return rows


def detection_summary(rows: list[dict], onset: int) -> dict:
    """For a sweep misaligned from frame ``onset`` on: the delay to the first flag after it, false alarms before."""
    flags = [r["frame"] for r in rows if r["misaligned"]]
    after = [f for f in flags if f >= onset]
    return {"onset_frame": onset, "detection_delay_frames": (after[0] - onset) if after else None,
            "detected": bool(after), "false_alarms": sum(1 for f in flags if f < onset)}


def plot_monitor(rows: list[dict], summary: dict, path: Path) -> None:
    """Shaft length, its ring-buffer mean and the monitor's flags per frame."""
    from ..report.chart import Series, line_chart

    line_chart(path, [r["frame"] for r in rows],
               [Series("shaft length (mm)", [r["length_mm"] for r in rows]),
                Series("ring-buffer mean (mm)", [r["reference_mm"] for r in rows], dashed=True)],
               marks=[r["frame"] for r in rows if r["misaligned"]], marks_label="misaligned flag",
               vline=summary.get("onset_frame"), vline_label="probe starts turning", xlabel="frame")
