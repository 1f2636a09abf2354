"""Helpers shared by the command-line verbs."""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig, OmegaConf


def to_dict(cfg: DictConfig | dict | None) -> dict[str, Any]:
    """Resolved plain-Python copy of a config node."""
    if cfg is None:
        return {}
    if isinstance(cfg, DictConfig):
        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    return dict(cfg)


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
