"""scripts/eval.py and scripts/monitor.py through their Python entry points."""

import csv
import json
import shutil

import cv2
import numpy as np
import pytest
from conftest import compose_cfg

from advseg.cli.monitor import run_monitor
from advseg.evaluation import evaluate

KEYS = ("recall", "precision", "iou", "continuity", "tip_error_mm", "angle_error_deg", "center_error_mm", "time_ms",
        "pipeline_time_ms")


def test_ground_truth_predictions_score_perfectly(sim_dataset, tmp_path):
    out = tmp_path / "eval"
    cfg = compose_cfg("eval", [f"predictions_dir={sim_dataset / 'masks'}", f"data.root={sim_dataset}",
                               f"paths.output_dir={out}", "n_overlays=2"])
    s = evaluate(cfg)
    m = json.loads((out / "metrics.json").read_text())
    for k in KEYS:
        assert set(m[k]) == {"mean", "std", "median", "n"}
    assert m["iou"]["mean"] == 1.0 and m["tip_error_mm"]["mean"] == 0.0 and m["angle_error_deg"]["mean"] == 0.0
    assert m["n_frames"] == 36 and m["iou"]["n"] == m["n_frames_with_needle"] and m["false_positive_frames"] == 0
    assert m["time_ms"]["n"] == 0  # no network was run
    rows = list(csv.DictReader((out / "per_image.csv").open()))
    assert len(rows) == 36 and {"id", "sweep", "frame", "iou", "tip_error_mm"} <= set(rows[0])
    assert len(list((out / "overlays").iterdir())) == 2
    assert s["n_frames"] == 36


def test_prediction_of_the_wrong_size_is_named(sim_dataset, tmp_path):
    preds = tmp_path / "preds"
    shutil.copytree(sim_dataset / "masks", preds)
    victim = sorted(preds.iterdir())[3]
    cv2.imwrite(str(victim), np.zeros((64, 64), np.uint8))
    cfg = compose_cfg("eval", [f"predictions_dir={preds}", f"data.root={sim_dataset}", f"paths.output_dir={tmp_path / 'o'}"])
    with pytest.raises(ValueError, match=victim.name):
        evaluate(cfg)
    with pytest.raises(ValueError, match="exactly one of"):
        evaluate(compose_cfg("eval", [f"data.root={sim_dataset}", f"paths.output_dir={tmp_path / 'o'}"]))


def test_checkpoint_evaluation_on_the_validation_split(tiny_run, sim_dataset, tmp_path):
    out = tmp_path / "eval_ckpt"
    cfg = compose_cfg("eval", [f"ckpt_path={tiny_run / 'checkpoints' / 'best.ckpt'}", f"data.root={sim_dataset}",
                               "data.split=val", f"paths.output_dir={out}", "n_overlays=1"])
    evaluate(cfg)
    m = json.loads((out / "metrics.json").read_text())
    val = json.loads((tiny_run / "splits.json").read_text())["val"]
    assert m["n_frames"] == len(val)  # the run's own splits.json was found next to the checkpoint
    assert m["time_ms"]["n"] == len(val) and m["pipeline_time_ms"]["mean"] >= m["time_ms"]["mean"]
    # every scored frame lands in exactly one mode's summary; the overall IoU is their frame-weighted mean
    by_mode = m["by_mode"]
    assert sum(s["n_frames"] for s in by_mode.values()) == len(val)
    weighted = sum(s["iou"]["mean"] * s["iou"]["n"] for s in by_mode.values()) / sum(s["iou"]["n"] for s in by_mode.values())
    assert weighted == pytest.approx(m["iou"]["mean"], abs=1e-9)


@pytest.mark.parametrize("misalign,offset", [(12.0, 0.0), (4.0, 3.0)])
def test_monitor_detects_a_simulated_misalignment(tmp_path, misalign, offset):
    out = tmp_path / "mon"
    cfg = compose_cfg("monitor", [f"paths.output_dir={out}", "scenario.frames=45", "scenario.onset_frame=30",
                                  f"scenario.misalign_deg={misalign}", f"scenario.offset_mm={offset}",
                                  "scenario.image_size=[128,128]"])
    s = run_monitor(cfg)
    assert s["detected"] and s["detection_delay_frames"] <= 4 and s["false_alarms"] == 0
    assert (out / "monitor.csv").exists() and (out / "monitor.png").exists()


def test_monitor_is_quiet_on_a_steady_insertion(tmp_path):
    cfg = compose_cfg("monitor", [f"paths.output_dir={tmp_path}", "scenario.frames=45", "scenario.onset_frame=30",
                                  "scenario.misalign_deg=0", "scenario.image_size=[128,128]"])
    s = run_monitor(cfg)
    assert s["flagged_frames"] == 0 and not s["detected"]


def test_shape_gate_column_is_the_needle_shape_check_of_each_scored_mask(sim_dataset, tmp_path):
    from advseg.data.format import IMAGE_DIR, MASK_DIR, read_png
    from advseg.evaluation import EvalRequest
    from advseg.needle.shape import check_needle_shape

    out = tmp_path / "gate"
    evaluate(EvalRequest(sim_dataset, out, predictions_dir=sim_dataset / MASK_DIR, shape_gate=True, n_overlays=0))
    rows = list(csv.DictReader((out / "per_image.csv").open()))
    spacing = tuple(json.loads((sim_dataset / "dataset.json").read_text())["pixel_spacing_mm"])
    expected = [float(check_needle_shape(read_png(sim_dataset / MASK_DIR / f"{r['id']}.png") > 0,
                                         read_png(sim_dataset / IMAGE_DIR / f"{r['id']}.png"), spacing).ok) for r in rows]
    assert [float(r["shape_ok"]) for r in rows] == expected
    assert 0 < sum(expected) < len(expected)  # the rendered needles pass where they are long enough, not everywhere
    evaluate(EvalRequest(sim_dataset, tmp_path / "plain", predictions_dir=sim_dataset / MASK_DIR, n_overlays=0))
    assert "shape_ok" not in (tmp_path / "plain" / "per_image.csv").open().readline()


def test_segmenter_options_are_one_rule_for_every_verb(tiny_run):
    from advseg.evaluation import EvalRequest
    from advseg.inference import SegmenterOptions

    ckpt = str(tiny_run / "checkpoints" / "best.ckpt")
    with pytest.raises(ValueError, match="exactly one of ckpt_path=.* and model=.*got both"):
        SegmenterOptions(ckpt_path=ckpt, model="x/model.json")
    with pytest.raises(ValueError, match="exactly one of"):
        SegmenterOptions()
    for key, bad in (("tta", "rot90"), ("adapt", "tent"), ("adapt_frames", 1), ("adapt_frames", True)):
        with pytest.raises(ValueError, match=f"^{key}="):
            SegmenterOptions(ckpt_path=ckpt, **{key: bad})
    cfg = compose_cfg("eval", [f"ckpt_path={ckpt}", "data.root=x", "threshold=0.3", "tta=flip", "adapt=bn"])
    from_cfg = SegmenterOptions.from_config(cfg)
    assert from_cfg == SegmenterOptions(ckpt_path=ckpt, threshold=0.3, tta="flip", adapt="bn")
    assert EvalRequest("x", "o", ckpt_path=ckpt, threshold=0.3, tta="flip", adapt="bn").segmenter_options() == from_cfg
    seg = from_cfg.build()
    assert seg.threshold == 0.3 and seg.tta == "flip" and seg.generator is not None
    assert SegmenterOptions.from_config(cfg, tta="none").tta == "none"  # given values override the config


def test_nice_ticks_are_round_and_cover_the_range():
    from advseg.report.chart import nice_ticks

    assert nice_ticks(0, 447) == [0, 100, 200, 300, 400, 500]
    assert nice_ticks(0, 0.37, 5) == [0, 0.1, 0.2, 0.3, 0.4]
    assert nice_ticks(-3, 7, 6) == [-4, -2, 0, 2, 4, 6, 8]
    assert nice_ticks(5, 5) == [5, 5.2, 5.4, 5.6, 5.8, 6.0]  # an empty range gets one unit


def test_line_chart_draws_each_value_where_its_axes_put_it(tmp_path):
    """A rising line y = x over x = 0..100 lies on the plot's diagonal; flags are red ticks at their frames."""
    from advseg.report.chart import COLOURS, Series, line_chart

    path = tmp_path / "c.png"
    x = list(range(101))
    line_chart(path, x, [Series("y", [float(v) for v in x])], marks=[50], marks_label="flag", xlabel="frame",
               size=(960, 420))
    img = cv2.imread(str(path))
    assert img.shape == (420, 960, 3)
    left, right, top, bottom = 70, 20, 20, 55  # the chart's margins
    blue = np.all(np.abs(img.astype(int) - COLOURS[0]) < 30, axis=2)
    for xv in (10, 50, 90):  # ticks 0..100 on both axes: y = x maps to the diagonal of the plot box
        u = round(left + xv / 100 * (960 - left - right))
        v = round(420 - bottom - xv / 100 * (420 - top - bottom))
        assert blue[v - 3:v + 4, u].any(), (xv, u, v)
    red = np.all(np.abs(img.astype(int) - COLOURS[3]) < 30, axis=2)
    u50 = round(left + 0.5 * (960 - left - right))
    assert red[420 - bottom - 6, u50 - 1:u50 + 2].any() and not red[420 - bottom - 6, left + 5:u50 - 5].any()


def test_the_monitor_plot_loads_no_matplotlib(tmp_path):
    import subprocess
    import sys

    code = ("import sys; from pathlib import Path; from advseg.needle.monitor import plot_monitor; "
            "plot_monitor([{'frame': i, 'length_mm': float(i), 'reference_mm': 1.0, 'misaligned': i == 3} "
            f"for i in range(9)], {{'onset_frame': 2}}, Path(r'{tmp_path / 'm.png'}')); "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False" and (tmp_path / "m.png").stat().st_size > 1000
