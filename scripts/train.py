"""Train AdvSeg-Net (both phases): python scripts/train.py experiment=quickstart key=value ..."""

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../configs", config_name="train", version_base="1.3")
def main(cfg: DictConfig):
    from advseg.cli.common import run_verb

    return run_verb("advseg.training.run:train", cfg)


if __name__ == "__main__":
    main()
