"""Structured configs of the simulated repositioning trials: ``noise=``, ``search=`` and ``trial=``.

Apart from :mod:`advseg.robot.trial` so that registering them (every verb does) loads no renderer.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from ..config import config_node


@config_node("noise")
@dataclass
class NoiseConfig:
    """Noise sources of a simulated trial (the structured config ``noise=default``)."""

    tracking_mm: float = 0.1
    tracking_deg: float = 0.1
    calibration_mm: float = 0.2
    calibration_deg: float = 0.2
    latency_ms: float = 10.0
    segmentation_jitter_mm: float = 0.2
    outlier_rate: float = 0.05
    dropout_rate: float = 0.05
    deformation_per_mm: float = 0.03
    drag_rotation_per_deg: float = 0.0  # needle turns with the tissue: deg (1 sigma) per deg of probe rotation
    bend_mm: float = 0.0       # tip deflection at 50 mm inserted length (cantilever, grows as length^3)
    compression: float = 0.0   # axial strain of the tissue under the probe during the transverse search


@config_node("search")
@dataclass
class SearchConfig:
    """Transverse search: probe turned by ``turn_deg``, ``range_mm`` along its short axis in ``step_mm`` steps."""

    turn_deg: float = 90.0
    # 40 mm (81 frames, 4 s at 10 mm/s): a network's misses over part of the shaft (a fascia beside it, a faint
    # stretch) still leave enough crossings and lever arm; at 20 mm two runs of the quickstart recipe restored
    # 41 and 38 of 45 trials, at 40 mm 44 and 43 (experiments/table2_network/seeds.md)
    range_mm: float = 40.0
    step_mm: float = 0.5
    speed_mm_s: float = 10.0
    correction: str = "centre"  # centre (the paper's slice-thickness correction) | top
    dbscan_eps_mm: float = 3.0  # up to 5 missed frames at 0.5 mm steps (a network's misses) stay one cluster
    dbscan_min_samples: int = 3
    ransac_residual_mm: float = 0.6
    ransac_max_trials: int = 1000
    min_points: int = 5
    short_line_max_mm: Optional[float] = 6.0  # longer segmented parts are layers seen side-on, not the crossing


@config_node("trial")
@dataclass
class TrialConfig:
    """Trial layout (the structured config ``trial=default``)."""

    image_size: Optional[tuple[int, int]] = None  # rendered frames; None: the model's input size (256 x 256 without one)
    insertion_angle_deg: tuple[float, float] = (15.0, 40.0)
    monitor_frames: int = 8  # in-plane frames fed to the monitor before the misalignment
    success_fraction: float = 0.3  # visible again: at least this share of the in-plane visible length
    footprint_half_mm: float = 25.65
