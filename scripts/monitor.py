"""Run the misalignment monitor over a sweep: python scripts/monitor.py [source=folder folder=DIR]"""

import sys

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../configs", config_name="monitor", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from advseg.cli.monitor import run_monitor

    try:
        run_monitor(cfg)
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
