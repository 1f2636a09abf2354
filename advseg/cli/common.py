"""Helpers shared by the command-line verbs."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from omegaconf import DictConfig, OmegaConf

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"


def to_dict(cfg: DictConfig | dict | None) -> dict[str, Any]:
    """Resolved plain-Python copy of a config node."""
    if cfg is None:
        return {}
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    return dict(cfg)


def compose_config(name: str, overrides: list[str]) -> DictConfig:
    """Compose a config with Hydra's compose API, inside a running Hydra app or outside one."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        return compose(name, overrides=overrides)
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose(name, overrides=overrides)


def strip_overrides(task_overrides: Sequence[str], own_keys: Sequence[str]) -> list[str]:
    """The command line minus a verb's own keys (and their sub-keys): the training overrides."""
    out = []
    for o in task_overrides:
        key = o.lstrip("+~").split("=", 1)[0]
        if not any(key == k or key.startswith(k + ".") for k in own_keys):
            out.append(o)
    return out


def run_verb(target: str, cfg: DictConfig):
    """Run ``module:function`` on the config; bad input exits with status 2 and a one-line error.

    The error names the file, field or value (each verb raises with that detail).
    """
    import importlib
    import logging
    import sys

    from ..data.format import DatasetError
    from ..training.module import NonFiniteLossError

    logging.getLogger("lightning.pytorch").propagate = False  # Lightning prints its own lines
    module, _, name = target.partition(":")
    fn = getattr(importlib.import_module(module), name)
    try:
        return fn(cfg)
    except (DatasetError, NonFiniteLossError, ValueError, FileNotFoundError, FileExistsError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
