"""Train AdvSeg-Net (both phases): python scripts/train.py experiment=quickstart key=value ..."""

import sys

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../configs", config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> float:
    import logging

    logging.getLogger("lightning.pytorch").propagate = False  # Lightning prints its own lines
    from advseg.data.format import DatasetError
    from advseg.training.module import NonFiniteLossError
    from advseg.training.run import train

    try:
        return train(cfg)
    except (DatasetError, NonFiniteLossError, ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
