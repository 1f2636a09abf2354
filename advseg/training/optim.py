"""Optimizers and learning-rate schedulers from ``_target_`` configs, one of each per training phase.

``optim.<phase>`` is any ``torch.optim`` class (``_target_`` plus its keyword arguments, without
``params``); ``scheduler.<phase>`` is any ``torch.optim.lr_scheduler`` class, or null for a constant
rate. The phases are ``supervised`` (phase 1, the generator), ``generator`` and ``discriminator``
(phase 2). Filled in when not given: ``T_max`` of cosine annealing (the phase's epochs) and
``total_steps`` of one-cycle (the phase's batches). How each is stepped follows from its class:
per batch for one-cycle and cyclic rates, with the monitored metric for plateau, else per epoch.
"""

from __future__ import annotations

import math
from typing import Any, Iterable

import torch
from hydra.utils import get_class, instantiate

from ..config import ConfigError, is_number

PHASE_OPTIMIZERS = ("supervised", "generator", "discriminator")
PER_STEP = (torch.optim.lr_scheduler.OneCycleLR, torch.optim.lr_scheduler.CyclicLR)


def _target_class(node: dict[str, Any], key: str) -> type:
    target = node.get("_target_") if isinstance(node, dict) else None
    if not target:
        raise ConfigError(f"{key}: needs a _target_ (e.g. {key}._target_=torch.optim.Adam), got {node!r}")
    try:
        return get_class(str(target))
    except Exception:
        raise ConfigError(f"{key}._target_={target}: no such class") from None


def _finite_non_negative(v: Any) -> bool:
    """True for anything but a number (or a list of them) that is negative, NaN or infinite."""
    if isinstance(v, (list, tuple)):
        return all(_finite_non_negative(x) for x in v)
    return not is_number(v) or (math.isfinite(v) and v >= 0)


def build_optimizer(node: dict[str, Any], params: Iterable[torch.nn.Parameter], key: str) -> torch.optim.Optimizer:
    cls = _target_class(node, key)
    if not issubclass(cls, torch.optim.Optimizer):
        raise ConfigError(f"{key}._target_={node['_target_']}: not a torch.optim optimizer")
    kwargs = {k: v for k, v in node.items() if not k.startswith("_")}
    try:
        return instantiate({"_target_": node["_target_"], "_partial_": True, "_convert_": "all", **kwargs})(params)
    except Exception as e:
        raise ConfigError(f"{key}: {cls.__name__} refused its arguments {kwargs} ({e})") from None


def build_scheduler(node: dict[str, Any] | None, opt: torch.optim.Optimizer, epochs: int, steps_per_epoch: int,
                    key: str) -> torch.optim.lr_scheduler.LRScheduler | torch.optim.lr_scheduler.ReduceLROnPlateau:
    """The phase's scheduler; a constant rate (``LambdaLR`` of 1) when ``node`` is null."""
    if not node:
        return torch.optim.lr_scheduler.LambdaLR(opt, lambda _: 1.0)
    cls = _target_class(node, key)
    kwargs = {k: v for k, v in node.items() if not k.startswith("_")}
    bad = [f"{key}.{k}={v!r}" for k, v in kwargs.items() if k != "last_epoch" and not _finite_non_negative(v)]
    if bad:  # torch takes them and trains at a negative or NaN rate
        raise ConfigError(f"{', '.join(bad)}: a scheduler's numbers must be finite and >= 0")
    if issubclass(cls, torch.optim.lr_scheduler.CosineAnnealingLR):
        kwargs.setdefault("T_max", max(int(epochs), 1))
    if issubclass(cls, torch.optim.lr_scheduler.OneCycleLR):
        kwargs.setdefault("max_lr", [g["lr"] for g in opt.param_groups])
        kwargs.setdefault("total_steps", max(int(epochs) * int(steps_per_epoch), 1))
    try:
        return instantiate({"_target_": node["_target_"], "_partial_": True, "_convert_": "all", **kwargs})(opt)
    except Exception as e:
        raise ConfigError(f"{key}: {cls.__name__} refused its arguments {kwargs} ({e})") from None


def steps_per_batch(sched: Any) -> bool:
    return isinstance(sched, PER_STEP)


def needs_metric(sched: Any) -> bool:
    return isinstance(sched, torch.optim.lr_scheduler.ReduceLROnPlateau)
