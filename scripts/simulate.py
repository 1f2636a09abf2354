"""Simulate a B-mode needle dataset: python scripts/simulate.py out=DIR n_sweeps=N ..."""

from advseg.cli.console import run

if __name__ == "__main__":
    run("simulate")
