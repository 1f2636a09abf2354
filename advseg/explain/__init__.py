"""Explanations: Grad-CAM of needle predictions."""
