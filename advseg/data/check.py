"""Validate a dataset folder and summarise it; every problem is reported with its file, all at once."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .format import (
    IMAGE_DIR,
    INFO_FILE,
    LOOKALIKE_DIR,
    MANIFEST_FILE,
    MASK_DIR,
    DatasetError,
    DatasetInfo,
    is_colour,
    list_stems,
    parse_info,
    read_manifest,
    read_png,
)


@dataclass
class CheckReport:
    root: Path
    problems: list[str] = field(default_factory=list)
    summary: dict = field(default_factory=dict)
    info: DatasetInfo | None = None

    @property
    def ok(self) -> bool:
        return not self.problems

    def raise_if_failed(self) -> None:
        if self.problems:
            raise DatasetError(self.root, self.problems)

    def format_summary(self) -> str:
        s = self.summary
        lines = [f"dataset: {self.root}"]
        for key in ("name", "n_images", "n_sweeps", "image_sizes", "pixel_spacing_mm", "frames_with_needle",
                    "needle_pixel_fraction", "class_imbalance"):
            if key in s:
                lines.append(f"  {key:<22} {s[key]}")
        lines.append(f"  {'status':<22} {'OK' if self.ok else f'{len(self.problems)} problem(s)'}")
        lines.extend(f"  - {p}" for p in self.problems)
        return "\n".join(lines)


def _check_pair(img_path: Path, mask_path: Path, problems: list[str]):
    """Read one image/mask pair; returns the mask's needle pixel count and image size, or None."""
    try:
        img = read_png(img_path)
    except ValueError as e:
        problems.append(str(e))
        img = None
    try:
        mask = read_png(mask_path)
    except ValueError as e:
        problems.append(str(e))
        mask = None
    if img is not None and img.ndim == 3 and img.shape[2] > 1:
        problems.append(f"{img_path}: colour image with {img.shape[2]} channels (grayscale required)" if is_colour(img)
                        else f"{img_path}: grey frame stored with {img.shape[2]} equal channels; the format stores "
                             "one channel (re-save it as grayscale, or import it with scripts/import_data.py)")
        img = None
    if img is None or mask is None:
        return None
    if not _mask_ok(mask, mask_path, img_path, img.shape[:2], "mask", problems):
        return None
    return int(np.count_nonzero(mask)), img.shape[:2]


def _mask_ok(mask: np.ndarray, path: Path, img_path: Path, shape: tuple[int, int], kind: str,
             problems: list[str]) -> bool:
    """One channel, the image's size, 0 and at most one positive value; else a problem naming ``path``."""
    if mask.ndim == 3:
        problems.append(f"{path}: {kind} has {mask.shape[2]} channels (single channel required)")
        return False
    if tuple(shape) != mask.shape[:2]:
        problems.append(f"{path}: size {mask.shape[:2]} differs from image {img_path.name} {tuple(shape)}")
        return False
    values = np.unique(mask)
    if len(values) > 2 or (len(values) == 2 and values[0] != 0):
        shown = ", ".join(str(v) for v in values[:6]) + (" ..." if len(values) > 6 else "")
        problems.append(f"{path}: {kind} has {len(values)} values ({shown}); expected 0 and one positive value")
        return False
    return True


def check_dataset(root: str | Path) -> CheckReport:
    """Run every check on a dataset folder (see :mod:`advseg.data.format`)."""
    root = Path(root)
    rep = CheckReport(root)
    p = rep.problems
    if not root.is_dir():
        p.append(f"{root}: not a folder")
        return rep
    try:
        rep.info = parse_info(root / INFO_FILE)
    except DatasetError as e:
        p.extend(e.problems)
    for sub in (IMAGE_DIR, MASK_DIR):
        if not (root / sub).is_dir():
            p.append(f"{root / sub}: missing folder")
    images, masks = list_stems(root / IMAGE_DIR), list_stems(root / MASK_DIR)
    if not images and (root / IMAGE_DIR).is_dir():
        p.append(f"{root / IMAGE_DIR}: empty folder (no .png images)")
    for stem in sorted(set(images) - set(masks)):
        p.append(f"{images[stem]}: image without a mask (expected {root / MASK_DIR / (stem + '.png')})")
    for stem in sorted(set(masks) - set(images)):
        p.append(f"{masks[stem]}: mask without an image")

    sizes: Counter = Counter()
    shapes: dict[str, tuple[int, int]] = {}
    needle_px, total_px, with_needle = 0, 0, 0
    for stem in sorted(set(images) & set(masks)):
        res = _check_pair(images[stem], masks[stem], p)
        if res is None:
            continue
        n, shape = res
        shapes[stem] = shape
        sizes[f"{shape[0]}x{shape[1]}"] += 1
        needle_px += n
        total_px += shape[0] * shape[1]
        with_needle += n > 0

    _check_lookalikes(root, images, shapes, p)
    sweeps = _check_manifest(root, set(images), p)
    frac = needle_px / total_px if total_px else 0.0
    rep.summary = {
        "name": rep.info.name if rep.info else "",
        "n_images": len(images),
        "n_sweeps": len(sweeps) if sweeps is not None else len(images),
        "image_sizes": dict(sizes),
        "pixel_spacing_mm": list(rep.info.pixel_spacing_mm) if rep.info else None,
        "frames_with_needle": with_needle,
        "needle_pixel_fraction": round(frac, 6),
        "class_imbalance": f"1:{(1 - frac) / frac:.0f}" if frac > 0 else "no needle pixels",
    }
    return rep


def _check_lookalikes(root: Path, images: dict[str, Path], shapes: dict[str, tuple[int, int]],
                      problems: list[str]) -> None:
    """Optional ``lookalikes/<id>.png``, checked as masks against their image (``shapes``: the valid pairs')."""
    for stem, path in sorted(list_stems(root / LOOKALIKE_DIR).items()):
        if stem not in images:
            problems.append(f"{path}: look-alike mask without an image")
            continue
        if stem not in shapes:  # its image or needle mask is already reported
            continue
        try:
            look = read_png(path)
        except ValueError as e:
            problems.append(str(e))
            continue
        _mask_ok(look, path, images[stem], shapes[stem], "look-alike mask", problems)


def _check_manifest(root: Path, ids: set[str], problems: list[str]) -> set[str] | None:
    try:
        rows = read_manifest(root)
    except Exception as e:  # csv errors on a damaged file
        problems.append(f"{root / MANIFEST_FILE}: unreadable ({e})")
        return None
    if rows is None:
        return None
    path = root / MANIFEST_FILE
    if rows and not {"id", "sweep", "frame"} <= set(rows[0]):
        problems.append(f"{path}: needs columns id, sweep, frame; has {sorted(rows[0])}")
        return None
    seen = set()
    for i, r in enumerate(rows, start=2):
        if r["id"] in seen:
            problems.append(f"{path}: line {i}: duplicate id '{r['id']}'")
        seen.add(r["id"])
        if r["id"] not in ids:
            problems.append(f"{path}: line {i}: id '{r['id']}' has no image")
        try:
            int(r["frame"])
        except (TypeError, ValueError):
            problems.append(f"{path}: line {i}: frame '{r['frame']}' is not an integer")
    for stem in sorted(ids - seen):
        problems.append(f"{path}: no row for image '{stem}'")
    return {r["sweep"] for r in rows}
