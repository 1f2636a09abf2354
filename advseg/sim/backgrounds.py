"""Needle-free real B-mode frames used as the tissue of composite scenes.

The vendored library (``advseg/assets/backgrounds/<source>/``, licences and attribution in each
folder, file lists in ``sources.json``) or a user's folder (``sim.background.root=DIR``). Every
frame is validated (readable, grayscale, large enough) and cropped to its imaging field; a
source's optional ``masks/`` mark real bright structures (aponeuroses) that stay label 0.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from ..data.crop import CROP_MODES, CropBox, find_imaging_region
from ..data.format import DatasetError, frame_folder, is_colour, read_png
from .config import BackgroundConfig
from .speckle import psf_fwhm_px

LIBRARY = Path(__file__).resolve().parents[1] / "assets" / "backgrounds"
SPLITS = ("train", "held_out", "all")


@dataclass
class Background:
    """One needle-free frame, cropped to its imaging field."""

    image: np.ndarray  # uint8, the field only
    hard_negative: np.ndarray | None  # bool, same shape: real bright lines that are not a needle
    source: str
    name: str
    crop: CropBox  # where the field lies in the original file

    @property
    def key(self) -> str:
        return f"{self.source}/{self.name}"

    @cached_property
    def psf_fwhm_px(self) -> tuple[float, float]:
        """Axial and lateral PSF width (px of ``image``) that matches this frame's speckle grain."""
        return psf_fwhm_px(self.image)


def library_sources() -> dict[str, dict]:
    """The vendored sources and their metadata (licence, scanner, train / held-out files)."""
    return json.loads((LIBRARY / "sources.json").read_text())


def _as_gray(img: np.ndarray, path: Path, problems: list[str]) -> np.ndarray | None:
    """8-bit grayscale; a colour file (channels that differ) is a problem, not silently converted."""
    if is_colour(img):
        problems.append(f"{path}: colour image ({img.shape[2]} channels that differ); backgrounds are grayscale "
                        "B-mode frames")
        return None
    if img.ndim == 3:
        img = img[..., 0]
    if img.dtype == np.uint16:
        img = (img // 257).astype(np.uint8)
    return img


def _load_one(path: Path, mask_path: Path | None, source: str, cfg: BackgroundConfig,
              problems: list[str]) -> Background | None:
    try:
        raw = read_png(path)
    except ValueError as e:
        problems.append(str(e))
        return None
    img = _as_gray(raw, path, problems)
    if img is None:
        return None
    box = find_imaging_region(img) if cfg.crop == "auto" else CropBox.whole(img.shape)
    if min(box.height, box.width) < cfg.min_size:
        problems.append(f"{path}: imaging field {box.height} x {box.width} px is smaller than "
                        f"sim.background.min_size={cfg.min_size}")
        return None
    hard = None
    if mask_path is not None and mask_path.is_file():
        try:
            m = read_png(mask_path)
        except ValueError as e:
            problems.append(str(e))
            return None
        m = m if m.ndim == 2 else m[..., 0]
        if m.shape != img.shape:
            problems.append(f"{mask_path}: size {m.shape} differs from its image {img.shape}")
            return None
        hard = box.crop(m > 0)
    return Background(np.ascontiguousarray(box.crop(img)), hard, source, path.name, box)


def _library_files(cfg: BackgroundConfig) -> list[tuple[str, Path, Path | None]]:
    known = library_sources()
    unknown = [s for s in cfg.sources if s not in known]
    if unknown:
        raise ValueError(f"sim.background.sources: unknown source(s) {unknown}; the library has {sorted(known)}")
    out = []
    for src in cfg.sources:
        names = known[src]["train"] + known[src]["held_out"] if cfg.split == "all" else known[src][cfg.split]
        for n in names:
            out.append((src, LIBRARY / src / "images" / n, LIBRARY / src / "masks" / n))
    return out


def _folder_files(root: Path) -> list[tuple[str, Path, Path | None]]:
    """Frames of a user folder: ``root/*.png`` or ``root/images/*.png`` (+ optional ``root/masks/``)."""
    if not root.is_dir():
        raise FileNotFoundError(f"sim.background.root={root}: no such folder")
    _, files = frame_folder(root)
    masks = root / "masks"
    return [(root.name, p, masks / p.name if masks.is_dir() else None) for p in files]


def load_backgrounds(cfg: BackgroundConfig) -> list[Background]:
    """Every background the config selects, validated; all faulty files are named in one error."""
    if cfg.crop not in CROP_MODES:
        raise ValueError(f"sim.background.crop={cfg.crop!r}: must be one of {list(CROP_MODES)}")
    if cfg.split not in SPLITS:
        raise ValueError(f"sim.background.split={cfg.split!r}: must be one of {list(SPLITS)}")
    root = Path(cfg.root) if cfg.root else None
    files = _folder_files(root) if root is not None else _library_files(cfg)
    where = root if root is not None else LIBRARY
    if not files:
        raise DatasetError(where, [f"{where}: no PNG frames found"], what="background folder")
    problems: list[str] = []
    out = [b for b in (_load_one(p, m, s, cfg, problems) for s, p, m in files) if b is not None]
    if problems:
        raise DatasetError(where, problems, what="background folder")
    return out
