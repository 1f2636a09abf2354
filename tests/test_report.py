"""Ablation tables from fake run folders with known metrics."""

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from advseg.report.table import build_tables, compare, load_rows, write_report

ROOT = Path(__file__).resolve().parents[1]

METRICS = ("recall", "precision", "iou", "continuity", "tip_error_mm", "angle_error_deg", "center_error_mm", "time_ms")


def bench_script(name: str):
    """``scripts/<name>.py`` imported as a module (the benchmark scripts are not part of the package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def fake_run(root: Path, folder: str, name: str, seed: int, values: dict, per_image: list[float], missed: int = 0,
             phase: str = "supervised", commit: str = "abc123", frame_std: float = 0.0):
    run = root / folder
    (run / "eval").mkdir(parents=True)
    (run / "config.yaml").write_text(yaml.safe_dump({"run_name": name, "seed": seed}))
    (run / "meta.json").write_text(json.dumps({"git_commit": commit}))
    metrics = {k: {"mean": v, "std": frame_std, "median": v, "n": 4} for k, v in values.items()}
    metrics.update(missed_frames=missed, n_frames_with_needle=len(per_image), source={"checkpoint_phase": phase})
    (run / "eval" / "metrics.json").write_text(json.dumps(metrics))
    with (run / "eval" / "per_image.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["id", "sweep", "frame", "iou"])
        for i, v in enumerate(per_image):  # 8 sweeps of 2 frames
            w.writerow([f"s{i // 2}_f{i % 2}", f"s{i // 2}", i % 2, v])


def base_values(**kw):
    v = dict(recall=0.8, precision=0.7, iou=0.6, continuity=0.9, tip_error_mm=0.5, angle_error_deg=2.0,
             center_error_mm=0.2, time_ms=5.0)
    v.update(kw)
    return v


IOUS_A = [0.5, 0.6, 0.55, 0.65, 0.6, 0.58, 0.62, 0.57, 0.4, 0.7, 0.66, 0.52, 0.61, 0.59, 0.5, 0.64]


@pytest.fixture
def runs(tmp_path):
    # Folder names deliberately say nothing: rows come from each run's config.
    fake_run(tmp_path, "r1", "A", 0, base_values(iou=0.6, tip_error_mm=0.4), IOUS_A, missed=1, frame_std=0.10)
    fake_run(tmp_path, "r2", "A", 1, base_values(iou=0.7, tip_error_mm=0.6), IOUS_A, missed=2, frame_std=0.20)
    fake_run(tmp_path, "r3", "B", 0, base_values(iou=0.8, recall=0.9, time_ms=7.0), [v + 0.2 for v in IOUS_A],
             phase="adversarial", commit="def456")
    return tmp_path


def test_rows_mean_with_frame_std_and_seed_std(runs):
    rows = load_rows(runs)
    assert sorted(rows) == ["A", "B"] and len(rows["A"].runs) == 2
    a = rows["A"]
    assert a.mean("iou") == pytest.approx(0.65)
    assert a.frame_std("iou") == pytest.approx(0.15)  # the frames' std, averaged over the two seeds
    assert a.seed_std("iou") == pytest.approx(np.std([0.6, 0.7], ddof=1))
    assert np.isnan(rows["B"].seed_std("iou"))  # one seed: no spread over seeds


def test_comparison_is_over_sweeps_not_frames(runs):
    rows = load_rows(runs)
    c = compare(rows["B"], rows["A"])
    assert c.n_sweeps == 8  # 16 frames in 8 sweeps: the unit of the test is the sweep
    assert c.delta == pytest.approx(0.2) and c.low == pytest.approx(0.2) and c.high == pytest.approx(0.2)
    assert c.p == pytest.approx(2 / 2 ** 8)  # exact two-sided Wilcoxon, 8 positive differences


def test_markdown_latex_and_csv_tables(runs):
    t = build_tables(load_rows(runs), order=["B", "A"], baseline="A")
    lines = t["md"].splitlines()
    assert lines[0] == ("| Method | Runs | Phase | Recall | Precision | IoU | Continuity | Tip error (mm) | "
                        "Angle error (deg) | Centre error (mm) | Time (ms) | Missed | IoU (seeds) | "
                        "dIoU vs A [95% CI, 8 sweeps] | p (Wilcoxon, 8 sweeps) |")
    assert lines[2] == ("| B | 1 | adversarial | **0.90 +- 0.00** | **0.70 +- 0.00** | **0.80 +- 0.00** | "
                        "**0.90 +- 0.00** | **0.50 +- 0.00** | **2.00 +- 0.00** | **0.20 +- 0.00** | 7.0 +- 0.0 | "
                        "0/16 | 0.800 +- - | +0.200 [+0.200, +0.200] | 0.00781 |")
    assert lines[3] == ("| A | 2 | supervised | 0.80 +- 0.15 | **0.70 +- 0.15** | 0.65 +- 0.15 | **0.90 +- 0.15** | "
                        "**0.50 +- 0.15** | **2.00 +- 0.15** | **0.20 +- 0.15** | **5.0 +- 0.2** | 3/32 | "
                        "0.650 +- 0.071 | baseline | baseline |")
    assert t["tex"].startswith("\\begin{tabular}{l" + "c" * 14 + "}")
    assert "B & 1 & adversarial & \\textbf{0.90 $\\pm$ 0.00}" in t["tex"]
    rows = list(csv.DictReader(t["csv"].splitlines()))
    assert rows[0]["method"] == "B" and rows[0]["commit"] == "def456" and rows[0]["phase"] == "adversarial"
    assert float(rows[1]["iou_std_seeds"]) == pytest.approx(np.std([0.6, 0.7], ddof=1), rel=1e-5)
    assert rows[1]["missed_frames"] == "3" and rows[0]["p_iou_sweeps"] == "0.0078125"


def test_write_report_files_and_errors(runs, tmp_path):
    out = tmp_path / "report"
    write_report(runs, out, baseline="A")
    for f in ("table.md", "table.tex", "table.csv", "fig7_iou_sweep.png"):
        assert (out / f).exists()
    with pytest.raises(ValueError, match="baseline 'Z' is not a row"):
        write_report(runs, out, baseline="Z")
    with pytest.raises(ValueError, match="no run folder"):
        write_report(tmp_path / "empty", out)


def test_domain_benchmark_renders_every_set_and_keeps_its_commentary(tmp_path):
    """benchmarks/domain.md: (a)-(d) per recipe as mean +- std over seeds, per-seed rows, the CPU and config
    hash named, and the hand-written commentary kept when the script writes the file again."""
    from advseg.report.benchmark import COMMENTARY

    bench = bench_script("bench_domain")

    def row(seed, d_iou, axis):
        sets = {k: {m: 0.5 for m in bench.METRICS} | {"false_needle_share": 0.25, "n_frames": 10}
                for k in ("a_sim", "b_heldout_source", "c_real_needle_free")}
        sets["d_real_needle"] = {m: 0.0 for m in bench.METRICS} | {"iou": d_iou, "axis_found": axis,
                                                                   "false_needle_share": 0.0, "n_frames": 417}
        sets["d_real_needle_bn"] = dict(sets["d_real_needle"], iou=d_iou + 0.1)
        return {"seed": seed, "config_hash": "abc123", **sets}

    results = {"recipes": {"quickstart": [row(0, 0.1, 0.2), row(1, 0.3, 0.4)]}, "train_sources": ["s1"],
               "held_out_source": "s2", "seeds": [0, 1], "epochs": 8, "commit": "c0ffee",
               "hardware": {"processor": "Test CPU", "cpu_flags": ["avx2"], "cpu_capability": "AVX2", "cpu_threads": 2}}
    bench.write_markdown(results, tmp_path)
    md = (tmp_path / "domain.md").read_text()
    assert "commit `c0ffee`" in md and "Test CPU (avx2)" in md and "`abc123`" in md
    line = next(x for x in md.splitlines() if x.startswith("| quickstart | `abc123`"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[6] == "0.200 +- 0.141" and cells[9] == "0.300 +- 0.141" and cells[10] == "0.300 +- 0.141"
    assert "| quickstart | 1 | " in md and "(d) frames scored: 417" in md
    (tmp_path / "domain.md").write_text(md.split(COMMENTARY)[0] + COMMENTARY + "\n\nOur reading.\n")
    bench.write_markdown(results, tmp_path)
    assert (tmp_path / "domain.md").read_text().endswith(COMMENTARY + "\n\nOur reading.\n")
    assert json.loads((tmp_path / "domain.json").read_text())["commit"] == "c0ffee"


def test_fewshot_benchmark_splits_by_time_and_labels_the_reference_axis(tmp_path):
    """scripts/bench_fewshot.py: thirds in recording order, k labels spread over the first, each label the
    reference mask's fitted ends; the md names the frame ranges and gives mean +- std per k."""
    import cv2
    import numpy as np

    bench = bench_script("bench_fewshot")
    ids = [f"f{i:03d}" for i in range(30)]
    first, gap, last = bench.parts(ids)
    assert (first[-1], gap[0], gap[-1], last[0]) == ("f009", "f010", "f019", "f020")
    assert bench.spread(first, 3) == ["f000", "f004", "f009"] and bench.spread(first, 0) == []
    mask = cv2.line(np.zeros((100, 200), np.uint8), (20, 80), (170, 30), 1, 5) > 0
    x0, y0, x1, y1 = bench.reference_line(mask, (0.1, 0.1))
    ends = sorted([(x0, y0), (x1, y1)])
    assert np.allclose(ends, [(20, 80), (170, 30)], atol=3), ends
    rows = [{"k": k, "seed": s, "labelled": [], "config_hash": None if k == 0 else "h", "train_wall_s": None,
             "iou": 0.1 * k + 0.05 * s, "recall": 0.0, "precision": 0.0, "axis_found": 0.0, "tip_error_mm": None,
             "gate_passed": 0.5, "gate_on_axis": None} for k in (0, 10) for s in (0, 1)]
    bench.write_markdown({"commit": "c0ffee", "hardware": {"processor": "Test CPU", "cpu_flags": [], "cpu_threads": 2},
                          "seeds": [0, 1], "epochs": 4, "share": 0.25, "finetune": ["x=1"], "rows": rows,
                          "frames": {"first": [16, 154], "gap": [155, 293], "last": [294, 447]}}, tmp_path)
    md = (tmp_path / "fewshot.md").read_text()
    assert "frames 16-154" in md and "frames 294-447" in md and "2.3 s" in md
    assert "| quickstart | 10 | 1.025 +- 0.035 |" in md and "| quickstart | 0 | 0.025 +- 0.035 |" in md


def test_recipe_overrides_merge_the_recipes_mix_with_more_entries(tmp_path):
    """bench_domain's recipes: a +neg recipe keeps its mined negatives beside the few-shot frames, @192 trains at
    192 px with the contextual loss pooled to the 128 px recipe's grid, and the quickstart has no mix at all."""
    import sys

    sys.path.insert(0, str(ROOT / "scripts"))
    bench = bench_script("bench_domain")
    ov = bench.recipe_overrides("quickstart+real+neg@192", 1, tmp_path, ["timtrack_cc0"], ("{root:/k,share:0.5}",))
    negatives = tmp_path / "train_negatives"
    assert f"data.mix=[{{root:{negatives},share:0.25,mine:true}},{{root:/k,share:0.5}}]" in ov
    assert (negatives / "dataset.json").is_file() and len(list((negatives / "images").iterdir())) > 10
    assert {"data.image_size=[192,192]", "loss.terms.contextual.downsample=3", "seed=1"} <= set(ov)
    assert bench.recipe_size("quickstart+real+neg@192", 64) == 192 and bench.recipe_size("quickstart", 64) == 128
    assert bench.recipe_size("sim", 64) == 64
    evals = [tmp_path / "eval_a", tmp_path / "eval_b"]
    for d in evals:
        d.mkdir()
        (d / "metrics.json").write_text("{}")
    old = {"seed": 0, "ckpt": str(tmp_path / "best.ckpt"), "commit": "c7829f7", "train_wall_s": 2700.0}
    assert bench.kept_row(old, tmp_path / "best.ckpt", False, evals) is old  # all reused: its commit stays
    assert bench.kept_row(old, tmp_path / "best.ckpt", True, evals) is None  # trained now
    assert bench.kept_row(old, tmp_path / "other.ckpt", False, evals) is None
    assert bench.kept_row(None, tmp_path / "best.ckpt", False, evals) is None
    (evals[1] / "metrics.json").unlink()
    assert bench.kept_row(old, tmp_path / "best.ckpt", False, evals) is None  # a set scored anew
    # a row scored anew keeps who trained its checkpoint; a checkpoint trained now is this commit's
    old["hardware"] = {"processor": "Xeon"}
    assert bench.training_of(old, tmp_path / "best.ckpt", None, "new", "EPYC") == {
        "train_wall_s": 2700.0, "trained_at": "c7829f7", "trained_on": "Xeon"}
    assert bench.training_of(old, tmp_path / "best.ckpt", 60.0, "new", "EPYC") == {
        "train_wall_s": 60.0, "trained_at": "new", "trained_on": "EPYC"}
    assert bench.training_of(old, tmp_path / "other.ckpt", None, "new", "EPYC")["trained_at"] is None
    assert bench.training_of({**old, "train_wall_s": None}, tmp_path / "best.ckpt", None, "new", "EPYC") == {
        "train_wall_s": None, "trained_at": None, "trained_on": None}  # trained elsewhere: not guessed
    rescored = {**old, "commit": "later", **bench.training_of(old, tmp_path / "best.ckpt", None, "later", "EPYC")}
    assert bench.training_of(rescored, tmp_path / "best.ckpt", None, "newer", "EPYC")["trained_at"] == "c7829f7"
    assert not any(o.startswith("data.mix") for o in bench.recipe_overrides("quickstart", 0, tmp_path, ["timtrack_cc0"]))
    assert "data.mix=[{root:/k,share:0.5}]" in bench.recipe_overrides("quickstart", 0, tmp_path, ["timtrack_cc0"],
                                                                      ("{root:/k,share:0.5}",))
    # +neg+look: the mined negatives too, the look-alike head on, and dltrack_apache's aponeurosis masks as
    # the negatives' lookalikes/ (timtrack_cc0 has none)
    import cv2
    import numpy as np

    from advseg.sim.backgrounds import LIBRARY

    look = tmp_path / "look"
    ov = bench.recipe_overrides("quickstart+real+neg+look", 0, look, ["timtrack_cc0", "dltrack_apache"])
    assert "loss.lookalike.weight=1.0" in ov and any(o.startswith(f"data.mix=[{{root:{look / 'train_negatives'}")
                                                      for o in ov)
    written = sorted((look / "train_negatives" / "lookalikes").iterdir())
    assert written and all(p.name.startswith("dltrack_apache__") for p in written)
    src = LIBRARY / "dltrack_apache" / "masks" / (written[0].name.split("__", 1)[1])
    np.testing.assert_array_equal(cv2.imread(str(written[0]), 0) > 0, cv2.imread(str(src), 0) > 0)


def test_a_benchmark_rerun_is_not_dirty_from_the_results_it_rewrote(tmp_path):
    import subprocess

    from advseg.provenance import git_commit

    def git(*a):
        subprocess.run(["git", "-C", str(tmp_path), *a], check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "benchmarks").mkdir()
    (tmp_path / "benchmarks" / "x.md").write_text("old\n")
    (tmp_path / "code.py").write_text("a = 1\n")
    git("add", "-A")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "c")
    clean = git_commit(tmp_path)
    assert len(clean) == 40 and "+" not in clean
    (tmp_path / "benchmarks" / "x.md").write_text("new\n")
    assert git_commit(tmp_path) == clean + "+dirty"
    assert git_commit(tmp_path, ignore=("benchmarks/",)) == clean
    (tmp_path / "code.py").write_text("a = 2\n")
    assert git_commit(tmp_path, ignore=("benchmarks/",)) == clean + "+dirty"


def test_demo_benchmark_skips_avx2_runs_only_where_native_kernels_are_avx2():
    """scripts/bench_demo.py: on an AVX2-only CPU the `avx2` runs would repeat `native`; elsewhere they are kept."""
    bench = bench_script("bench_demo")
    wholes = ["before:native", "after:native", "after:avx2"]
    assert bench.without_redundant_avx2(wholes, "AVX2") == (["before:native", "after:native"], True)
    assert bench.without_redundant_avx2(wholes, "AVX512") == (wholes, False)
    assert bench.without_redundant_avx2(["native", "avx2"], "avx2") == (["native"], True)
    assert bench.without_redundant_avx2(["native"], "AVX2") == (["native"], False)


def test_tune_benchmark_composes_its_study_in_a_fresh_process(tmp_path):
    """scripts/bench_tune.py composes ``tune`` outside the CLI (no conftest registering the structured configs),
    with an adversarial phase longer than the pruner's warm-up (else nothing could be pruned)."""
    import subprocess
    import sys

    code = ("import importlib.util, pathlib, sys; s = importlib.util.spec_from_file_location('b', sys.argv[1]); "
            "m = importlib.util.module_from_spec(s); s.loader.exec_module(m); "
            "cfg, over = m.study_config(pathlib.Path(sys.argv[2]), 3, 'median', m.SMALL); "
            "print(cfg.n_trials, cfg.pruner.name, 'sim' in cfg, "
            "cfg.phases.adversarial_epochs > cfg.pruner.n_warmup_steps)")
    proc = subprocess.run([sys.executable, "-c", code, str(ROOT / "scripts" / "bench_tune.py"), str(tmp_path)],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    # the pruner judges the adversarial phase after its warm-up: that phase must have an epoch to judge
    assert proc.stdout.split() == ["3", "median", "True", "True"]


def test_demo_bench_before_and_previous_recipes_are_the_older_quickstart():
    """bench_demo's `before` row keeps smp's default decoder on all five encoder stages, 40 x 16 frames and no BCE on
    the current quickstart (a `before` breakdown run on the light decoder measured 1018 s where the old recipe takes
    2220 s); `previous` is the current quickstart with the five-stage encoder, the half-width decoder and the
    contextual loss pooled 2x (1eb4bba-5065793), everything else equal."""
    from omegaconf import OmegaConf

    from advseg.config import compose_config
    from advseg.jobs.schemas import register_schemas

    bench = bench_script("bench_demo")
    register_schemas()
    after = compose_config("demo", bench.RECIPES["after"])
    before = compose_config("demo", bench.RECIPES["before"])
    assert before.generator.decoder_channels is None and before.generator.encoder == after.generator.encoder
    assert before.generator.encoder_depth == 5 and after.generator.encoder_depth == 4
    assert (before.data.simulate.n_sweeps, before.data.simulate.frames_per_sweep) == (40, 16)
    assert before.loss.terms.bce.weight == 0.0 and after.loss.terms.bce.weight == 1.0
    assert list(after.generator.decoder_channels) == [32, 16, 8, 8] and after.data.simulate.frames_per_sweep == 12
    assert after.loss.terms.contextual.downsample == 4
    previous = OmegaConf.to_container(compose_config("demo", bench.RECIPES["previous"]))
    expected = OmegaConf.to_container(after)
    expected["generator"].update(encoder_depth=5, decoder_channels=[128, 64, 32, 16, 8])
    expected["loss"]["terms"]["contextual"]["downsample"] = 2
    assert previous == expected


def test_domain_recipes_keep_the_network_and_frames_they_were_measured_with():
    """bench_domain pins its quickstart recipes (smp's default decoder, 40 x 16 frames), whatever the quickstart
    experiment now says, so that a seed added later trains what the row's other seeds trained."""
    from advseg.config import compose_config
    from advseg.jobs.schemas import register_schemas

    bench = bench_script("bench_domain")
    register_schemas()
    for recipe in ("quickstart", "quickstart+real+neg+faint"):
        cfg = compose_config("train", bench.RECIPES[recipe])
        assert cfg.generator.decoder_channels is None and cfg.generator.encoder == "resnet18"
        assert (cfg.data.simulate.n_sweeps, cfg.data.simulate.frames_per_sweep) == (40, 16)
        assert cfg.loss.terms.bce.weight == 0.0  # measured before the quickstart's BCE term
    light = compose_config("train", bench.RECIPES["quickstart-light"])
    assert light.loss.terms.bce.weight == 0.0
    assert list(light.generator.decoder_channels) == [128, 64, 32, 16, 8]
    assert light.data.simulate.frames_per_sweep == 12
    assert light.data.root != compose_config("train", bench.RECIPES["quickstart"]).data.root  # no shared folder
    with_bce = compose_config("train", bench.RECIPES["quickstart-bce"])
    assert with_bce.loss.terms.bce.weight == 1.0 and with_bce.generator == light.generator
    assert with_bce.data.root == light.data.root and with_bce.loss.terms.dice == light.loss.terms.dice
    for recipe in ("quickstart", "quickstart-light", "quickstart-bce"):  # the five-stage network they were measured on
        cfg = compose_config("train", bench.RECIPES[recipe])
        assert cfg.generator.encoder_depth == 5 and cfg.loss.terms.contextual.downsample == 2
    now = compose_config("train", ["experiment=quickstart"])
    d4 = compose_config("train", bench.RECIPES["quickstart-d4"])
    assert d4.generator == now.generator and d4.loss == now.loss and d4.data == now.data


def test_predict_bench_bare_script_loads_a_checkpoint_with_its_own_decoder_widths(learned_run, tmp_path):
    """bench_predict's bare OpenCV + PyTorch script rebuilds the checkpoint's network, decoder widths included
    (the tiny model's [64,32,16,16,8]; built with smp's default widths it could not load the quickstart model)."""
    import subprocess
    import sys

    bench = bench_script("bench_predict")
    run_dir, _ = learned_run
    video = tmp_path / "rec.mp4"
    bench.make_video(video, 3, (96, 112))
    (tmp_path / "bare.py").write_text(bench.BARE)
    proc = subprocess.run([sys.executable, str(tmp_path / "bare.py"), str(run_dir / "checkpoints" / "last.ckpt"),
                           str(video), str(tmp_path), "1"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-1500:]
    assert proc.stdout.split()[-1] == "3"  # FRAMES_S <seconds> N <frames>
    with (tmp_path / "bare.csv").open() as f:
        assert [int(r[0]) for r in csv.reader(f)] == [0, 1, 2]


def test_predict_bench_bare_script_builds_the_checkpoints_encoder_depth(tmp_path):
    """The bare script builds as many encoder stages as the checkpoint's generator (the quickstart's four, with four
    decoder widths; built with smp's five it refused the quickstart model), so its masks are the checkpoint's own."""
    import subprocess
    import sys

    import torch

    from advseg.models import build_generator

    bench = bench_script("bench_predict")
    spec = {"arch": "unet", "encoder": "resnet18", "encoder_depth": 4, "decoder_channels": [32, 16, 8, 8]}
    net = build_generator(**spec).eval()
    ckpt = tmp_path / "d4.ckpt"
    torch.save({"hyper_parameters": {"generator": spec, "preprocess": {"image_size": [64, 64]}},
                "state_dict": {f"generator.{k}": v for k, v in net.state_dict().items()}}, ckpt)
    video = tmp_path / "rec.mp4"
    bench.make_video(video, 2, (64, 64))
    (tmp_path / "bare.py").write_text(bench.BARE)
    proc = subprocess.run([sys.executable, str(tmp_path / "bare.py"), str(ckpt), str(video), str(tmp_path), "1"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-1500:]
    assert proc.stdout.split()[-1] == "2"


def test_domain_merge_of_some_seeds_keeps_the_recipes_other_seeds():
    """``--recipes r --seeds 1 2 --merge`` adds seeds 1 and 2 to r's seed 0 (it dropped seed 0 before), each earlier
    row with its own commit."""
    bench = bench_script("bench_domain")
    old = [{"seed": 0, "x": 0.5}, {"seed": 1, "x": 0.1}]
    previous = {("r", r["seed"]): {"commit": "abc", **r} for r in old}
    rows = [{"seed": 2, "x": 0.3, "commit": "new"}, {"seed": 1, "x": 0.2, "commit": "new"}]
    merged = bench.merged_seeds(rows, old, previous, "r")
    assert [(r["seed"], r["x"], r["commit"]) for r in merged] == [(0, 0.5, "abc"), (1, 0.2, "new"), (2, 0.3, "new")]
    assert bench.merged_seeds(rows, [], {}, "r") == sorted(rows, key=lambda r: r["seed"])


def test_domain_header_names_every_seed_with_a_row():
    """A --merge run of one seed keeps the other recipes' three: the header lists the seeds of all rows."""
    bench = bench_script("bench_domain")
    results = {"recipes": {"a": [{"seed": 0}, {"seed": 1}, {"seed": 2}], "b": [{"seed": 0}]}, "seeds": [0]}
    assert bench.seeds_of(results) == [0, 1, 2]


def test_predict_bench_keeps_one_export_per_checkpoint(tmp_path):
    """bench_predict reuses an export only for the checkpoint it was made from: another file, or the same path
    retrained, gets its own folder (a folder per backend alone once timed and compared a stale model)."""
    bench = bench_script("bench_predict")
    a, b = tmp_path / "a.ckpt", tmp_path / "b.ckpt"
    a.write_bytes(b"weights one")
    b.write_bytes(b"weights two")
    fa = bench.export_folder(a, "openvino", tmp_path)
    assert fa == bench.export_folder(a, "openvino", tmp_path) != bench.export_folder(b, "openvino", tmp_path)
    assert fa != bench.export_folder(a, "onnx", tmp_path)
    a.write_bytes(b"weights one, retrained")
    assert bench.export_folder(a, "openvino", tmp_path) != fa


def test_rank_scores_put_a_learned_needle_above_the_background_and_the_complement_below(learned_run, tmp_path):
    """bench_rank's pixel AUC: high on the needles a model learned, one minus that with the reference swapped for
    its complement (the background as "needle", the real recording's pattern), and a missing checkpoint is
    refused with exit 2."""
    import shutil
    import subprocess
    import sys

    import cv2

    from advseg.data.format import read_png
    from advseg.inference import Segmenter

    bench = bench_script("bench_rank")
    run_dir, ds = learned_run
    seg = Segmenter.from_checkpoint(run_dir / "checkpoints" / "best.ckpt")
    learned = bench.rank_scores(seg, Path(ds), 1, np.random.default_rng(0))
    assert learned["frames"] >= 6 and learned["pixel_auc"] > 0.9 and learned["mean_on"] > 10 * learned["mean_off"]
    assert learned["touched"] > 0.8 and learned["gain"] == 1.0
    frame = np.array([[0, 100, 200, 255]], np.uint8)
    assert bench.with_gain(frame, 1.0) is frame and bench.with_gain(frame, 2.0).tolist() == [[0, 200, 255, 255]]
    assert bench.with_gain(frame.astype(np.uint16) * 200, 0.5).tolist() == [[0, 10000, 20000, 25500]]

    swapped = tmp_path / "swapped"
    shutil.copytree(ds, swapped)
    for p in (swapped / "masks").iterdir():
        m = read_png(p) > 0
        cv2.imwrite(str(p), (~m if m.any() else m).astype(np.uint8) * 255)  # needle-free frames stay needle-free
    off = bench.rank_scores(seg, swapped, 1, np.random.default_rng(0))
    assert off["pixel_auc"] < 0.1 and abs(off["pixel_auc"] - (1 - learned["pixel_auc"])) < 0.05
    assert off["median_share_above"] > 0

    out = tmp_path / "bench"
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "bench_rank.py"), "--ckpts", str(tmp_path / "no.ckpt"),
                           "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 2 and "no.ckpt" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "bench_rank.py"), "--ckpts", str(tmp_path / "no.ckpt"),
                           "--sets", "d_real_needle", "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 2 and "'d_real_needle'" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "bench_rank.py"), "--ckpts", str(tmp_path / "no.ckpt"),
                           "--gains", "1", "0", "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 2 and "--gains" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_timed_calls_and_median_seconds_time_each_call_after_the_warm_up(monkeypatch):
    """The benchmarks' one timer: the warm-up calls are timed together and left out of the median, and the
    sync hook runs before every clock read (a GPU's queued work counts in the call that queued it)."""
    from advseg.report import benchmark

    clock, events = [0.0], []
    monkeypatch.setattr(benchmark.time, "perf_counter", lambda: events.append("clock") or clock[0])
    durations = iter([5.0, 7.0, 1.0, 3.0, 2.0])

    def fn():
        clock[0] += next(durations)

    warm, times = benchmark.timed_calls(fn, 3, warmup=2, sync=lambda: events.append("sync"))
    assert warm == 12.0 and times == [1.0, 3.0, 2.0]
    assert events[:3] == ["sync", "clock", "sync"] and events.count("sync") == 5
    durations = iter([9.0, 4.0, 1.0, 6.0])
    assert benchmark.median_seconds(fn, 3) == 4.0  # 9 s is the warm-up
    with pytest.raises(ValueError, match="n=0"):
        benchmark.median_seconds(fn, 0)
