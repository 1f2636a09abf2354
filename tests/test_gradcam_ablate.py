"""Grad-CAM grids for UNet++ and DeepLabV3+, and an ablation suite end to end on tiny data."""

import json

import pytest
import yaml
from conftest import compose_cfg, tiny_train_overrides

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
        out[arch] = run / "checkpoints" / "phase2_adversarial.ckpt"
    return out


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


def test_frames_without_prediction_are_reported(two_runs, sim_dataset, tmp_path):
    cfg = compose_cfg("gradcam", [f"ckpts=[{two_runs['deeplabv3plus']}]", f"data.root={sim_dataset}",
                                  f"paths.output_dir={tmp_path}", "n_frames=2", "threshold=1.0"])
    s = run_gradcam(cfg)
    assert len(s["no_prediction"]) == 2 and s["per_checkpoint"][next(iter(s["per_checkpoint"]))]["n_frames_with_prediction"] == 0


def test_ablation_suite_runs_skips_and_tabulates(sim_dataset, tmp_path):
    suite = {
        "name": "tiny", "seeds": [0], "baseline": "U-Net Dice",
        "test_data": {"root": str(sim_dataset)},
        "common": [o for o in tiny_train_overrides(tmp_path, sim_dataset) if not o.startswith(("paths.", "generator=", "loss="))]
        + ["debug=fast", "data.image_size=[64,64]", "data.num_workers=0"],
        "runs": [{"name": "U-Net Dice", "experiment": "unet_dice"},
                 {"name": "AdvSeg tiny", "experiment": "advsegnet2",
                  "overrides": ["generator.encoder=mobilenet_v2", "generator.decoder_channels=null"]}],
    }
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(suite))
    over = [f"suite={path}", f"paths.output_dir={tmp_path / 'out'}"]
    r = ablate(compose_cfg("ablate", over), task_overrides=over)
    assert len(r["done"]) == 2 and not r["skipped"]
    md = (tmp_path / "out" / "table.md").read_text()
    assert "| U-Net Dice | 1 |" in md and "| AdvSeg tiny | 1 |" in md and "baseline" in md
    settings = json.loads((tmp_path / "out" / "settings.json").read_text())
    assert settings["git_commit"] and settings["seeds"] == [0]
    again = ablate(compose_cfg("ablate", over), task_overrides=over)
    assert not again["done"] and len(again["skipped"]) == 2  # finished runs are skipped
