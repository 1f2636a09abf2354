"""Run an ablation suite: python scripts/ablate.py suite=table1_quick [train overrides]"""

from advseg.cli.entry import main

if __name__ == "__main__":
    main("ablate", "advseg.cli.ablate:ablate")
