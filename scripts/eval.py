"""Evaluate a checkpoint or predicted masks: python scripts/eval.py ckpt_path=... data.root=DIR"""

from advseg.cli.entry import main

if __name__ == "__main__":
    main("eval", "advseg.evaluation:evaluate")
