"""Run the misalignment monitor over a sweep: python scripts/monitor.py [source=folder folder=DIR]"""

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../configs", config_name="monitor", version_base="1.3")
def main(cfg: DictConfig):
    from advseg.cli.common import run_verb

    return run_verb("advseg.cli.monitor:run_monitor", cfg)


if __name__ == "__main__":
    main()
