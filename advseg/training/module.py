"""The two-phase AdvSeg-Net trainer (paper Section II-C) as one LightningModule.

Phase 1 (``supervised_epochs``): the generator alone on L_Seg (Eq. 3), Adam lr 1e-4.
Phase 2 (``adversarial_epochs``): alternating updates, the generator on L_Gen (Eq. 5) and the
discriminator on L_Adv (Eq. 4), Adam lr 5e-5 and 1e-5, both halved every 8 epochs.

Manual optimisation throughout (Lightning's ``global_step`` counts optimizer steps, so it grows
twice per batch in phase 2); schedulers are stepped by hand once per epoch of their phase; the
phase is a function of ``current_epoch``, so checkpoints and resumption work on epochs.
"""

from __future__ import annotations

import math
import random
from typing import Any

import lightning.pytorch as pl
import numpy as np
import torch
import torch.nn as nn

from ..losses import SegmentationLoss, discriminator_loss, generator_adversarial_loss
from ..models import Discriminator, build_generator
from ..metrics.pixel import MaskStats


class NonFiniteLossError(RuntimeError):
    """A loss term became NaN or infinite; the message names the term, the epoch and the step."""


def _adam(params, cfg: dict) -> torch.optim.Adam:
    return torch.optim.Adam(params, lr=float(cfg["lr"]), betas=tuple(cfg.get("betas", (0.5, 0.999))),
                            weight_decay=float(cfg.get("weight_decay", 0.0)))


def _step_lr(opt, cfg: dict) -> torch.optim.lr_scheduler.LRScheduler:
    step = int(cfg.get("step_size") or 0)
    if step > 0:
        return torch.optim.lr_scheduler.StepLR(opt, step_size=step, gamma=float(cfg.get("gamma", 0.5)))
    return torch.optim.lr_scheduler.LambdaLR(opt, lambda _: 1.0)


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
    ):
        """``preprocess`` (image_size, multiple, normalisation) is stored so that a checkpoint alone
        is enough for inference (:meth:`advseg.inference.Segmenter.from_checkpoint`)."""
        super().__init__()
        self.save_hyperparameters()
        self.automatic_optimization = False
        self.generator = build_generator(**generator)
        self.discriminator = Discriminator(**discriminator)
        self.seg_loss = SegmentationLoss(loss["terms"])
        self.lambda_adv = self.seg_loss.adversarial_weight
        self.supervised_epochs = int(phases.get("supervised_epochs", 40))
        self.adversarial_epochs = int(phases.get("adversarial_epochs", 40))
        self.g_steps, self.d_steps = int(phases.get("g_steps", 1)), int(phases.get("d_steps", 1))
        self.grad_clip = float(optim.get("grad_clip") or 0.0)
        self.val_cfg = {"threshold": 0.5, "n_overlays": 4, **(val or {})}
        self._val = MaskStats(self.val_cfg["threshold"])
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

    def _d(self, mask: torch.Tensor, image: torch.Tensor) -> torch.Tensor:
        return self.discriminator(mask, image if self.discriminator.conditional else None)

    # -- optimisation ---------------------------------------------------------------------
    def configure_optimizers(self):
        o = self.hparams.optim
        opts = [_adam(self.generator.parameters(), o["supervised"]),
                _adam(self.generator.parameters(), o["generator"]),
                _adam(self.discriminator.parameters(), o["discriminator"])]
        scheds = [_step_lr(opt, cfg) for opt, cfg in zip(opts, (o["supervised"], o["generator"], o["discriminator"]))]
        return opts, [{"scheduler": s, "interval": "epoch"} for s in scheds]

    def _check_finite(self, values: dict[str, torch.Tensor]) -> None:
        for name, v in values.items():
            if not torch.isfinite(v.detach()).all():
                raise NonFiniteLossError(
                    f"loss term '{name}' is {float(v.detach())} in the {self.phase} phase at epoch {self.current_epoch}, "
                    f"global step {self.global_step}; the last checkpoint (checkpoints/last.ckpt) was saved before it"
                )

    def _update(self, opt, loss: torch.Tensor, params) -> None:
        opt.zero_grad(set_to_none=True)
        self.manual_backward(loss)
        if self.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(params, self.grad_clip)
        opt.step()

    def training_step(self, batch: dict, batch_idx: int) -> None:
        x, y = batch["image"], batch["mask"]
        opt_sup, opt_g, opt_d = self.optimizers()
        n = x.shape[0]
        if self.phase == self.SUPERVISED:
            logits = self.generator(x)
            total, parts = self.seg_loss(logits, y)
            self._check_finite({"total": total, **parts})
            self._update(opt_sup, total, self.generator.parameters())
            self.log_dict({f"train/{k}": v.detach() for k, v in parts.items()}, on_epoch=True, on_step=False,
                          batch_size=n)
            self.log("train/loss", total.detach(), on_epoch=True, on_step=False, prog_bar=True, batch_size=n)
            return

        for _ in range(self.g_steps):
            self.toggle_optimizer(opt_g)
            logits = self.generator(x)
            seg, parts = self.seg_loss(logits, y)
            fake_logits = self._d(torch.sigmoid(logits), x)
            adv = generator_adversarial_loss(fake_logits)
            total = seg + self.lambda_adv * adv
            self._check_finite({"total": total, "adversarial": adv, **parts})
            self._update(opt_g, total, self.generator.parameters())
            self.untoggle_optimizer(opt_g)
        probs = torch.sigmoid(logits).detach()
        for _ in range(self.d_steps):
            self.toggle_optimizer(opt_d)
            real_logits = self._d(y, x)
            fake_logits = self._d(probs, x)
            d_loss = discriminator_loss(real_logits, fake_logits)
            self._check_finite({"discriminator": d_loss})
            self._update(opt_d, d_loss, self.discriminator.parameters())
            self.untoggle_optimizer(opt_d)
        logs = {f"train/{k}": v.detach() for k, v in parts.items()}
        logs.update({"train/seg": seg.detach(), "train/adversarial": adv.detach(), "train/d_loss": d_loss.detach(),
                     "train/d_real": torch.sigmoid(real_logits).mean().detach(),
                     "train/d_fake": torch.sigmoid(fake_logits).mean().detach()})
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
        if self.phase == self.SUPERVISED:
            sup.step()
        else:
            gen.step()
            dis.step()

    # -- validation -----------------------------------------------------------------------
    def on_validation_epoch_start(self) -> None:
        self._val.reset()
        self._overlays = []

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        x, y = batch["image"], batch["mask"]
        logits = self.generator(x)
        total, _ = self.seg_loss(logits, y)
        self.log("val/loss", total, on_epoch=True, batch_size=x.shape[0], sync_dist=True)
        probs = torch.sigmoid(logits)
        self._val.update(probs, y)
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
        name, keys, pos, has_gauss, cached = np.random.get_state()
        # Plain tensors and numbers only, so the checkpoint loads with torch.load(weights_only=True).
        checkpoint["advseg_rng"] = {"torch": torch.get_rng_state(),
                                    "numpy": [name, torch.from_numpy(keys.astype(np.int64)), pos, has_gauss, cached],
                                    "python": list(random.getstate()[1]) + [random.getstate()[0]]}
        checkpoint["advseg_phase"] = self.phase_of(self.current_epoch)

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        state = checkpoint.setdefault("state_dict", {})
        for k, v in self.seg_loss.state_dict(prefix="seg_loss.").items():
            state.setdefault(k, v)
        rng = checkpoint.get("advseg_rng")
        if rng is not None:
            torch.set_rng_state(rng["torch"])
            name, keys, pos, has_gauss, cached = rng["numpy"]
            np.random.set_state((name, keys.numpy().astype(np.uint32), pos, has_gauss, cached))
            *state, version = rng["python"]
            random.setstate((version, tuple(state), None))


def load_generator_weights(module: nn.Module, path: str) -> dict[str, Any]:
    """Initialise from another run's checkpoint (weights only, e.g. phase 2 from phase 1)."""
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    state = ckpt.get("state_dict", ckpt)
    missing, unexpected = module.load_state_dict(state, strict=False)
    gen_missing = [k for k in missing if k.startswith("generator.")]
    if gen_missing:
        raise ValueError(f"init_ckpt '{path}': generator weights missing, e.g. {gen_missing[:3]}")
    return {"missing": missing, "unexpected": unexpected}
