"""Grad-CAM grids: python scripts/gradcam.py ckpts=[A.ckpt,B.ckpt] data.root=DIR"""

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../configs", config_name="gradcam", version_base="1.3")
def main(cfg: DictConfig):
    from advseg.cli.common import run_verb

    return run_verb("advseg.cli.gradcam:run_gradcam", cfg)


if __name__ == "__main__":
    main()
