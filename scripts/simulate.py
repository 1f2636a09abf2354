"""Simulate a B-mode needle dataset: python scripts/simulate.py out=DIR n_sweeps=N ..."""

from advseg.cli.entry import main

if __name__ == "__main__":
    main("simulate", "advseg.cli.simulate:simulate")
