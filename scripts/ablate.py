"""Run an ablation suite: python scripts/ablate.py suite=table1_quick [train overrides]"""

from advseg.cli.console import run

if __name__ == "__main__":
    run("ablate")
