"""Recordings and annotations -> the AdvSeg dataset folder format (``scripts/import_data.py``).

One call imports a file or a folder of recordings (``format=dicom|video|folder``). Frames are named
``<recording>_f<index>`` (a PNG folder keeps its file names), ``sweep`` is the recording and
``frame`` its index. Every problem (file, frame, reason) is collected; if there is any, nothing
is written: frames are staged and moved into place only when all is well.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ...config import ConfigError, check_number, to_plain
from ..crop import CropBox, find_imaging_region
from ..format import DatasetError, ImportedFrame, write_dataset
from .annotations import FORMATS, parse_annotations, rasterise
from .sources import (
    Recording,
    SourceError,
    find_recordings,
    open_recording,
    recording_spacing,
    selected,
)

CROPS = ("region", "auto", "none")
UNANNOTATED = ("skip", "negative")


def _frame_id(rec: Recording, index: int, name: str | None) -> str:
    return Path(name).stem if rec.kind == "folder" and name else f"{rec.path.stem}_f{index:05d}"


def _crop(cfg_crop: str, rec: Recording, image: np.ndarray) -> CropBox:
    if cfg_crop == "region" and rec.crop is not None:
        return rec.crop
    if cfg_crop == "auto":
        return find_imaging_region(image)
    return CropBox.whole(image.shape)


@dataclass
class ImportRequest:
    """What ``scripts/import_data.py`` imports (the fields of ``configs/import_data.yaml``)."""

    src: str | Path
    out: str | Path
    format: str = "dicom"  # dicom | video | folder (PNG frames)
    annotations: str | Path | None = None  # CVAT XML, COCO JSON, LabelMe JSON (file or folder) or a lines CSV
    annotation_format: str = "cvat_xml"
    unannotated: str = "skip"  # skip | negative
    needle_width_mm: float = 1.3
    pixel_spacing_mm: list[float] | None = None  # [row_mm, col_mm]; DICOM carries its own
    crop: str = "region"  # region | auto | none
    stride: int = 1
    start_s: float | None = None
    end_s: float | None = None
    name: str | None = None
    overwrite: bool = False

    @classmethod
    def from_config(cls, cfg) -> "ImportRequest":
        return cls(**{f.name: to_plain(cfg.get(f.name)) for f in fields(cls) if f.name in cfg})


def import_recordings(cfg: ImportRequest) -> Path:
    """Import ``cfg.src`` into ``cfg.out``; returns the dataset folder."""
    kind, out = str(cfg.format), Path(cfg.out)
    if cfg.crop not in CROPS:
        raise ConfigError(f"crop={cfg.crop!r}: must be one of {CROPS}")
    if cfg.unannotated not in UNANNOTATED:
        raise ConfigError(f"unannotated={cfg.unannotated!r}: must be one of {UNANNOTATED}")
    check_number("stride", cfg.stride, low=1, integer=True)
    check_number("needle_width_mm", cfg.needle_width_mm, low=0.0, low_open=True)
    problems: list[str] = []
    recs = []
    for p in find_recordings(cfg.src, kind):
        try:
            recs.append(open_recording(p, kind))
        except SourceError as e:
            problems.append(str(e))
    ann = None
    if cfg.annotations:
        if cfg.annotation_format not in FORMATS:
            raise ConfigError(f"annotation_format={cfg.annotation_format!r}: must be one of {list(FORMATS)}")
        ann = parse_annotations(cfg.annotations, str(cfg.annotation_format), problems)
    by_stem: dict[str, list[str]] = {}
    for r in recs:
        by_stem.setdefault(r.path.stem, []).append(r.path.name)
    problems += [f"{' and '.join(names)} would write frames of the same names ({stem}_...); rename one"
                 for stem, names in by_stem.items() if len(names) > 1]
    if problems:
        raise DatasetError(Path(cfg.src), problems, what="import source")
    spacing = recording_spacing(cfg.pixel_spacing_mm, recs)
    width_px = float(cfg.needle_width_mm) / (0.5 * (spacing[0] + spacing[1]))
    used: set[str] = set()

    def shapes_for(fid: str, rec: Recording, index: int):
        if ann is None:
            return None
        if fid in ann:
            used.add(fid)
            return ann[fid]
        if len(recs) == 1:  # tools name a recording's frames frame_000012, 000012, ...
            for key in ann:
                m = re.search(r"(\d+)$", key)
                if m and int(m.group(1)) == index and key not in used:
                    used.add(key)
                    return ann[key]
        return None

    def frames():
        for rec in recs:
            try:
                for fr in rec.frames():
                    fid = _frame_id(rec, fr.index, fr.name)
                    shapes = shapes_for(fid, rec, fr.index)  # also for frames left out: their annotations exist
                    if not selected(fr, int(cfg.stride), cfg.start_s, cfg.end_s):
                        continue
                    if shapes is None and ann is not None and cfg.unannotated == "skip":
                        continue
                    try:
                        full = rasterise(shapes or [], fr.image.shape, width_px)
                    except ValueError as e:
                        problems.append(f"{rec.path}: frame {fr.index}: {e}")
                        continue
                    box = _crop(str(cfg.crop), rec, fr.image)
                    rec_row = {"sweep": rec.path.stem, "frame": fr.index, "source": rec.path.name,
                               "has_needle": bool(full.any()), "annotated": shapes is not None,
                               "crop": f"{box.top} {box.left} {box.height} {box.width}",
                               "full_shape": f"{fr.image.shape[0]} {fr.image.shape[1]}"}
                    if fr.time_s is not None:
                        rec_row["time_s"] = round(fr.time_s, 6)
                    yield fid, ImportedFrame(box.crop(fr.image).copy(), box.crop(full).copy(), rec_row)
            except SourceError as e:
                problems.append(str(e))
        if ann is not None:
            unused = sorted(set(ann) - used - {k for k, v in ann.items() if not v})
            problems.extend(f"{cfg.annotations}: annotation for image '{k}' matches no imported frame" for k in unused)
        if problems:  # raised inside write_dataset's loop: the staging folder is removed, nothing moves
            raise DatasetError(Path(cfg.src), problems, what="import source")

    info = {"name": str(cfg.name or Path(cfg.src).stem), "pixel_spacing_mm": list(spacing),
            "description": f"imported from {kind} by scripts/import_data.py",
            "importer": {"format": kind, "sources": [r.path.name for r in recs], "stride": int(cfg.stride),
                         "annotations": Path(cfg.annotations).name if cfg.annotations else None,
                         "annotation_format": str(cfg.annotation_format) if cfg.annotations else None,
                         "needle_width_mm": float(cfg.needle_width_mm), "unannotated": str(cfg.unannotated),
                         "crop": str(cfg.crop)}}
    write_dataset(out, frames(), info, overwrite=bool(cfg.overwrite))
    return out
