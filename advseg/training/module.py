"""The two-phase AdvSeg-Net trainer (paper Section II-C) as one LightningModule.

Phase 1 (``supervised_epochs``): the generator alone on L_Seg (Eq. 3), Adam lr 1e-4.
Phase 2 (``adversarial_epochs``): alternating updates, the generator on L_Gen (Eq. 5) and the
discriminator on L_Adv (Eq. 4), Adam lr 5e-5 and 1e-5, both halved every 8 epochs.
With unlabelled target frames (``data.unlabelled``, output-space adaptation as in AdaptSegNet), the
discriminator also calls the generator's predictions on those frames fake, and the generator's
adversarial term includes fooling it on them (weight lambda_Adv, so lambda_Adv = 0 is the control).
Optimizers and schedulers are ``_target_`` configs (:mod:`advseg.training.optim`).

Manual optimisation throughout (Lightning's ``global_step`` counts optimizer steps, so it grows
twice per batch in phase 2); schedulers are stepped by hand (per epoch of their phase, per batch
for one-cycle, with the monitored metric for plateau); the
phase is a function of ``current_epoch``, so checkpoints and resumption work on epochs.
"""

from __future__ import annotations

import copy
import math
import random
from typing import Any

import lightning.pytorch as pl
import numpy as np
import torch
import torch.nn as nn
from torchvision.transforms.functional import gaussian_blur

from ..checkpoint import load_checkpoint, load_state_into
from ..losses import SegmentationLoss, discriminator_loss, generator_adversarial_loss
from ..metrics.pixel import MaskStats
from ..models import Discriminator, build_generator
from ..models.generators import without_pruned
from .errors import NonFiniteLossError
from .interrupt import last_checkpoint
from .lookalike import LookalikeHead
from .optim import (
    PHASE_OPTIMIZERS,
    build_optimizer,
    build_scheduler,
    needs_metric,
    steps_per_batch,
)

VAL_MODES = ("insertion", "transverse", "composite")  # validation frames reported per kind, as the manifest names them



class AdvSegModule(pl.LightningModule):
    SUPERVISED, ADVERSARIAL = "supervised", "adversarial"

    def __init__(
        self,
        generator: dict[str, Any],
        discriminator: dict[str, Any],
        loss: dict[str, Any],
        optim: dict[str, Any],
        phases: dict[str, Any],
        val: dict[str, Any] | None = None,
        preprocess: dict[str, Any] | None = None,
        scheduler: dict[str, Any] | None = None,
        monitor: str = "val/iou",
        channels_last: bool = False,
    ):
        """``preprocess`` (image_size, multiple, normalisation) is stored so that a checkpoint alone
        is enough for inference (:meth:`advseg.inference.Segmenter.from_checkpoint`). ``channels_last``
        runs the generator and the loss networks in NHWC layout (faster oneDNN convolutions on CPU)."""
        super().__init__()
        self.save_hyperparameters()
        self.automatic_optimization = False
        self.generator = build_generator(**generator)
        disc = dict(discriminator)
        self.real_label = float(disc.pop("real_label", 1.0))
        self.real_noise = float(disc.pop("real_noise", 0.0))
        self.real_blur_px = float(disc.pop("real_blur_px", 0.0))
        self.discriminator = Discriminator(**disc)
        self.seg_loss = SegmentationLoss(loss["terms"])
        self.memory_format = torch.channels_last if channels_last else torch.contiguous_format
        if channels_last:
            self.generator.to(memory_format=self.memory_format)
            self.seg_loss.to(memory_format=self.memory_format)
        self.lambda_adv = self.seg_loss.adversarial_weight
        look_w = float((loss.get("lookalike") or {}).get("weight", 0.0))
        self.lookalike = LookalikeHead(self.generator, look_w) if look_w > 0 else None
        if self.lookalike is not None and channels_last:
            self.lookalike.to(memory_format=self.memory_format)
        self.supervised_epochs = int(phases.get("supervised_epochs", 40))
        self.adversarial_epochs = int(phases.get("adversarial_epochs", 40))
        self.g_steps, self.d_steps = int(phases.get("g_steps", 1)), int(phases.get("d_steps", 1))
        self.grad_clip = float(optim.get("grad_clip") or 0.0)
        self.ema_decay = float(optim.get("ema_decay") or 0.0)
        # The averaged generator validates and is what a checkpoint's generator.* holds (on_save_checkpoint).
        self.generator_avg = copy.deepcopy(self.generator).requires_grad_(False) if self.ema_decay > 0 else None
        if self.generator_avg is not None:
            self.register_buffer("ema_updates", torch.zeros((), dtype=torch.long))
        self.val_cfg = {"threshold": 0.5, "n_overlays": 4, "loss": None, **(val or {})}
        # The validation loss costs a second pass of every loss term (VGG19 features for CL) per
        # validation batch; computed when asked for or monitored (val.loss: null = only then).
        self.val_loss = bool(self.val_cfg["loss"]) if self.val_cfg["loss"] is not None else monitor == "val/loss"
        self._val = MaskStats(self.val_cfg["threshold"])
        self._val_modes = {m: MaskStats(self.val_cfg["threshold"]) for m in VAL_MODES}
        self._overlays: list[torch.Tensor] = []
        self.last_val_metrics: dict[str, float] = {}

    # -- phases ---------------------------------------------------------------------------
    @property
    def total_epochs(self) -> int:
        return self.supervised_epochs + self.adversarial_epochs

    def phase_of(self, epoch: int) -> str:
        return self.SUPERVISED if epoch < self.supervised_epochs else self.ADVERSARIAL

    @property
    def phase(self) -> str:
        return self.phase_of(self.current_epoch)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.generator(x)

    def _inputs(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        return batch["image"].contiguous(memory_format=self.memory_format), batch["mask"]

    def _d(self, mask: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
        return self.discriminator(mask, image if self.discriminator.conditional else None)

    def real_masks(self, y: torch.Tensor) -> torch.Tensor:
        """Ground truth as the discriminator sees it: optionally blurred and noised (soft like predictions)."""
        if self.real_blur_px > 0:
            k = 2 * math.ceil(3 * self.real_blur_px) + 1
            y = gaussian_blur(y, [k, k], [self.real_blur_px, self.real_blur_px])
        if self.real_noise > 0:
            y = (y + self.real_noise * torch.randn_like(y)).clamp(0, 1)
        return y

    # -- optimisation ---------------------------------------------------------------------
    def generator_parameters(self) -> list[nn.Parameter]:
        """What the generator's optimizers update: the generator and, with ``loss.lookalike``, its look-alike head."""
        return [*self.generator.parameters(), *(self.lookalike.parameters() if self.lookalike is not None else ())]

    def _with_lookalike(self, total: torch.Tensor, parts: dict, batch: dict) -> torch.Tensor:
        """``total`` plus the weighted look-alike loss of the generator's last forward (logged as ``lookalike``)."""
        if self.lookalike is None:
            return total
        parts["lookalike"] = self.lookalike.loss(batch)
        return total + self.lookalike.weight * parts["lookalike"]

    def configure_optimizers(self):
        o, sch = self.hparams.optim, self.hparams.scheduler or {}
        params = {"supervised": self.generator_parameters, "generator": self.generator_parameters,
                  "discriminator": self.discriminator.parameters}
        opts = [build_optimizer(o[k], params[k](), f"optim.{k}") for k in PHASE_OPTIMIZERS]
        steps = self._steps_per_epoch()
        epochs = {"supervised": self.supervised_epochs, "generator": self.adversarial_epochs,
                  "discriminator": self.adversarial_epochs}
        scheds = [build_scheduler(sch.get(k), opt, epochs[k], steps, f"scheduler.{k}")
                  for k, opt in zip(PHASE_OPTIMIZERS, opts)]
        return opts, [{"scheduler": s, "interval": "epoch"} for s in scheds]

    def _steps_per_epoch(self) -> int:
        try:
            total = self.trainer.estimated_stepping_batches
            return max(int(total // max(self.trainer.max_epochs or 1, 1)), 1)
        except (RuntimeError, AttributeError, ValueError, TypeError):
            return 1

    def _check_finite(self, values: dict[str, torch.Tensor]) -> None:
        """Raise naming the first non-finite term (the parts before their sum)."""
        names = [k for k in values if k != "total"] + (["total"] if "total" in values else [])
        for name in names:
            v = values[name]
            if not torch.isfinite(v.detach()).all():
                raise NonFiniteLossError(
                    f"loss term '{name}' is {float(v.detach())} in the {self.phase} phase at epoch {self.current_epoch}, "
                    f"global step {self.global_step}; {self._checkpoint_note()}")

    def _checkpoint_note(self) -> str:
        last = last_checkpoint(getattr(self.trainer, "default_root_dir", None))
        if last is not None:
            return f"the last checkpoint ({last}, end of an earlier epoch) was saved before it"
        return "no checkpoint was saved yet"

    def _update(self, opt, loss: torch.Tensor, params, generator: bool = True) -> None:
        opt.zero_grad(set_to_none=True)
        self.manual_backward(loss)
        if self.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(params, self.grad_clip)
        opt.step()
        for sched, o in zip(self.lr_schedulers(), self.optimizers()):
            if o is opt and steps_per_batch(sched):
                sched.step()
        if generator and self.generator_avg is not None:
            self._update_average()

    @torch.no_grad()
    def _update_average(self) -> None:
        """One EMA step of every generator tensor; the decay ramps up as (1 + n) / (10 + n) over the first steps
        so that the average does not keep the initial weights for hundreds of steps."""
        self.ema_updates += 1
        n = self.ema_updates.to(torch.float32)
        move = 1.0 - torch.clamp((1.0 + n) / (10.0 + n), max=self.ema_decay)  # on the device: no host sync a step
        for avg, cur in zip(self.generator_avg.parameters(), self.generator.parameters()):
            avg.lerp_(cur, move)
        for avg, cur in zip(self.generator_avg.buffers(), self.generator.buffers()):
            if avg.is_floating_point():
                avg.lerp_(cur, move)
            else:  # batch-norm step counters
                avg.copy_(cur)

    @property
    def evaluated_generator(self) -> nn.Module:
        """The generator validation scores and checkpoints export: the weight average when ``optim.ema_decay > 0``."""
        return self.generator if self.generator_avg is None else self.generator_avg

    def training_step(self, batch: dict, batch_idx: int) -> None:
        target = None
        if "labelled" in batch:  # data.unlabelled: {"labelled": ..., "unlabelled": ...}
            batch, target = batch["labelled"], batch["unlabelled"]["image"].contiguous(memory_format=self.memory_format)
        x, y = self._inputs(batch)
        opt_sup, opt_g, opt_d = self.optimizers()
        n = x.shape[0]
        if self.phase == self.SUPERVISED:
            logits = self.generator(x)
            total, parts = self.seg_loss(logits, y)
            total = self._with_lookalike(total, parts, batch)
            self._check_finite({"total": total, **parts})
            self._update(opt_sup, total, self.generator_parameters())
            self.log_dict({f"train/{k}": v.detach() for k, v in parts.items()}, on_epoch=True, on_step=False,
                          batch_size=n)
            self.log("train/loss", total.detach(), on_epoch=True, on_step=False, prog_bar=True, batch_size=n)
            return

        for _ in range(self.g_steps):
            self.toggle_optimizer(opt_g)
            logits = self.generator(x)
            seg, parts = self.seg_loss(logits, y)
            seg = self._with_lookalike(seg, parts, batch)
            fake_logits = self._d(torch.sigmoid(logits), x)
            adv = generator_adversarial_loss(fake_logits)
            extra = {}
            if target is not None:
                logits_t = self.generator(target)
                extra["adversarial_target"] = generator_adversarial_loss(self._d(torch.sigmoid(logits_t), target))
                adv = adv + extra["adversarial_target"]
            total = seg + self.lambda_adv * adv
            self._check_finite({"total": total, "adversarial": adv, **extra, **parts})
            self._update(opt_g, total, self.generator_parameters())
            self.untoggle_optimizer(opt_g)
        probs = torch.sigmoid(logits).detach()
        for _ in range(self.d_steps):
            self.toggle_optimizer(opt_d)
            real_logits = self._d(self.real_masks(y), x)
            fake_logits = self._d(probs, x)
            if target is not None:  # the target frames' predictions are fake too, beside the labelled ones
                fake_t = self._d(torch.sigmoid(logits_t).detach(), target)
                extra["d_fake_target"] = torch.sigmoid(fake_t).mean().detach()
                fake_logits = torch.cat([fake_logits, fake_t])
            d_loss = discriminator_loss(real_logits, fake_logits, self.real_label)
            self._check_finite({"discriminator": d_loss})
            self._update(opt_d, d_loss, self.discriminator.parameters(), generator=False)
            self.untoggle_optimizer(opt_d)
        logs = {f"train/{k}": v.detach() for k, v in parts.items()}
        logs.update({"train/seg": seg.detach(), "train/adversarial": adv.detach(), "train/d_loss": d_loss.detach(),
                     "train/d_real": torch.sigmoid(real_logits).mean().detach(),
                     "train/d_fake": torch.sigmoid(fake_logits).mean().detach()})
        logs.update({f"train/{k}": v.detach() for k, v in extra.items()})
        self.log_dict(logs, on_epoch=True, on_step=False, batch_size=n)
        self.log("train/loss", total.detach(), on_epoch=True, on_step=False, prog_bar=True, batch_size=n)

    def on_train_epoch_start(self) -> None:
        if self.supervised_epochs and self.current_epoch == self.supervised_epochs:
            # Phase 1's optimizer is done: drop its Adam moments so phase-2 checkpoints stay small.
            self.optimizers()[0].optimizer.state.clear()

    def on_train_epoch_end(self) -> None:
        sup, gen, dis = self.lr_schedulers()
        opt_sup, opt_g, opt_d = self.optimizers()
        self.log_dict({"lr/supervised": opt_sup.param_groups[0]["lr"], "lr/generator": opt_g.param_groups[0]["lr"],
                       "lr/discriminator": opt_d.param_groups[0]["lr"]})
        for sched in ((sup,) if self.phase == self.SUPERVISED else (gen, dis)):
            if needs_metric(sched):
                value = self.trainer.callback_metrics.get(self.hparams.monitor)
                if value is not None:
                    sched.step(float(value))
            elif not steps_per_batch(sched):
                sched.step()

    # -- validation -----------------------------------------------------------------------
    def on_validation_epoch_start(self) -> None:
        self._val.reset()
        for stats in self._val_modes.values():
            stats.reset()
        self._overlays = []

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        x, y = self._inputs(batch)
        logits = self.evaluated_generator(x)
        if self.val_loss:
            total, _ = self.seg_loss(logits, y)
            self.log("val/loss", total, on_epoch=True, batch_size=x.shape[0], sync_dist=True)
        probs = torch.sigmoid(logits)
        self._val.update(probs, y)
        modes = batch.get("mode") or []
        for mode, stats in self._val_modes.items():
            sel = [i for i, m in enumerate(modes) if m == mode]
            if sel:
                stats.update(probs[sel], y[sel])
        if len(self._overlays) < self.val_cfg["n_overlays"]:
            k = self.val_cfg["n_overlays"] - len(self._overlays)
            for img, gt, pr in zip(x[:k], y[:k], probs[:k]):
                self._overlays.append(torch.cat([img, gt, pr], dim=-1).detach().cpu())

    def on_validation_epoch_end(self) -> None:
        sums = self._val.tensor(self.device)
        sums = self.all_gather(sums)
        if sums.ndim > 1:
            sums = sums.sum(0)
        metrics = MaskStats.summarise(sums)
        for mode, stats in self._val_modes.items():  # each kind of frame on its own (val/iou_transverse, ...)
            part = self.all_gather(stats.tensor(self.device))
            part = MaskStats.summarise(part.sum(0) if part.ndim > 1 else part)
            if part["n_frames"]:
                metrics.update({f"iou_{mode}": part["iou"], f"n_frames_{mode}": part["n_frames"]})
        self.log_dict({f"val/{k}": v for k, v in metrics.items() if k != "iou"})
        self.log("val/iou", metrics["iou"], prog_bar=True)
        self.last_val_metrics = {**metrics, "loss": float(self.trainer.callback_metrics.get("val/loss", math.nan))}
        exp = getattr(self.logger, "experiment", None)
        if self._overlays and hasattr(exp, "add_images") and not self.trainer.sanity_checking:
            grid = torch.stack(self._overlays).clamp(0, 1)
            exp.add_images("val/image|truth|prediction", grid, self.current_epoch)

    # -- reproducible resumption ----------------------------------------------------------
    def on_save_checkpoint(self, checkpoint: dict) -> None:
        # The frozen VGG19 of the contextual loss is rebuilt from its own weights file: not saved.
        state = checkpoint.get("state_dict", {})
        for k in [k for k in state if k.startswith("seg_loss.")]:
            del state[k]
        _swap_average(state)
        name, keys, pos, has_gauss, cached = np.random.get_state()
        # Plain tensors and numbers only, so the checkpoint loads with torch.load(weights_only=True).
        checkpoint["advseg_rng"] = {"torch": torch.get_rng_state(),
                                    "numpy": [name, torch.from_numpy(keys.astype(np.int64)), pos, has_gauss, cached],
                                    "python": list(random.getstate()[1]) + [random.getstate()[0]]}
        checkpoint["advseg_phase"] = self.phase_of(self.current_epoch)

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        state = checkpoint.setdefault("state_dict", {})
        _swap_average(state)
        kept = without_pruned(self.generator, state, "generator.")
        for k in set(state) - set(kept):  # unused encoder stages of a checkpoint written before they were pruned
            del state[k]
        for k, v in self.seg_loss.state_dict(prefix="seg_loss.").items():
            state.setdefault(k, v)
        rng = checkpoint.get("advseg_rng")
        if rng is not None:
            torch.set_rng_state(rng["torch"])
            name, keys, pos, has_gauss, cached = rng["numpy"]
            np.random.set_state((name, keys.numpy().astype(np.uint32), pos, has_gauss, cached))
            *state, version = rng["python"]
            random.setstate((version, tuple(state), None))


def _swap_average(state: dict) -> None:
    """Exchange ``generator.*`` and ``generator_avg.*`` in a state dict (its own inverse).

    Saved, a checkpoint's ``generator.*`` is the weight average, so inference, export, ``generator.init``
    and every script reading ``generator.*`` use the averaged network; ``generator_avg.*`` holds the raw
    training weights, which resuming puts back into the generator."""
    avg = [k for k in state if k.startswith("generator_avg.")]
    for k in avg:
        raw = "generator." + k[len("generator_avg."):]
        state[k], state[raw] = state[raw], state[k]


def load_generator_weights(module: nn.Module, path: str) -> dict[str, Any]:
    """Initialise from another run's checkpoint (weights only, e.g. phase 2 from phase 1).

    The generator must fit; discriminator weights of another shape (e.g. ``discriminator=conditional``
    after an image-blind phase 1) are left out and that discriminator starts fresh (``reinitialised``)."""
    ckpt = load_checkpoint(path, "init_ckpt")
    state = dict(ckpt.get("state_dict", ckpt))
    own = module.state_dict()
    reinit = [k for k, v in state.items() if k.startswith("discriminator.")
              and (k not in own or tuple(own[k].shape) != tuple(v.shape))]
    if reinit:
        state = {k: v for k, v in state.items() if not k.startswith("discriminator.")}
    state = without_pruned(module.generator, state, "generator.")
    missing, unexpected = load_state_into(module, state, "init_ckpt", path, strict=False)
    gen_missing = [k for k in missing if k.startswith("generator.")]
    if gen_missing:
        raise ValueError(f"init_ckpt={path}: generator weights missing, e.g. {gen_missing[:3]}")
    return {"missing": missing, "unexpected": unexpected, "reinitialised": sorted({k.split(".")[0] for k in reinit})}
