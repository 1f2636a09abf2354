"""Grad-CAM grids: python scripts/gradcam.py ckpts=[A.ckpt,B.ckpt] data.root=DIR"""

from advseg.cli.entry import main

if __name__ == "__main__":
    main("gradcam", "advseg.cli.gradcam:run_gradcam")
