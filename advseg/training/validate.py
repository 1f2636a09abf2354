"""Checks of a composed training config before anything is read, simulated or written.

Every message names the key and the value (:class:`advseg.config.ConfigError`, exit 2).
"""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig

from ..config import ConfigError, check_number, check_size, select, to_plain
from ..data.crop import CROP_MODES
from ..data.normalise import NORMALISATIONS
from ..models.names import STAGED_DECODERS, canonical_arch

# What a run folder's own config.yaml may instantiate on a resume without trust_run_config=true: a
# run folder is data someone may have sent; only the command line and the project's configs are code.
TRUSTED_TARGETS = ("torch.optim.", "lightning.pytorch.callbacks.", "lightning.pytorch.loggers.", "pytorch_lightning.callbacks.",
                   "pytorch_lightning.loggers.", "advseg.")


def untrusted_targets(node: Any, key: str = "") -> list[tuple[str, str]]:
    """``(key, target)`` for every ``_target_`` in a plain config outside :data:`TRUSTED_TARGETS`."""
    found: list[tuple[str, str]] = []
    if isinstance(node, dict):
        for k, v in node.items():
            where = f"{key}.{k}" if key else str(k)
            if k == "_target_" and not (isinstance(v, str) and v.startswith(TRUSTED_TARGETS)):
                found.append((key or "_target_", str(v)))
            else:
                found += untrusted_targets(v, where)
    elif isinstance(node, list):
        for i, v in enumerate(node):
            found += untrusted_targets(v, f"{key}[{i}]")
    return found


# Which phase's best checkpoint best.ckpt links to (checkpoint.select); callbacks.PhaseBest applies it.
SELECT_RULES = ("last_phase", "supervised", "adversarial", "overall")

# Keys the validation loop logs (val/<k>); ``monitor`` must be one of them.
MONITOR_KEYS = ("val/iou", "val/dice", "val/recall", "val/precision", "val/marked_empty_frames", "val/loss")


def _check_generator(gen: Any) -> None:
    """``generator.encoder_depth`` is an integer 1-5 and a U-Net-family ``decoder_channels`` lists one width per stage."""
    if gen is None:
        return
    depth = select(gen, "encoder_depth", 5)
    check_number("generator.encoder_depth", depth, low=1, high=5, integer=True)
    arch = canonical_arch(str(select(gen, "arch", "unet")))
    widths = to_plain(select(gen, "decoder_channels"))
    if arch in STAGED_DECODERS and widths is not None:
        if not (isinstance(widths, list) and all(isinstance(w, int) and not isinstance(w, bool) and w > 0
                                                 for w in widths)):
            raise ConfigError(f"generator.decoder_channels={widths!r}: must be null or a list of positive integers")
        if len(widths) != int(depth):
            raise ConfigError(f"generator.decoder_channels={widths}: {len(widths)} widths for generator.encoder_depth="
                              f"{depth}; give one width per encoder stage")


def validate_train_config(cfg: DictConfig) -> None:
    """Raise :class:`ConfigError` for the first invalid setting of a training config."""
    data = cfg.data
    _check_generator(select(cfg, "generator"))
    check_size("data.image_size", to_plain(select(data, "image_size")), optional=True)
    check_number("data.multiple", select(data, "multiple", 32), low=1, integer=True)
    check_number("data.batch_size", select(data, "batch_size"), low=1, integer=True)
    check_number("data.num_workers", select(data, "num_workers", 0), low=0, integer=True)
    check_number("data.val_fraction", select(data, "val_fraction", 0.2), low=0.0, high=1.0, low_open=True)
    check_number("data.test_fraction", select(data, "test_fraction", 0.0), low=0.0, high=1.0)
    check_number("data.n_folds", select(data, "n_folds"), low=2, integer=True, optional=True)
    norm = select(data, "normalisation", "minmax")
    if norm not in NORMALISATIONS:
        raise ConfigError(f"data.normalisation={norm!r}: must be one of {NORMALISATIONS}")
    spec = select(data, "simulate")
    if spec:
        check_number("data.simulate.n_sweeps", select(spec, "n_sweeps"), low=2, integer=True)
        check_number("data.simulate.frames_per_sweep", select(spec, "frames_per_sweep"), low=1, integer=True)
        check_size("data.simulate.image_size", to_plain(select(spec, "image_size")))
        check_number("data.simulate.composite_fraction", select(spec, "composite_fraction", 0.0), low=0.0, high=1.0)
    crop = select(data, "crop", "none")
    if crop not in CROP_MODES:
        raise ConfigError(f"data.crop={crop!r}: must be one of {CROP_MODES}")
    check_number("phases.supervised_epochs", select(cfg, "phases.supervised_epochs"), low=0, integer=True)
    check_number("phases.adversarial_epochs", select(cfg, "phases.adversarial_epochs"), low=0, integer=True)
    if int(cfg.phases.supervised_epochs) + int(cfg.phases.adversarial_epochs) == 0:
        raise ConfigError("phases.supervised_epochs=0 and phases.adversarial_epochs=0: nothing would be trained")
    unlabelled = select(data, "unlabelled")
    if unlabelled is not None and (not isinstance(unlabelled, str) or not unlabelled.strip()):
        raise ConfigError(f"data.unlabelled={unlabelled!r}: must be null or a folder of frames")
    if unlabelled and int(cfg.phases.adversarial_epochs) == 0:
        raise ConfigError(f"data.unlabelled={unlabelled}: only phase 2 uses unlabelled frames, and "
                          "phases.adversarial_epochs=0")
    for k in ("g_steps", "d_steps"):
        check_number(f"phases.{k}", select(cfg, f"phases.{k}", 1), low=1, integer=True)
    for name, term in (to_plain(select(cfg, "loss.terms")) or {}).items():
        if isinstance(term, dict) and "weight" in term:
            check_number(f"loss.terms.{name}.weight", term["weight"], low=0.0)
    check_number("loss.lookalike.weight", select(cfg, "loss.lookalike.weight", 0.0), low=0.0)
    for phase in ("supervised", "generator", "discriminator"):
        node = select(cfg, f"optim.{phase}")
        if node is None or "_target_" not in node:
            raise ConfigError(f"optim.{phase}: needs a _target_ such as torch.optim.Adam")
        if "lr" in node:
            check_number(f"optim.{phase}.lr", node["lr"], low=0.0, low_open=True)
    check_number("optim.grad_clip", select(cfg, "optim.grad_clip", 0.0), low=0.0)
    check_number("optim.ema_decay", select(cfg, "optim.ema_decay", 0.0), low=0.0, high=0.9999)
    check_number("val.threshold", select(cfg, "val.threshold", 0.5), low=0.0, high=1.0, low_open=True)
    every = select(cfg, "val.every_supervised", 1)
    check_number("val.every_supervised", every, low=1, integer=True)
    sup_sched = str((to_plain(select(cfg, "scheduler.supervised")) or {}).get("_target_", ""))
    if every > 1 and sup_sched.endswith("ReduceLROnPlateau"):
        raise ConfigError(f"val.every_supervised={every}: phase 1's scheduler {sup_sched} steps on the validation "
                          "metric of every epoch; use val.every_supervised=1 or another scheduler")
    check_number("seed", select(cfg, "seed"), low=0, integer=True)
    monitor = select(cfg, "monitor")
    if monitor not in MONITOR_KEYS:
        raise ConfigError(f"monitor={monitor!r}: must be one of {MONITOR_KEYS}")
    rule = select(cfg, "checkpoint.select", "last_phase")
    if rule not in SELECT_RULES:
        raise ConfigError(f"checkpoint.select={rule!r}: must be one of {SELECT_RULES}")
    if select(cfg, "monitor_mode") not in ("min", "max"):
        raise ConfigError(f"monitor_mode={select(cfg, 'monitor_mode')!r}: must be min or max")


def protected_differences(saved: dict[str, Any], given: dict[str, Any], keys: list[str]) -> list[str]:
    """``key: saved -> given`` for each dotted key whose value differs between two configs."""
    out = []
    for k in keys:
        a, b = select(saved, k), select(given, k)
        if a != b:
            out.append(f"{k}: {_short(a)} -> {_short(b)}")
    return out


def _short(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."
