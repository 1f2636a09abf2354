"""Run an ablation suite: python scripts/ablate.py suite=table1_quick [train overrides]"""

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../configs", config_name="ablate", version_base="1.3")
def main(cfg: DictConfig):
    from advseg.cli.common import run_verb

    return run_verb("advseg.cli.ablate:ablate", cfg)


if __name__ == "__main__":
    main()
