"""Frame sources for import and prediction: DICOM (single or multi-frame), video files, PNG folders.

Each source yields :class:`SourceFrame` one at a time (constant memory). DICOM gives its pixel
spacing (``SequenceOfUltrasoundRegions`` physical deltas with their units, else ``PixelSpacing``)
and the ultrasound region's bounds as the crop; nothing that identifies a patient is read out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from ...config import ConfigError
from ..crop import CropBox
from ..format import is_frame_file, read_png

KINDS = ("dicom", "video", "folder")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".wmv")
DICOM_SUFFIXES = (".dcm", ".dicom", "")
# DICOM PhysicalUnits{X,Y}Direction codes -> mm per unit (3 = cm, 4 = seconds/others are not lengths).
UNIT_MM = {3: 10.0}


class SourceError(ValueError):
    """A recording that cannot be read; the message names the file (and the frame)."""


@dataclass
class SourceFrame:
    image: np.ndarray  # 8-bit grayscale, full frame
    index: int  # frame number within the recording
    time_s: float | None
    name: str | None = None  # the file name, for frames of a PNG folder


@dataclass
class Recording:
    """One recording: where it is, its spacing and region if known, and its frames."""

    path: Path
    kind: str
    spacing_mm: tuple[float, float] | None
    crop: CropBox | None
    n_frames: int | None

    def frames(self) -> Iterator[SourceFrame]:
        """Every frame, in order (decoded one at a time)."""
        reader = {"dicom": _dicom_frames, "video": _video_frames, "folder": _folder_frames}[self.kind]
        return reader(self.path)


def selected(fr: SourceFrame, stride: int = 1, start_s: float | None = None, end_s: float | None = None) -> bool:
    """Whether a frame is kept: every ``stride``-th, inside the time range when it has a time stamp."""
    if fr.index % stride:
        return False
    return fr.time_s is None or not ((start_s is not None and fr.time_s < start_s) or
                                     (end_s is not None and fr.time_s > end_s))


def to_gray(img: np.ndarray, photometric: str = "RGB") -> np.ndarray:
    """8-bit grayscale from grey, RGB or BGR (OpenCV) frames; 16-bit is scaled to 8."""
    if img.ndim == 3:
        code = cv2.COLOR_BGR2GRAY if photometric == "BGR" else cv2.COLOR_RGB2GRAY
        img = cv2.cvtColor(np.ascontiguousarray(img[..., :3]), code)
    if img.dtype != np.uint8:
        img = img.astype(np.float64)
        lo, hi = float(img.min()), float(img.max())
        img = np.zeros(img.shape, np.uint8) if hi <= lo else np.rint(255 * (img - lo) / (hi - lo)).astype(np.uint8)
    return img


# -- DICOM -------------------------------------------------------------------------------------
def _read_dicom(path: Path, pixels: bool):
    try:
        import pydicom
        from pydicom.errors import InvalidDicomError
    except ImportError:
        raise SourceError("format=dicom needs pydicom (pip install pydicom)") from None
    try:
        ds = pydicom.dcmread(str(path), stop_before_pixels=not pixels)
        if pixels:
            arr = ds.pixel_array
        else:
            arr = None
            if "PixelData" not in ds and "Rows" not in ds:
                raise SourceError(f"{path}: no image in this DICOM file")
    except InvalidDicomError as e:
        raise SourceError(f"{path}: not a DICOM file ({e})") from None
    except SourceError:
        raise
    except Exception as e:  # truncated pixel data and the like
        raise SourceError(f"{path}: unreadable DICOM ({type(e).__name__}: {' '.join(str(e).split())[:160]})") from None
    return ds, arr


def dicom_geometry(ds) -> tuple[tuple[float, float] | None, CropBox | None]:
    """Pixel spacing (mm, row then column) and the ultrasound region of a DICOM dataset."""
    rows, cols = int(ds.Rows), int(ds.Columns)
    regions = ds.get("SequenceOfUltrasoundRegions")
    if regions:
        r = regions[0]
        ux, uy = int(r.get("PhysicalUnitsXDirection", 0)), int(r.get("PhysicalUnitsYDirection", 0))
        spacing = None
        dx, dy = r.get("PhysicalDeltaX"), r.get("PhysicalDeltaY")
        if ux in UNIT_MM and uy in UNIT_MM and dx is not None and dy is not None:
            spacing = (abs(float(dy)) * UNIT_MM[uy], abs(float(dx)) * UNIT_MM[ux])  # checked by the caller
        crop = None
        if all(k in r for k in ("RegionLocationMinX0", "RegionLocationMinY0", "RegionLocationMaxX1",
                                "RegionLocationMaxY1")):
            x0, y0 = int(r.RegionLocationMinX0), int(r.RegionLocationMinY0)
            x1, y1 = min(int(r.RegionLocationMaxX1), cols - 1), min(int(r.RegionLocationMaxY1), rows - 1)
            if x1 > x0 and y1 > y0:
                crop = CropBox(y0, x0, y1 - y0 + 1, x1 - x0 + 1, (rows, cols))
        if spacing is not None:
            return spacing, crop
    ps = ds.get("PixelSpacing")
    if ps is not None and len(ps) == 2:
        return (float(ps[0]), float(ps[1])), None
    return None, None


def _dicom_frames(path: Path) -> Iterator[SourceFrame]:
    ds, arr = _read_dicom(path, pixels=True)
    n = int(ds.get("NumberOfFrames", 1) or 1)
    if n == 1:
        arr = arr[None]
    photometric = str(ds.get("PhotometricInterpretation", "MONOCHROME2"))
    times = None
    if "FrameTimeVector" in ds:
        times = np.cumsum([float(v) for v in ds.FrameTimeVector]) / 1000.0
    elif "FrameTime" in ds:
        times = np.arange(n) * float(ds.FrameTime) / 1000.0
    if photometric == "PALETTE COLOR":  # the pixels are indices into the file's colour table
        from pydicom.pixels import apply_color_lut

        try:
            arr = apply_color_lut(arr, ds)
        except Exception as e:
            raise SourceError(f"{path}: PALETTE COLOR without a usable colour table ({type(e).__name__}: {e})") from None
    for i in range(n):
        img = to_gray(arr[i], "RGB")  # pydicom's pixel_array gives YBR data as RGB
        if photometric == "MONOCHROME1":
            img = 255 - img
        yield SourceFrame(img, i, float(times[i]) if times is not None and i < len(times) else None)


# -- video -------------------------------------------------------------------------------------
def _open_video(path: Path) -> cv2.VideoCapture:
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise SourceError(f"{path}: cannot be opened as a video")
    return cap


def _video_frames(path: Path, grey: bool = True) -> Iterator[SourceFrame]:
    """Every frame of a video, grey (default) or as OpenCV's BGR colour."""
    cap = _open_video(path)
    fps = cap.get(cv2.CAP_PROP_FPS) or 0.0
    i = 0
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            yield SourceFrame(to_gray(frame, "BGR") if grey else frame, i, i / fps if fps > 0 else None)
            i += 1
    finally:
        cap.release()
    if i == 0:
        raise SourceError(f"{path}: the video has no readable frames")


# -- folder ------------------------------------------------------------------------------------
def _folder_frames(path: Path) -> Iterator[SourceFrame]:
    for i, p in enumerate(sorted(q for q in path.iterdir() if is_frame_file(q))):
        try:
            img = read_png(p)
        except ValueError as e:
            raise SourceError(str(e)) from None
        yield SourceFrame(to_gray(img, "BGR"), i, None, p.name)


def open_recording(path: str | Path, kind: str) -> Recording:
    """A recording of ``kind``; DICOM spacing and region are read without decoding pixels."""
    path = Path(path)
    if kind not in KINDS:
        raise ValueError(f"format={kind!r}: must be one of {list(KINDS)}")
    if not path.exists():
        raise FileNotFoundError(f"src={path}: not found")
    if kind == "dicom":
        ds, _ = _read_dicom(path, pixels=False)
        spacing, crop = dicom_geometry(ds)
        return Recording(path, kind, spacing, crop, int(ds.get("NumberOfFrames", 1) or 1))
    if kind == "video":
        cap = _open_video(path)
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        cap.release()
        return Recording(path, kind, None, None, n or None)
    return Recording(path, kind, None, None, None)


def find_recordings(src: str | Path, kind: str) -> list[Path]:
    """``src`` itself, or every recording of ``kind`` in the folder ``src`` (a PNG folder is one recording)."""
    src = Path(src)
    if not src.exists():
        raise FileNotFoundError(f"src={src}: not found")
    if src.is_file() or kind == "folder":
        return [src]
    suffixes = VIDEO_SUFFIXES if kind == "video" else DICOM_SUFFIXES
    found = sorted(p for p in src.iterdir() if p.is_file() and p.suffix.lower() in suffixes)
    if not found:
        raise FileNotFoundError(f"src={src}: no {kind} files ({', '.join(s or 'no suffix' for s in suffixes)})")
    return found


def recording_spacing(given: object, recs: list[Recording]) -> tuple[float, float]:
    """``pixel_spacing_mm`` when given (a plain value), else the recordings' own (DICOM); refused when unknown."""
    if given is not None:
        if not (isinstance(given, list) and len(given) == 2 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0 for v in given)):
            raise ConfigError(f"pixel_spacing_mm={given!r}: must be [row_mm, col_mm], finite and > 0")
        return float(given[0]), float(given[1])
    bad = [f"{r.path.name} ({list(r.spacing_mm)} mm)" for r in recs if r.spacing_mm is not None
           and not all(math.isfinite(v) and v > 0 for v in r.spacing_mm)]
    if bad:
        raise ConfigError(f"pixel_spacing_mm: {', '.join(bad[:5])} {'carries' if len(bad) == 1 else 'carry'} a pixel spacing that is not finite and > 0; "
                          f"give pixel_spacing_mm=[row_mm,col_mm]")
    known = [r.spacing_mm for r in recs if r.spacing_mm is not None]
    missing = [r.path.name for r in recs if r.spacing_mm is None]
    if missing:
        raise ConfigError(f"pixel_spacing_mm: {', '.join(missing[:5])} {'carries' if len(missing) == 1 else 'carry'} no pixel spacing; give "
                          f"pixel_spacing_mm=[row_mm,col_mm]")
    return known[0]
