"""Self-training: the shape gate keeps needle-shaped predictions as pseudo-labels; bad input is one line."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from advseg.data.format import read_png
from advseg.data.letterbox import Letterbox
from advseg.inference import Segmenter
from advseg.needle.shape import ShapeLimits
from advseg.selftrain import frames_and_spacing, pseudo_label

from conftest import compose_cfg


def bright_pixel_segmenter() -> Segmenter:
    """A real network, a 1x1 convolution: logit = 40 (x - 0.8) on the min-max normalised frame."""
    net = torch.nn.Conv2d(1, 1, 1)
    with torch.no_grad():
        net.weight.fill_(40.0)
        net.bias.fill_(-32.0)
    return Segmenter(net, Letterbox(None, 1))


def _frames(folder: Path) -> list[Path]:
    """Dark layered tissue with a bright straight needle (two frames) or a bright curved band (one)."""
    folder.mkdir(parents=True)
    rng = np.random.default_rng(0)
    rr = np.mgrid[:120, :160][0]
    for name in ("needle_a", "needle_b", "band"):
        img = (60 + 20 * np.cos(2 * np.pi * rr / 10) + rng.normal(0, 3, (120, 160))).clip(0, 255).astype(np.uint8)
        if name == "band":
            cv2.ellipse(img, (80, 130), (70, 70), 0, 190, 350, 255, 3)
        else:
            cv2.line(img, (20, 30 if name == "needle_a" else 40), (140, 90), 255, 3)
        cv2.imwrite(str(folder / f"{name}.png"), img)
    return sorted(folder.iterdir())


def test_pseudo_labels_are_the_needle_shaped_predictions(tmp_path):
    files = _frames(tmp_path / "frames")
    stats = pseudo_label(bright_pixel_segmenter(), files, (0.2, 0.2), ShapeLimits(), tmp_path / "pseudo",
                         {"round": 1})
    assert (stats["frames"], stats["accepted"]) == (3, 2) and stats["rejected_by"]["bend"] == 1
    kept = sorted(p.stem for p in (tmp_path / "pseudo" / "images").iterdir())
    assert kept == ["needle_a", "needle_b"]
    mask = read_png(tmp_path / "pseudo" / "masks" / "needle_a.png") > 0
    line = cv2.line(np.zeros((120, 160), np.uint8), (20, 30), (140, 90), 1, 3) > 0
    assert (mask & line).sum() / (mask | line).sum() > 0.8  # the prediction itself is the label
    info = json.loads((tmp_path / "pseudo" / "dataset.json").read_text())
    assert info["pseudo_labels"]["accepted"] == 2 and info["pixel_spacing_mm"] == [0.2, 0.2]


def test_frames_need_a_spacing_and_never_an_evaluation_only_folder(tmp_path):
    files = _frames(tmp_path / "frames")
    assert frames_and_spacing(tmp_path / "frames", [0.1, 0.2]) == (files, (0.1, 0.2))
    with pytest.raises(ValueError, match=r"pixel_spacing_mm: needed for frames="):
        frames_and_spacing(tmp_path / "frames", None)
    with pytest.raises(ValueError, match=r"pixel_spacing_mm=\[0.1, -1\]"):
        frames_and_spacing(tmp_path / "frames", [0.1, -1])
    (tmp_path / "frames" / "dataset.json").write_text(json.dumps({"pixel_spacing_mm": [0.3, 0.3],
                                                                 "evaluation_only": True}))
    with pytest.raises(ValueError, match="evaluation_only"):
        frames_and_spacing(tmp_path / "frames", None)


def test_selftrain_round_fine_tunes_with_the_pseudo_labels_mixed_in(tiny_run, tmp_path):
    """One round from a trained run: pseudo-labels written, a run trained from the checkpoint with them
    in data.mix and the starting run's splits, and selftrain.json naming the model."""
    from advseg.selftrain import selftrain

    files = _frames(tmp_path / "frames")
    out = tmp_path / "st"
    # threshold=0 makes each prediction the whole frame, one part that these loose limits pass: the tiny
    # model's masks are not needle-shaped, the round's plumbing is what is under test.
    loose = ["threshold=0.0", "shape.min_length_mm=0", "shape.max_width_mm=1000", "shape.max_bend_mm=1000", "shape.angle_range_deg=[0,90]",
             "shape.min_layer_coherence=2", "shape.min_area_px=1"]
    cfg = compose_cfg("selftrain", [f"ckpt_path={tiny_run / 'checkpoints' / 'best.ckpt'}", f"frames={files[0].parent}",
                                    "pixel_spacing_mm=[0.2,0.2]", f"paths.output_dir={out}", "rounds=1", "min_pseudo=0",
                                    "finetune.phases.supervised_epochs=1", "finetune.data.epoch_samples=4", *loose])
    summary = selftrain(cfg)
    r = summary["rounds"][0]
    assert (r["frames"], r["accepted"]) == (3, 3)
    assert json.loads((out / "selftrain.json").read_text())["model"] == summary["model"]
    run_cfg = (out / "round1" / "run" / "config.yaml").read_text()
    assert str(out / "round1" / "pseudo") in run_cfg and str(tiny_run / "checkpoints" / "best.ckpt") in run_cfg
    assert summary["model"] == str(out / "round1" / "run" / "checkpoints" / "last.ckpt")
    assert Path(summary["model"]).is_file()
    assert json.loads((out / "round1" / "run" / "splits.json").read_text())["val"] == \
        json.loads((tiny_run / "splits.json").read_text())["val"]


def test_selftrain_stops_when_nothing_passes_and_refuses_bad_values(tiny_run, tmp_path):
    from advseg.selftrain import selftrain

    files = _frames(tmp_path / "frames")
    base = [f"ckpt_path={tiny_run / 'checkpoints' / 'best.ckpt'}", f"frames={files[0].parent}",
            "pixel_spacing_mm=[0.2,0.2]"]
    strict = selftrain(compose_cfg("selftrain", base + [f"paths.output_dir={tmp_path / 'a'}", "threshold=0.0"]))
    assert strict["rounds"][0]["accepted"] == 0 and "stopped" in strict["rounds"][0]
    assert not (tmp_path / "a" / "round1" / "run").exists()
    for bad, match in (("rounds=0", "rounds=0"), ("share=1.5", "share=1.5")):
        with pytest.raises(ValueError, match=match):
            selftrain(compose_cfg("selftrain", base + [f"paths.output_dir={tmp_path / 'b'}", bad]))
