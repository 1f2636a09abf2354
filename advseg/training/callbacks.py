"""Training callbacks."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
from lightning.pytorch.callbacks import Callback, Checkpoint, ModelCheckpoint
from lightning.pytorch.loggers import TensorBoardLogger

from ..checkpoint import load_checkpoint
from ..jsonio import write_json


class PhaseCheckpoint(Checkpoint):
    """Saves ``phase1_supervised.ckpt`` and ``phase2_adversarial.ckpt`` at the end of each phase.

    A :class:`Checkpoint` subclass, so Lightning runs it after the module's ``on_train_epoch_end``
    (the phase's scheduler step is included in the saved state).
    """

    def __init__(self, dirpath: str | Path):
        self.dirpath = Path(dirpath)

    def on_train_epoch_end(self, trainer: pl.Trainer, module: pl.LightningModule) -> None:
        if trainer.sanity_checking:
            return
        done = trainer.current_epoch + 1
        if done == module.supervised_epochs:
            trainer.save_checkpoint(self.dirpath / "phase1_supervised.ckpt")
        if module.adversarial_epochs and done == module.total_epochs:
            trainer.save_checkpoint(self.dirpath / "phase2_adversarial.ckpt")



class RunSummary(Callback):
    """Writes ``metrics.json`` (final and best validation metrics) and fills TensorBoard's HPARAMS tab.

    Runs in the process that trains (also under ``ddp_spawn``), on rank 0 only.
    """

    def __init__(self, out: str | Path, best: ModelCheckpoint, hparams: dict[str, Any]):
        self.out, self.best, self.hparams = Path(out), best, hparams

    def on_fit_start(self, trainer: pl.Trainer, module: pl.LightningModule) -> None:
        self._t0 = time.time()

    def on_fit_end(self, trainer: pl.Trainer, module: pl.LightningModule) -> None:
        if not trainer.is_global_zero:
            return
        score = self.best.best_model_score
        best_score = float(score) if score is not None else math.nan
        best_epoch = None
        if self.best.best_model_path and Path(self.best.best_model_path).exists():
            best_epoch = int(load_checkpoint(self.best.best_model_path)["epoch"])
        metrics = {"monitor": self.best.monitor, "best": {"value": best_score, "epoch": best_epoch,
                                                          "checkpoint": self.best.best_model_path},
                   "final": module.last_val_metrics, "epochs_run": trainer.current_epoch,
                   "global_step": trainer.global_step, "train_seconds": time.time() - self._t0}
        write_json(self.out / "metrics.json", metrics)
        if trainer.logger:
            final = {f"hparam/{k}": v for k, v in module.last_val_metrics.items() if isinstance(v, float)}
            final["hparam/best"] = best_score
            if isinstance(trainer.logger, TensorBoardLogger):  # fills TensorBoard's HPARAMS tab
                trainer.logger.log_hyperparams(self.hparams, final)
            else:
                trainer.logger.log_hyperparams(self.hparams)
                trainer.logger.log_metrics({k: v for k, v in final.items() if math.isfinite(v)})
