"""Train AdvSeg-Net (both phases): python scripts/train.py experiment=quickstart key=value ..."""

from advseg.cli.entry import main

if __name__ == "__main__":
    main("train", "advseg.training.run:train")
