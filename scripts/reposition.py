"""Table II on simulated trajectories: python scripts/reposition.py [noise.*=...] [ckpt_path=CKPT]"""

from advseg.cli.console import run

if __name__ == "__main__":
    run("reposition")
