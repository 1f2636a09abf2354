"""Validate a dataset folder: python scripts/check_data.py root=DIR"""

from advseg.cli.entry import main

if __name__ == "__main__":
    main("check_data", "advseg.cli.check_data:check_data")
