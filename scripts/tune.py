"""Optuna study over training runs: python scripts/tune.py hparams_search=paper experiment=quickstart n_trials=20"""

from advseg.cli.entry import main

if __name__ == "__main__":
    main("tune", "advseg.cli.tune:tune")
