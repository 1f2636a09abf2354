"""scripts/import_data.py: DICOM, video and PNG folders with CVAT, COCO, LabelMe and CSV annotations.

Inputs are built from simulated frames with known masks; importing them back must give the same
masks (IoU >= 0.95), the exact spacing, no patient identifiers, and malformed inputs named.
"""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import compose_cfg

from advseg.data.format import read_manifest
from advseg.data.importers.annotations import line_mask, rle_decode
from advseg.sim import SimConfig, simulate_dataset

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "NO_ALBUMENTATIONS_UPDATE": "1", "PYTHONPATH": str(ROOT)}
PATIENT = ("Doe^Jane", "PID-314159")


def _iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """One in-plane insertion sweep: frames, masks and the manifest's needle ends."""
    cfg = SimConfig()
    cfg.insertion.misaligned_fraction, cfg.insertion.no_needle_fraction, cfg.insertion.pre_entry_frames = 0.0, 0.0, 0.0
    root = simulate_dataset(tmp_path_factory.mktemp("rec") / "ds", cfg, 1, 6, (120, 140), seed=4)
    rows = read_manifest(root)
    frames = [cv2.imread(str(root / "images" / f"{r['id']}.png"), 0) for r in rows]
    masks = [cv2.imread(str(root / "masks" / f"{r['id']}.png"), 0) > 0 for r in rows]
    spacing = json.loads((root / "dataset.json").read_text())["pixel_spacing_mm"]
    return frames, masks, rows, spacing


def _write_dicom(path: Path, frames, spacing, region=None, frame_time_ms=50.0, photometric="MONOCHROME2"):
    from pydicom.dataset import Dataset, FileMetaDataset
    from pydicom.sequence import Sequence
    from pydicom.uid import (
        ExplicitVRLittleEndian,
        UltrasoundMultiFrameImageStorage,
        generate_uid,
    )

    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = UltrasoundMultiFrameImageStorage
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID, ds.SOPInstanceUID = meta.MediaStorageSOPClassUID, meta.MediaStorageSOPInstanceUID
    ds.Modality, ds.PatientName, ds.PatientID = "US", PATIENT[0], PATIENT[1]
    arr = np.stack(frames).astype(np.uint8)
    ds.NumberOfFrames, ds.Rows, ds.Columns = len(frames), arr.shape[1], arr.shape[2]
    ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, photometric
    ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 8, 8, 7, 0
    ds.FrameTime = frame_time_ms
    r = Dataset()
    r.PhysicalUnitsXDirection, r.PhysicalUnitsYDirection = 3, 3  # cm
    r.PhysicalDeltaX, r.PhysicalDeltaY = spacing[1] / 10.0, spacing[0] / 10.0
    x0, y0, x1, y1 = region or (0, 0, arr.shape[2] - 1, arr.shape[1] - 1)
    r.RegionLocationMinX0, r.RegionLocationMinY0, r.RegionLocationMaxX1, r.RegionLocationMaxY1 = x0, y0, x1, y1
    ds.SequenceOfUltrasoundRegions = Sequence([r])
    ds.PixelData = arr.tobytes()
    ds.save_as(str(path), enforce_file_format=True)
    return path


def _lines_csv(path: Path, rows, names, spacing):
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["id", "x0", "y0", "x1", "y1", "width_px"])
        for r, n in zip(rows, names):
            width = float(r["needle_diameter_mm"]) / (0.5 * (spacing[0] + spacing[1]))
            w.writerow([n, r["vis_start_col"], r["vis_start_row"], r["vis_end_col"], r["vis_end_row"], width])
    return path


def _import(*args, cwd=ROOT):
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "import_data.py"), *args], capture_output=True,
                          text=True, env=ENV, cwd=cwd, check=False)


def _read_masks(out: Path):
    rows = read_manifest(out)
    return rows, [cv2.imread(str(out / "masks" / f"{r['id']}.png"), 0) > 0 for r in rows]


def test_dicom_with_line_annotations_round_trips(tmp_path, recording):
    frames, masks, rows, spacing = recording
    dcm = _write_dicom(tmp_path / "cine.dcm", frames, spacing)
    names = [f"cine_f{i:05d}" for i in range(len(frames))]
    ann = _lines_csv(tmp_path / "lines.csv", rows, names, spacing)
    out = tmp_path / "out"
    proc = _import(f"src={dcm}", "format=dicom", f"annotations={ann}", "annotation_format=lines_csv", f"out={out}")
    assert proc.returncode == 0, proc.stderr
    info = json.loads((out / "dataset.json").read_text())
    assert info["pixel_spacing_mm"] == pytest.approx(spacing, rel=1e-9)
    got_rows, got = _read_masks(out)
    assert [r["id"] for r in got_rows] == names and [r["sweep"] for r in got_rows] == ["cine"] * len(names)
    assert [float(r["time_s"]) for r in got_rows] == pytest.approx([0.05 * i for i in range(len(names))])
    for g, m in zip(got, masks):
        assert _iou(g, m) >= 0.95
    for i, f in enumerate(frames):  # uncompressed pixels come back exactly
        assert np.array_equal(cv2.imread(str(out / "images" / f"{names[i]}.png"), 0), f)
    text = (out / "dataset.json").read_text() + (out / "manifest.csv").read_text()
    assert all(p not in text for p in PATIENT) and "Doe" not in text


def test_dicom_region_is_the_crop(tmp_path, recording):
    frames, masks, rows, spacing = recording
    dcm = _write_dicom(tmp_path / "r.dcm", frames, spacing, region=(10, 5, 129, 109))
    out = tmp_path / "out"
    cfg = compose_cfg("import_data", [f"src={dcm}", "format=dicom", f"out={out}"])
    from advseg.cli.import_data import import_data

    import_data(cfg)
    rows_out = read_manifest(out)
    assert rows_out[0]["crop"] == "5 10 105 120" and rows_out[0]["full_shape"] == "120 140"
    img = cv2.imread(str(out / "images" / f"{rows_out[0]['id']}.png"), 0)
    assert np.array_equal(img, frames[0][5:110, 10:130])


def test_video_import_with_spacing_and_timestamps(tmp_path, recording):
    frames, masks, rows, spacing = recording
    video = tmp_path / "grab.mp4"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10, (frames[0].shape[1], frames[0].shape[0]))
    for f in frames:
        w.write(cv2.cvtColor(f, cv2.COLOR_GRAY2BGR))
    w.release()
    names = [f"grab_f{i:05d}" for i in range(len(frames))]
    ann = _lines_csv(tmp_path / "lines.csv", rows, names, spacing)
    out = tmp_path / "out"
    proc = _import(f"src={video}", "format=video", f"annotations={ann}", "annotation_format=lines_csv",
                   f"pixel_spacing_mm=[{spacing[0]},{spacing[1]}]", "stride=2", f"out={out}")
    assert proc.returncode == 0, proc.stderr
    got_rows, got = _read_masks(out)
    assert [int(r["frame"]) for r in got_rows] == [0, 2, 4]
    assert [float(r["time_s"]) for r in got_rows] == pytest.approx([0.0, 0.2, 0.4])
    for r, g in zip(got_rows, got):
        assert _iou(g, masks[int(r["frame"])]) >= 0.95
    # A video carries no spacing: without pixel_spacing_mm the import refuses, naming the key.
    proc = _import(f"src={video}", "format=video", f"out={tmp_path / 'o2'}")
    assert proc.returncode == 2 and "pixel_spacing_mm" in proc.stderr


def _folder(tmp_path, frames):
    d = tmp_path / "pngs"
    d.mkdir()
    names = []
    for i, f in enumerate(frames):
        cv2.imwrite(str(d / f"img{i:03d}.png"), f)
        names.append(f"img{i:03d}.png")
    return d, names


def _contour(mask):
    cs, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return max(cs, key=len)[:, 0, :].astype(float)


def _rle_counts(mask):
    flat = mask.T.ravel()
    counts, prev, run = [], False, 0
    for v in flat:
        if v == prev:
            run += 1
        else:
            counts.append(run)
            prev, run = v, 1
    counts.append(run)
    return counts


def _rle_string(counts):
    """pycocotools' compressed RLE string (the encoder the decoder must invert)."""
    out = []
    for i, c in enumerate(counts):
        x = c - counts[i - 2] if i > 2 else c
        more = True
        while more:
            ch = x & 0x1F
            x >>= 5
            more = not ((x == 0 and not ch & 0x10) or (x == -1 and ch & 0x10))
            if more:
                ch |= 0x20
            out.append(chr(ch + 48))
    return "".join(out)


def test_rle_decoding_both_encodings():
    rng = np.random.default_rng(0)
    m = rng.uniform(size=(13, 17)) > 0.6
    counts = _rle_counts(m)
    assert np.array_equal(rle_decode(counts, 13, 17), m)
    assert np.array_equal(rle_decode(_rle_string(counts), 13, 17), m)


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["cvat_xml", "coco_json", "labelme"])
def test_annotation_formats_round_trip(tmp_path, recording, fmt):
    frames, masks, rows, spacing = recording
    d, names = _folder(tmp_path, frames)
    if fmt == "cvat_xml":
        items = []
        for i, (n, m, r) in enumerate(zip(names, masks, rows)):
            if i % 2:  # polygons on odd frames, polylines with a width on even ones
                pts = ";".join(f"{x},{y}" for x, y in _contour(m))
                items.append(f'<image id="{i}" name="{n}"><polygon label="needle" points="{pts}"/></image>')
            else:
                width = float(r["needle_diameter_mm"]) / (0.5 * (spacing[0] + spacing[1]))
                pts = f"{r['vis_start_col']},{r['vis_start_row']};{r['vis_end_col']},{r['vis_end_row']}"
                items.append(f'<image id="{i}" name="{n}"><polyline label="needle" points="{pts}">'
                             f'<attribute name="width">{width}</attribute></polyline></image>')
        ann = tmp_path / "a.xml"
        ann.write_text("<annotations>" + "".join(items) + "</annotations>")
    elif fmt == "coco_json":
        images = [{"id": i, "file_name": n, "height": m.shape[0], "width": m.shape[1]}
                  for i, (n, m) in enumerate(zip(names, masks))]
        anns = []
        for i, m in enumerate(masks):
            seg = ({"counts": _rle_string(_rle_counts(m)), "size": list(m.shape)} if i % 2
                   else [_contour(m).ravel().tolist()])
            anns.append({"id": i, "image_id": i, "category_id": 1, "segmentation": seg})
        ann = tmp_path / "a.json"
        ann.write_text(json.dumps({"images": images, "annotations": anns, "categories": [{"id": 1, "name": "needle"}]}))
    else:
        ann = tmp_path / "labelme"
        ann.mkdir()
        for i, (n, m) in enumerate(zip(names, masks)):
            shape = {"label": "needle", "shape_type": "polygon", "points": _contour(m).tolist()}
            (ann / f"{Path(n).stem}.json").write_text(json.dumps({"imagePath": n, "shapes": [shape]}))
    out = tmp_path / "out"
    proc = _import(f"src={d}", "format=folder", f"annotations={ann}", f"annotation_format={fmt}",
                   f"pixel_spacing_mm=[{spacing[0]},{spacing[1]}]", f"out={out}")
    assert proc.returncode == 0, proc.stderr
    got_rows, got = _read_masks(out)
    assert [r["id"] for r in got_rows] == [Path(n).stem for n in names]
    for g, m in zip(got, masks):
        assert _iou(g, m) >= 0.95


def test_labelme_lines_are_the_rasterised_line(tmp_path, recording):
    frames, _, _, spacing = recording
    d, names = _folder(tmp_path, frames[:2])
    ann = tmp_path / "lm"
    ann.mkdir()
    pts = [[10.0, 20.0], [60.0, 50.0], [120.0, 55.0]]
    for n in names:
        (ann / f"{Path(n).stem}.json").write_text(json.dumps(
            {"imagePath": n, "shapes": [{"label": "n", "shape_type": "linestrip", "points": pts}]}))
    out = tmp_path / "out"
    proc = _import(f"src={d}", "format=folder", f"annotations={ann}", "annotation_format=labelme",
                   "pixel_spacing_mm=[0.1,0.1]", "needle_width_mm=0.5", f"out={out}")
    assert proc.returncode == 0, proc.stderr
    _, got = _read_masks(out)
    ref = line_mask(np.array(pts), 5.0, frames[0].shape)
    # An independent rasterisation: every pixel centre within 2.5 px of one of the two segments.
    yy, xx = np.mgrid[0:frames[0].shape[0], 0:frames[0].shape[1]]
    near = np.zeros_like(ref)
    for (ax, ay), (bx, by) in zip(pts[:-1], pts[1:]):
        t = np.clip(((xx - ax) * (bx - ax) + (yy - ay) * (by - ay)) / ((bx - ax) ** 2 + (by - ay) ** 2), 0, 1)
        near |= np.hypot(xx - ax - t * (bx - ax), yy - ay - t * (by - ay)) <= 2.5
    assert np.array_equal(ref, near) and _iou(got[0], near) >= 0.95


def test_unannotated_frames_skip_or_negative(tmp_path, recording):
    frames, _, rows, spacing = recording
    d, names = _folder(tmp_path, frames)
    ann = _lines_csv(tmp_path / "l.csv", rows[:2], [Path(n).stem for n in names[:2]], spacing)
    common = [f"src={d}", "format=folder", f"annotations={ann}", "annotation_format=lines_csv",
              f"pixel_spacing_mm=[{spacing[0]},{spacing[1]}]"]
    assert _import(*common, f"out={tmp_path / 'skip'}").returncode == 0
    assert len(read_manifest(tmp_path / "skip")) == 2
    assert _import(*common, "unannotated=negative", f"out={tmp_path / 'neg'}").returncode == 0
    neg_rows, neg = _read_masks(tmp_path / "neg")
    assert len(neg_rows) == len(frames) and not any(m.any() for m in neg[2:]) and neg[0].any()


@pytest.mark.slow
def test_malformed_inputs_are_named_and_nothing_is_written(tmp_path, recording):
    frames, masks, rows, spacing = recording
    good = _write_dicom(tmp_path / "good.dcm", frames, spacing).read_bytes()
    trunc = tmp_path / "trunc.dcm"
    trunc.write_bytes(good[: len(good) // 2])
    out = tmp_path / "out"
    proc = _import(f"src={trunc}", "format=dicom", f"out={out}")
    assert proc.returncode == 2 and "trunc.dcm" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (out / "dataset.json").exists()

    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"\x00" * 100)
    proc = _import(f"src={empty}", "format=video", "pixel_spacing_mm=[0.1,0.1]", f"out={out}")
    assert proc.returncode == 2 and "empty.mp4" in proc.stderr
    assert not (out / "dataset.json").exists()

    d, names = _folder(tmp_path, frames[:2])
    missing = tmp_path / "missing.json"
    missing.write_text(json.dumps({"images": [{"id": 0, "file_name": "ghost.png"}],
                                   "annotations": [{"id": 0, "image_id": 0, "segmentation": [[1, 1, 5, 1, 5, 5]]}]}))
    proc = _import(f"src={d}", "format=folder", f"annotations={missing}", "annotation_format=coco_json",
                   "pixel_spacing_mm=[0.1,0.1]", f"out={out}")
    assert proc.returncode == 2 and "ghost" in proc.stderr and "missing.json" in proc.stderr
    assert not (out / "dataset.json").exists()

    two = tmp_path / "two.xml"
    two.write_text(f'<annotations><image id="0" name="{names[0]}"><polygon points="1,1;5,5"/></image></annotations>')
    proc = _import(f"src={d}", "format=folder", f"annotations={two}", "annotation_format=cvat_xml",
                   "pixel_spacing_mm=[0.1,0.1]", f"out={out}")
    assert proc.returncode == 2 and "two.xml" in proc.stderr and "2 point(s)" in proc.stderr
    assert not (out / "dataset.json").exists() and not list(out.glob(".staging-*"))


def test_predict_reproduces_eval_per_frame(tmp_path, tiny_run, sim_dataset):
    """predict.py on a recording gives eval.py's tip and angle for every frame (same model, same code)."""
    from advseg.cli.predict import predict
    from advseg.evaluation import evaluate

    ckpt = tiny_run / "checkpoints" / "last.ckpt"
    spacing = json.loads((sim_dataset / "dataset.json").read_text())["pixel_spacing_mm"]
    ev = tmp_path / "eval"
    evaluate(compose_cfg("eval", [f"ckpt_path={ckpt}", f"data.root={sim_dataset}", f"paths.output_dir={ev}", "allow_train_frames=true",
                                  "n_overlays=0", "threshold=0.3"]))
    pr = tmp_path / "pred"
    summary = predict(compose_cfg("predict", [f"ckpt_path={ckpt}", f"src={sim_dataset / 'images'}", "format=folder",
                                              f"pixel_spacing_mm=[{spacing[0]},{spacing[1]}]", "threshold=0.3",
                                              f"paths.output_dir={pr}"]))
    ev_rows = list(csv.DictReader((ev / "per_image.csv").open()))
    pr_rows = list(csv.DictReader((pr / "needle.csv").open()))
    assert len(pr_rows) == len(ev_rows) == summary["n_frames"]
    found = 0
    for e, p in zip(ev_rows, pr_rows):
        assert bool(int(p["found"])) == (e.get("pred_tip_row", "") != "")
        if int(p["found"]):
            found += 1
            assert float(p["tip_row"]) == pytest.approx(float(e["pred_tip_row"]))
            assert float(p["tip_col"]) == pytest.approx(float(e["pred_tip_col"]))
            assert float(p["angle_deg"]) == pytest.approx(float(e["pred_angle_deg"]))
    assert found > 0
    cap = cv2.VideoCapture(str(pr / "overlay_images.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == len(pr_rows)
    assert (pr / "length.png").stat().st_size > 0
    # An existing result is not overwritten.
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "predict.py"), f"ckpt_path={ckpt}",
                           f"src={sim_dataset / 'images'}", "format=folder", "pixel_spacing_mm=[0.1,0.1]",
                           f"paths.output_dir={pr}"], capture_output=True, text=True, env=ENV, check=False)
    assert proc.returncode == 2 and "needle.csv" in proc.stderr


def test_single_frame_rgb_dicom_with_pixel_spacing(tmp_path, recording):
    """RGB pixels become grey (ITU-R 601 luma); PixelSpacing is used when there is no ultrasound region."""
    from pydicom.dataset import Dataset, FileMetaDataset
    from pydicom.uid import ExplicitVRLittleEndian, UltrasoundImageStorage, generate_uid

    frames, _, _, _ = recording
    rgb = np.stack([frames[0], np.roll(frames[0], 3, axis=1), frames[0] // 2], axis=-1).astype(np.uint8)
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID, meta.MediaStorageSOPInstanceUID = UltrasoundImageStorage, generate_uid()
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID, ds.SOPInstanceUID = meta.MediaStorageSOPClassUID, meta.MediaStorageSOPInstanceUID
    ds.Modality, ds.PatientName = "US", PATIENT[0]
    ds.Rows, ds.Columns, ds.SamplesPerPixel, ds.PhotometricInterpretation = rgb.shape[0], rgb.shape[1], 3, "RGB"
    ds.PlanarConfiguration, ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 0, 8, 8, 7, 0
    ds.PixelSpacing = [0.11, 0.12]
    ds.PixelData = rgb.tobytes()
    path = tmp_path / "still.dcm"
    ds.save_as(str(path), enforce_file_format=True)
    out = tmp_path / "out"
    proc = _import(f"src={path}", "format=dicom", f"out={out}")
    assert proc.returncode == 0, proc.stderr
    assert json.loads((out / "dataset.json").read_text())["pixel_spacing_mm"] == [0.11, 0.12]
    got = cv2.imread(str(out / "images" / "still_f00000.png"), 0)
    assert np.array_equal(got, cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))
    assert PATIENT[0] not in (out / "manifest.csv").read_text() + (out / "dataset.json").read_text()


@pytest.mark.parametrize("spacing, culprit", [((float("nan"), 0.1), "not finite and > 0"),
                                              ((0.0, 0.1), "not finite and > 0"),
                                              (None, "bad.dcm carries no pixel spacing")])
def test_a_dicom_spacing_that_is_not_finite_and_positive_is_named_and_nothing_is_written(tmp_path, recording, spacing,
                                                                                        culprit):
    """NaN, zero or no PhysicalDeltaX: one line naming the file and pixel_spacing_mm; not even ``out`` is made."""
    frames, _, _, _ = recording
    src = _write_dicom(tmp_path / "bad.dcm", frames[:2], spacing or (0.1, 0.1))
    if spacing is None:
        import pydicom

        ds = pydicom.dcmread(str(src))
        del ds.SequenceOfUltrasoundRegions[0].PhysicalDeltaX
        ds.save_as(str(src))
    out = tmp_path / "out"
    proc = _import(f"src={src}", "format=dicom", f"out={out}")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[-1500:]
    line = proc.stderr.strip()
    assert "\n" not in line and "bad.dcm" in line and "pixel_spacing_mm" in line and culprit in line, line
    assert not out.exists()


def test_two_recordings_with_one_stem_are_refused_naming_both(tmp_path, recording):
    frames, _, _, _ = recording
    src = tmp_path / "videos"
    src.mkdir()
    for suffix, fourcc in ((".mp4", "mp4v"), (".avi", "MJPG")):
        w = cv2.VideoWriter(str(src / f"x{suffix}"), cv2.VideoWriter_fourcc(*fourcc), 10, frames[0].shape[::-1])
        for f in frames:
            w.write(cv2.cvtColor(f, cv2.COLOR_GRAY2BGR))
        w.release()
    out = tmp_path / "out"
    proc = _import(f"src={src}", "format=video", "pixel_spacing_mm=[0.1,0.1]", f"out={out}")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[-1500:]
    assert "x.avi and x.mp4" in proc.stderr or "x.mp4 and x.avi" in proc.stderr
    assert not (out / "dataset.json").exists()


def _coco(names, segmentation) -> dict:
    return {"images": [{"id": i, "file_name": n} for i, n in enumerate(names)],
            "annotations": [{"id": 0, "image_id": 0, "segmentation": segmentation}]}


@pytest.mark.parametrize("fmt, make, culprit", [
    ("coco_json", lambda n: _coco(n, [[10, 10, 60, 10, float("nan"), 40]]), "not a finite pixel position"),
    ("coco_json", lambda n: _coco(n, [[10, 10, 60, 10, 1e12, 40]]), "not a finite pixel position"),
    ("coco_json", lambda n: _coco(n, [[10, 10, 60, 10, 40]]), "not x, y pairs"),
    ("coco_json", lambda n: {"images": [{"id": 0, "file_name": n[0]}], "annotations": {"id": 0}},
     "'annotations' must be a list"),
    ("coco_json", lambda n: _coco(n, [[500, 500, 560, 500, 560, 540]]), "covers no pixel"),
    ("labelme", lambda n: {"imagePath": n[0], "shapes": [{"shape_type": "polygon",
                                                          "points": [[1, 2, 3], [4, 5, 6], [7, 8, 9]]}]},
     "not x, y pairs"),
    ("labelme", lambda n: {"imagePath": None, "shapes": []}, "'imagePath' must be a file name"),
    ("labelme", lambda n: {"imagePath": n[0], "shapes": [7]}, "shapes[0] must be an object"),
    ("lines_csv", lambda n: f"id,x0,y0,x1,y1,width_px\n{Path(n[0]).stem},10,10,80,60,-3\n", "must be finite and > 0"),
    ("lines_csv", lambda n: f"id,x0,y0,x1,y1,width_px\n{Path(n[0]).stem},10,10,inf,60,3\n", "not a finite pixel"),
])
@pytest.mark.slow
def test_annotations_that_would_invent_or_erase_a_mask_are_named_and_nothing_is_written(tmp_path, recording, fmt,
                                                                                         make, culprit):
    frames, _, _, _ = recording
    d, names = _folder(tmp_path, frames[:2])
    content = make(names)
    ann = tmp_path / ("ann.csv" if fmt == "lines_csv" else "ann.json")
    ann.write_text(content if isinstance(content, str) else json.dumps(content))
    out = tmp_path / "out"
    proc = _import(f"src={d}", "format=folder", f"annotations={ann}", f"annotation_format={fmt}",
                   "pixel_spacing_mm=[0.1,0.1]", "unannotated=negative", f"out={out}")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[-1500:]
    assert len(proc.stderr.strip().splitlines()) == 1 and culprit in proc.stderr, proc.stderr
    assert not (out / "dataset.json").exists()


def test_palette_colour_dicom_is_imported_through_its_colour_table(tmp_path, recording):
    """PALETTE COLOR pixels are indices: a reversed grey table must give the inverted image, not the indices."""
    frames, _, _, spacing = recording
    src = _write_dicom(tmp_path / "pal.dcm", frames[:1], spacing, photometric="PALETTE COLOR")
    import pydicom

    ds = pydicom.dcmread(str(src))
    lut = (np.arange(255, -1, -1, dtype=np.uint16) * 257).tobytes()  # index i -> grey 255 - i (16-bit)
    for i, c in enumerate(("Red", "Green", "Blue")):
        ds.add_new(0x00281101 + i, "US", [256, 0, 16])  # the colour's LUT descriptor
        setattr(ds, f"{c}PaletteColorLookupTableData", lut)
    ds.save_as(str(src))
    out = tmp_path / "out"
    proc = _import(f"src={src}", "format=dicom", f"out={out}")
    assert proc.returncode == 0, proc.stderr[-1500:]
    got = cv2.imread(str(next((out / "images").iterdir())), cv2.IMREAD_UNCHANGED).astype(int)
    inverted = 255 - frames[0].astype(int)
    assert np.corrcoef(got.ravel(), inverted.ravel())[0, 1] > 0.99
