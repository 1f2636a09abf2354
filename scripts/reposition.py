"""Table II on simulated trajectories: python scripts/reposition.py [noise.*=...] [ckpt_path=CKPT]"""

import sys

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../configs", config_name="reposition", version_base="1.3")
def main(cfg: DictConfig) -> None:
    from advseg.cli.reposition import run_reposition

    try:
        run_reposition(cfg)
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
