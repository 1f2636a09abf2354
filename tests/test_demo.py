"""``make demo`` end to end at toy size: both modes and composites simulated, trained, scored per mode, re-scored."""

import json

from conftest import compose_cfg

from advseg.cli.demo import demo


def test_demo_trains_on_both_modes_and_scores_each_kind_of_frame(tmp_path, capsys):
    over = [f"paths.output_dir={tmp_path / 'run'}", f"paths.data_dir={tmp_path / 'data'}", "debug=fast",
            "data.simulate.n_sweeps=4", "data.simulate.frames_per_sweep=3", "data.simulate.image_size=[64,64]",
            "data.image_size=[64,64]", "data.batch_size=4", "heldout.n_sweeps=4", "heldout.frames_per_sweep=2",
            "heldout.n_overlays=1", "generator.encoder=mobilenet_v2",  # the quickstart's four stages and decoder widths
            "loss.terms.contextual.layers=[relu1_2]", "trainer.accelerator=cpu"]
    summary = demo(compose_cfg("demo", over))
    # 4 sweeps with half composites: one insertion, one transverse, two composite sweeps (held out: the same mix)
    assert sorted(summary["by_mode"]) == ["composite", "insertion", "transverse"]
    assert {m: s["n_frames"] for m, s in summary["by_mode"].items()} == {"composite": 4, "insertion": 2, "transverse": 2}
    out = capsys.readouterr().out
    assert "  transverse:" in out and "  insertion:" in out and "held-out sweeps:" in out
    assert out.rstrip().splitlines()[-1].startswith("total time:")
    stages = json.loads((tmp_path / "run" / "demo_summary.json").read_text())["stages"]
    assert set(stages) == {"simulate_train_data_s", "train_s", "simulate_heldout_s", "evaluate_s", "total_s"}
    assert stages["total_s"] >= sum(v for k, v in stages.items() if k != "total_s") > 0
    assert (tmp_path / "data" / "sim-both-4x3-64x64-composite0.5-seed0" / "dataset.json").is_file()
    again = demo(compose_cfg("demo", over))  # a finished run is scored again, on the same held-out folder
    assert "holds a finished run" in capsys.readouterr().out
    assert again["iou"] == summary["iou"]
