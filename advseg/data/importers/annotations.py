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


MAX_COORD_PX = 1e5  # no frame is this large: a coordinate beyond it is a corrupt value, not a point


def _pairs(values) -> np.ndarray | None:
    """``[[x, y], ...]`` as an (N, 2) float array; None when the values are not x, y pairs of numbers."""
    try:
        a = np.array(values, float)
    except (TypeError, ValueError):
        return None
    return a if a.ndim == 2 and a.shape[1] == 2 else None


def _add(out: Annotations, problems: list[str], where: str, image: str, shape: Shape) -> None:
    """Keep a shape only when it can be drawn: enough finite points in a sane range, a positive width."""
    need = 3 if shape.kind == "polygon" else 2
    if shape.kind != "mask":
        if shape.points is None:
            problems.append(f"{where}: image '{image}': {shape.kind} points are not x, y pairs of numbers")
            return
        if len(shape.points) < need:
            problems.append(f"{where}: image '{image}': {shape.kind} with {len(shape.points)} point(s) "
                            f"(needs at least {need})")
            return
        if not np.isfinite(shape.points).all() or np.abs(shape.points).max() > MAX_COORD_PX:
            bad = shape.points[~(np.isfinite(shape.points) & (np.abs(np.nan_to_num(shape.points)) <= MAX_COORD_PX))]
            problems.append(f"{where}: image '{image}': {shape.kind} coordinate {bad[0]:g} is not a finite pixel "
                            f"position (|x|, |y| <= {MAX_COORD_PX:g})")
            return
    if shape.width_px is not None and not (np.isfinite(shape.width_px) and shape.width_px > 0):
        problems.append(f"{where}: image '{image}': line width {shape.width_px:g} px must be finite and > 0")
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
                    try:
                        width = float(attr.text)
                    except ValueError:
                        width = float("nan")  # named by _add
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
        if not isinstance(anns, list) or not all(isinstance(a, dict) for a in anns):
            raise TypeError(f"'annotations' must be a list of objects, got {type(anns).__name__}")
        if not all(isinstance(im.get("file_name"), str) for im in images.values()):
            raise TypeError("every image needs a 'file_name'")
    except (json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError) as e:
        problems.append(f"{path}: not a COCO file ({type(e).__name__}: {e})")
        return {}
    out: Annotations = {Path(im["file_name"]).stem: [] for im in images.values()}
    for a in anns:
        image_id = a.get("image_id")
        im = images.get(image_id) if isinstance(image_id, int) and not isinstance(image_id, bool) else None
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
                flat = poly if isinstance(poly, list) and len(poly) % 2 == 0 else None
                pts = _pairs([flat[i:i + 2] for i in range(0, len(flat), 2)]) if flat else None
                _add(out, problems, str(path), name, Shape("polygon", pts))
        else:
            problems.append(f"{path}: image '{name}': annotation {a.get('id')} has no segmentation")
    return out


def parse_labelme(path: Path, problems: list[str]) -> Annotations:
    files = sorted(path.glob("*.json")) if path.is_dir() else [path]
    out: Annotations = {}
    for f in files:
        try:
            raw = json.loads(f.read_text())
            name, shapes = raw["imagePath"], raw.get("shapes") or []
        except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as e:
            problems.append(f"{f}: not a LabelMe file ({type(e).__name__}: {e})")
            continue
        if not isinstance(name, str) or not name or not isinstance(shapes, list):
            problems.append(f"{f}: 'imagePath' must be a file name and 'shapes' a list, got {name!r} and "
                            f"{type(shapes).__name__}")
            continue
        out.setdefault(Path(name).stem, [])
        for i, sh in enumerate(shapes):
            if not isinstance(sh, dict):
                problems.append(f"{f}: shapes[{i}] must be an object, got {sh!r}")
                continue
            kind = sh.get("shape_type") or "polygon"
            if kind not in ("polygon", "line", "linestrip"):
                continue
            pts = _pairs(sh["points"]) if sh.get("points") else np.zeros((0, 2))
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
    """The union of an image's shapes as a boolean mask of ``shape`` (rows, cols).

    A shape that covers no pixel of the frame (outside it, or thinner than a pixel) is an error: an
    annotated frame with an empty mask would teach "no needle here"."""
    mask = np.zeros(shape, bool)
    for s in shapes:
        if s.kind == "polygon":
            layer = np.zeros(shape, np.uint8)
            cv2.fillPoly(layer, [np.round(s.points).astype(np.int32)], 1)
            part = layer > 0
        elif s.kind == "line":
            part = line_mask(s.points, s.width_px or default_width_px, shape)
        else:
            if s.mask is None or s.mask.shape != shape:
                raise ValueError(f"RLE mask {None if s.mask is None else s.mask.shape} differs from the image {shape}")
            part = s.mask
        if s.kind != "mask" and not part.any():
            raise ValueError(f"{s.kind} {np.round(s.points, 1).tolist()[:3]} covers no pixel of the "
                             f"{shape[1]} x {shape[0]} frame")
        mask |= part
    return mask
