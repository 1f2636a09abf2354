"""Fault injection: bad input never trains, never overwrites, never prints a traceback, never runs code.

Each case asserts the exit status (2 for bad input), that the one line names the key, file or value,
and, where a run or dataset already exists, that none of its files changed (checksums).
"""

import hashlib
import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from conftest import compose_cfg, tiny_train_overrides

from advseg.config import ConfigError
from advseg.data.check import check_dataset
from advseg.data.format import DatasetError
from advseg.training.module import AdvSegModule, NonFiniteLossError
from advseg.training.run import train
from advseg.training.validate import validate_train_config

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "NO_ALBUMENTATIONS_UPDATE": "1", "PYTHONPATH": str(ROOT)}


def run(script: str, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "scripts" / f"{script}.py"), *args], capture_output=True,
                          text=True, env=ENV, cwd=cwd, timeout=300)


def checksums(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def assert_one_line(proc: subprocess.CompletedProcess, *needles: str) -> None:
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert len(err) == 1 and err[0].startswith("error: "), proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    for n in needles:
        assert n in err[0], err[0]


# -- data is simulated only where the user asked for it ------------------------------------------
def test_mistyped_data_folder_is_not_simulated(tmp_path):
    typo = tmp_path / "typo_folder"
    proc = run("train", "experiment=quickstart", "data=folder", f"data.root={typo}", f"paths.output_dir={tmp_path / 'r'}")
    assert_one_line(proc, f"data.root={typo}", "no such folder")
    assert not typo.exists()


@pytest.mark.slow
def test_reposition_without_a_model_names_the_demo_checkpoint_and_writes_nothing(tmp_path):
    """The robot loop segments with a network by default; with no model anywhere it says which, and how to get one."""
    missing = tmp_path / "nowhere" / "best.ckpt"
    out = tmp_path / "rep"
    proc = run("reposition", f"demo_ckpt={missing}", f"paths.output_dir={out}")
    assert_one_line(proc, f"demo_ckpt={missing}", "make demo", "segmentation=ground_truth")
    assert not out.exists()
    proc = run("reposition", "segmentation=ground_truth", f"ckpt_path={missing}", f"paths.output_dir={out}")
    assert_one_line(proc, "segmentation=ground_truth", f"ckpt_path={missing}")
    proc = run("reposition", "segmentation=gt", f"paths.output_dir={out}")
    assert_one_line(proc, "segmentation='gt'")
    assert not out.exists()
    out.mkdir()
    (out / "table2.md").write_text("an earlier table\n")
    proc = run("reposition", "segmentation=ground_truth", "calibrate.enabled=true", "calibrate.noise_repeats=0",
               f"paths.output_dir={out}")
    assert_one_line(proc, "calibrate.noise_repeats=0")
    assert [p.name for p in out.iterdir()] == ["table2.md"] and (out / "table2.md").read_text() == "an earlier table\n"


@pytest.mark.slow
def test_a_simulated_folder_made_with_other_settings_is_refused_unchanged(tmp_path):
    """data=sim re-uses a folder by name; one simulated with other sim.* settings is named, not trained on."""
    from advseg.sim import SimConfig, simulate_dataset

    root = simulate_dataset(tmp_path / "sim", SimConfig(), n_sweeps=2, frames_per_sweep=2, image_size=(48, 48), seed=0)
    before = checksums(root)
    spec = ["data.simulate.n_sweeps=2", "data.simulate.frames_per_sweep=2", "data.simulate.image_size=[48,48]",
            "data.simulate.seed=0", f"data.root={root}"]
    proc = run("train", *spec, "sim.speckle.decorrelation=0.5", f"paths.output_dir={tmp_path / 'r'}")
    assert_one_line(proc, f"data.root={root}", "sim.speckle.decorrelation: 0.15 there, 0.5 asked",
                    f"data=folder data.root={root}")  # the way to train on the folder as it is
    proc = run("train", *spec[:3], "data.simulate.seed=3", spec[4], f"paths.output_dir={tmp_path / 'r'}")
    assert_one_line(proc, "seed: 0 there, 3 asked")
    assert checksums(root) == before and not (tmp_path / "r").exists()


@pytest.mark.slow
def test_folder_without_dataset_json_says_how_to_write_one(tmp_path):
    root = tmp_path / "mine"
    (root / "images").mkdir(parents=True)
    (root / "images" / "a.png").write_bytes(b"x")
    before = checksums(root)
    proc = run("train", "data=folder", f"data.root={root}", f"paths.output_dir={tmp_path / 'r'}")
    assert_one_line(proc, "no dataset.json", "write_template=true")
    assert "overwrite" not in proc.stderr and checksums(root) == before
    proc = run("check_data", f"root={root}", "write_template=true")
    assert proc.returncode == 0 and json.loads((root / "dataset.json").read_text())["pixel_spacing_mm"] == [0.0, 0.0]
    proc = run("check_data", f"root={root}", "write_template=true")  # never over an existing file
    assert_one_line(proc, "already exists")


# -- resumes ----------------------------------------------------------------------------------------
@pytest.mark.slow
def test_resume_with_a_conflicting_override_leaves_the_run_byte_identical(tiny_run):
    before = checksums(tiny_run)
    last = tiny_run / "checkpoints" / "last.ckpt"
    for conflict in ("generator=unetplusplus", "data.image_size=[96,96]", "seed=9"):
        proc = run("train", f"paths.output_dir={tiny_run}", f"ckpt_path={last}", conflict)
        assert_one_line(proc, f"ckpt_path={last}", conflict.split("=")[0])
        assert checksums(tiny_run) == before


def test_resume_with_missing_overrides_uses_the_runs_own_config(tiny_run, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(tiny_run, copy)
    saved = (copy / "config.yaml").read_text()
    cfg = compose_cfg("train", [f"paths.output_dir={copy}", f"ckpt_path={copy / 'checkpoints' / 'last.ckpt'}"])
    train(cfg, overrides=[f"paths.output_dir={copy}", f"ckpt_path={copy / 'checkpoints' / 'last.ckpt'}"])
    assert (copy / "config.yaml").read_text() == saved  # not rewritten with defaults (unetplusplus, 16 sweeps)
    assert (copy / "splits.json").read_bytes() == (tiny_run / "splits.json").read_bytes()
    meta = json.loads((copy / "meta.json").read_text())
    assert len(meta["resumes"]) == 1


def test_training_into_a_finished_run_is_refused(tiny_run):
    before = checksums(tiny_run)
    proc = run("train", f"paths.output_dir={tiny_run}", "experiment=quickstart")
    assert_one_line(proc, f"paths.output_dir={tiny_run}", "ckpt_path=")
    assert checksums(tiny_run) == before


# -- nonsense settings --------------------------------------------------------------------------
@pytest.mark.parametrize("override,key", [
    ("loss.terms.dice.weight=-1", "loss.terms.dice.weight"),
    ("data.image_size=[0,0]", "data.image_size"),
    ("data.image_size=[-64,-64]", "data.image_size"),
    ("data.image_size=[64]", "data.image_size"),
    ("phases.supervised_epochs=-1", "phases.supervised_epochs"),
    ("phases.adversarial_epochs=-5", "phases.adversarial_epochs"),
    ("monitor=val/bogus", "monitor"),
    ("data.batch_size=0", "data.batch_size"),
    ("optim.generator.lr=0", "optim.generator.lr"),
    ("data.simulate.composite_fraction=1.5", "data.simulate.composite_fraction"),
    ("data.crop=sometimes", "data.crop"),
    ("generator.encoder_depth=7", "generator.encoder_depth"),
    ("generator.encoder_depth=5", "generator.decoder_channels"),  # the quickstart's four widths for five stages
    ("generator.decoder_channels=[32,16,0,8]", "generator.decoder_channels"),
])
def test_nonsense_settings_are_refused_naming_the_key(override, key):
    cfg = compose_cfg("train", ["experiment=quickstart", override])
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        validate_train_config(cfg)


@pytest.mark.parametrize("arch", ["unet_plusplus", "UNet++", "AttentionUnet", "attention-unet"])
def test_decoder_widths_are_checked_for_every_spelling_of_a_staged_decoder(arch):
    """The light check and build_generator share one spelling table: each alias of a U-Net-family decoder gets the
    width check (before, ``unet_plusplus`` and ``AttentionUnet`` skipped it and reached smp's ValueError)."""
    cfg = compose_cfg("train", ["experiment=quickstart", f"generator.arch={arch}", "generator.encoder_depth=5"])
    with pytest.raises(ConfigError, match=r"4 widths for generator\.encoder_depth=5"):
        validate_train_config(cfg)
    ok = compose_cfg("train", ["experiment=quickstart", f"generator.arch={arch}"])
    validate_train_config(ok)  # four widths for four stages


def test_the_architecture_names_load_without_torch():
    code = ("import sys\nfrom advseg.models.names import canonical_arch\nimport advseg.training.validate\n"
            "print(canonical_arch('Unet_PlusPlus'), [m for m in ('torch', 'segmentation_models_pytorch') if m in sys.modules])\n"
            "from advseg.models import build_generator, canonical_arch as c\nprint(build_generator.__module__, c('UNet++'))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, timeout=300, check=True)
    assert proc.stdout.splitlines() == ["unetplusplus []", "advseg.models.generators unetplusplus"]


@pytest.mark.slow
def test_nonsense_setting_on_the_command_line_exits_2_before_any_work(tmp_path):
    proc = run("train", "experiment=quickstart", "data.image_size=[64]", f"paths.output_dir={tmp_path / 'r'}")
    assert_one_line(proc, "data.image_size=[64]")
    proc = run("train", "optim.supervised.lr=abc")
    assert_one_line(proc, "optim.supervised.lr")
    proc = run("tune", "n_trials=-1", f"paths.output_dir={tmp_path / 't'}")
    assert_one_line(proc, "n_trials=-1")


def test_bad_training_settings_are_refused_before_lightning_is_imported(tmp_path):
    """The light check runs on the composed config first: one line, exit 2, no folder, no Lightning or torch import."""
    out = tmp_path / "r"
    proc = subprocess.run([sys.executable, "-X", "importtime", str(ROOT / "scripts" / "train.py"), "data.batch_size=0",
                           f"paths.output_dir={out}"], capture_output=True, text=True, env=ENV, timeout=300)
    assert proc.returncode == 2
    errors = [ln for ln in proc.stderr.splitlines() if not ln.startswith("import time:")]
    assert errors == ["error: data.batch_size=0: must be an integer >= 1"], errors
    imported = {ln.split("|")[-1].strip() for ln in proc.stderr.splitlines() if ln.startswith("import time:")}
    assert "advseg.data.normalise" in imported  # validate's own import: the check ran in this process
    assert not any(m == "lightning" or m.startswith("lightning.") for m in imported)
    assert "torch" not in imported  # composing the config (register_schemas) needs no torch either
    assert not out.exists()


@pytest.mark.parametrize("spacing", ["Infinity", "true", "[1, true]", "[0.1, -0.1]"])
def test_non_finite_or_boolean_spacing_is_named(sim_dataset, tmp_path, spacing):
    root = tmp_path / "ds"
    shutil.copytree(sim_dataset, root)
    raw = json.loads((root / "dataset.json").read_text())
    text = json.dumps(raw).replace(json.dumps(raw["pixel_spacing_mm"]), spacing if spacing.startswith("[")
                                   else f"[{spacing}, {spacing}]")
    (root / "dataset.json").write_text(text)
    rep = check_dataset(root)
    assert not rep.ok and any("pixel_spacing_mm" in p and "dataset.json" in p for p in rep.problems)


# -- checkpoints --------------------------------------------------------------------------------
class _RunsCode:
    def __reduce__(self):
        return (os.system, (f"touch {MARKER}",))


MARKER = Path("/tmp/advseg_pwned_marker")


@pytest.mark.slow
def test_bad_checkpoints_are_one_line_and_a_crafted_pickle_runs_nothing(tiny_run, sim_dataset, tmp_path):
    good = tiny_run / "checkpoints" / "best.ckpt"
    MARKER.unlink(missing_ok=True)
    cases = {
        "empty.ckpt": b"",
        "text.ckpt": b"this is not a checkpoint\n",
        "truncated.ckpt": good.read_bytes()[:4096],
    }
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
    torch.save({"hyper_parameters": {"generator": {"arch": "unet", "encoder": "resnet18"}},
                "state_dict": torch.load(good, map_location="cpu", weights_only=True)["state_dict"]},
               tmp_path / "wrong_arch.ckpt")
    with open(tmp_path / "crafted.ckpt", "wb") as f:
        pickle.dump({"state_dict": _RunsCode()}, f)
    for name in [*cases, "wrong_arch.ckpt", "crafted.ckpt"]:
        proc = run("eval", f"ckpt_path={tmp_path / name}", f"data.root={sim_dataset}",
                   f"paths.output_dir={tmp_path / 'ev'}")
        assert_one_line(proc, str(tmp_path / name))
    assert not MARKER.exists()
    proc = run("eval", f"ckpt_path={tiny_run}", f"data.root={sim_dataset}", f"paths.output_dir={tmp_path / 'ev'}")
    assert_one_line(proc, "is a folder")
    proc = run("train", f"init_ckpt={tmp_path / 'crafted.ckpt'}", f"paths.output_dir={tmp_path / 'r'}")
    assert_one_line(proc, "init_ckpt=", "refused")
    assert not MARKER.exists()


CRAFTED_TORCHSCRIPT = """
import sys
import torch


class Writes(torch.nn.Module):  # a network that creates and writes a file of the attacker's choosing when run
    def forward(self, x):
        t = torch.from_file(MARKER, True, 8, dtype=torch.uint8)
        t.fill_(65)
        return x + t[:1].float() * 0.0


torch.jit.script(Writes()).save(sys.argv[1])
"""


def test_a_crafted_torchscript_export_runs_nothing_unless_trusted(tiny_run, tmp_path):
    """A TorchScript export is code: every verb refuses it without trust_torchscript=true, and no file appears.

    The same export with trust_torchscript=true does write its file: the refusal is what protects."""
    from advseg.export import export_model
    from advseg.inference import Segmenter

    marker = tmp_path / "written_by_the_model"
    real = export_model(tiny_run / "checkpoints" / "last.ckpt", "torchscript", tmp_path / "real")
    evil = tmp_path / "evil"
    evil.mkdir()
    (evil / "model.json").write_text(real.read_text())  # a valid sidecar, checked, naming model.pt
    script = tmp_path / "craft.py"
    script.write_text(CRAFTED_TORCHSCRIPT.replace("MARKER", repr(str(marker))))
    subprocess.run([sys.executable, str(script), str(evil / "model.pt")], check=True, env=ENV, timeout=300)
    before = checksums(evil)
    frames = tmp_path / "frames"
    frames.mkdir()
    import cv2

    cv2.imwrite(str(frames / "f0.png"), np.full((64, 64), 90, np.uint8))
    for verb, args in (("predict", [f"src={frames}", "format=folder", "pixel_spacing_mm=[0.1,0.1]"]),
                       ("reposition", ["grid.theta_deg=[5]", "grid.dp_mm=[0]", "grid.trials=1", "sensitivity.enabled=false"]),
                       ("monitor", ["source=sim"])):
        proc = run(verb, f"model={evil / 'model.json'}", *args, f"paths.output_dir={tmp_path / verb}")
        assert_one_line(proc, "trust_torchscript")
        assert not marker.exists(), verb
    proc = run("eval", f"model={evil / 'model.json'}", f"data.root={frames}", f"paths.output_dir={tmp_path / 'ev'}")
    assert proc.returncode == 2 and not marker.exists()
    assert checksums(evil) == before
    Segmenter.from_model(evil / "model.json", trust_torchscript=True).predict(np.full((64, 64), 90, np.uint8))
    assert marker.read_bytes() == b"A" * 8  # trusted, it ran


# -- other verbs --------------------------------------------------------------------------------
@pytest.mark.slow
def test_bad_storage_urls_are_one_line(tmp_path):
    for url in ("notaurl", f"sqlite:///{tmp_path}/no/such/dir/x.db"):
        proc = run("tune", "experiment=quickstart", f"storage={url}", f"paths.output_dir={tmp_path / 't'}")
        assert_one_line(proc, f"storage={url}")


def test_check_data_without_root_or_with_an_unwritable_report(sim_dataset, tmp_path):
    assert_one_line(run("check_data"), "root")
    ro = tmp_path / "ro"
    ro.mkdir()
    (ro / "report.json").mkdir()  # a folder where the report file should go: unwritable as a file
    assert_one_line(run("check_data", f"root={sim_dataset}", f"report={ro / 'report.json'}"), "report.json")


def test_non_finite_loss_names_the_first_bad_term_and_says_no_checkpoint_exists(sim_dataset, tmp_path, monkeypatch):
    original = AdvSegModule.training_step

    def poisoned(self, batch, batch_idx):
        return original(self, dict(batch, image=batch["image"] * float("nan")), batch_idx)

    monkeypatch.setattr(AdvSegModule, "training_step", poisoned)
    cfg = compose_cfg("train", tiny_train_overrides(tmp_path / "nan", sim_dataset) + ["debug=fast"])
    with pytest.raises(NonFiniteLossError) as e:
        train(cfg)
    assert "'total'" not in str(e.value) and "no checkpoint was saved yet" in str(e.value)


def test_ctrl_c_exits_130_and_says_where_the_checkpoint_is(sim_dataset, tmp_path, monkeypatch, capsys):
    from advseg.cli.entry import run_verb

    original = AdvSegModule.training_step

    def interrupted(self, batch, batch_idx):
        if self.current_epoch == 1:
            raise KeyboardInterrupt
        return original(self, batch, batch_idx)

    monkeypatch.setattr(AdvSegModule, "training_step", interrupted)
    out = tmp_path / "int"
    cfg = compose_cfg("train", tiny_train_overrides(out, sim_dataset) + ["debug=fast"])
    with pytest.raises(SystemExit) as e:
        run_verb("advseg.training.run:train", cfg, [out])  # as if Hydra had made it: its checkpoint keeps it
    assert e.value.code == 130 and (out / "checkpoints" / "last.ckpt").is_file()
    assert f"{out / 'checkpoints' / 'last.ckpt'}" in capsys.readouterr().err


def test_ctrl_c_before_anything_is_written_leaves_no_folder(tmp_path, monkeypatch, capsys):
    """The folders Hydra made for an interrupted verb that wrote nothing are removed, as after bad input."""
    from omegaconf import OmegaConf

    import advseg.cli.predict as verb
    from advseg.cli.entry import run_verb

    out = tmp_path / "made" / "pred"
    out.mkdir(parents=True)

    def stopped(cfg):
        raise KeyboardInterrupt

    monkeypatch.setattr(verb, "predict", stopped)
    cfg = OmegaConf.create({"task_name": "predict", "paths": {"output_dir": str(out)}})
    with pytest.raises(SystemExit) as e:
        run_verb("advseg.cli.predict:predict", cfg, [out, out.parent])
    assert e.value.code == 130 and list(tmp_path.iterdir()) == []
    assert "predict wrote nothing" in capsys.readouterr().err


# -- checker and loader agree ---------------------------------------------------------------------
def test_upper_case_png_loads_in_training_and_evaluation(sim_dataset, tmp_path):
    from advseg.data.datamodule import NeedleDataModule

    root = tmp_path / "upper"
    shutil.copytree(sim_dataset, root)
    for p in [*root.glob("images/*.png"), *root.glob("masks/*.png")]:
        p.rename(p.with_suffix(".PNG"))
    assert check_dataset(root).ok
    dm = NeedleDataModule(root, image_size=(64, 64), batch_size=4)
    dm.setup("fit")
    assert dm.datasets["train"][0]["image"].shape == (1, 64, 64)


def test_a_resize_that_removes_the_needle_is_refused(tmp_path):
    from advseg.data.datamodule import NeedleDataModule
    from advseg.data.format import write_dataset

    class Fr:
        def __init__(self, k):
            self.image = np.full((64, 2000), 60, np.uint8)
            self.mask = np.zeros((64, 2000), bool)
            self.mask[30, 100 + 10 * k: 400 + 10 * k] = True  # one pixel thick: gone at 64 / 2000 scale
            self.record = {"sweep": f"s{k % 3}", "frame": k}

    write_dataset(tmp_path / "wide", ((f"f{k}", Fr(k)) for k in range(9)), {"pixel_spacing_mm": [0.1, 0.1]})
    dm = NeedleDataModule(tmp_path / "wide", image_size=(64, 64), batch_size=2)
    dm.setup("fit")
    with pytest.raises(ValueError, match=r"data\.image_size=\[64, 64\]: the resize removes the whole needle mask"):
        dm.check_resize()


def test_last_batch_of_one_is_dropped_in_training(sim_dataset):
    from advseg.data.datamodule import NeedleDataModule

    dm = NeedleDataModule(sim_dataset, image_size=(64, 64), batch_size=5)
    dm.setup("fit")
    n = len(dm.datasets["train"])
    loader = dm.train_dataloader()
    assert (n % 5 == 1) == loader.drop_last
    dm.batch_size = n - 1  # n = k (n-1) + 1 for k = 1: a last batch of one
    assert dm.train_dataloader().drop_last and len(dm.train_dataloader()) == 1


@pytest.mark.slow
def test_scoring_a_model_on_its_own_training_folder_is_refused(tiny_run, sim_dataset, tmp_path):
    out = tmp_path / "ev"
    best = tiny_run / "checkpoints" / "best.ckpt"
    proc = run("eval", f"ckpt_path={best}", f"data.root={sim_dataset}", f"paths.output_dir={out}")
    assert_one_line(proc, f"data.root={sim_dataset}", "data.split=all", "allow_train_frames=true")
    assert not out.exists()  # nothing written
    proc = run("eval", f"ckpt_path={best}", f"data.root={sim_dataset}", "data.split=val", f"paths.output_dir={out}",
               "n_overlays=0")
    assert proc.returncode == 0, proc.stderr[-2000:]
    n_val = len(json.loads((tiny_run / "splits.json").read_text())["val"])
    assert json.loads((out / "metrics.json").read_text())["n_frames"] == n_val


def test_metrics_json_is_strict(tiny_run, sim_dataset, tmp_path):
    from advseg.evaluation import evaluate

    ev = tmp_path / "ev"
    evaluate(compose_cfg("eval", [f"ckpt_path={tiny_run / 'checkpoints' / 'best.ckpt'}", f"data.root={sim_dataset}",
                                  f"paths.output_dir={ev}", "n_overlays=0", "allow_train_frames=true"]))

    def refuse(c):
        raise AssertionError(f"non-standard JSON constant {c}")

    json.loads((ev / "metrics.json").read_text(), parse_constant=refuse)
    json.loads((tiny_run / "metrics.json").read_text(), parse_constant=refuse)


def test_staging_folders_of_a_killed_writer_are_removed(tmp_path):
    from advseg.sim import SimConfig, simulate_dataset

    out = tmp_path / "ds"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (out / ".staging-deadbeef" / "images").mkdir(parents=True)  # an older writer's name, without a pid
    (out / f".staging-{int(dead.stdout)}-0badcafe" / "images").mkdir(parents=True)  # its writer has exited
    live = out / f".staging-{os.getpid()}-0fedcba9"  # a writer that still runs: another import into this folder
    (live / "images").mkdir(parents=True)
    (live / "images" / "x.png").write_bytes(b"in progress")
    simulate_dataset(out, SimConfig(), n_sweeps=2, frames_per_sweep=1, image_size=(32, 32), seed=0)
    assert list(out.glob(".staging-*")) == [live] and (live / "images" / "x.png").read_bytes() == b"in progress"
    assert (out / "dataset.json").exists()


def test_interrupted_verbs_say_what_they_left():
    from omegaconf import OmegaConf

    from advseg.training.interrupt import interrupted_message

    msg = {t: interrupted_message(OmegaConf.create({"task_name": t, "paths": {"output_dir": "/o"}}))
           for t in ("predict", "import_data", "eval", "train")}
    assert "wrote nothing" in msg["predict"] and "wrote nothing" in msg["import_data"]
    assert "may be incomplete" in msg["eval"] and "checkpoint" not in msg["predict"] + msg["eval"]
    assert "no checkpoint was written yet in /o" in msg["train"]
    imported = interrupted_message(OmegaConf.create({"task_name": "import_data", "out": "/data/x",
                                                     "paths": {"output_dir": "/o"}}))
    assert "what /data/x held before" in imported, imported


def test_a_threshold_that_is_not_a_probability_is_one_line(tiny_run, sim_dataset, tmp_path):
    from advseg.inference import Segmenter

    out = tmp_path / "e"
    proc = run("eval", f"ckpt_path={tiny_run / 'checkpoints' / 'best.ckpt'}", f"data.root={sim_dataset}",
               "data.split=val", "threshold=nan", f"paths.output_dir={out}")
    assert_one_line(proc, "threshold=nan")
    assert not out.exists()
    for value in (1.5, -0.2, float("inf"), "0.5"):
        with pytest.raises(ValueError, match="must be a probability, 0 to 1"):
            Segmenter.from_checkpoint(tiny_run / "checkpoints" / "best.ckpt", threshold=value)

def test_a_study_whose_trials_all_failed_exits_non_zero(sim_dataset, tmp_path):
    """A trial that fails while it runs (its data folder is missing; the config itself is valid)."""
    proc = run("tune", "hparams_search=paper", "n_trials=1", f"paths.output_dir={tmp_path / 't'}",
               *tiny_train_overrides(tmp_path / "unused", sim_dataset)[1:], "debug=fast",
               f"data.root={tmp_path / 'missing'}")
    assert proc.returncode == 2 and "all 1 trials failed" in proc.stderr and "no such folder" in proc.stderr, \
        proc.stderr[-2000:]


def test_dataset_errors_name_the_file():
    with pytest.raises(DatasetError, match="no such folder"):
        from advseg.data.format import require_dataset

        require_dataset(Path("/nonexistent/advseg"))


# -- predict.py keeps or removes its outputs as one --------------------------------------------
@pytest.mark.slow
def test_predict_refuses_a_frame_size_change_and_leaves_the_folder_as_it_was(tmp_path, tiny_run, sim_dataset):
    """A folder whose frames change size mid-stream: one line naming the frame, exit 2, no partial files."""
    import cv2

    src = tmp_path / "frames"
    src.mkdir()
    names = sorted(p.name for p in (sim_dataset / "images").iterdir())[:4]
    for i, name in enumerate(names):
        img = cv2.imread(str(sim_dataset / "images" / name), cv2.IMREAD_UNCHANGED)
        cv2.imwrite(str(src / name), img if i < 2 else cv2.resize(img, (96, 96)))
    out = tmp_path / "pred"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    before = checksums(out)
    proc = run("predict", f"ckpt_path={tiny_run / 'checkpoints' / 'last.ckpt'}", f"src={src}", "format=folder",
               "pixel_spacing_mm=[0.3,0.3]", f"paths.output_dir={out}")
    assert_one_line(proc, f"src={src}", "frame 2", "96 x 96")
    assert checksums(out) == before  # no needle.csv, no overlay, no staged leftovers
    proc = run("predict", f"ckpt_path={tiny_run / 'checkpoints' / 'last.ckpt'}", f"src={src}", "format=folder",
               "pixel_spacing_mm=[0.3,0.3]", f"paths.output_dir={out}", "video=false")
    assert proc.returncode == 0, proc.stderr[-2000:]  # without a video the sizes may differ
    assert (out / "needle.csv").read_text().count("\n") == 1 + 4


def test_a_run_folders_config_runs_no_code_on_resume(tmp_path, tiny_run):
    """A config.yaml naming shutil.copyfile as a callback: refused before anything is built; no marker file."""
    import yaml

    run_dir = tmp_path / "sent_to_me"
    shutil.copytree(tiny_run, run_dir)
    cfg = yaml.safe_load((run_dir / "config.yaml").read_text())
    marker = tmp_path / "marker"
    cfg.setdefault("callbacks", {})["evil"] = {"_target_": "shutil.copyfile", "src": str(run_dir / "config.yaml"),
                                               "dst": str(marker)}
    (run_dir / "config.yaml").write_text(yaml.safe_dump(cfg))
    before = checksums(run_dir)
    proc = run("train", f"ckpt_path={run_dir / 'checkpoints' / 'last.ckpt'}", f"paths.output_dir={run_dir}")
    assert_one_line(proc, "callbacks.evil._target_=shutil.copyfile", "trust_run_config=true")
    assert not marker.exists() and checksums(run_dir) == before


@pytest.mark.slow  # about a minute; run by make test-slow
def test_one_run_folder_has_one_writer_and_a_stale_lock_is_taken_over(tmp_path, sim_dataset):
    """A live writer's .lock refuses a second train.py (exit 2, nothing written); a crashed writer's does not."""
    import socket

    out = tmp_path / "run"
    out.mkdir()
    live = {"pid": os.getpid(), "host": socket.gethostname()}  # this test process: alive
    (out / ".lock").write_text(json.dumps(live))
    before = checksums(out)
    args = tiny_train_overrides(out, sim_dataset) + ["debug=fast"]
    proc = run("train", *args)
    assert_one_line(proc, f"paths.output_dir={out}", f"pid {os.getpid()}")
    assert checksums(out) == before
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (out / ".lock").write_text(json.dumps({"pid": int(dead.stdout), "host": socket.gethostname()}))
    proc = run("train", *args)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (out / "metrics.json").is_file() and not (out / ".lock").exists()


@pytest.mark.parametrize("text, culprit", [
    ("runs: [\n", "not valid YAML"),
    ("", "must be a mapping"),
    ("runs: 5\nseeds: [0]\n", "'runs' must be a list"),
    ("runs: [{name: U-Net Dice, experiment: unet_dice}, {name: 'u net: dice', experiment: unet_dice}]\nseeds: [0]\n",
     "'u net: dice' and 'U-Net Dice' both map to the run folder 'u_net_dice'"),
    ("runs: [{name: A, experiment: unet_dice}]\nseeds: zero\n", "'seeds' must be a non-empty list"),
])
@pytest.mark.slow
def test_a_bad_suite_file_is_one_line_and_trains_nothing(tmp_path, text, culprit):
    suite = tmp_path / "suite.yaml"
    suite.write_text(text)
    out = tmp_path / "abl"
    proc = run("ablate", f"suite={suite}", f"paths.output_dir={out}")
    assert_one_line(proc, str(suite), culprit)
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize("key", ["generator.encoder_weights", "loss.terms.contextual.vgg_weights"])
def test_a_crafted_pickle_as_weights_file_runs_nothing(tmp_path, sim_dataset, key):
    MARKER.unlink(missing_ok=True)
    crafted = tmp_path / "weights.pth"
    with open(crafted, "wb") as f:
        pickle.dump({"conv1.weight": _RunsCode()}, f)
    out = tmp_path / "r"
    args = tiny_train_overrides(out, sim_dataset) + ["debug=fast", f"{key}={crafted}"]
    proc = run("train", *args)
    assert_one_line(proc, f"{key}={crafted}", "refused")
    assert not MARKER.exists() and not (out / "config.yaml").exists()


@pytest.mark.slow
def test_training_inputs_of_the_wrong_shape_are_one_line(tmp_path, sim_dataset):
    """A splits file holding a list, a logger whose package is missing: one line each, exit 2, nothing trained."""
    splits = tmp_path / "splits.json"
    splits.write_text(json.dumps(["s0000_f0000"]))
    out = tmp_path / "r"
    base = tiny_train_overrides(out, sim_dataset) + ["debug=fast"]
    assert_one_line(run("train", *base, f"data.splits_file={splits}"), str(splits), "must be an object")
    assert not (out / "metrics.json").exists()
    proc = run("train", *[a for a in base if not a.startswith("logger")], "logger=mlflow")
    assert_one_line(proc, "logger=", "not installed")
    assert not (out / "metrics.json").exists()


def test_a_launcher_setup_that_is_not_a_list_of_lines_is_one_line(tmp_path):
    out = tmp_path / "abl"
    proc = run("ablate", "suite=table1_quick", "launcher.setup=5", f"paths.output_dir={out}")
    assert_one_line(proc, "launcher.setup=5", "list of shell lines")


def test_an_output_folder_that_cannot_be_made_is_one_line(sim_dataset, tmp_path):
    """A file where a folder must be: one line naming paths.output_dir, exit 2, the file unchanged."""
    blocker = tmp_path / "a_file"
    blocker.write_bytes(b"keep me")
    proc = run("eval", f"predictions_dir={sim_dataset / 'masks'}", f"data.root={sim_dataset}",
               f"paths.output_dir={blocker / 'sub' / 'out'}")
    assert_one_line(proc, f"paths.output_dir={blocker / 'sub' / 'out'}", "cannot be created")
    assert blocker.read_bytes() == b"keep me" and sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]
    from advseg.cli.entry import _cannot_create

    ok = tmp_path / "new" / "deeper" / "out"  # one that can be made: tried, then undone for Hydra to make
    assert _cannot_create(ok) is None and not (tmp_path / "new").exists()


def test_scoring_on_a_mixed_in_training_folder_is_refused(tmp_path):
    """A data.mix folder was trained on in full: split=all on it is refused like data.root, another folder is not."""
    import yaml

    from advseg.evaluation.engine import refuse_training_frames, training_roots

    run_dir, main, extra, other = (tmp_path / n for n in ("run", "main", "extra", "other"))
    (run_dir / "checkpoints").mkdir(parents=True)
    (run_dir / "config.yaml").write_text(yaml.safe_dump({"data": {"root": str(main), "mix": [{"root": str(extra),
                                                                                               "share": 0.3}]}}))
    ckpt = run_dir / "checkpoints" / "best.ckpt"
    assert training_roots(ckpt) == [main.resolve(), extra.resolve()]
    for root in (main, extra):
        with pytest.raises(ValueError, match=f"data.root={root}: .* was trained on this folder"):
            refuse_training_frames(ckpt, root, "all", False)
        refuse_training_frames(ckpt, root, "all", True)
    refuse_training_frames(ckpt, other, "all", False)


@pytest.mark.slow
def test_selftrain_bad_input_is_one_line_and_writes_nothing(tiny_run, sim_dataset, tmp_path):
    """An evaluation-only frames folder, a missing spacing, a bad share: one line naming it, exit 2, no output."""
    ref = tmp_path / "ref"
    shutil.copytree(sim_dataset, ref)
    info = json.loads((ref / "dataset.json").read_text())
    (ref / "dataset.json").write_text(json.dumps({**info, "evaluation_only": True}))
    plain = tmp_path / "plain"
    shutil.copytree(sim_dataset / "images", plain)
    ckpt = f"ckpt_path={tiny_run / 'checkpoints' / 'best.ckpt'}"
    for args, needles in (([f"frames={ref}"], [f"frames={ref}", "evaluation_only"]),
                          ([f"frames={plain}"], ["pixel_spacing_mm: needed", f"frames={plain}"]),
                          ([f"frames={sim_dataset}", "share=2"], ["share=2"])):
        out = tmp_path / "out"
        assert_one_line(run("selftrain", ckpt, *args, f"paths.output_dir={out}"), *needles)
        assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("bad, needle", [
    ("scheduler=cosine scheduler.supervised._target_=torch.optim.lr_scheduler.NoSuch", "scheduler.supervised._target_="),
    ("scheduler=cosine +scheduler.supervised.step_sizee=3", "unexpected keyword argument 'step_sizee'"),
    ("optim.discriminator._target_=torch.nn.Linear", "optim.discriminator._target_=torch.nn.Linear"),
    ("scheduler=cosine scheduler.supervised.eta_min=-1", "scheduler.supervised.eta_min=-1"),
    ("scheduler=cosine scheduler.supervised.eta_min=nan", "scheduler.supervised.eta_min=nan"),
])
@pytest.mark.slow
def test_a_bad_optimiser_or_scheduler_is_refused_before_the_run_folder_is_written(sim_dataset, tmp_path, bad, needle):
    out = tmp_path / "run"
    proc = run("train", *tiny_train_overrides(out, sim_dataset), "debug=fast", "logger=none", *bad.split())
    assert_one_line(proc, needle)
    assert not out.exists()


def test_tune_refuses_a_bad_training_override_before_the_study_exists(tmp_path):
    """Every trial would fail on it: one line naming it, exit 2, no study.journal, no trials."""
    out = tmp_path / "study"
    proc = run("tune", "hparams_search=paper", "phases.supervised_epochs=-2", f"paths.output_dir={out}")
    assert_one_line(proc, "phases.supervised_epochs=-2")
    assert not (out / "study.journal").exists() and not (out / "trials").exists()


@pytest.mark.parametrize("output_dir", [None, "${paths.root_dir}/runs/${task_name}/${now:%H-%M-%S-%f}"])
def test_bad_input_leaves_no_output_folder_even_when_its_name_is_a_time(tmp_path, output_dir):
    """Hydra names the default output folder after the second it starts in, resolved again after the precheck:
    the folder it made (and the parents it made for it) must still be removed, here with microseconds so
    the two names always differ."""
    img = tmp_path / "src"
    img.mkdir()
    (img / "f0.png").write_bytes(b"not a png")
    env = {**ENV, "ADVSEG_ROOT": str(tmp_path / "root")}
    (tmp_path / "root").mkdir()
    extra = [f"paths.output_dir={output_dir}"] if output_dir else []
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "import_data.py"), f"src={img}", "format=folder",
                           "pixel_spacing_mm=[0.1,0.1]", f"out={tmp_path / 'out'}", *extra], capture_output=True,
                          text=True, env=env, cwd=tmp_path, timeout=300)
    assert_one_line(proc, "f0.png")
    assert list((tmp_path / "root").iterdir()) == [] and not (tmp_path / "out").exists()
