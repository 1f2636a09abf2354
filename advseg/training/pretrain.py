"""``scripts/pretrain.py``: masked-image pretraining of the generator on unlabelled B-mode frames.

The network is the one training will use (``generator=...``); it learns to fill in random square
patches hidden from its input (loss on the hidden pixels only, as in masked autoencoders), which
needs speckle, tissue layers and bright reflectors to be understood, and no labels. The result,
``pretrain.ckpt``, holds the generator's weights under ``state_dict["generator.*"]``; training
starts from it with ``generator.init=PATH``.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
import numpy as np
import torch
import torch.nn.functional as F
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader, Dataset

from ..config import ConfigError, check_number, check_size, to_dict
from ..data.crop import CROP_MODES
from ..data.letterbox import Letterbox
from ..data.unlabelled import prepare_unlabelled
from ..jsonio import write_json
from ..models import build_generator

log = logging.getLogger(__name__)


def load_unlabelled(root: Path, letterbox: Letterbox, crop: str) -> list[np.ndarray]:
    """The frames of ``root`` as the network sees them, padded (:func:`advseg.data.unlabelled.prepare_unlabelled`)."""
    return [letterbox.pad(x, lp) for x, lp in prepare_unlabelled(root, letterbox, crop)]


class MaskedFrames(Dataset):
    """Prepared frames (:func:`load_unlabelled`) and a random patch mask per item and epoch."""

    def __init__(self, frames: list[np.ndarray], patch: int, ratio: float, seed: int):
        self.frames, self.patch, self.ratio, self.seed = frames, patch, ratio, seed
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        x = self.frames[i]
        rng = np.random.default_rng([self.seed, self.epoch, i])
        if rng.uniform() < 0.5:
            x = x[:, ::-1]
        h, w = x.shape
        gh, gw = -(-h // self.patch), -(-w // self.patch)
        hidden = rng.uniform(size=(gh, gw)) < self.ratio
        m = np.kron(hidden, np.ones((self.patch, self.patch)))[:h, :w].astype(np.float32)
        return {"image": torch.from_numpy(np.ascontiguousarray(x))[None], "hidden": torch.from_numpy(m)[None]}


class MaskedPretrain(pl.LightningModule):
    """Reconstruct hidden patches; the loss is the L1 error on hidden pixels."""

    def __init__(self, generator: dict[str, Any], lr: float, weight_decay: float):
        super().__init__()
        self.save_hyperparameters()
        self.generator = build_generator(**{**generator, "init": None})

    def training_step(self, batch: dict[str, torch.Tensor], _: int) -> torch.Tensor:
        x, m = batch["image"], batch["hidden"]
        recon = torch.sigmoid(self.generator(x * (1 - m)))
        loss = (F.l1_loss(recon, x, reduction="none") * m).sum() / m.sum().clamp_min(1.0)
        self.log("pretrain/loss", loss, prog_bar=True, on_epoch=True, on_step=False)
        return loss

    def on_train_epoch_start(self) -> None:
        self.trainer.train_dataloader.dataset.epoch = self.current_epoch

    def configure_optimizers(self):
        return torch.optim.AdamW(self.generator.parameters(), lr=self.hparams.lr, weight_decay=self.hparams.weight_decay)


def _validate(cfg: DictConfig) -> None:
    check_size("data.image_size", list(cfg.data.image_size))
    check_number("data.batch_size", cfg.data.batch_size, low=1, integer=True)
    check_number("mask.patch", cfg.mask.patch, low=1, integer=True)
    check_number("mask.ratio", cfg.mask.ratio, low=0.0, high=1.0, low_open=True)
    check_number("epochs", cfg.epochs, low=1, integer=True)
    check_number("lr", cfg.lr, low=0.0, low_open=True)
    if cfg.data.crop not in CROP_MODES:
        raise ConfigError(f"data.crop={cfg.data.crop!r}: must be one of {CROP_MODES}")


def pretrain(cfg: DictConfig) -> Path:
    """Pretrain and write ``pretrain.ckpt`` (+ ``pretrain.json``) into ``paths.output_dir``."""
    _validate(cfg)
    out = Path(cfg.paths.output_dir)
    target = out / "pretrain.ckpt"
    if target.exists() and not cfg.get("overwrite", False):
        raise FileExistsError(f"{target} exists; pass overwrite=true or another paths.output_dir")
    frames = load_unlabelled(Path(cfg.data.root), Letterbox(tuple(cfg.data.image_size), int(cfg.data.multiple)),
                             str(cfg.data.crop))
    pl.seed_everything(int(cfg.seed), workers=True, verbose=False)
    gen = to_dict(cfg.generator)
    module = MaskedPretrain(gen, float(cfg.lr), float(cfg.weight_decay))
    ds = MaskedFrames(frames, int(cfg.mask.patch), float(cfg.mask.ratio), int(cfg.seed))
    loader = DataLoader(ds, batch_size=int(cfg.data.batch_size), shuffle=True, drop_last=len(ds) > int(cfg.data.batch_size),
                        generator=torch.Generator().manual_seed(int(cfg.seed)))
    trainer = pl.Trainer(max_epochs=int(cfg.epochs), logger=False, enable_checkpointing=False,
                         default_root_dir=str(out), **to_dict(cfg.get("trainer") or {}))
    trainer.fit(module, loader)
    out.mkdir(parents=True, exist_ok=True)
    state = {f"generator.{k}": v.detach().cpu() for k, v in module.generator.state_dict().items()}
    tmp = target.with_suffix(".tmp")
    torch.save({"state_dict": state, "advseg_pretrain": {"generator": gen, "frames": len(frames),
                                                          "data_root": str(cfg.data.root)}}, tmp)
    tmp.replace(target)
    loss = trainer.callback_metrics.get("pretrain/loss")
    write_json(out / "pretrain.json", {"checkpoint": str(target), "frames": len(frames), "epochs": int(cfg.epochs),
                                       "final_loss": float(loss) if loss is not None else None,
                                       "config": OmegaConf.to_container(cfg, resolve=True)})
    print(f"pretrained {gen.get('arch')}/{gen.get('encoder')} on {len(frames)} frames: {target} "
          f"(final masked L1 {float(loss):.4f}); train from it with generator.init={target}")
    return target
