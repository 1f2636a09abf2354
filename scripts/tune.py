"""Optuna study over training runs: python scripts/tune.py hparams_search=paper experiment=quickstart n_trials=20"""

import sys

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../configs", config_name="tune", version_base="1.3")
def main(cfg: DictConfig) -> None:
    import logging

    logging.getLogger("lightning.pytorch").propagate = False
    from advseg.cli.tune import tune

    try:
        tune(cfg)
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
