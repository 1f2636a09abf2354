"""Validate a dataset folder: python scripts/check_data.py root=DIR"""

from advseg.cli.console import run

if __name__ == "__main__":
    run("check_data")
