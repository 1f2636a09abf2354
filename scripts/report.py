"""Tables from run folders: python scripts/report.py runs=DIR [baseline=NAME]"""

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../configs", config_name="report", version_base="1.3")
def main(cfg: DictConfig):
    from advseg.cli.common import run_verb

    return run_verb("advseg.cli.ablate:report", cfg)


if __name__ == "__main__":
    main()
