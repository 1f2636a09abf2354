"""The evaluation-only reference from an outlined copy of a recording: registration, filling, spacing."""

import json

import cv2
import numpy as np
import pytest

from advseg.data.format import read_manifest, read_png
from advseg.data.importers.outlined import (
    import_outlined,
    outline_mask,
    register_copy,
    ruler_spacing_mm,
)
from advseg.data.importers.sources import SourceError

SCALE, DX, DY = 0.5, 6, 4  # raw = (copy + (DX, DY)) / SCALE
RAW_SHAPE = (400, 520)


def _raw_frames(n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    texture = cv2.GaussianBlur(rng.random((RAW_SHAPE[0], RAW_SHAPE[1] + 4 * n)).astype(np.float32), (0, 0), 3)
    texture = cv2.normalize(texture, None, 20, 160, cv2.NORM_MINMAX).astype(np.uint8)
    frames = []
    for i in range(n):
        f = np.ascontiguousarray(texture[:, 4 * i: 4 * i + RAW_SHAPE[1]])  # the probe slides: frames differ
        for y in range(10, RAW_SHAPE[0] - 5, 20):  # depth ruler: a dot every 2 mm at 0.1 mm/px
            cv2.circle(f, (505, y), 2, 255, -1)
        frames.append(f)
    return frames


def _band_polygon() -> np.ndarray:
    """A thin oblique band in the copy's pixels (x, y), 10 px wide and 120 px long."""
    c, L, W, t = np.array([120.0, 90.0]), 120.0, 10.0, np.radians(-20)
    u, v = np.array([np.cos(t), np.sin(t)]), np.array([-np.sin(t), np.cos(t)])
    return np.array([c - u * L / 2 - v * W / 2, c + u * L / 2 - v * W / 2, c + u * L / 2 + v * W / 2,
                     c - u * L / 2 + v * W / 2])


def _copy(raw: np.ndarray, outline: str) -> np.ndarray:
    small = cv2.resize(raw, None, fx=SCALE, fy=SCALE, interpolation=cv2.INTER_AREA)
    copy = cv2.cvtColor(np.ascontiguousarray(small[DY:DY + 180, DX:DX + 240]), cv2.COLOR_GRAY2BGR)
    poly = _band_polygon().round().astype(np.int32)
    if outline in ("closed", "tip"):
        cv2.polylines(copy, [poly], True, (0, 0, 255), 2)
    if outline == "broken":  # compression broke the stroke: two open pieces
        cv2.polylines(copy, [poly[:3]], False, (0, 0, 255), 2)
        cv2.line(copy, tuple(int(v) for v in poly[3]), tuple(int(v) for v in (poly[3] + 0.6 * (poly[0] - poly[3]))),
                 (0, 0, 255), 2)
    if outline == "tip":
        cv2.circle(copy, (40, 150), 5, (0, 0, 255), 2)  # the small closed circle some frames draw at the tip
    return copy


def _write(path, frames) -> None:
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10, (w, h))
    assert vw.isOpened()
    for f in frames:
        vw.write(f if f.ndim == 3 else cv2.cvtColor(f, cv2.COLOR_GRAY2BGR))
    vw.release()


def _expected_raw_mask() -> np.ndarray:
    """The band inside the stroke's centre line, drawn on the copy, sampled at each raw pixel's place there."""
    copy = np.zeros((180, 240), np.uint8)
    poly = _band_polygon().round().astype(np.int32)
    cv2.fillConvexPoly(copy, poly, 1)
    ys, xs = np.mgrid[0:RAW_SHAPE[0], 0:RAW_SHAPE[1]]
    cx, cy = np.rint(xs * SCALE - DX).astype(int), np.rint(ys * SCALE - DY).astype(int)
    inside = (cx >= 0) & (cx < 240) & (cy >= 0) & (cy < 180)
    out = np.zeros(RAW_SHAPE, bool)
    out[inside] = copy[cy[inside], cx[inside]] > 0
    return out


def _iou(a, b) -> float:
    return float((a & b).sum() / (a | b).sum())


def test_ruler_spacing_and_registration_have_known_answers():
    raw = _raw_frames(1)[0]
    assert ruler_spacing_mm(raw) == pytest.approx(0.1, rel=1e-6)
    reg = register_copy(raw, _copy(raw, "none"))
    assert reg.scale == pytest.approx(SCALE, abs=1e-6) and (reg.dx, reg.dy) == (DX, DY) and reg.score > 0.95
    with pytest.raises(SourceError, match="no depth ruler"):
        ruler_spacing_mm(np.full((100, 100), 40, np.uint8))


def test_outline_filled_broken_stroke_closed_tip_circle_left_out():
    raw = _raw_frames(1)[0]
    ideal = np.zeros((180, 240), np.uint8)
    cv2.fillConvexPoly(ideal, _band_polygon().round().astype(np.int32), 1)
    for kind in ("closed", "broken", "tip"):
        m = outline_mask(_copy(raw, kind))
        assert m is not None and _iou(m, ideal.astype(bool)) > 0.9, kind
        assert not m[150, 40], kind  # the tip circle is not part of the needle
    assert outline_mask(_copy(raw, "none")) is None


def test_import_writes_raw_frames_with_mapped_masks_and_skips_unoutlined(tmp_path):
    raws = _raw_frames(5)
    kinds = ["closed", "none", "broken", "tip", "closed"]
    _write(tmp_path / "raw.mp4", raws)
    _write(tmp_path / "copy.mp4", [_copy(r, k) for r, k in zip(raws, kinds)])
    out = import_outlined(tmp_path / "copy.mp4", tmp_path / "raw.mp4", tmp_path / "ref")
    info = json.loads((out / "dataset.json").read_text())
    assert info["pixel_spacing_mm"] == pytest.approx([0.1, 0.1], rel=1e-6) and info["evaluation_only"] is True
    assert info["reference"]["scale"] == pytest.approx(SCALE, abs=1e-6)
    assert [int(r["frame"]) for r in read_manifest(out)] == [0, 2, 3, 4]  # frame 1 has no outline: skipped
    want = _expected_raw_mask()
    for r in read_manifest(out):
        mask = read_png(out / "masks" / f"{r['id']}.png") > 0
        image = read_png(out / "images" / f"{r['id']}.png")
        # lossy video bleeds the red into its neighbours (chroma at half resolution): the hull of the
        # stroke alone would give about 0.65 here
        assert image.shape == RAW_SHAPE and _iou(mask, want) > 0.75, r["id"]
        # the image is the raw frame (lossy video): no red stroke, no inpainting
        assert np.abs(image.astype(int) - raws[int(r["frame"])]).mean() < 4
    with pytest.raises(FileExistsError):  # a second import does not replace the first unasked
        import_outlined(tmp_path / "copy.mp4", tmp_path / "raw.mp4", tmp_path / "ref")


def test_a_raw_recording_without_a_depth_ruler_is_named_and_nothing_is_written(tmp_path):
    raw = [np.full(RAW_SHAPE, 60, np.uint8) for _ in range(3)]  # no ruler dots: the spacing cannot be read
    _write(tmp_path / "raw.mp4", raw)
    _write(tmp_path / "copy.mp4", [_copy(f, "closed") for f in raw])
    with pytest.raises(SourceError, match=r"raw\.mp4: no depth ruler found"):
        import_outlined(tmp_path / "copy.mp4", tmp_path / "raw.mp4", tmp_path / "out")
    assert not (tmp_path / "out").exists()
