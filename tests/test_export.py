"""scripts/export.py and Segmenter backends: ONNX Runtime, OpenVINO and TorchScript agree with the checkpoint."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from advseg.checkpoint import CheckpointError
from advseg.export import export_model, sample_frames
from advseg.inference import Segmenter
from advseg.metrics.pixel import mask_iou
from advseg.needle import find_needle

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "NO_ALBUMENTATIONS_UPDATE": "1", "PYTHONPATH": str(ROOT)}


@pytest.fixture(scope="module")
def exports(tiny_run, tmp_path_factory):
    ckpt = tiny_run / "checkpoints" / "last.ckpt"
    base = tmp_path_factory.mktemp("exports")
    return ckpt, {fmt: export_model(ckpt, fmt, base / fmt) for fmt in ("onnx", "openvino", "torchscript")}


@pytest.mark.parametrize("fmt", ["onnx", "openvino", "torchscript"])
def test_export_agrees_with_the_checkpoint(exports, fmt):
    ckpt, paths = exports
    spec = json.loads(paths[fmt].read_text())
    assert spec["format"] == fmt and spec["check"]["max_abs_prob_diff"] < 1e-3 and spec["input_shape"] == [64, 64]
    frames = sample_frames((120, 130), n=4, seed=3)
    # The threshold at the eager model's 90th percentile: masks of about a tenth of each frame, so
    # agreement is judged on marked pixels, never on two empty masks (a tiny model's probabilities are flat).
    threshold = float(np.quantile(Segmenter.from_checkpoint(ckpt).predict(frames[0]).prob, 0.9))
    eager = Segmenter.from_checkpoint(ckpt, threshold=threshold)
    exported = Segmenter.from_model(paths[fmt], threshold=threshold, trust_torchscript=fmt == "torchscript")
    assert exported.network is not None and exported.generator is None
    spacing = (0.08, 0.08)
    for img in frames:
        a, b = eager.predict(img), exported.predict(img)
        assert a.prob.shape == b.prob.shape == img.shape
        assert np.abs(a.prob - b.prob).max() < 1e-3
        assert 0.01 < a.mask.mean() < 0.5, "agreement must be judged on masks that mark something"
        assert mask_iou(a.mask, b.mask) >= 0.99
        na, nb = find_needle(a.mask, spacing), find_needle(b.mask, spacing)
        assert (na is None) == (nb is None)
        if na is not None:
            assert np.hypot(*(np.array(na.tip) - np.array(nb.tip))) <= 1.0


def test_flip_tta_averages_the_frame_and_its_mirror_and_is_mirror_equivariant(exports):
    ckpt, _ = exports
    plain, tta = Segmenter.from_checkpoint(ckpt), Segmenter.from_checkpoint(ckpt, tta="flip")
    for img in sample_frames((64, 64), n=3, seed=5):  # the network's own size: no padding, so mirroring is exact
        expected = 0.5 * (plain.predict(img).prob + plain.predict(img[:, ::-1].copy()).prob[:, ::-1])
        got = tta.predict(img).prob
        np.testing.assert_allclose(got, expected, atol=1e-5)
        np.testing.assert_allclose(tta.predict(img[:, ::-1].copy()).prob, got[:, ::-1], atol=1e-5)
        assert np.abs(got - plain.predict(img).prob).max() > 1e-4  # the trained network is not mirror-symmetric
    with pytest.raises(ValueError, match="tta='rot90'"):
        Segmenter.from_checkpoint(ckpt, tta="rot90")


TTA_THROUGH_EXPORT = """
import sys
import numpy as np
from advseg.export import sample_frames
from advseg.inference import Segmenter
ckpt, model, fmt = sys.argv[1:4]
eager = Segmenter.from_checkpoint(ckpt, threshold=0.3, tta="flip")
exported = Segmenter.from_model(model, threshold=0.3, tta="flip", trust_torchscript=fmt == "torchscript")
plain = Segmenter.from_model(model, threshold=0.3, trust_torchscript=fmt == "torchscript")
worst, moved = 0.0, 0.0
for img in sample_frames((120, 130), n=2, seed=4):
    a, b = eager.predict(img).prob, exported.predict(img).prob
    worst = max(worst, float(np.abs(a - b).max()))
    moved = max(moved, float(np.abs(b - plain.predict(img).prob).max()))
print(f"TTA {worst:.3e} {moved:.3e}")
"""


@pytest.mark.slow  # three subprocesses, about 75 s
@pytest.mark.parametrize("fmt", ["onnx", "openvino", "torchscript"])
def test_flip_tta_through_each_exported_runtime_agrees_with_the_checkpoint(exports, fmt):
    """Each runtime in its own process: an earlier in-process version crashed the next torch test."""
    ckpt, paths = exports
    proc = subprocess.run([sys.executable, "-c", TTA_THROUGH_EXPORT, str(ckpt), str(paths[fmt]), fmt],
                          capture_output=True, text=True, timeout=300, env=ENV)
    assert proc.returncode == 0, proc.stderr[-2000:]
    worst, moved = (float(v) for v in proc.stdout.split("TTA ")[-1].split())
    assert worst < 1e-3  # flip-averaged through the export = flip-averaged through the checkpoint
    assert moved > 1e-4  # and the averaging did something (the network is not mirror-symmetric)


def test_corrupt_or_mismatched_export_is_refused(exports, tmp_path):
    _, paths = exports
    src = paths["onnx"].parent
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "model.onnx").write_bytes((src / "model.onnx").read_bytes()[:500])
    (bad / "model.json").write_text((src / "model.json").read_text())
    with pytest.raises(CheckpointError, match="model.onnx"):
        Segmenter.from_model(bad / "model.json")
    spec = json.loads((src / "model.json").read_text())
    spec["input_shape"] = [96, 96]
    mism = tmp_path / "mism"
    mism.mkdir()
    (mism / "model.onnx").write_bytes((src / "model.onnx").read_bytes())
    (mism / "model.json").write_text(json.dumps(spec))
    with pytest.raises(CheckpointError, match="does not match"):
        Segmenter.from_model(mism / "model.json")
    with pytest.raises(CheckpointError, match="no model.json"):
        Segmenter.from_model(tmp_path / "nowhere" / "model.onnx")


@pytest.mark.slow
def test_eval_and_export_cli_accept_exports(exports, sim_dataset, tmp_path):
    ckpt, paths = exports
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "eval.py"), f"model={paths['onnx']}",
                           f"data.root={sim_dataset}", f"paths.output_dir={tmp_path / 'ev'}", "n_overlays=0", "allow_train_frames=true"],
                          capture_output=True, text=True, env=ENV, check=False)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "ev" / "metrics.json").read_text())["n_frames"] > 0
    # Exporting into a folder that holds an export is refused, naming it; nothing changes.
    before = paths["onnx"].read_bytes()
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "export.py"), f"ckpt_path={ckpt}", "format=onnx",
                           f"paths.output_dir={paths['onnx'].parent}"], capture_output=True, text=True, env=ENV,
                          check=False)
    assert proc.returncode == 2 and "already holds an export" in proc.stderr
    assert paths["onnx"].read_bytes() == before


def test_reposition_runs_with_an_exported_model_as_with_its_checkpoint(exports, tmp_path):
    """The robot loop takes model= (an export) wherever it takes ckpt_path=, with the same trial results."""
    from conftest import compose_cfg

    from advseg.cli.reposition import run_reposition

    ckpt, paths = exports
    common = ["grid.theta_deg=[10]", "grid.dp_mm=[3]", "grid.trials=1", "sensitivity.enabled=false"]
    a = run_reposition(compose_cfg("reposition", common + [f"ckpt_path={ckpt}", f"paths.output_dir={tmp_path / 'a'}"]))
    assert a["config"]["trial"]["image_size"] == (64, 64)  # rendered at the size the model was trained on
    b = run_reposition(compose_cfg("reposition", common + [f"model={paths['onnx']}", f"paths.output_dir={tmp_path / 'b'}"]))
    assert a["n_trials"] == b["n_trials"] == 1
    assert a["config"]["segmentation"] == str(ckpt) and b["config"]["segmentation"] == str(paths["onnx"])
    rows_a = list(csv.DictReader((tmp_path / "a" / "trials.csv").open()))
    rows_b = list(csv.DictReader((tmp_path / "b" / "trials.csv").open()))
    # the same masks, so the same search, fit and repositioning; the probability-weighted centres
    # differ in the last digits only (ONNX Runtime against PyTorch)
    assert len(rows_a) == len(rows_b) and rows_a[0].keys() == rows_b[0].keys()
    for ra, rb in zip(rows_a, rows_b):
        for k in ra:
            try:
                assert float(ra[k]) == pytest.approx(float(rb[k]), rel=1e-5, abs=1e-6, nan_ok=True), k
            except ValueError:
                assert ra[k] == rb[k], k
    table = (tmp_path / "b" / "table2.md").read_text()
    assert "### Network in the loop" in table and "### Ground-truth masks + noise (same trials)" in table
    assert b["ground_truth"]["n_trials"] == 1 and (tmp_path / "b" / "trials_ground_truth.csv").is_file()
    # the network's detections against the ground truth's on the same frames: a share, and a distance
    assert 0.0 <= b["short_lines"]["recall"]["mean"] <= 1.0 and "short_line_recall" in rows_b[0]
    assert "of the search frames that show the needle" in table
    with pytest.raises(ValueError, match="not both"):
        run_reposition(compose_cfg("reposition", common + [f"ckpt_path={ckpt}", f"model={paths['onnx']}",
                                                         f"paths.output_dir={tmp_path / 'c'}"]))


def _copy_export(src: Path, dst: Path, **changes) -> Path:
    dst.mkdir()
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    spec = json.loads((src / "model.json").read_text())
    spec.update(changes)
    for k in [k for k, v in changes.items() if v is None]:
        del spec[k]
    (dst / "model.json").write_text(json.dumps(spec))
    return dst / "model.json"


def test_model_files_are_data_a_torchscript_export_needs_trust(exports, tmp_path):
    """TorchScript runs code when loaded: refused unless trusted; ckpt_path= never loads an export."""
    ckpt, paths = exports
    ts = paths["torchscript"]
    with pytest.raises(CheckpointError, match="trust_torchscript=true"):
        Segmenter.from_model(ts)
    assert Segmenter.from_model(ts, trust_torchscript=True).network.format == "torchscript"
    assert Segmenter.from_config({"model": str(ts), "trust_torchscript": True}).network is not None
    with pytest.raises(CheckpointError, match="trust_torchscript"):
        Segmenter.from_config({"model": str(ts)})
    with pytest.raises(CheckpointError):  # a .pt given as a checkpoint is read as one (and is not one), never run
        Segmenter.from_config({"ckpt_path": str(ts.parent / "model.pt")})
    with pytest.raises(ValueError, match="exactly one of"):
        Segmenter.from_config({"model": str(paths["onnx"]), "ckpt_path": str(ckpt)})


@pytest.mark.parametrize("file", ["/etc/hostname", "../onnx/model.onnx", "link.onnx"])
def test_an_exports_file_must_lie_inside_its_folder(exports, tmp_path, file):
    _, paths = exports
    mj = _copy_export(paths["onnx"].parent, tmp_path / "exp", file=file)
    (tmp_path / "exp" / "link.onnx").symlink_to(paths["onnx"].parent / "model.onnx")  # a link out of the folder
    with pytest.raises(CheckpointError, match="must be inside"):
        Segmenter.from_model(mj)


def test_an_export_without_its_check_is_refused_and_a_killed_export_leaves_nothing(exports, tmp_path):
    ckpt, paths = exports
    mj = _copy_export(paths["onnx"].parent, tmp_path / "unchecked", check=None)
    with pytest.raises(CheckpointError, match="no check against its checkpoint"):
        Segmenter.from_model(mj)
    # an export that fails its check (here: a tolerance no export meets) writes nothing into the folder
    import advseg.export as export

    out = tmp_path / "fails"
    saved = dict(export.TOLERANCE)
    export.TOLERANCE[False] = -1.0
    try:
        with pytest.raises(export.ExportError, match="nothing was written"):
            export_model(ckpt, "onnx", out)
    finally:
        export.TOLERANCE.update(saved)
    assert list(out.iterdir()) == []
    assert json.loads(export_model(ckpt, "onnx", out).read_text())["check"]["frames"] == 4  # and a rerun works


@pytest.mark.slow  # about a minute; run by make test-slow
def test_int8_export_is_quantised_checked_on_masks_and_smaller(exports, tmp_path, monkeypatch):
    """format=onnx int8=true: static int8 (QDQ) whose recorded mask agreement is the true one; below the bar, nothing.

    The tiny test models do not generalise, so their masks on the unseen check frames are ragged
    and int8 flips them (IoU 0.1-0.4): the bar is lowered here to test the accepted path. On the
    quickstart model the same check gives 0.96-1.00 (benchmarks/predict.md)."""
    import onnx

    import advseg.export as export

    ckpt, paths = exports
    monkeypatch.setattr(export, "INT8_MIN_IOU", 1.01)  # no int8 model meets it: refused, nothing written
    with pytest.raises(export.ExportError, match="int8 masks agree .* nothing was written"):
        export_model(ckpt, "onnx", tmp_path / "refused", int8=True)
    assert list((tmp_path / "refused").iterdir()) == []
    monkeypatch.setattr(export, "INT8_MIN_IOU", 0.0)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)  # ONNX Runtime's tools leave temporary files in the working directory: none may stay
    mj = export_model(ckpt, "onnx", tmp_path / "int8", int8=True)
    assert list(cwd.iterdir()) == []
    spec = json.loads(mj.read_text())
    graph = onnx.load(str(tmp_path / "int8" / "model.onnx")).graph
    ops = {n.op_type for n in graph.node}
    assert {"QuantizeLinear", "DequantizeLinear"} <= ops
    assert any(t.data_type == onnx.TensorProto.INT8 for t in graph.initializer)  # int8 weights
    assert (tmp_path / "int8" / "model.onnx").stat().st_size < 0.5 * (paths["onnx"].parent / "model.onnx").stat().st_size
    eager, q = Segmenter.from_checkpoint(ckpt), Segmenter.from_model(mj)
    frames = sample_frames((64, 64), n=spec["check"]["frames"])  # the export's own check frames
    ious = [mask_iou(eager.predict(img).mask, q.predict(img).mask) for img in frames]
    assert spec["int8"] is True and spec["check"]["min_mask_iou"] == pytest.approx(min(ious), abs=1e-9)
    assert q.network.format == "onnx" and 0.0 < spec["check"]["max_abs_prob_diff"] < 1.0
    with pytest.raises(export.ExportError, match="int8=true is supported for format=onnx"):
        export_model(ckpt, "openvino", tmp_path / "ov8", int8=True)


@pytest.mark.parametrize("size", [None, [96, 96], [64], "64x64"])
def test_an_export_whose_image_size_does_not_fit_its_network_is_refused(exports, tmp_path, size):
    _, paths = exports
    mj = _copy_export(paths["onnx"].parent, tmp_path / "exp", image_size=size)
    with pytest.raises(CheckpointError, match="image_size"):
        Segmenter.from_model(mj)


def test_predict_with_an_export_loads_no_torch(exports, sim_dataset, tmp_path):
    """predict.py with an ONNX Runtime or OpenVINO export runs the whole command (schemas, compose, model,
    frames, monitor plot) without importing torch, smp or Lightning: about 2 s less start-up on 2 cores
    (benchmarks/predict.md). The masks are the checkpoint's, as the agreement tests check."""
    _, paths = exports
    heavy = ("torch", "segmentation_models_pytorch", "timm", "torchvision", "lightning", "albumentations",
             "matplotlib.pyplot", "scipy.spatial")
    for fmt in ("onnx", "openvino"):
        out = tmp_path / fmt
        code = ("import runpy, sys\n"
                f"sys.argv = ['predict.py', 'model={paths[fmt]}', 'src={sim_dataset / 'images'}', 'format=folder',"
                f" 'pixel_spacing_mm=[0.1,0.1]', 'paths.output_dir={out}']\n"
                "runpy.run_path('scripts/predict.py', run_name='__main__')\n"
                f"print('LOADED', [m for m in {heavy!r} if m in sys.modules])\n")
        proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, env=ENV,
                              check=False)
        assert proc.returncode == 0, proc.stderr[-2000:]
        assert "LOADED []" in proc.stdout, proc.stdout[-500:]
        rows = list(csv.DictReader((out / "needle.csv").open()))
        assert len(rows) == len(list((sim_dataset / "images").glob("*.png"))) and (out / "length.png").stat().st_size > 0


@pytest.mark.parametrize("fmt", ["checkpoint", "onnx", "openvino"])
def test_predict_stream_with_several_workers_equals_one_frame_at_a_time(exports, fmt):
    """predict.py's workers: frames segmented at once in threads come back in order and equal to serial
    predictions (the same network: bit for bit)."""
    ckpt, paths = exports
    seg = (Segmenter.from_checkpoint(ckpt) if fmt == "checkpoint" else Segmenter.from_model(paths[fmt]))
    frames = sample_frames((120, 130), n=9, seed=5)
    serial = [seg.predict(img) for img in frames]
    stream = list(seg.predict_stream(enumerate(frames), lambda item: item[1], workers=3))
    assert [i for (i, _), _ in stream] == list(range(9))
    for a, (_, b) in zip(serial, stream):
        assert np.array_equal(a.prob, b.prob) and np.array_equal(a.mask, b.mask)
    assert len({float(p.prob.mean()) for p in serial}) == 9  # nine different frames, not one answer nine times
    if fmt == "openvino":  # two asynchronous requests per frame with test-time mirroring
        flip = Segmenter.from_model(paths[fmt], tta="flip")
        pairs = zip([flip.predict(img) for img in frames], flip.predict_stream(frames, lambda f: f, workers=3))
        assert all(np.array_equal(a.prob, b.prob) for a, (_, b) in pairs)


STRESS = """
import sys
from advseg.export import sample_frames
from advseg.inference import Segmenter
seg = Segmenter.from_model(sys.argv[1])
frames = sample_frames((120, 130), n=6, seed=1)
for _ in range(40):
    for w in (2, 3, 4):
        assert len(list(seg.predict_stream(frames, lambda f: f, workers=w))) == 6
print("DONE")
"""


def test_openvino_streams_many_times_without_deadlock(exports):
    """predict.py workers=3 with OpenVINO once hung when several Python threads called it; the asynchronous
    requests from one thread run 120 streams here (a hang fails the timeout instead of stalling the suite)."""
    _, paths = exports
    proc = subprocess.run([sys.executable, "-c", STRESS, str(paths["openvino"])], cwd=ROOT, capture_output=True,
                          text=True, env=ENV, timeout=240, check=False)
    assert proc.returncode == 0 and "DONE" in proc.stdout, proc.stderr[-2000:]


@pytest.mark.parametrize("fmt", ["onnx", "openvino"])
def test_predict_stream_raises_a_frames_error_after_the_frames_before_it(exports, fmt):
    ckpt, paths = exports
    seg = Segmenter.from_model(paths[fmt])
    frames = sample_frames((120, 130), n=4, seed=5)
    frames[2] = np.zeros((0, 130), np.uint8)  # an empty frame: the letterbox refuses it
    got = []
    with pytest.raises(Exception):
        for i, _ in seg.predict_stream(range(4), lambda i: frames[i], workers=2):
            got.append(i)
    assert got == [0, 1]


def test_the_predict_verb_runs_with_several_workers_as_with_one(exports, sim_dataset, tmp_path):
    """The whole verb: needle.csv is the same row for row (timing columns aside) with workers=1 and workers=3, for
    ONNX Runtime (threads) and OpenVINO (asynchronous requests)."""
    _, paths = exports
    tables = {}
    for fmt, w in (("onnx", 1), ("onnx", 3), ("openvino", 3)):
        out = tmp_path / f"{fmt}{w}"
        proc = subprocess.run([sys.executable, "scripts/predict.py", f"model={paths[fmt]}",
                               f"src={sim_dataset / 'images'}", "format=folder", "pixel_spacing_mm=[0.1,0.1]",
                               f"workers={w}", f"paths.output_dir={out}"], cwd=ROOT, capture_output=True, text=True,
                              env=ENV, check=False, timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
        rows = list(csv.DictReader((out / "needle.csv").open()))
        tables[fmt, w] = [{k: v for k, v in r.items() if not k.endswith("_ms")} for r in rows]
        assert json.loads((out / "summary.json").read_text())["workers"] == w
    assert tables["onnx", 1] == tables["onnx", 3] and len(tables["onnx", 1]) == len(list((sim_dataset / "images").glob("*.png")))
    assert [r["found"] for r in tables["openvino", 3]] == [r["found"] for r in tables["onnx", 1]]
    bad = subprocess.run([sys.executable, "scripts/predict.py", f"model={paths['openvino']}", f"src={sim_dataset / 'images'}",
                          "format=folder", "pixel_spacing_mm=[0.1,0.1]", "workers=0", f"paths.output_dir={tmp_path / 'w0'}"],
                         cwd=ROOT, capture_output=True, text=True, env=ENV, check=False)
    assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [
        "error: workers=0: must be an integer >= 1 (frames segmented at once)"], bad.stderr[-1000:]
    assert not (tmp_path / "w0" / "needle.csv").exists()
