"""Evaluate a checkpoint or predicted masks: python scripts/eval.py ckpt_path=... data.root=DIR"""

from advseg.cli.console import run

if __name__ == "__main__":
    run("eval")
