"""Simulated datasets on disk: determinism, format, the checker and its planted faults."""

import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from advseg.data.check import check_dataset
from advseg.data.format import DatasetError, read_manifest
from advseg.sim import SimConfig, simulate_dataset

ROOT = Path(__file__).resolve().parents[1]


def _digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_same_seed_same_bytes_and_other_seed_differs(tmp_path):
    kw = dict(n_sweeps=3, frames_per_sweep=3, image_size=(96, 112), mode="both")
    a = simulate_dataset(tmp_path / "a", SimConfig(), seed=7, **kw)
    b = simulate_dataset(tmp_path / "b", SimConfig(), seed=7, **kw)
    c = simulate_dataset(tmp_path / "c", SimConfig(), seed=8, **kw)
    da, db, dc = _digest(a), _digest(b), _digest(c)
    assert da == db
    assert da["images/s0000_f0000.png"] != dc["images/s0000_f0000.png"]


def test_worker_processes_write_the_same_bytes_as_one_process(tmp_path):
    """Sweeps rendered in two spawned processes (simulated and composite ones) give the serial dataset, the
    look-alike masks of the composites on backgrounds with aponeurosis masks included."""
    kw = dict(n_sweeps=5, frames_per_sweep=3, image_size=(64, 72), mode="both", composite_fraction=0.4, seed=5)
    serial = _digest(simulate_dataset(tmp_path / "serial", SimConfig(), workers=1, **kw))
    parallel = _digest(simulate_dataset(tmp_path / "parallel", SimConfig(), workers=2, **kw))
    looks = [k for k in serial if k.startswith("lookalikes/")]
    assert len(serial) == 2 * 15 + 2 + len(looks) and serial == parallel
    assert 0 < len(looks) <= 6  # composites only (2 sweeps x 3 frames), those on dltrack_apache frames
    modes = {r["mode"] for r in read_manifest(tmp_path / "parallel")}
    assert modes == {"composite", "insertion", "transverse"}


def test_format_manifest_and_spacing(sim_dataset):
    info = json.loads((sim_dataset / "dataset.json").read_text())
    assert info["pixel_spacing_mm"] == pytest.approx([50.0 / 128, 51.3 / 128])
    rows = read_manifest(sim_dataset)
    assert len(rows) == 36 and {r["sweep"] for r in rows} == {f"s{k:04d}" for k in range(6)}
    for r in rows:
        mask = cv2.imread(str(sim_dataset / "masks" / f"{r['id']}.png"), cv2.IMREAD_UNCHANGED)
        assert set(np.unique(mask)) <= {0, 255}
        assert (r["has_needle"] == "True") == bool(mask.any())


def test_frames_without_needle_are_present(tmp_path):
    cfg = SimConfig.from_dict({"insertion": {"no_needle_fraction": 0.5}})
    ds = simulate_dataset(tmp_path / "d", cfg, n_sweeps=6, frames_per_sweep=2, image_size=(64, 64), seed=3)
    flags = [r["has_needle"] for r in read_manifest(ds)]
    assert "False" in flags and "True" in flags


def test_checker_passes_on_simulated_data(sim_dataset):
    rep = check_dataset(sim_dataset)
    assert rep.ok, rep.problems
    assert rep.summary["n_images"] == 36 and rep.summary["n_sweeps"] == 6
    assert 0 < rep.summary["needle_pixel_fraction"] < 0.1


def _corrupt(src: Path, dst: Path) -> dict[str, str]:
    shutil.copytree(src, dst)
    ids = sorted(p.stem for p in (dst / "images").iterdir())
    faults = {}
    (dst / "masks" / f"{ids[0]}.png").unlink()
    faults["no_mask"] = ids[0]
    shutil.copy(dst / "masks" / f"{ids[1]}.png", dst / "masks" / "orphan.png")
    faults["orphan"] = "orphan.png"
    data = (dst / "images" / f"{ids[2]}.png").read_bytes()
    (dst / "images" / f"{ids[2]}.png").write_bytes(data[: len(data) // 3])
    faults["truncated"] = ids[2]
    cv2.imwrite(str(dst / "masks" / f"{ids[3]}.png"), np.zeros((50, 60), np.uint8))
    faults["size"] = ids[3]
    m = np.zeros((128, 128), np.uint8)
    m[:10], m[10:20] = 1, 2
    cv2.imwrite(str(dst / "masks" / f"{ids[4]}.png"), m)
    faults["values"] = ids[4]
    cv2.imwrite(str(dst / "images" / f"{ids[5]}.png"), np.zeros((128, 128, 3), np.uint8) + [0, 0, 255])
    faults["colour"] = ids[5]
    cv2.imwrite(str(dst / "images" / f"{ids[6]}.png"), np.zeros((128, 128, 3), np.uint8) + 90)
    faults["grey_rgb"] = ids[6]
    (dst / "dataset.json").write_text("{not json")
    faults["json"] = "dataset.json"
    return faults


def test_checker_reports_every_planted_fault(sim_dataset, tmp_path):
    bad = tmp_path / "bad"
    faults = _corrupt(sim_dataset, bad)
    rep = check_dataset(bad)
    text = "\n".join(rep.problems)
    assert f"{faults['no_mask']}.png: image without a mask" in text
    assert "orphan.png: mask without an image" in text
    assert f"{faults['truncated']}.png: unreadable or truncated" in text
    assert f"{faults['size']}.png: size (50, 60) differs" in text
    assert f"{faults['values']}.png: mask has 3 values" in text
    assert f"{faults['colour']}.png: colour image" in text
    # one definition of colour (advseg.data.format.is_colour): grey saved as RGB is not colour, but the
    # format stores one channel
    assert f"{faults['grey_rgb']}.png: grey frame stored with 3 equal channels" in text
    assert f"{faults['grey_rgb']}.png: colour" not in text
    assert "dataset.json: malformed JSON" in text
    # orphan.png has no manifest row problem; the manifest still names the image without mask
    assert len(rep.problems) >= 7
    with pytest.raises(DatasetError) as e:
        rep.raise_if_failed()
    assert str(bad) in str(e.value)


def test_checker_missing_info_and_empty_folder(tmp_path):
    (tmp_path / "images").mkdir()
    (tmp_path / "masks").mkdir()
    rep = check_dataset(tmp_path)
    text = "\n".join(rep.problems)
    assert "dataset.json: missing" in text and "empty folder" in text
    (tmp_path / "dataset.json").write_text(json.dumps({"pixel_spacing_mm": [0.1]}))
    assert "field 'pixel_spacing_mm'" in "\n".join(check_dataset(tmp_path).problems)


def test_check_data_cli_exit_codes(sim_dataset, tmp_path):
    ok = subprocess.run([sys.executable, "scripts/check_data.py", f"root={sim_dataset}"], cwd=ROOT,
                        capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert "status                 OK" in ok.stdout
    bad = tmp_path / "bad"
    _corrupt(sim_dataset, bad)
    res = subprocess.run([sys.executable, "scripts/check_data.py", f"root={bad}"], cwd=ROOT,
                         capture_output=True, text=True)
    assert res.returncode == 1
    assert "problem(s)" in res.stdout and "orphan.png" in res.stdout


def test_simulate_cli_refuses_to_overwrite_and_writes_output_dir(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "scripts/simulate.py", f"paths.output_dir={out}", "n_sweeps=1", "frames_per_sweep=2",
           "image_size=[64,64]", "check=false"]
    first = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    before = _digest(out / "images")
    again = subprocess.run(cmd + ["seed=5"], cwd=ROOT, capture_output=True, text=True)
    assert again.returncode == 2 and "already holds a dataset" in again.stderr
    assert _digest(out / "images") == before  # nothing already written is lost


def test_bad_sim_parameter_is_named():
    with pytest.raises(KeyError, match="sim.needle.gage"):
        SimConfig.from_dict({"needle": {"gage": 18}})

