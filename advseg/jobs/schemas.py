"""The structured config schemas a process registers before it composes a config."""

from __future__ import annotations


def register_schemas() -> None:
    """Register every ``@config_node`` dataclass with Hydra's ConfigStore (importing its module does it)."""
    from .. import needle  # noqa: F401  (needle=, misalignment=)
    from ..robot import config as robot_config  # noqa: F401  (noise=, search=, trial=)
    from ..sim import config as sim_config  # noqa: F401  (sim=)
