"""Tables from run folders: python scripts/report.py runs=DIR [baseline=NAME]"""

from advseg.cli.console import run

if __name__ == "__main__":
    run("report")
