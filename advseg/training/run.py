"""``train(cfg)``: one run folder, both phases, metadata and metrics; returns the monitored metric.

Order of work, so that bad input never trains and never rewrites a run: validate the config;
on a resume, read the run's own ``config.yaml`` and refuse overrides that change the model, data
or splits; check the checkpoint and the dataset; only then write into the run folder.
"""

from __future__ import annotations

import json
import logging
import os
import time
from contextlib import nullcontext
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
from hydra.utils import instantiate
from lightning.pytorch.callbacks import ModelCheckpoint
from omegaconf import DictConfig, OmegaConf

from ..checkpoint import load_training_checkpoint
from ..config import ConfigError, select, to_dict
from ..data.datamodule import NeedleDataModule
from ..data.format import require_dataset
from ..data.splits import save_splits
from ..jsonio import read_json_or_none, write_json
from ..models import check_input_size
from ..sim import SimConfig, simulate_spec
from .callbacks import HardNegativeMining, PhaseBest, RunSummary, ValidationSchedule
from .lock import check_free, run_folder_lock
from ..provenance import git_commit, hardware, package_versions
from .module import AdvSegModule, load_generator_weights
from .progress import EpochProgress
from .validate import protected_differences, untrusted_targets, validate_train_config

log = logging.getLogger(__name__)
DATAMODULE_KEYS = ("root", "test_root", "image_size", "multiple", "batch_size", "num_workers", "val_fraction",
                   "test_fraction", "n_folds", "fold", "seed", "normalisation", "splits_file", "crop", "epoch_samples", "mix",
                   "unlabelled")
# What a resume may not change: the model, its losses and phases, the data and the splits.
PROTECTED = ("generator", "discriminator", "loss", "phases", "sim", "augment", "seed", "data.root", "data.test_root",
             "data.image_size", "data.multiple", "data.val_fraction", "data.test_fraction", "data.n_folds", "data.fold",
             "data.seed", "data.normalisation", "data.simulate", "data.source", "data.crop", "data.mix", "data.unlabelled")
RUN_MARKERS = ("metrics.json", "checkpoints/last.ckpt")


def _first_difference(a: Any, b: Any, key: str = "") -> str | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            d = _first_difference(a.get(k), b.get(k), f"{key}.{k}" if key else k)
            if d:
                return d
        return None
    return None if a == b else f"{key}: {a!r} there, {b!r} asked"


def simulation_mismatch(root: Path, spec: dict[str, Any], sim: dict[str, Any]) -> str | None:
    """How a simulated folder's recorded settings differ from ``data.simulate`` and ``sim`` (None when equal
    or when the folder was not simulated here)."""
    info = read_json_or_none(root / "dataset.json") or {}
    made = info.get("simulator")
    if not isinstance(made, dict) or "config" not in made:
        return None
    asked = {"seed": int(spec["seed"]), "n_sweeps": int(spec["n_sweeps"]), "frames_per_sweep": int(spec["frames_per_sweep"]),
             "mode": str(spec.get("mode", "insertion")),
             "composite_fraction": float(spec.get("composite_fraction", 0.0) or 0.0),
             "image_size": [int(v) for v in spec["image_size"]], "sim": SimConfig.from_dict(sim).to_dict()}
    there = {**{k: made.get(k) for k in ("seed", "n_sweeps", "frames_per_sweep", "mode", "composite_fraction")},
             "image_size": info.get("image_size"), "sim": SimConfig.from_dict(made["config"]).to_dict()}
    return _first_difference(there, asked)


def ensure_data(data: dict[str, Any], sim: dict[str, Any]) -> Path:
    """The dataset folder; simulated when missing only if the user chose simulated data (``data=sim``)."""
    root = Path(data["root"])
    spec = data.get("simulate")
    if (root / "dataset.json").exists():
        if data.get("source") == "sim" and spec:
            stale = simulation_mismatch(root, spec, sim)
            if stale:
                raise ValueError(f"data.root={root}: simulated with other settings ({stale}); to train on it as it "
                                 f"is, pass data=folder data.root={root}; to simulate it again, delete the folder or "
                                 "set data.root to another path")
        return root
    if data.get("source", "folder") != "sim" or not spec:
        return require_dataset(root)
    if int(os.environ.get("LOCAL_RANK", "0")) != 0:  # other ranks wait for rank 0's dataset
        for _ in range(600):
            if (root / "dataset.json").exists():
                return root
            time.sleep(1)
    log.info("simulating %s", root)
    simulate_spec(root, SimConfig.from_dict(sim), spec)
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
                          preprocess={k: to_dict(cfg.data).get(k) for k in ("image_size", "multiple", "normalisation", "crop")},
                          scheduler=to_dict(cfg.get("scheduler")), monitor=str(cfg.monitor),
                          channels_last=bool(cfg.get("channels_last", False)))
    check_input_size(module.generator, input_shape)
    return module


def build_logger(cfg: DictConfig):
    node = cfg.get("logger")
    if not node:
        return False
    try:
        return instantiate(node)
    except Exception as e:  # Hydra wraps the ImportError of a missing package in its own exception
        cause = e
        while cause is not None and not isinstance(cause, ImportError):
            cause = cause.__cause__ or cause.__context__
        if cause is None and "ModuleNotFoundError" not in str(e) and "ImportError" not in str(e):
            raise ConfigError(f"logger={node.get('_target_')}: cannot be built ({' '.join(str(e).split())[:200]})") from None
        raise ConfigError(f"logger={node.get('_target_')}: its package is not installed ({cause or e}); "
                          f"e.g. pip install -e '.[mlflow]'") from None


def build_callbacks(cfg: DictConfig) -> list:
    """The ``callbacks`` group: each non-null ``_target_`` node, instantiated."""
    out = []
    for name, node in (cfg.get("callbacks") or {}).items():
        if not node:
            continue
        try:
            out.append(instantiate(node))
        except ImportError as e:
            raise ConfigError(f"callbacks.{name}: its package is not installed ({e})") from None
        except Exception as e:
            raise ConfigError(f"callbacks.{name}: cannot be built ({' '.join(str(e).split())[:200]})") from None
    return out


def build_trainer(cfg: DictConfig, module: AdvSegModule, out: Path, extra_callbacks: list | None = None) -> pl.Trainer:
    tcfg = to_dict(cfg.trainer)
    if tcfg.get("gradient_clip_val"):
        raise ValueError("trainer.gradient_clip_val is refused with manual optimisation; use optim.grad_clip")
    if tcfg.get("max_epochs") is None:
        tcfg["max_epochs"] = module.total_epochs
    ckpt_dir = out / "checkpoints"
    ck = to_dict(cfg.get("checkpoint")) or {}
    best = PhaseBest(ckpt_dir, str(cfg.monitor), str(cfg.monitor_mode), select=str(ck.get("select", "last_phase")),
                     weights_only=bool(ck.get("best_weights_only", True)))
    # Lightning 2.6 writes save_last only in epochs that also wrote a top-k file: keep our own.
    last = ModelCheckpoint(dirpath=ckpt_dir, filename="last", monitor=None, save_top_k=1, save_on_train_epoch_end=True,
                           enable_version_counter=False)
    hparams = {k: v for k, v in to_dict(cfg.generator).items() if isinstance(v, (int, float, str, bool))}
    hparams.update({f"loss/{k}": v for k, v in module.seg_loss.weights.items()}, seed=int(cfg.seed),
                   lambda_adv=module.lambda_adv, supervised_epochs=module.supervised_epochs,
                   adversarial_epochs=module.adversarial_epochs)
    progress = EpochProgress(out / "train.log", str(cfg.monitor), str(cfg.monitor_mode))
    every = int(cfg.get("val", {}).get("every_supervised", 1) or 1)
    schedule = [ValidationSchedule(every)] if every > 1 else []
    callbacks = [*schedule, best, last, RunSummary(out, best, hparams), progress, *build_callbacks(cfg),
                 *(extra_callbacks or [])]
    return pl.Trainer(default_root_dir=str(out), callbacks=callbacks, logger=build_logger(cfg),
                      use_distributed_sampler=False, **tcfg)


def _override_keys(overrides: list[str]) -> list[str]:
    return [o.lstrip("+~").split("=", 1)[0] for o in overrides]


def _protected(key: str) -> bool:
    return any(key == p or key.startswith(p + ".") or p.startswith(key + ".") for p in PROTECTED)


def resume_config(cfg: DictConfig, overrides: list[str]) -> DictConfig:
    """The run's own config with this command's harmless overrides (trainer, logger, ...) applied.

    A resume that would change the model, the data or the splits is refused with every
    conflicting key listed; the run folder is not touched.
    """
    out = Path(cfg.paths.output_dir)
    ckpt = load_training_checkpoint(cfg.ckpt_path)
    saved_path = out / "config.yaml"
    if not saved_path.is_file():
        given_gen = to_dict(cfg.generator)
        if {k: v for k, v in ckpt["hyper_parameters"]["generator"].items() if k != "encoder_weights"} != \
                {k: v for k, v in given_gen.items() if k != "encoder_weights"}:
            raise ConfigError(f"ckpt_path={cfg.ckpt_path}: its generator {ckpt['hyper_parameters']['generator']} "
                              f"differs from generator={given_gen}")
        return cfg
    saved = OmegaConf.load(saved_path)
    if not cfg.get("trust_run_config", False):
        bad = untrusted_targets(OmegaConf.to_container(saved, resolve=False))
        if bad:
            key, target = bad[0]
            raise ConfigError(f"{saved_path}: {key}._target_={target} is not a torch optimiser or scheduler, a Lightning "
                              "callback or logger, or an advseg class; a run folder's config runs no other code unless "
                              "you pass trust_run_config=true")
    given = to_dict(cfg)
    keys = _override_keys(overrides)
    checked = list(PROTECTED) if "experiment" in keys else [k for k in keys if _protected(k)]
    diffs = protected_differences(to_dict(saved), given, sorted(set(checked)))
    if diffs:
        raise ConfigError(f"ckpt_path={cfg.ckpt_path}: the resume would change the run in {out} "
                          f"({'; '.join(diffs)}); drop these overrides or train into a new paths.output_dir")
    eff = OmegaConf.create(to_dict(saved))
    for k in keys:
        if not _protected(k) and k != "experiment":
            OmegaConf.update(eff, k, select(given, k), force_add=True)
    eff.ckpt_path = str(cfg.ckpt_path)
    eff.paths.output_dir = str(out)
    if (out / "splits.json").is_file():
        eff.data.splits_file = str(out / "splits.json")
    return eff


def _current_overrides(overrides: list[str] | None) -> list[str]:
    if overrides is not None:
        return list(overrides)
    try:
        from hydra.core.hydra_config import HydraConfig

        return list(HydraConfig.get().overrides.task)
    except ValueError:
        return []


def _primary() -> bool:
    """Not a worker process that Lightning started for DDP (they write into the primary's run folder)."""
    return int(os.environ.get("LOCAL_RANK", "0")) == 0 and int(os.environ.get("NODE_RANK", "0")) == 0


def train(cfg: DictConfig, overrides: list[str] | None = None, extra_callbacks: list | None = None) -> float:
    """Run both phases as configured; return the best value of ``cfg.monitor``."""
    overrides = _current_overrides(overrides)
    out = Path(cfg.paths.output_dir)
    resuming = bool(cfg.get("ckpt_path"))
    if resuming:
        cfg = resume_config(cfg, overrides)
    elif any((out / m).exists() for m in RUN_MARKERS):
        raise FileExistsError(f"paths.output_dir={out}: holds a trained run; resume it with "
                              f"ckpt_path={out / 'checkpoints' / 'last.ckpt'} or choose another folder")
    validate_train_config(cfg)
    if _primary():
        check_free(out)
    if cfg.get("init_ckpt"):
        load_training_checkpoint(cfg.init_ckpt, "init_ckpt")

    pl.seed_everything(int(cfg.seed), workers=True, verbose=False)  # before the model is built: its initial weights
    dm = build_datamodule(cfg)
    dm.setup("fit")
    dm.check_resize()
    native = dm.datasets["train"].load(0)[0].shape if len(dm.datasets["train"]) else (256, 256)
    input_shape = dm.letterbox.params(native).padded_shape
    module = build_module(cfg, input_shape)
    module.configure_optimizers()  # a bad optimiser or scheduler is refused here, before the run folder is written
    if cfg.get("init_ckpt"):
        loaded = load_generator_weights(module, cfg.init_ckpt)
        if loaded["reinitialised"] and _primary():
            log.info("init_ckpt=%s: its discriminator's weights do not fit this discriminator, which starts fresh",
                     cfg.init_ckpt)
    if HardNegativeMining.mined(dm.datasets["train"]):
        extra_callbacks = [*(extra_callbacks or []), HardNegativeMining(out)]
    trainer = build_trainer(cfg, module, out, extra_callbacks)

    # Everything is consistent: now the run folder is written, by this process alone (.lock).
    with run_folder_lock(out) if _primary() else nullcontext():
        out.mkdir(parents=True, exist_ok=True)
        if not resuming:
            OmegaConf.save(cfg, out / "config.yaml", resolve=True)
            (out / "overrides.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(list(overrides))))
            splits_out = select(cfg, "data.splits_out")
            if splits_out:
                save_splits(dm.splits, splits_out, {"root": str(dm.root), **dm.split_args})
        meta_path = out / "meta.json"
        meta = json.loads(meta_path.read_text()) if resuming and meta_path.is_file() else {
            "seed": int(cfg.seed), "git_commit": git_commit(), "packages": package_versions(), "hardware": hardware(),
            "run_name": cfg.get("run_name"), "loss": module.seg_loss.describe(), "input_shape": list(input_shape),
            "discriminator": module.discriminator.describe(),
            "pixel_spacing_mm": list(dm.pixel_spacing_mm), "data_root": str(dm.root), "overrides": list(overrides),
            "phases": {"supervised_epochs": module.supervised_epochs, "adversarial_epochs": module.adversarial_epochs}}
        if resuming:
            meta.setdefault("resumes", []).append({"ckpt_path": str(cfg.ckpt_path), "overrides": list(overrides),
                                                   "git_commit": git_commit()})
        write_json(meta_path, meta)
        try:
            trainer.fit(module, datamodule=dm, ckpt_path=cfg.get("ckpt_path"))
        except SystemExit:
            if trainer.interrupted:  # Lightning turns Ctrl-C into exit(1): report it as an interruption
                raise KeyboardInterrupt from None
            raise
        if trainer.interrupted:
            raise KeyboardInterrupt
        metrics = json.loads((out / "metrics.json").read_text())
        meta["train_seconds"] = metrics["train_seconds"]
        write_json(meta_path, meta)
        best = metrics["best"]["value"]
        return float(best) if best is not None else float("nan")  # null in strict JSON: no validation ran
