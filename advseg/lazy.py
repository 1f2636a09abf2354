"""Package attributes loaded from their submodules on first use (PEP 562).

A package whose ``__init__`` imported every submodule made any import of it pay for all of them:
registering the config schemas (``advseg.sim.config``, ``advseg.robot.config``) loaded scipy, the
renderer and albumentations' neighbours, 0.5 s of every verb's start-up.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import Any, Callable


class _LazyPackage(types.ModuleType):
    """A package module that keeps an exported name when the import system binds a same-named submodule
    over it (``advseg.robot.reposition``, the module, against ``advseg.robot.reposition``, the function):
    the eager ``__init__`` bound the function last, so ``from advseg.robot import reposition`` gave it."""

    _lazy_names: frozenset[str] = frozenset()

    def __setattr__(self, name: str, value: Any) -> None:
        if (name in self._lazy_names and isinstance(value, types.ModuleType)
                and value.__name__ == f"{self.__name__}.{name}"):
            return
        super().__setattr__(name, value)


def lazy_exports(package: str, table: dict[str, str]) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for ``package``: ``table`` maps each public name to its submodule
    (relative, e.g. ``".render"``); the attribute is imported, cached on the package and returned."""
    module = sys.modules[package]
    module.__class__ = _LazyPackage
    module._lazy_names = frozenset(table)

    def __getattr__(name: str) -> Any:
        if name not in table:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(table[name], package), name)
        setattr(module, name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(table) | set(vars(module)))

    return __getattr__, __dir__
