"""Optuna hyperparameter studies over Hydra-composed training runs."""
