"""Simulator parameters, one dataclass per physical effect.

A field given as a two-element list ``[lo, hi]`` is a *range*: it is drawn uniformly once per
sweep (domain randomisation); a scalar is used as is. These dataclasses are the only copy of the defaults: ``SimConfig`` is registered as the structured
config ``sim=default``, so ``sim.<effect>.<field>=...`` overrides are checked against it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields, is_dataclass
from typing import Any, Optional, Sequence

import numpy as np

from ..config import ConfigError, config_node, is_number

Range = Any  # a scalar or ``[lo, hi]`` (OmegaConf types cannot express the union; checked in from_dict)


def draw(rng: np.random.Generator, spec: Range) -> float:
    """Draw a value from a scalar or a ``[lo, hi]`` range."""
    if isinstance(spec, (int, float)):
        return float(spec)
    lo, hi = spec
    return float(rng.uniform(lo, hi))


@dataclass
class ProbeConfig:
    """Linear probe and field of view (paper: 12L3, 51.3 mm footprint, 50 mm depth)."""

    width_mm: float = 51.3
    depth_mm: float = 50.0
    lens_offset_mm: float = 0.0
    center_frequency_mhz: float = 6.7


@dataclass
class ElevationConfig:
    """Elevational beam profile (slice thickness): FWHM ``W(z)`` of a two-way Gaussian profile."""

    focus_depth_mm: Range = field(default_factory=lambda: [18.0, 30.0])
    width_at_focus_mm: Range = field(default_factory=lambda: [0.8, 2.5])
    width_at_skin_mm: Range = field(default_factory=lambda: [2.5, 4.0])


@dataclass
class SpeckleConfig:
    """Speckle from a complex Gaussian scatterer field (Rayleigh envelope)."""

    decorrelation: float = 0.15  # fraction of fresh scatterers per frame of a static-probe sweep
    electronic_noise: float = 0.02  # complex receiver noise, before TGC, relative to tissue


@dataclass
class PSFConfig:
    """Separable Gaussian point-spread function; the lateral width is narrowest at the transmit focus."""

    axial_fwhm_mm: Range = field(default_factory=lambda: [0.25, 0.35])
    lateral_fwhm_focus_mm: Range = field(default_factory=lambda: [0.35, 0.45])
    lateral_fwhm_far_mm: Range = field(default_factory=lambda: [0.5, 0.7])


@dataclass
class AttenuationConfig:
    """Depth attenuation ``10^(-alpha f 2z / 20)`` and the time-gain compensation that undoes it."""

    alpha_db_cm_mhz: Range = field(default_factory=lambda: [0.4, 0.7])
    tgc_residual_db: Range = field(default_factory=lambda: [3.0, 6.0])  # peak of the smooth TGC error


@dataclass
class FocalZoneConfig:
    """Transmit focal zone: a brighter band around the focal depth."""

    depth_mm: Range = field(default_factory=lambda: [25.0, 32.0])
    gain_db: Range = field(default_factory=lambda: [1.0, 3.0])
    width_mm: float = 8.0


@dataclass
class LogCompressionConfig:
    """Log compression to 8 bits over a dynamic range; unit-echogenicity tissue maps to ``tissue_grey``."""

    dynamic_range_db: Range = field(default_factory=lambda: [50.0, 80.0])
    tissue_grey: Range = field(default_factory=lambda: [30.0, 55.0])


@dataclass
class TissueConfig:
    """Tissue layers separated by smooth boundaries, each layer with its own echogenicity."""

    n_layers: Any = field(default_factory=lambda: [3, 6])
    layer_contrast_db: float = 5.0  # std of the per-layer echogenicity offset
    boundary_tilt_deg: float = 12.0  # std of boundary tilt
    boundary_waviness_mm: Range = field(default_factory=lambda: [0.0, 1.5])
    near_field_clutter: Range = field(default_factory=lambda: [0.0, 1.5])  # bright band under the probe face


@dataclass
class FasciaConfig:
    """Specular fascia: thin, broken bright sheets, the main false positives of real images."""

    count: Any = field(default_factory=lambda: [2, 6])
    thickness_mm: Range = field(default_factory=lambda: [0.2, 0.8])
    length_mm: Range = field(default_factory=lambda: [10.0, 50.0])
    tilt_deg_std: float = 10.0
    amplitude: Range = field(default_factory=lambda: [8.0, 30.0])  # relative to unit tissue
    gap_fraction: Range = field(default_factory=lambda: [0.0, 0.35])
    needle_parallel_fraction: float = 0.3  # share of fascia tilted like the needle (hard negatives)
    # of those: laid alongside the shaft, near_needle_mm above or below it (needles are often advanced
    # along a fascial plane); across the needle its crossing then sits on or beside the fascia's line
    near_needle_fraction: float = 0.0
    near_needle_mm: Range = field(default_factory=lambda: [0.3, 3.0])


@dataclass
class HypoechoicConfig:
    """Hypoechoic regions: cysts (spheres) and vessels (tubes)."""

    count: Any = field(default_factory=lambda: [0, 3])
    radius_mm: Range = field(default_factory=lambda: [1.5, 6.0])
    echogenicity: Range = field(default_factory=lambda: [0.03, 0.3])
    vessel_fraction: float = 0.5
    posterior_enhancement: float = 0.3


@dataclass
class DistractorConfig:
    """Straight needle-like bright rods that are not the needle."""

    count: Any = field(default_factory=lambda: [0, 2])
    length_mm: Range = field(default_factory=lambda: [5.0, 15.0])
    diameter_mm: Range = field(default_factory=lambda: [0.3, 0.8])
    amplitude: Range = field(default_factory=lambda: [10.0, 30.0])


@dataclass
class NeedleSimConfig:
    """A straight steel needle: specular shaft, bright tip, comet-tail reverberation, acoustic shadow."""

    gauge: Any = field(default_factory=lambda: [18, 22])
    insertion_angle_deg: Range = field(default_factory=lambda: [10.0, 50.0])
    shaft_amplitude: Range = field(default_factory=lambda: [30.0, 80.0])  # at normal incidence, vs tissue
    shaft_min_fraction: Range = field(default_factory=lambda: [0.15, 0.45])  # s_min of S(beta)
    shaft_beta0_deg: Range = field(default_factory=lambda: [5.0, 10.0])
    tip_amplitude: Range = field(default_factory=lambda: [20.0, 50.0])
    reverb_ratio: Range = field(default_factory=lambda: [0.3, 0.6])
    reverb_count: int = 4
    shadow_factor: Range = field(default_factory=lambda: [0.3, 0.7])
    entry_margin_mm: Range = field(default_factory=lambda: [0.0, 10.0])  # skin entry beyond the footprint
    max_tip_depth_mm: Range = field(default_factory=lambda: [25.0, 45.0])
    entry_depth_mm: Range = 0.0  # depth at which the needle enters the side of the view (0: at the skin)


@dataclass
class InsertionSweepConfig:
    """Insertion mode: a static probe, the needle advancing frame by frame."""

    no_needle_fraction: float = 0.1  # sweeps with no needle at all
    pre_entry_frames: Range = field(default_factory=lambda: [0.0, 0.15])  # share of frames before the needle shows
    misaligned_fraction: float = 0.4  # sweeps whose probe is rotated / shifted off the needle plane
    misalign_deg: Range = field(default_factory=lambda: [0.0, 15.0])
    offset_mm: Range = field(default_factory=lambda: [0.0, 3.0])
    drift_fraction: float = 0.3  # of misaligned sweeps: misalignment grows during the sweep


@dataclass
class TransverseSweepConfig:
    """Transverse mode: the probe turned ~90 degrees, stepping across the fully inserted needle."""

    angle_deg: Range = field(default_factory=lambda: [75.0, 105.0])
    range_mm: Range = field(default_factory=lambda: [20.0, 40.0])


NEEDLE_PSFS = ("simulator", "speckle")
BLENDS = ("envelope", "max", "screen")


@dataclass
class BackgroundConfig:
    """Composite scenes: a real needle-free frame as the tissue, the simulated needle added to it.

    A background's pixel spacing is unknown, so the field's depth (hence the needle's apparent
    width) and the dynamic range used to undo its log compression are drawn per frame.
    """

    root: Optional[str] = None  # a folder of needle-free frames; None = the vendored library
    sources: list[str] = field(default_factory=lambda: ["timtrack_cc0", "usgra_ccby", "dltrack_apache"])
    split: str = "train"  # library files: train | held_out | all (a user folder: all)
    crop: str = "auto"  # auto: find the imaging field inside screen captures first; none: use whole frames
    min_size: int = 64  # smallest usable side (px) of a background's field
    dynamic_range_db: Range = field(default_factory=lambda: [50.0, 80.0])
    field_depth_mm: Range = field(default_factory=lambda: [25.0, 60.0])
    window_scale: Range = field(default_factory=lambda: [0.55, 1.0])  # random sub-window of the field
    needle_angle_deg: Range = field(default_factory=lambda: [5.0, 60.0])
    entry_depth_fraction: Range = field(default_factory=lambda: [0.0, 0.6])  # of the field depth
    needle_gain_db: Range = field(default_factory=lambda: [-10.0, 4.0])  # vs the simulated shaft amplitude
    out_of_plane_fraction: float = 0.3  # frames whose probe is rotated / shifted off the needle
    out_of_plane_deg: Range = field(default_factory=lambda: [1.0, 8.0])
    out_of_plane_mm: Range = field(default_factory=lambda: [0.0, 1.5])
    no_needle_fraction: float = 0.15  # frames that are the real background only (label 0 everywhere)
    hard_negative_fraction: float = 0.3  # with a hard-negative mask: needle laid near and parallel to it
    # of the needle frames not already out of plane: the probe turned across the needle (transverse.angle_deg),
    # the short line of its cross-section on real tissue (what the robot's transverse search sees)
    transverse_fraction: float = 0.0
    # How the needle looks on the tissue (defaults: the simulator's PSF, no gaps, envelope sum).
    needle_psf: str = "simulator"  # simulator | speckle: blurred with the background's own speckle-sized PSF
    shaft_gaps: Range = 0  # gaps in the shaft's echo per frame (e.g. [0, 3]); the mask keeps the whole shaft
    gap_mm: Range = field(default_factory=lambda: [1.0, 4.0])  # length of each gap along the shaft
    blend: list[str] = field(default_factory=lambda: ["envelope"])  # drawn per frame: envelope | max | screen
    # The tissue window turned by this angle (degrees, counter-clockwise as displayed; e.g. [-40, 40]) before the
    # needle is added, so that real bright layers also lie at needle-like angles, as negatives. 0: not turned.
    tissue_rotation_deg: Range = 0

    def __post_init__(self):
        if self.needle_psf not in NEEDLE_PSFS:
            raise ConfigError(f"sim.background.needle_psf={self.needle_psf!r}: must be one of {list(NEEDLE_PSFS)}")
        bad = [b for b in self.blend if b not in BLENDS]
        if bad or not self.blend:
            raise ConfigError(f"sim.background.blend={list(self.blend)!r}: must be a non-empty list of {list(BLENDS)}")


@config_node("sim")
@dataclass
class SimConfig:
    """All simulator parameters."""

    probe: ProbeConfig = field(default_factory=ProbeConfig)
    elevation: ElevationConfig = field(default_factory=ElevationConfig)
    speckle: SpeckleConfig = field(default_factory=SpeckleConfig)
    psf: PSFConfig = field(default_factory=PSFConfig)
    attenuation: AttenuationConfig = field(default_factory=AttenuationConfig)
    focal_zone: FocalZoneConfig = field(default_factory=FocalZoneConfig)
    log_compression: LogCompressionConfig = field(default_factory=LogCompressionConfig)
    tissue: TissueConfig = field(default_factory=TissueConfig)
    fascia: FasciaConfig = field(default_factory=FasciaConfig)
    hypoechoic: HypoechoicConfig = field(default_factory=HypoechoicConfig)
    distractors: DistractorConfig = field(default_factory=DistractorConfig)
    needle: NeedleSimConfig = field(default_factory=NeedleSimConfig)
    insertion: InsertionSweepConfig = field(default_factory=InsertionSweepConfig)
    transverse: TransverseSweepConfig = field(default_factory=TransverseSweepConfig)
    background: BackgroundConfig = field(default_factory=BackgroundConfig)

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> "SimConfig":
        """Build from a (possibly partial) nested mapping; unknown keys are an error naming the key."""
        return _from_dict(cls, d or {}, "sim")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _from_dict(cls, d: dict[str, Any], where: str):
    known = {f.name: f for f in fields(cls)}
    kwargs = {}
    for key, value in d.items():
        if key not in known:
            raise KeyError(f"unknown simulator parameter '{where}.{key}' (known: {sorted(known)})")
        default = getattr(cls(), key)
        if is_dataclass(default):
            kwargs[key] = _from_dict(type(default), dict(value), f"{where}.{key}")
        else:
            value = list(value) if isinstance(value, (list, tuple)) else value
            _check_like(f"{where}.{key}", value, default)
            kwargs[key] = value
    return cls(**kwargs)


def _check_like(key: str, value: Any, default: Any) -> None:
    """A numeric setting stays numeric: a finite scalar or a ``[lo, hi]`` range with lo <= hi."""
    if isinstance(default, str) or default is None:
        if value is not None and not isinstance(value, str):
            raise ConfigError(f"{key}={value!r}: must be a string")
        return
    if isinstance(default, list) and all(isinstance(v, str) for v in default):
        if not (isinstance(value, list) and value and all(isinstance(v, str) for v in value)):
            raise ConfigError(f"{key}={value!r}: must be a non-empty list of names")
        return
    if is_number(value, finite=True):
        return
    if (isinstance(value, list) and len(value) == 2 and all(is_number(v, finite=True) for v in value) and value[0] <= value[1]):
        return
    raise ConfigError(f"{key}={value!r}: must be a finite number or a range [lo, hi] with lo <= hi")


def draw_int(rng: np.random.Generator, spec: Sequence[int] | int) -> int:
    """Draw an integer from ``[lo, hi]`` inclusive, or return a scalar."""
    if isinstance(spec, int):
        return spec
    lo, hi = spec
    return int(rng.integers(lo, hi + 1))
