"""AdvSeg: needle segmentation in 2-D ultrasound (AdvSeg-Net) and robotic probe repositioning."""

__version__ = "0.1.0"
