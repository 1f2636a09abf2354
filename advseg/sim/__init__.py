"""Built-in B-mode ultrasound needle simulator (3-D scene, any probe pose)."""

from ..lazy import lazy_exports

_EXPORTS = {
    "ImageGrid": "..transforms", "misaligned_pose": "..transforms", "Background": ".backgrounds",
    "load_backgrounds": ".backgrounds", "composite_frame": ".composite", "BackgroundConfig": ".config",
    "SimConfig": ".config", "Frame": ".render", "Renderer": ".render", "beam_width": ".render",
    "elevation_weight": ".render", "Scene": ".scene", "SceneNeedle": ".scene", "sample_scene": ".scene",
    "plan_insertion": ".sweeps", "plan_transverse": ".sweeps", "render_sweep": ".sweeps",
    "simulate_dataset": ".sweeps", "simulate_spec": ".sweeps",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
