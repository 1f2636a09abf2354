"""Simulate a B-mode needle dataset: python scripts/simulate.py out=DIR n_sweeps=N ..."""

import sys

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../configs", config_name="simulate", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from advseg.cli.simulate import simulate

    try:
        simulate(cfg)
    except (ValueError, FileExistsError, KeyError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
