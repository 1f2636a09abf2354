"""Built-in B-mode ultrasound needle simulator (3-D scene, any probe pose)."""

from ..transforms import ImageGrid, misaligned_pose
from .backgrounds import Background, load_backgrounds
from .composite import composite_frame
from .config import BackgroundConfig, SimConfig
from .render import Frame, Renderer, beam_width, elevation_weight
from .scene import Scene, SceneNeedle, sample_scene
from .sweeps import (
    plan_insertion,
    plan_transverse,
    render_sweep,
    simulate_dataset,
    simulate_spec,
)

__all__ = [
    "Background", "BackgroundConfig", "composite_frame", "load_backgrounds", "SimConfig", "Frame", "ImageGrid", "Renderer", "beam_width", "elevation_weight", "SceneNeedle", "Scene",
    "sample_scene", "misaligned_pose", "plan_insertion", "plan_transverse", "render_sweep", "simulate_dataset", "simulate_spec",
]
