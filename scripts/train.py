"""Train AdvSeg-Net (both phases): python scripts/train.py experiment=quickstart key=value ..."""

from advseg.cli.console import run

if __name__ == "__main__":
    run("train")
