"""Run the misalignment monitor over a sweep: python scripts/monitor.py [source=folder folder=DIR]"""

from advseg.cli.console import run

if __name__ == "__main__":
    run("monitor")
