"""Table II on simulated trajectories: python scripts/reposition.py [noise.*=...] [ckpt_path=CKPT]"""

from advseg.cli.entry import main

if __name__ == "__main__":
    main("reposition", "advseg.cli.reposition:run_reposition")
