"""Table II on simulated trajectories: python scripts/reposition.py [noise.*=...] [ckpt_path=CKPT]"""

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../configs", config_name="reposition", version_base="1.3")
def main(cfg: DictConfig):
    from advseg.cli.common import run_verb

    return run_verb("advseg.cli.reposition:run_reposition", cfg)


if __name__ == "__main__":
    main()
