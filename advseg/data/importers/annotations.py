"""Needle annotations from labelling tools, rasterised to masks.

Formats: CVAT for images XML (``polygon``; ``polyline`` with an optional ``width`` attribute),
COCO JSON (polygons and RLE, compressed or not), LabelMe JSON (``polygon``, ``line``,
``linestrip``; one file or a folder of them) and a CSV of needle lines (``id,x0,y0,x1,y1[,width_px]``).
A line is the needle's axis: it becomes every pixel whose centre lies within half the needle's
width of the polyline. Every problem is collected with its file and image, never the first only.
"""

from __future__ import annotations

import csv
import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

FORMATS = ("cvat_xml", "coco_json", "labelme", "lines_csv")


@dataclass
class Shape:
    """One annotated needle: a filled polygon, a polyline of some width, or a decoded mask."""

    kind: str  # "polygon" | "line" | "mask"
    points: np.ndarray | None = None  # (N, 2) x, y in pixels
    width_px: float | None = None  # lines only; None = the importer's default needle width
    mask: np.ndarray | None = None  # kind "mask" (COCO RLE)


Annotations = dict[str, list[Shape]]  # image name stem -> shapes


def _points(text: str) -> np.ndarray:
    """CVAT ``"x,y;x,y"`` points."""
    return np.array([[float(v) for v in p.split(",")] for p in text.strip().split(";") if p], float)


def _add(out: Annotations, problems: list[str], where: str, image: str, shape: Shape) -> None:
    need = 3 if shape.kind == "polygon" else 2
    if shape.kind != "mask" and (shape.points is None or len(shape.points) < need):
        n = 0 if shape.points is None else len(shape.points)
        problems.append(f"{where}: image '{image}': {shape.kind} with {n} point(s) (needs at least {need})")
        return
    out.setdefault(Path(image).stem, []).append(shape)


def parse_cvat(path: Path, problems: list[str]) -> Annotations:
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        problems.append(f"{path}: malformed XML ({e})")
        return {}
    out: Annotations = {}
    for img in root.iter("image"):
        name = img.get("name", "")
        out.setdefault(Path(name).stem, [])
        for el in img:
            if el.tag not in ("polygon", "polyline"):
                continue
            try:
                pts = _points(el.get("points", ""))
            except ValueError:
                problems.append(f"{path}: image '{name}': unreadable points '{el.get('points')}'")
                continue
            width = None
            for attr in el.iter("attribute"):
                if attr.get("name") == "width" and attr.text:
                    width = float(attr.text)
            _add(out, problems, str(path), name, Shape("polygon" if el.tag == "polygon" else "line", pts, width))
    return out


def rle_decode(counts: list[int] | str, h: int, w: int) -> np.ndarray:
    """COCO RLE (uncompressed counts or the compressed string), column-major, to a boolean mask."""
    if isinstance(counts, str):
        counts = _rle_string_counts(counts)
    flat = np.zeros(h * w, bool)
    pos, value = 0, False
    for c in counts:
        flat[pos:pos + c] = value
        pos += c
        value = not value
    if pos != h * w:
        raise ValueError(f"RLE covers {pos} pixels, the image has {h * w}")
    return flat.reshape(w, h).T


def _rle_string_counts(s: str) -> list[int]:
    """Decode pycocotools' compressed RLE string (6 bits per char, offset 48, differential)."""
    counts: list[int] = []
    i = 0
    while i < len(s):
        x, k, more = 0, 0, True
        while more:
            c = ord(s[i]) - 48
            x |= (c & 0x1F) << (5 * k)
            more = bool(c & 0x20)
            i += 1
            k += 1
            if not more and (c & 0x10):
                x |= -1 << (5 * k)
        if len(counts) > 2:
            x += counts[-2]
        counts.append(x)
    return counts


def parse_coco(path: Path, problems: list[str]) -> Annotations:
    try:
        raw = json.loads(path.read_text())
        images = {int(im["id"]): im for im in raw["images"]}
        anns = raw.get("annotations", [])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        problems.append(f"{path}: not a COCO file ({type(e).__name__}: {e})")
        return {}
    out: Annotations = {Path(im["file_name"]).stem: [] for im in images.values()}
    for a in anns:
        im = images.get(int(a.get("image_id", -1)))
        if im is None:
            problems.append(f"{path}: annotation {a.get('id')} refers to image id {a.get('image_id')}, not listed")
            continue
        name, seg = im["file_name"], a.get("segmentation")
        if isinstance(seg, dict):
            try:
                m = rle_decode(seg["counts"], int(seg["size"][0]), int(seg["size"][1]))
            except (KeyError, ValueError, IndexError) as e:
                problems.append(f"{path}: image '{name}': bad RLE ({e})")
                continue
            _add(out, problems, str(path), name, Shape("mask", mask=m))
        elif isinstance(seg, list):
            for poly in seg:
                _add(out, problems, str(path), name, Shape("polygon", np.array(poly, float).reshape(-1, 2)))
        else:
            problems.append(f"{path}: image '{name}': annotation {a.get('id')} has no segmentation")
    return out


def parse_labelme(path: Path, problems: list[str]) -> Annotations:
    files = sorted(path.glob("*.json")) if path.is_dir() else [path]
    out: Annotations = {}
    for f in files:
        try:
            raw = json.loads(f.read_text())
            name, shapes = raw["imagePath"], raw.get("shapes", [])
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            problems.append(f"{f}: not a LabelMe file ({type(e).__name__}: {e})")
            continue
        out.setdefault(Path(name).stem, [])
        for sh in shapes:
            kind = sh.get("shape_type", "polygon")
            if kind not in ("polygon", "line", "linestrip"):
                continue
            pts = np.array(sh.get("points", []), float).reshape(-1, 2)
            _add(out, problems, str(f), name, Shape("polygon" if kind == "polygon" else "line", pts))
    return out


def parse_lines_csv(path: Path, problems: list[str]) -> Annotations:
    out: Annotations = {}
    try:
        rows = list(csv.DictReader(path.open(newline="")))
    except (OSError, csv.Error) as e:
        problems.append(f"{path}: unreadable CSV ({e})")
        return {}
    for n, r in enumerate(rows, start=2):
        try:
            pts = np.array([[float(r["x0"]), float(r["y0"])], [float(r["x1"]), float(r["y1"])]])
            width = float(r["width_px"]) if r.get("width_px") not in (None, "") else None
            name = r["id"]
        except (KeyError, TypeError, ValueError):
            problems.append(f"{path}: line {n}: needs id,x0,y0,x1,y1[,width_px] with numbers, got {dict(r)}")
            continue
        _add(out, problems, f"{path}: line {n}", name, Shape("line", pts, width))
    return out


PARSERS = {"cvat_xml": parse_cvat, "coco_json": parse_coco, "labelme": parse_labelme, "lines_csv": parse_lines_csv}


def parse_annotations(path: str | Path, fmt: str, problems: list[str]) -> Annotations:
    """Shapes per image stem; problems (file, image, reason) are appended to ``problems``."""
    if fmt not in PARSERS:
        raise ValueError(f"annotation_format={fmt!r}: must be one of {list(FORMATS)}")
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"annotations={path}: not found")
    return PARSERS[fmt](path, problems)


def line_mask(points: np.ndarray, width_px: float, shape: tuple[int, int]) -> np.ndarray:
    """Pixels whose centre lies within ``width_px / 2`` of the polyline through ``points`` (x, y)."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    p = np.stack([xx, yy], axis=-1).astype(float)
    best = np.full(shape, np.inf)
    for a, b in zip(points[:-1], points[1:]):
        d = b - a
        t = np.clip(((p - a) @ d) / max(d @ d, 1e-12), 0, 1)
        best = np.minimum(best, np.linalg.norm(p - (a + t[..., None] * d), axis=-1))
    return best <= width_px / 2


def rasterise(shapes: list[Shape], shape: tuple[int, int], default_width_px: float) -> np.ndarray:
    """The union of an image's shapes as a boolean mask of ``shape`` (rows, cols)."""
    mask = np.zeros(shape, bool)
    for s in shapes:
        if s.kind == "polygon":
            layer = np.zeros(shape, np.uint8)
            cv2.fillPoly(layer, [np.round(s.points).astype(np.int32)], 1)
            mask |= layer > 0
        elif s.kind == "line":
            mask |= line_mask(s.points, s.width_px or default_width_px, shape)
        elif s.mask is not None:
            if s.mask.shape != shape:
                raise ValueError(f"RLE mask {s.mask.shape} differs from the image {shape}")
            mask |= s.mask
    return mask
