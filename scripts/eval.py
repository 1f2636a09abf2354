"""Evaluate a checkpoint or predicted masks: python scripts/eval.py ckpt_path=... data.root=DIR"""

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../configs", config_name="eval", version_base="1.3")
def main(cfg: DictConfig):
    from advseg.cli.common import run_verb

    return run_verb("advseg.cli.eval:evaluate", cfg)


if __name__ == "__main__":
    main()
