"""The AdvSeg dataset folder format, shared by simulated and real data.

```
DIR/images/<id>.png     8- or 16-bit grayscale B-mode frames
DIR/masks/<id>.png      same names; 0 = background, any single positive value = needle
DIR/dataset.json        {"pixel_spacing_mm": [row, col], "name": ..., "description": ...}
DIR/manifest.csv        optional: id, sweep, frame (+ ground-truth columns for simulated data)
DIR/lookalikes/<id>.png optional, per frame: real needle-like lines that are not a needle (an auxiliary
                        training target, ``loss.lookalike``); a frame without a file has none known
```
Images and masks are paired by file stem, never by listing order.
"""

from __future__ import annotations

import csv
import glob
import json
import math
import os
import shutil
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import cv2
import numpy as np

from ..folders import missing_folders, remove_empty

IMAGE_DIR, MASK_DIR, INFO_FILE, MANIFEST_FILE = "images", "masks", "dataset.json", "manifest.csv"
LOOKALIKE_DIR = "lookalikes"
EXTENSIONS = (".png",)
DATASET_ITEMS = (IMAGE_DIR, MASK_DIR, INFO_FILE, MANIFEST_FILE, LOOKALIKE_DIR)


class DatasetError(ValueError):
    """A dataset (or background) folder that fails validation; ``problems`` lists every issue with its file."""

    def __init__(self, root: Path, problems: list[str], what: str = "dataset"):
        self.root, self.problems = Path(root), list(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{what} '{root}' has {len(self.problems)} problem(s):\n{lines}")


@dataclass
class DatasetInfo:
    """Contents of ``dataset.json``."""

    pixel_spacing_mm: tuple[float, float]
    name: str = ""
    description: str = ""
    extra: dict = field(default_factory=dict)


def refuse_evaluation_only(root: Path, key: str, info: DatasetInfo | None) -> None:
    """A folder marked ``evaluation_only`` (e.g. an outlined reference) is never trained on."""
    if info is not None and info.extra.get("evaluation_only"):
        raise ValueError(f"{key}={root}: {root / 'dataset.json'} marks it evaluation_only; it may be a test_root, "
                         "never training data")


def parse_info(path: Path) -> DatasetInfo:
    """Read and validate ``dataset.json``; errors name the file and the field."""
    try:
        raw = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise DatasetError(path.parent, [f"{path}: missing (needs at least pixel_spacing_mm)"]) from None
    except json.JSONDecodeError as e:
        raise DatasetError(path.parent, [f"{path}: malformed JSON ({e})"]) from None
    if not isinstance(raw, dict):
        raise DatasetError(path.parent, [f"{path}: top level must be an object"])
    sp = raw.get("pixel_spacing_mm")
    ok = isinstance(sp, list) and len(sp) == 2 and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0 for v in sp)
    if not ok:
        raise DatasetError(path.parent, [f"{path}: field 'pixel_spacing_mm' must be [row_mm, col_mm], finite and > 0, "
                                         f"got {sp!r}"])
    extra = {k: v for k, v in raw.items() if k not in ("pixel_spacing_mm", "name", "description")}
    return DatasetInfo((float(sp[0]), float(sp[1])), str(raw.get("name", "")), str(raw.get("description", "")), extra)


def is_frame_file(p: Path) -> bool:
    """The one rule for frame files, shared by the checker and every loader: a ``.png`` suffix in any case."""
    return p.suffix.lower() in EXTENSIONS and p.is_file()


def frame_folder(root: Path) -> tuple[Path, list[Path]]:
    """The frames of a plain folder of frames: ``root/images/`` when it exists, else ``root/``; sorted."""
    folder = root / IMAGE_DIR if (root / IMAGE_DIR).is_dir() else root
    return folder, sorted(p for p in folder.iterdir() if is_frame_file(p))


def list_stems(folder: Path) -> dict[str, Path]:
    """Map file stem -> path for the image files of a folder."""
    if not folder.is_dir():
        return {}
    return {p.stem: p for p in sorted(folder.iterdir()) if is_frame_file(p)}


def frame_file(folder: Path, stem: str) -> Path:
    """The frame file of ``stem`` in ``folder`` (``<stem>.png`` or another case of the suffix)."""
    p = Path(folder) / f"{stem}.png"
    if p.is_file():
        return p
    for q in sorted(Path(folder).glob(f"{glob.escape(stem)}.*")):
        if is_frame_file(q):
            return q
    return p


TEMPLATE_INFO = {"name": "", "description": "", "pixel_spacing_mm": [0.0, 0.0]}


def require_dataset(root: Path, key: str = "data.root") -> Path:
    """A folder the user named as real data must exist and hold ``dataset.json`` (nothing is simulated into it)."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(root, [f"{key}={root}: no such folder (for the built-in simulated data use data=sim)"])
    if not (root / INFO_FILE).is_file():
        hint = (f"write a template with `python scripts/check_data.py root={root} write_template=true`, then set its "
                f"pixel_spacing_mm" if (root / IMAGE_DIR).is_dir() else
                f"expected {IMAGE_DIR}/, {MASK_DIR}/ and {INFO_FILE} (see the README's dataset format)")
        raise DatasetError(root, [f"{key}={root}: no {INFO_FILE}; {hint}"])
    return root


def write_template(root: Path) -> Path:
    """Write a ``dataset.json`` template into a folder that has none; an existing file is never touched."""
    path = Path(root) / INFO_FILE
    if path.exists():
        raise FileExistsError(f"{path}: already exists; it is left as it is")
    if not Path(root).is_dir():
        raise FileNotFoundError(f"root={root}: no such folder")
    path.write_text(json.dumps(TEMPLATE_INFO, indent=2) + "\n")
    return path


def _writer_alive(folder: Path) -> bool:
    """Whether the process named in a ``.staging-<pid>-<hex>`` folder still runs (no pid: an old writer's)."""
    parts = folder.name.split("-")
    if len(parts) < 3 or not parts[1].isdigit():
        return False
    try:
        os.kill(int(parts[1]), 0)
    except PermissionError:  # another user's live process
        return True
    except (OverflowError, OSError):  # no such process (ProcessLookupError), or not a pid at all
        return False
    return True


def staging_name(prefix: str = ".staging") -> str:
    """A staging folder's name: the writer's pid (so another writer leaves it alone) and a random part."""
    return f"{prefix}-{os.getpid()}-{uuid.uuid4().hex[:8]}"


def clean_staging(out: Path) -> list[Path]:
    """Remove staging folders left by a killed writer (``.staging-*`` / ``.replaced-*``); a live
    writer's are left alone, so two writers into one folder do not destroy each other's work."""
    stale = [p for pat in (".staging-*", ".replaced-*") for p in Path(out).glob(pat)
             if p.is_dir() and not _writer_alive(p)]
    for p in stale:
        shutil.rmtree(p, ignore_errors=True)
    return stale


def read_png(path: Path) -> np.ndarray:
    """Decode a PNG as stored (8 or 16 bit, 1 to 4 channels); raise ``ValueError`` naming the file."""
    data = np.fromfile(str(path), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise ValueError(f"{path}: unreadable or truncated image")
    return img


def is_colour(img: np.ndarray) -> bool:
    """More than one channel, and the channels differ (a grey frame saved as RGB is not colour)."""
    if img.ndim != 3 or img.shape[2] == 1:
        return False
    c = img[..., :3]
    return not (np.array_equal(c[..., 0], c[..., 1]) and np.array_equal(c[..., 0], c[..., -1]))


def full_scale(dtype: np.dtype) -> float:
    """The grey level that means 1.0 for a frame of this type: 65535 for 16-bit frames, 255 otherwise."""
    return 65535.0 if dtype == np.uint16 else 255.0


def to_unit_float(img: np.ndarray) -> np.ndarray:
    """Grayscale 8/16-bit image -> float32 in [0, 1] by its bit depth."""
    return img.astype(np.float32) / full_scale(img.dtype)


def read_manifest(root: Path) -> list[dict[str, str]] | None:
    path = Path(root) / MANIFEST_FILE
    if not path.exists():
        return None
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


@dataclass
class ImportedFrame:
    """One frame for :func:`write_dataset`: image, boolean needle mask, its manifest columns and,
    where known, a boolean mask of needle-like lines that are not a needle (``lookalikes/``)."""

    image: np.ndarray
    mask: np.ndarray
    record: dict = field(default_factory=dict)
    lookalike: np.ndarray | None = None


def _encode_png(img: np.ndarray, name: str = "frame") -> bytes:
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    if not ok:
        raise ValueError(f"{name}: cannot be encoded as PNG (dtype {img.dtype}, shape {img.shape})")
    return buf.tobytes()


def write_dataset(out: Path, frames: Iterable[tuple[str, object]], info: dict, overwrite: bool = False) -> Path:
    """Write frames (``(id, Frame)`` pairs) and metadata into ``out``, atomically.

    Everything goes to a hidden staging folder inside ``out`` first and is moved into place only
    when complete; an existing dataset in ``out`` is refused unless ``overwrite`` is set.
    """
    out = Path(out)
    existing = [n for n in DATASET_ITEMS if (out / n).exists()]
    if existing and not overwrite:
        raise FileExistsError(f"{out} already holds a dataset ({', '.join(existing)}); pass overwrite=true to replace it")
    made = missing_folders(out)
    out.mkdir(parents=True, exist_ok=True)
    clean_staging(out)
    stage = out / staging_name()
    (stage / IMAGE_DIR).mkdir(parents=True)
    (stage / MASK_DIR).mkdir()
    done = False
    try:
        rows: list[dict] = []
        for fid, fr in frames:
            (stage / IMAGE_DIR / f"{fid}.png").write_bytes(_encode_png(fr.image, f"{IMAGE_DIR}/{fid}.png"))
            (stage / MASK_DIR / f"{fid}.png").write_bytes(_encode_png(fr.mask.astype(np.uint8) * 255, f"{MASK_DIR}/{fid}.png"))
            look = getattr(fr, "lookalike", None)
            if look is not None:
                (stage / LOOKALIKE_DIR).mkdir(exist_ok=True)
                (stage / LOOKALIKE_DIR / f"{fid}.png").write_bytes(
                    _encode_png(look.astype(np.uint8) * 255, f"{LOOKALIKE_DIR}/{fid}.png"))
            rows.append({"id": fid, **fr.record})
        keys = ["id", "sweep", "frame"] + sorted({k for r in rows for k in r} - {"id", "sweep", "frame"})
        with (stage / MANIFEST_FILE).open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys, restval="")
            w.writeheader()
            w.writerows(rows)
        info = dict(info, n_frames=len(rows))
        (stage / INFO_FILE).write_text(json.dumps(info, indent=2, sort_keys=True, default=float))
        trash = out / staging_name(".replaced")
        for name in existing:
            trash.mkdir(exist_ok=True)
            os.replace(out / name, trash / name)
        for name in DATASET_ITEMS:
            if (stage / name).exists():  # lookalikes/ only where a frame has one
                os.replace(stage / name, out / name)
        shutil.rmtree(trash, ignore_errors=True)
        done = True
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        if not done:  # a refused import leaves no empty folder behind
            remove_empty(made)
    return out
