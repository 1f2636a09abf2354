"""Masked-image pretraining of the generator on unlabelled frames: python scripts/pretrain.py data.root=DIR"""

from advseg.cli.console import run

if __name__ == "__main__":
    run("pretrain")
