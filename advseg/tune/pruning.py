"""Pruning that judges a trial only on the phase its objective scores.

The objective of a two-phase run is the best ``monitor`` value of its last phase (the
``best.ckpt`` rule ``select=last_phase``), so reports from phase-1 epochs would let the pruner
stop AdvSeg-Net trials for reasons that lambda_Adv and the discriminator's learning rate cannot
affect. Steps are epochs counted from the start of the judged phase.
"""

from __future__ import annotations

import lightning.pytorch as pl
import optuna
from lightning.pytorch.callbacks import Callback


def judged_phase(adversarial_epochs: int) -> str:
    """The phase a run's objective comes from: the last one that has epochs."""
    return "adversarial" if int(adversarial_epochs) > 0 else "supervised"


class PhasePruning(Callback):
    def __init__(self, trial: optuna.Trial, monitor: str):
        self.trial, self.monitor = trial, monitor

    def on_validation_end(self, trainer: pl.Trainer, module: pl.LightningModule) -> None:
        if trainer.sanity_checking:
            return
        phase = judged_phase(module.adversarial_epochs)
        if module.phase != phase:
            return
        value = trainer.callback_metrics.get(self.monitor)
        if value is None:
            return
        step = trainer.current_epoch - (module.supervised_epochs if phase == "adversarial" else 0)
        self.trial.report(float(value), step)
        if self.trial.should_prune():
            raise optuna.TrialPruned(f"pruned at epoch {step} of the {phase} phase ({self.monitor}={float(value):.4f})")
