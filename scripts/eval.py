"""Evaluate a checkpoint or a folder of predicted masks: python scripts/eval.py ckpt_path=... data.root=DIR"""

import sys

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../configs", config_name="eval", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from advseg.cli.eval import evaluate
    from advseg.data.format import DatasetError

    try:
        evaluate(cfg)
    except (DatasetError, ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
