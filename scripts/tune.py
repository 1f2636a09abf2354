"""Optuna study over training runs: python scripts/tune.py hparams_search=paper experiment=quickstart n_trials=20"""

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../configs", config_name="tune", version_base="1.3")
def main(cfg: DictConfig):
    from advseg.cli.common import run_verb

    return run_verb("advseg.cli.tune:tune", cfg)


if __name__ == "__main__":
    main()
