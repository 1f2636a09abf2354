"""Quickstart demo: python scripts/demo.py paths.output_dir=outputs/quickstart [training overrides]"""

from advseg.cli.console import run

if __name__ == "__main__":
    run("demo")
