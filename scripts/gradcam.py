"""Grad-CAM grids: python scripts/gradcam.py ckpts=[A.ckpt,B.ckpt] data.root=DIR"""

from advseg.cli.console import run

if __name__ == "__main__":
    run("gradcam")
