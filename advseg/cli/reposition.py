"""``scripts/reposition.py``: the paper's Table II on simulated trajectories (:func:`advseg.robot.study.run_study`)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from ..config import to_dict
from ..robot.study import StudyGrid, run_study
from ..robot.trial import NoiseConfig, SearchConfig, TrialConfig
from ..sim import SimConfig

SEGMENTATION = ("network", "ground_truth")
GROUND_TRUTH_IMAGE_SIZE = (256, 256)  # trial.image_size=null with ground-truth masks


def segmentation_source(cfg: DictConfig) -> str | None:
    """The model that segments the transverse frames (``segmentation=network``), or None for ground truth.

    ``model=`` or ``ckpt_path=`` when given, else make demo's best checkpoint (``demo_ckpt``).
    """
    mode = cfg.get("segmentation", "network")
    if mode not in SEGMENTATION:
        raise ValueError(f"segmentation={mode!r}: must be one of {list(SEGMENTATION)}")
    if cfg.get("ckpt_path") and cfg.get("model"):
        raise ValueError("give one of ckpt_path=RUN/checkpoints/best.ckpt or model=EXPORT/model.json, not both")
    given = cfg.get("model") or cfg.get("ckpt_path")
    if mode == "ground_truth":
        if given:
            raise ValueError(f"segmentation=ground_truth does not use a model; drop {'model' if cfg.get('model') else 'ckpt_path'}="
                             f"{given} or use segmentation=network")
        return None
    if given:
        return str(given)
    demo = Path(str(cfg.demo_ckpt))
    if not demo.exists():
        raise FileNotFoundError(f"demo_ckpt={demo}: no model to segment the transverse frames; run `make demo`, give "
                                "ckpt_path=CKPT or model=EXPORT, or segmentation=ground_truth (masks + noise)")
    return str(demo)


def run_reposition(cfg: DictConfig) -> dict:
    """Table II: with a model (``ckpt_path=`` or ``model=``) segmenting the transverse frames, side by side
    with ground-truth masks + noise on the same trials (``compare_ground_truth``); else the latter alone."""
    trial = TrialConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in to_dict(cfg.trial).items()})
    calibration = to_dict(cfg.calibrate) if cfg.get("calibrate") and cfg.calibrate.enabled else None
    source, segment, size = segmentation_source(cfg), None, GROUND_TRUTH_IMAGE_SIZE
    if source is not None:
        from ..inference import SegmenterOptions

        which = "model" if cfg.get("model") else "ckpt_path"
        seg = SegmenterOptions.from_config(cfg, **{which: source}).without_adaptation().build()

        def segment(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            pred = seg.predict(image)
            return pred.mask, pred.prob

        size = seg.letterbox.size or size
    # Frames are rendered at the size the model takes (its training frames were simulated at that size):
    # a larger render shrunk by the letterbox has finer speckle than anything the model saw.
    trial = replace(trial, image_size=tuple(trial.image_size or size))
    grid = StudyGrid(tuple(cfg.grid.theta_deg), tuple(cfg.grid.dp_mm), int(cfg.grid.trials), int(cfg.seed))
    summary, text = run_study(
        Path(cfg.paths.output_dir), SimConfig.from_dict(to_dict(cfg.sim)), trial, SearchConfig(**to_dict(cfg.search)),
        NoiseConfig(**to_dict(cfg.noise)), grid, segment, str(source), bool(cfg.get("compare_ground_truth", True)),
        bool(cfg.get("figures", True)), bool(cfg.sensitivity.enabled), tuple(cfg.sensitivity.scales), calibration)
    print(text)
    return summary
