"""Run the misalignment monitor over a sweep: python scripts/monitor.py [source=folder folder=DIR]"""

from advseg.cli.entry import main

if __name__ == "__main__":
    main("monitor", "advseg.cli.monitor:run_monitor")
