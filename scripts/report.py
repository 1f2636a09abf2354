"""Tables from run folders: python scripts/report.py runs=DIR [baseline=NAME]"""

from advseg.cli.entry import main

if __name__ == "__main__":
    main("report", "advseg.cli.ablate:report")
