"""Validate a dataset folder: python scripts/check_data.py root=DIR"""

import sys

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../configs", config_name="check_data", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from advseg.cli.check_data import check_data

    if not check_data(cfg).ok:
        sys.exit(1)


if __name__ == "__main__":
    main()
