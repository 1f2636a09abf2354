"""Grad-CAM grids for UNet++ and DeepLabV3+, and an ablation suite end to end on tiny data."""

import json
from pathlib import Path

import pytest
import yaml
from conftest import TINY_ADV, compose_cfg, tiny_suite, tiny_train_overrides

from advseg.cli.ablate import ablate
from advseg.cli.gradcam import run_gradcam
from advseg.training.run import train


@pytest.fixture(scope="module")
def two_runs(sim_dataset, tmp_path_factory):
    out = {}
    for arch in ("unetplusplus", "deeplabv3plus"):
        run = tmp_path_factory.mktemp(arch)
        train(compose_cfg("train", tiny_train_overrides(run, sim_dataset) + ["debug=fast", f"generator={arch}",
                                                                             "generator.encoder=mobilenet_v2",
                                                                             "generator.decoder_channels=null"]))
        out[arch] = run / "checkpoints" / "best_adversarial.ckpt"
    return out


@pytest.mark.slow
def test_gradcam_grid_for_unetplusplus_and_deeplabv3plus(two_runs, sim_dataset, tmp_path):
    ckpts = ",".join(str(p) for p in two_runs.values())
    cfg = compose_cfg("gradcam", [f"ckpts=[{ckpts}]", f"data.root={sim_dataset}", f"paths.output_dir={tmp_path}",
                                  "n_frames=2", "threshold=0.3"])
    s = run_gradcam(cfg)
    assert (tmp_path / "gradcam_grid.png").exists() and (tmp_path / "scores.csv").exists()
    assert len(s["per_checkpoint"]) == 2 and len(s["frames"]) == 2
    layers = {r.split(",")[2] for r in (tmp_path / "scores.csv").read_text().splitlines()[1:]}
    assert layers == {"decoder.blocks.x_0_4", "decoder.block2"}
    for label, v in s["per_checkpoint"].items():
        n_missing = sum(1 for x in s["no_prediction"] if x["label"] == label)
        assert v["n_frames_with_prediction"] + n_missing == 2
        if v["n_frames_with_prediction"]:
            assert 0.0 <= v["mean_mass_in_needle"] <= 1.0
    # The maps themselves, at a threshold where each model marks a tenth of the frame: a CAM that is
    # zero everywhere, constant, or on another grid would pass the table above unnoticed.
    import numpy as np

    from advseg.data.format import IMAGE_DIR, MASK_DIR, read_png
    from advseg.explain.gradcam import gradcam_frame
    from advseg.inference import Segmenter

    fid = s["frames"][0]
    image = read_png(sim_dataset / IMAGE_DIR / f"{fid}.png")
    gt = read_png(sim_dataset / MASK_DIR / f"{fid}.png") > 0
    for ckpt in two_runs.values():
        threshold = float(np.quantile(Segmenter.from_checkpoint(ckpt).predict(image).prob, 0.9))
        res = gradcam_frame(Segmenter.from_checkpoint(ckpt, threshold=threshold), image, gt)
        assert res.has_prediction and res.cam.shape == image.shape
        assert res.cam.min() >= 0 and res.cam.max() > 0 and res.cam.std() > 0
        assert 0.0 <= res.mass_in_needle <= 1.0


def test_frames_without_prediction_are_reported(two_runs, sim_dataset, tmp_path):
    cfg = compose_cfg("gradcam", [f"ckpts=[{two_runs['deeplabv3plus']}]", f"data.root={sim_dataset}",
                                  f"paths.output_dir={tmp_path}", "n_frames=2", "threshold=1.0"])
    s = run_gradcam(cfg)
    assert len(s["no_prediction"]) == 2 and s["per_checkpoint"][next(iter(s["per_checkpoint"]))]["n_frames_with_prediction"] == 0


@pytest.mark.slow
def test_ablation_suite_scores_phase_two_skips_by_run_key_and_reruns_a_changed_row(sim_dataset, tmp_path):
    adv = list(TINY_ADV)
    suite = tiny_suite(tmp_path, sim_dataset)
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(suite))
    over = [f"suite={path}", f"paths.output_dir={tmp_path / 'out'}"]
    r = ablate(compose_cfg("ablate", over), task_overrides=over)
    assert len(r["done"]) == 3 and not r["skipped"]
    md = (tmp_path / "out" / "table.md").read_text()
    assert "| U-Net Dice | 1 | supervised |" in md and "| AdvSeg tiny | 1 | adversarial |" in md
    assert "| AdvSeg tiny control | 1 | adversarial |" in md and "baseline" in md
    runs = tmp_path / "out" / "runs"
    ev = json.loads((runs / "advseg_tiny_seed0" / "eval" / "metrics.json").read_text())
    assert ev["source"]["checkpoint_phase"] == "adversarial"  # the AdvSeg row is scored on its phase-2 model
    control = yaml.safe_load((runs / "advseg_tiny_control_seed0" / "config.yaml").read_text())
    full = yaml.safe_load((runs / "advseg_tiny_seed0" / "config.yaml").read_text())
    assert control["loss"]["terms"]["adversarial"]["weight"] == 0 and full["loss"]["terms"]["adversarial"]["weight"] == 0.1
    assert control["phases"] == full["phases"] and control["optim"] == full["optim"]
    settings = json.loads((tmp_path / "out" / "settings.json").read_text())
    assert len(settings["commits"]) == 1 and settings["seeds"] == [0] and len(settings["run_keys"]) == 3
    again = ablate(compose_cfg("ablate", over), task_overrides=over)
    assert not again["done"] and len(again["skipped"]) == 3  # same config, same code: nothing reruns
    # A changed config reruns that row alone; the old run is kept under stale/.
    suite["runs"][1]["overrides"] = adv + ["optim.generator.lr=1e-3"]
    path.write_text(yaml.safe_dump(suite))
    changed = ablate(compose_cfg("ablate", over), task_overrides=over)
    assert [Path(d).name for d in changed["done"]] == ["advseg_tiny_seed0"] and len(changed["skipped"]) == 2
    stale = list((tmp_path / "out" / "stale").iterdir())
    assert len(stale) == 1 and stale[0].name.startswith("advseg_tiny_seed0-") and (stale[0] / "eval" / "metrics.json").exists()
    rerun = yaml.safe_load((runs / "advseg_tiny_seed0" / "config.yaml").read_text())
    assert rerun["optim"]["generator"]["lr"] == 1e-3


def test_table1_suites_have_a_control_for_every_adversarial_row():
    from advseg.jobs.suite import load_suite

    for name in ("table1", "table1_quick"):
        suite = load_suite(name)
        rows = {r["name"]: r for r in suite["runs"]}
        adversarial = [r for r in suite["runs"] if r["experiment"].startswith("advsegnet")
                       and "loss.terms.adversarial.weight=0" not in r.get("overrides", [])]
        assert len(adversarial) == 2
        for r in adversarial:
            c = rows[f"{r['name']} control"]
            assert c["experiment"] == r["experiment"]
            assert c["overrides"] == r.get("overrides", []) + ["loss.terms.adversarial.weight=0"]


def test_run_key_marks_a_changed_config_or_code_stale(tmp_path):
    from advseg.training.runkey import (
        EVALUATED,
        MISSING,
        RUNNING,
        STALE,
        TRAINED,
        config_hash,
        run_key,
        run_state,
        write_key,
    )

    cfg = compose_cfg("train", ["experiment=quickstart", f"paths.output_dir={tmp_path / 'a'}"])
    moved = compose_cfg("train", ["experiment=quickstart", f"paths.output_dir={tmp_path / 'b'}", "ckpt_path=x.ckpt"])
    assert config_hash(cfg) == config_hash(moved)  # where it is written and how it resumes do not change a run
    assert config_hash(cfg) != config_hash(compose_cfg("train", ["experiment=quickstart", "seed=4"]))
    run = tmp_path / "run"
    key = run_key(cfg, code="abc")
    assert run_state(run, key) == MISSING
    write_key(run, key)
    assert run_state(run, key) == RUNNING
    (run / "metrics.json").write_text("{}")
    assert run_state(run, key) == TRAINED
    (run / "eval").mkdir()
    (run / "eval" / "metrics.json").write_text("{}")
    assert run_state(run, key) == EVALUATED
    assert run_state(run, run_key(cfg, code="def")) == STALE  # new code
    assert run_state(run, run_key(compose_cfg("train", ["experiment=quickstart", "seed=4"]), code="abc")) == STALE
