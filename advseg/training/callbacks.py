"""Training callbacks."""

from __future__ import annotations

import math
import os
import shutil
import time
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
from lightning.pytorch.callbacks import Callback, Checkpoint
from lightning.pytorch.loggers import TensorBoardLogger

from ..jsonio import write_json
from .validate import SELECT_RULES



class PhaseBest(Checkpoint):
    """``best_supervised.ckpt`` and ``best_adversarial.ckpt``: the best epoch of each phase on ``monitor``.

    ``best.ckpt`` is a relative link to the selected one (``select``): ``last_phase`` (the best of
    the last phase that has epochs: phase 2 for AdvSeg-Net, phase 1 for a baseline), a named
    phase, or ``overall`` (the better of the two). Best files hold weights and hyperparameters
    without optimizer state when ``weights_only``; ``last.ckpt`` keeps everything for resuming.
    A :class:`Checkpoint` subclass, so Lightning runs it after the module's ``on_train_epoch_end``.
    """

    def __init__(self, dirpath: str | Path, monitor: str, mode: str = "max", select: str = "last_phase",
                 weights_only: bool = True):
        if select not in SELECT_RULES:
            raise ValueError(f"checkpoint.select={select!r}: must be one of {SELECT_RULES}")
        self.dirpath, self.monitor, self.mode = Path(dirpath), monitor, mode
        self.select, self.weights_only = select, bool(weights_only)
        self.best: dict[str, dict[str, Any]] = {}

    @property
    def state_key(self) -> str:
        return "PhaseBest"

    def _better(self, value: float, than: float) -> bool:
        return value > than if self.mode == "max" else value < than

    def on_train_epoch_end(self, trainer: pl.Trainer, module: pl.LightningModule) -> None:
        if trainer.sanity_checking:
            return
        value = trainer.callback_metrics.get(self.monitor)
        if value is None or not math.isfinite(float(value)):
            return  # no validation this epoch
        phase = module.phase_of(trainer.current_epoch)
        current = self.best.get(phase)
        if current is not None and not self._better(float(value), current["value"]):
            return
        path = self.dirpath / f"best_{phase}.ckpt"
        trainer.save_checkpoint(path, weights_only=self.weights_only)
        self.best[phase] = {"value": float(value), "epoch": int(trainer.current_epoch), "phase": phase,
                            "checkpoint": str(path)}
        if trainer.is_global_zero:
            self._link(module)

    def selected(self, module: pl.LightningModule) -> dict[str, Any] | None:
        """The per-phase best that ``select`` names (None before any validation)."""
        if self.select == "overall":
            found = list(self.best.values())
            if not found:
                return None
            top = found[0]
            for b in found[1:]:
                top = b if self._better(b["value"], top["value"]) else top
            return top
        if self.select == "last_phase":
            phase = "adversarial" if module.adversarial_epochs else "supervised"
            return self.best.get(phase) or (self.best.get("supervised") if phase == "adversarial" else None)
        return self.best.get(self.select)

    def _link(self, module: pl.LightningModule) -> None:
        chosen = self.selected(module)
        if chosen is None or not Path(chosen["checkpoint"]).is_file():
            return
        link = self.dirpath / "best.ckpt"
        tmp = self.dirpath / ".best.ckpt.tmp"
        tmp.unlink(missing_ok=True)
        try:
            tmp.symlink_to(Path(chosen["checkpoint"]).name)
        except OSError:  # no symlinks (some Windows set-ups): a copy
            shutil.copyfile(chosen["checkpoint"], tmp)
        os.replace(tmp, link)

    def state_dict(self) -> dict[str, Any]:
        return {"best": self.best}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        # A resume may train into another folder: the files are this run's, under this dirpath.
        self.best = {phase: {**b, "checkpoint": str(self.dirpath / Path(b["checkpoint"]).name)}
                     for phase, b in state.get("best", {}).items()}


class ValidationSchedule(Callback):
    """Validate phase 1 only every ``every_supervised``-th epoch and at its last; phase 2 as the trainer says.

    Phase 1's validation picks nothing that ``best.ckpt`` uses under the default ``last_phase`` rule and
    phase 2 continues from phase 1's last weights, so skipping it leaves training and the selected checkpoint
    as they were (tested); ``best_supervised.ckpt`` is then the best of the validated epochs."""

    def __init__(self, every_supervised: int):
        self.every = int(every_supervised)

    def on_fit_start(self, trainer: pl.Trainer, module: pl.LightningModule) -> None:
        self._configured = trainer.check_val_every_n_epoch

    def on_train_epoch_start(self, trainer: pl.Trainer, module: pl.LightningModule) -> None:
        epoch = trainer.current_epoch
        if epoch >= module.supervised_epochs:
            trainer.check_val_every_n_epoch = self._configured
        elif (epoch + 1) % self.every == 0 or epoch + 1 == module.supervised_epochs:
            trainer.check_val_every_n_epoch = 1
        else:  # Lightning validates when (epoch + 1) is a multiple of this: here it is not
            trainer.check_val_every_n_epoch = epoch + 2


def checkpoint_sizes(ckpt_dir: Path) -> dict[str, int]:
    """Bytes of each checkpoint file in the folder (a link counts once, as its target)."""
    return {p.name: p.stat().st_size for p in sorted(Path(ckpt_dir).glob("*.ckpt")) if not p.is_symlink()}


class RunSummary(Callback):
    """Writes ``metrics.json`` (final metrics, the selected best and each phase's best, checkpoint
    sizes) and fills TensorBoard's HPARAMS tab. Runs in the process that trains, on rank 0 only.
    """

    def __init__(self, out: str | Path, best: PhaseBest, hparams: dict[str, Any]):
        self.out, self.best, self.hparams = Path(out), best, hparams

    def on_fit_start(self, trainer: pl.Trainer, module: pl.LightningModule) -> None:
        self._t0 = time.time()

    def on_fit_end(self, trainer: pl.Trainer, module: pl.LightningModule) -> None:
        if not trainer.is_global_zero:
            return
        chosen = self.best.selected(module)
        best = {"value": math.nan, "epoch": None, "phase": None, "checkpoint": None, **(chosen or {}),
                "select": self.best.select}
        if chosen is not None:
            best["checkpoint"] = str(self.best.dirpath / "best.ckpt")
            best["file"] = str(chosen["checkpoint"])
        metrics = {"monitor": self.best.monitor, "best": best, "best_per_phase": self.best.best,
                   "final": module.last_val_metrics, "epochs_run": trainer.current_epoch,
                   "global_step": trainer.global_step, "train_seconds": time.time() - self._t0,
                   "checkpoint_bytes": checkpoint_sizes(self.best.dirpath)}
        write_json(self.out / "metrics.json", metrics)
        if trainer.logger:
            final = {f"hparam/{k}": v for k, v in module.last_val_metrics.items() if isinstance(v, float)}
            final["hparam/best"] = float(best["value"])
            if isinstance(trainer.logger, TensorBoardLogger):  # fills TensorBoard's HPARAMS tab
                trainer.logger.log_hyperparams(self.hparams, final)
            else:
                trainer.logger.log_hyperparams(self.hparams)
                trainer.logger.log_metrics({k: v for k, v in final.items() if math.isfinite(v)})


class HardNegativeMining(Callback):
    """After each training epoch, re-weight the draws of every mined ``data.mix`` folder (needle-free frames)
    by how much needle the model marks on them: weight ``floor + marked share of the frame``.

    The frames are scored as validation sees them (no augmentation), by the generator in eval mode.
    With ``floor`` 0.002 (about a 1-px-wide, 30-px needle at 128 x 128), a frame where the model marks
    nothing keeps a weight of 1 in 1 + (marked share / floor). ``hard_negatives.json`` in the run folder
    lists each epoch's most-marked frames.
    """

    def __init__(self, out: Path, floor: float = 0.002, threshold: float = 0.5, batch_size: int = 16, top: int = 10):
        self.out, self.floor, self.threshold, self.batch_size, self.top = Path(out), floor, threshold, batch_size, top
        self.history: list[dict] = []
        self._plain: dict[int, object] = {}  # each mined folder without augmentation, built once

    @staticmethod
    def mined(train_ds) -> list[int]:
        return [j for j, w in enumerate(getattr(train_ds, "weights", [])) if w is not None]

    def on_train_epoch_end(self, trainer: pl.Trainer, module: pl.LightningModule) -> None:
        import torch

        from ..data.datamodule import NeedleDataset

        train_ds = trainer.datamodule.datasets["train"]
        record = {"epoch": int(trainer.current_epoch), "folders": []}
        was_training = module.generator.training
        module.generator.eval()
        try:
            for j in self.mined(train_ds):
                src = train_ds.extras[j]
                if j not in self._plain:
                    self._plain[j] = NeedleDataset(src.root, src.ids, src.letterbox, None, src.normalisation, src.seed,
                                                   src.crop)
                plain = self._plain[j]
                marked = []
                with torch.no_grad():
                    for start in range(0, len(plain), self.batch_size):
                        x = torch.stack([plain[i]["image"] for i in range(start, min(start + self.batch_size,
                                                                                       len(plain)))])
                        prob = torch.sigmoid(module.generator(x.to(module.device)))
                        marked.append((prob > self.threshold).double().mean(dim=(1, 2, 3)).cpu())
                area = torch.cat(marked)
                train_ds.weights[j].copy_(self.floor + area)  # in place: the shared tensor the workers read
                order = torch.argsort(area, descending=True)[: self.top]
                record["folders"].append({"root": str(src.root), "frames": len(area),
                                          "mean_marked_share": float(area.mean()),
                                          "frames_marked": int((area > 0).sum()),
                                          "top": [{"id": src.ids[int(i)], "marked_share": float(area[i])} for i in order]})
        finally:
            module.generator.train(was_training)
        if trainer.is_global_zero:
            self.history.append(record)
            write_json(self.out / "hard_negatives.json", {"floor": self.floor, "threshold": self.threshold,
                                                          "epochs": self.history})
