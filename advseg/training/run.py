"""``train(cfg)``: one run folder, both phases, metadata and metrics; returns the monitored metric."""

from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.loggers import TensorBoardLogger
from omegaconf import DictConfig, OmegaConf

from ..cli.common import to_dict
from ..data.datamodule import NeedleDataModule
from ..models import check_input_size
from ..sim import SimConfig, simulate_dataset
from .callbacks import PhaseCheckpoint, RunSummary, write_json
from .meta import git_commit, hardware, package_versions
from .module import AdvSegModule, load_generator_weights

log = logging.getLogger(__name__)
DATAMODULE_KEYS = ("root", "test_root", "image_size", "multiple", "batch_size", "num_workers", "val_fraction",
                   "test_fraction", "n_folds", "fold", "seed", "normalisation", "splits_file", "splits_out")


def ensure_data(data: dict[str, Any], sim: dict[str, Any]) -> Path:
    """Simulate the dataset folder when it is missing and ``data.simulate`` is set."""
    root = Path(data["root"])
    spec = data.get("simulate")
    if (root / "dataset.json").exists() or not spec:
        return root
    if int(os.environ.get("LOCAL_RANK", "0")) != 0:  # other ranks wait for rank 0's dataset
        for _ in range(600):
            if (root / "dataset.json").exists():
                return root
            time.sleep(1)
    log.info("simulating %s", root)
    simulate_dataset(root, SimConfig.from_dict(sim), n_sweeps=int(spec["n_sweeps"]),
                     frames_per_sweep=int(spec["frames_per_sweep"]), image_size=tuple(spec["image_size"]),
                     seed=int(spec["seed"]), mode=str(spec.get("mode", "insertion")))
    return root


def build_datamodule(cfg: DictConfig) -> NeedleDataModule:
    data = to_dict(cfg.data)
    ensure_data(data, to_dict(cfg.get("sim")))
    kwargs = {k: data[k] for k in DATAMODULE_KEYS if k in data}
    return NeedleDataModule(augment=to_dict(cfg.get("augment")).get("transforms"), **kwargs)


def build_module(cfg: DictConfig, input_shape: tuple[int, int]) -> AdvSegModule:
    disc = to_dict(cfg.discriminator)
    if disc.get("head") == "flatten" and not disc.get("input_size"):
        disc["input_size"] = list(input_shape)
    module = AdvSegModule(generator=to_dict(cfg.generator), discriminator=disc, loss=to_dict(cfg.loss),
                          optim=to_dict(cfg.optim), phases=to_dict(cfg.phases), val=to_dict(cfg.get("val")),
                          preprocess={k: to_dict(cfg.data).get(k) for k in ("image_size", "multiple", "normalisation")})
    check_input_size(module.generator, input_shape)
    return module


def build_trainer(cfg: DictConfig, module: AdvSegModule, out: Path, extra_callbacks: list | None = None) -> pl.Trainer:
    tcfg = to_dict(cfg.trainer)
    if tcfg.get("gradient_clip_val"):
        raise ValueError("trainer.gradient_clip_val is refused with manual optimisation; use optim.grad_clip")
    if tcfg.get("max_epochs") is None:
        tcfg["max_epochs"] = module.total_epochs
    ckpt_dir = out / "checkpoints"
    best = ModelCheckpoint(dirpath=ckpt_dir, filename="best", monitor=cfg.monitor, mode=cfg.monitor_mode,
                           save_top_k=1, auto_insert_metric_name=False, save_on_train_epoch_end=True,
                           enable_version_counter=False)
    # Lightning 2.6 writes save_last only in epochs that also wrote a top-k file: keep our own.
    last = ModelCheckpoint(dirpath=ckpt_dir, filename="last", monitor=None, save_top_k=1, save_on_train_epoch_end=True,
                           enable_version_counter=False)
    logger = TensorBoardLogger(save_dir=str(out), name="tensorboard", version="", default_hp_metric=False) \
        if cfg.get("logger") else False
    hparams = {k: v for k, v in to_dict(cfg.generator).items() if isinstance(v, (int, float, str, bool))}
    hparams.update({f"loss/{k}": v for k, v in module.seg_loss.weights.items()}, seed=int(cfg.seed),
                   lambda_adv=module.lambda_adv, supervised_epochs=module.supervised_epochs,
                   adversarial_epochs=module.adversarial_epochs)
    callbacks = [best, last, PhaseCheckpoint(ckpt_dir), RunSummary(out, best, hparams), *(extra_callbacks or [])]
    return pl.Trainer(default_root_dir=str(out), callbacks=callbacks, logger=logger, use_distributed_sampler=False,
                      **tcfg)


def train(cfg: DictConfig, overrides: list[str] | None = None, extra_callbacks: list | None = None) -> float:
    """Run both phases as configured; return the best value of ``cfg.monitor``."""
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(cfg, out / "config.yaml", resolve=True)
    if overrides is None:
        try:
            from hydra.core.hydra_config import HydraConfig

            overrides = list(HydraConfig.get().overrides.task)
        except ValueError:
            overrides = []
    (out / "overrides.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(list(overrides))))
    pl.seed_everything(int(cfg.seed), workers=True, verbose=False)

    dm = build_datamodule(cfg)
    dm.setup("fit")
    native = dm.datasets["train"].load(0)[0].shape if len(dm.datasets["train"]) else (256, 256)
    input_shape = dm.letterbox.params(native).padded_shape
    module = build_module(cfg, input_shape)
    if cfg.get("init_ckpt"):
        load_generator_weights(module, cfg.init_ckpt)
    trainer = build_trainer(cfg, module, out, extra_callbacks)

    meta = {"seed": int(cfg.seed), "git_commit": git_commit(), "packages": package_versions(), "hardware": hardware(),
            "run_name": cfg.get("run_name"), "loss": module.seg_loss.describe(), "input_shape": list(input_shape),
            "pixel_spacing_mm": list(dm.pixel_spacing_mm), "data_root": str(dm.root), "overrides": list(overrides),
            "phases": {"supervised_epochs": module.supervised_epochs, "adversarial_epochs": module.adversarial_epochs}}
    write_json(out / "meta.json", meta)
    trainer.fit(module, datamodule=dm, ckpt_path=cfg.get("ckpt_path"))
    metrics = json.loads((out / "metrics.json").read_text())
    meta["train_seconds"] = metrics["train_seconds"]
    write_json(out / "meta.json", meta)
    return float(metrics["best"]["value"])
