"""Configuration: the config directory, structured-config registration, composition and conversion.

This is the lowest layer of the package (it imports nothing of ``advseg``). Domain modules
declare their settings as dataclasses and register them with :func:`config_node`; those
dataclasses are the single source of their defaults (there is no YAML copy), and Hydra checks
the type of every override against them.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence, TypeVar

from omegaconf import DictConfig, ListConfig, OmegaConf

CONFIG_DIR = Path(__file__).resolve().parent / "configs"  # package data: also in a non-editable install
SUITE_DIR = CONFIG_DIR / "suites"  # ablation suites (experiments/<suite>.yaml link here)
T = TypeVar("T")


class ConfigError(ValueError):
    """A setting has an invalid value; the message names the key and the value."""


def config_node(group: str, name: str = "default") -> Callable[[type[T]], type[T]]:
    """Class decorator: register a dataclass as the config ``group=name`` in Hydra's ConfigStore."""

    def register(cls: type[T]) -> type[T]:
        from hydra.core.config_store import ConfigStore

        ConfigStore.instance().store(group=group, name=name, node=cls)
        return cls

    return register


def to_dict(cfg: DictConfig | ListConfig | dict | None) -> dict[str, Any]:
    """Resolved plain-Python copy of a config node."""
    if cfg is None:
        return {}
    if isinstance(cfg, (DictConfig, ListConfig)):
        return OmegaConf.to_container(cfg, resolve=True)  # type: ignore[return-value]
    return dict(cfg)


def compose_config(name: str, overrides: list[str], values: Mapping[str, Any] | None = None) -> DictConfig:
    """Compose a config with Hydra's compose API, inside a running Hydra app or outside one.

    ``overrides`` are command-line text (a user's or a suite's); ``values`` are dotted keys set
    afterwards as Python values, so a path with ``,``, ``=``, ``]`` or a quote needs no escaping.
    """
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        cfg = compose(name, overrides=overrides)
    else:
        with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
            cfg = compose(name, overrides=overrides)
    for key, value in (values or {}).items():
        OmegaConf.update(cfg, key, str(value) if isinstance(value, Path) else value, force_add=True)
    return cfg


def as_override(key: str, value) -> str:
    """``key=value`` as Hydra reads it back (quoted when the value holds more than a plain word or path)."""
    text = str(value)
    if re.fullmatch(r"[\w./:+-]*", text):
        return f"{key}={text}"
    # Hydra's quoted values: backslashes are doubled only before a quote or at the end
    return f"{key}='" + re.sub(r"(\\*)('|$)", lambda m: 2 * m[1] + ("\\'" if m[2] else ""), text) + "'"


def strip_overrides(task_overrides: Sequence[str], own_keys: Sequence[str]) -> list[str]:
    """The command line minus a verb's own keys (and their sub-keys): the training overrides."""
    out = []
    for o in task_overrides:
        key = o.lstrip("+~").split("=", 1)[0]
        if not any(key == k or key.startswith(k + ".") for k in own_keys):
            out.append(o)
    return out


def select(cfg: DictConfig | dict, key: str, default: Any = None) -> Any:
    """The value at a dotted key of a config or a nested dict, ``default`` when absent."""
    node: Any = cfg
    for part in key.split("."):
        if isinstance(node, (DictConfig, dict)) and part in node:
            node = node[part]
        else:
            return default
    return node


def is_number(v: Any, finite: bool = False) -> bool:
    """An int or float that is not a bool (and, with ``finite``, neither NaN nor infinite)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and (not finite or math.isfinite(v))


def check_number(key: str, value: Any, *, low: float | None = None, high: float | None = None,
                 low_open: bool = False, integer: bool = False, optional: bool = False) -> None:
    """Raise :class:`ConfigError` naming ``key`` unless ``value`` is a finite number in range."""
    if value is None and optional:
        return
    bound = (f" > {low:g}" if low_open else f" >= {low:g}") if low is not None else ""
    kind = "an integer" if integer else "a finite number"
    msg = f"{key}={value!r}: must be {kind}{bound}" + (f" and <= {high:g}" if high is not None else "")
    if not is_number(value, finite=True) or (integer and float(value) != int(value)):
        raise ConfigError(msg)
    if low is not None and (value <= low if low_open else value < low):
        raise ConfigError(msg)
    if high is not None and value > high:
        raise ConfigError(msg)


def check_size(key: str, value: Any, n: int = 2, optional: bool = False) -> None:
    """A list of ``n`` positive integers (an image size), named by ``key`` when it is not."""
    if value is None and optional:
        return
    seq = list(value) if isinstance(value, (list, tuple, ListConfig)) else None
    if seq is None or len(seq) != n or not all(is_number(v) and float(v) == int(v) and v > 0 for v in seq):
        raise ConfigError(f"{key}={to_plain(value)!r}: must be a list of {n} positive integers, e.g. [256, 256]")


def to_plain(value: Any) -> Any:
    """Plain Python for a config value (lists and dicts of OmegaConf become Python's)."""
    if isinstance(value, (DictConfig, ListConfig)):
        return OmegaConf.to_container(value, resolve=True)
    return value


def mix_roots(data: dict) -> list[str]:
    """The folders of a config's ``data.mix`` (a run's ``data`` section), as written."""
    return [str(m["root"]) for m in (data.get("mix") or []) if isinstance(m, dict) and m.get("root")]
