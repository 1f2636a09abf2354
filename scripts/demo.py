"""Quickstart demo: python scripts/demo.py paths.output_dir=outputs/quickstart [training overrides]"""

from advseg.cli.entry import main

if __name__ == "__main__":
    main("demo", "advseg.cli.demo:demo")
