"""One plain progress line per epoch, readable in a terminal, a redirected log and the run's ``train.log``.

Lightning's bar draws nothing useful when stdout is not a terminal (a cluster log, ``make demo >
log``), so every epoch also ends with a line such as::

    epoch 3/15 supervised  loss 0.412  val/iou 0.361 (best 0.372 @2)  41.2 s  elapsed 2:05  left ~8:14
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import lightning.pytorch as pl
from lightning.pytorch.callbacks import Callback

log = logging.getLogger("advseg.training")


def clock(seconds: float) -> str:
    """``m:ss`` (or ``h:mm:ss``) of a duration in seconds."""
    if not math.isfinite(seconds):
        return "?"
    s = int(round(max(seconds, 0.0)))
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def remaining_seconds(durations: dict[str, list[float]], phase_epochs: dict[str, int], done: dict[str, int]) -> float:
    """Estimate of the time left: each phase's epochs still to run at that phase's mean epoch time
    (a phase not begun yet at the mean of the phases seen so far)."""
    seen = [t for ts in durations.values() for t in ts]
    if not seen:
        return math.nan
    overall = sum(seen) / len(seen)
    left = 0.0
    for phase, n in phase_epochs.items():
        ts = durations.get(phase) or []
        left += max(n - done.get(phase, 0), 0) * (sum(ts) / len(ts) if ts else overall)
    return left


class EpochProgress(Callback):
    """Logs (``advseg.training``, INFO) and appends to ``log_file`` one line per finished epoch."""

    def __init__(self, log_file: str | Path | None = None, monitor: str = "val/iou", mode: str = "max"):
        self.log_file = Path(log_file) if log_file else None
        self.monitor, self.mode = monitor, mode
        self.durations: dict[str, list[float]] = {}
        self.best: tuple[float, int] | None = None
        self._validated: int | None = None  # the last epoch that ran validation

    def on_fit_start(self, trainer: pl.Trainer, module: pl.LightningModule) -> None:
        self._t_fit = time.perf_counter()

    def on_train_epoch_start(self, trainer: pl.Trainer, module: pl.LightningModule) -> None:
        self._t_epoch = time.perf_counter()

    def on_validation_epoch_end(self, trainer: pl.Trainer, module: pl.LightningModule) -> None:
        if not trainer.sanity_checking:  # callback_metrics keep an earlier epoch's value in an epoch without one
            self._validated = trainer.current_epoch

    def _improved(self, value: float) -> bool:
        if self.best is None:
            return True
        return value > self.best[0] if self.mode == "max" else value < self.best[0]

    def line(self, trainer: pl.Trainer, module: pl.LightningModule, seconds: float) -> str:
        epoch, total = trainer.current_epoch, module.total_epochs
        phase = module.phase_of(epoch)
        self.durations.setdefault(phase, []).append(seconds)
        phases = {module.SUPERVISED: module.supervised_epochs, module.ADVERSARIAL: module.adversarial_epochs}
        done = {p: sum(1 for e in range(epoch + 1) if module.phase_of(e) == p) for p in phases}
        metrics = trainer.callback_metrics
        parts = [f"epoch {epoch + 1}/{total} {phase}"]
        loss = metrics.get("train/loss")
        if loss is not None:
            parts.append(f"loss {float(loss):.4f}")
        value = metrics.get(self.monitor) if self._validated == epoch else None
        if value is None:
            parts.append(f"{self.monitor} -")
        elif math.isfinite(float(value)):
            v = float(value)
            if self._improved(v):
                self.best = (v, epoch + 1)
            parts.append(f"{self.monitor} {v:.3f} (best {self.best[0]:.3f} @{self.best[1]})")
        elapsed = time.perf_counter() - self._t_fit
        parts += [f"{seconds:.1f} s", f"elapsed {clock(elapsed)}", f"left ~{clock(remaining_seconds(self.durations, phases, done))}"]
        return "  ".join(parts)

    def on_train_epoch_end(self, trainer: pl.Trainer, module: pl.LightningModule) -> None:
        if trainer.sanity_checking or not trainer.is_global_zero:
            return
        text = self.line(trainer, module, time.perf_counter() - self._t_epoch)
        log.info(text)
        if self.log_file is not None:
            self.log_file.parent.mkdir(parents=True, exist_ok=True)
            with self.log_file.open("a") as f:
                f.write(text + "\n")
