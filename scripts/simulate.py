"""Simulate a B-mode needle dataset: python scripts/simulate.py out=DIR n_sweeps=N ..."""

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../configs", config_name="simulate", version_base="1.3")
def main(cfg: DictConfig):
    from advseg.cli.common import run_verb

    return run_verb("advseg.cli.simulate:simulate", cfg)


if __name__ == "__main__":
    main()
