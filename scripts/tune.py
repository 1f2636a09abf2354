"""Optuna study over training runs: python scripts/tune.py hparams_search=paper experiment=quickstart n_trials=20"""

from advseg.cli.console import run

if __name__ == "__main__":
    run("tune")
