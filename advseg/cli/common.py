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
