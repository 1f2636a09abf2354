"""Built-in B-mode ultrasound needle simulator (3-D scene, any probe pose)."""

from ..transforms import ImageGrid
from .config import SimConfig
from .render import Frame, Renderer, beam_width, elevation_weight
from .scene import Scene, SceneNeedle, sample_scene
from .sweeps import (
    misaligned_pose,
    plan_insertion,
    plan_transverse,
    render_sweep,
    simulate_dataset,
)

__all__ = [
    "SimConfig", "Frame", "ImageGrid", "Renderer", "beam_width", "elevation_weight", "SceneNeedle", "Scene",
    "sample_scene", "misaligned_pose", "plan_insertion", "plan_transverse", "render_sweep", "simulate_dataset",
]
