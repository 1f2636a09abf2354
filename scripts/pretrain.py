"""Masked-image pretraining of the generator on unlabelled frames: python scripts/pretrain.py data.root=DIR"""

from advseg.cli.entry import main

if __name__ == "__main__":
    main("pretrain", "advseg.training.pretrain:pretrain")
