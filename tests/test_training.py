"""The two-phase trainer end to end on tiny simulated data (compose API, CPU)."""

import json
from pathlib import Path

import pytest
import torch
from conftest import compose_cfg, tiny_train_overrides
from hydra import compose, initialize_config_dir

from advseg.training.module import AdvSegModule, NonFiniteLossError, load_generator_weights
from advseg.training.run import build_module, train

ROOT = Path(__file__).resolve().parents[1]


def make_cfg(out: Path, data_root: Path, *overrides: str):
    return compose_cfg("train", tiny_train_overrides(out, data_root) + list(overrides))


def _metrics(out: Path) -> dict:
    return json.loads((out / "metrics.json").read_text())


def test_both_phases_run_and_write_a_complete_run_folder(sim_dataset, tmp_path):
    out = tmp_path / "run"
    best = train(make_cfg(out, sim_dataset, "debug=fast", "logger=tensorboard"))
    m = _metrics(out)
    assert m["best"]["value"] == pytest.approx(best)
    # Phase 1: one optimizer step per batch; phase 2: one G and one D step per batch.
    assert m["epochs_run"] == 2 and m["global_step"] == 1 + 2
    names = sorted(p.name for p in (out / "checkpoints").iterdir())
    assert names == ["best.ckpt", "best_adversarial.ckpt", "best_supervised.ckpt", "last.ckpt"]
    # best.ckpt is the phase-2 model (select=last_phase), a link, not a third copy.
    best_link = out / "checkpoints" / "best.ckpt"
    assert best_link.is_symlink() and best_link.resolve().name == "best_adversarial.ckpt"
    assert m["best"]["phase"] == "adversarial" and m["best"]["epoch"] == 1 and m["best"]["select"] == "last_phase"
    assert m["best_per_phase"]["supervised"]["epoch"] == 0
    assert best == pytest.approx(m["best_per_phase"]["adversarial"]["value"])  # train() returns the last phase's
    ck = {n: torch.load(out / "checkpoints" / n, map_location="cpu", weights_only=True) for n in names}
    assert ck["best.ckpt"]["advseg_phase"] == "adversarial" and ck["best_supervised.ckpt"]["advseg_phase"] == "supervised"
    for n in ("best_adversarial.ckpt", "best_supervised.ckpt"):  # weights only: no optimizer state
        assert "optimizer_states" not in ck[n] and "state_dict" in ck[n]
    assert "optimizer_states" in ck["last.ckpt"]
    sizes = m["checkpoint_bytes"]
    assert set(sizes) == {"best_adversarial.ckpt", "best_supervised.ckpt", "last.ckpt"}
    assert sizes["best_adversarial.ckpt"] < 0.6 * sizes["last.ckpt"]
    for name in ("config.yaml", "overrides.yaml", "splits.json", "meta.json"):
        assert (out / name).exists()
    meta = json.loads((out / "meta.json").read_text())
    assert meta["seed"] == 3 and meta["git_commit"] and "torch" in meta["packages"]
    assert meta["loss"]["contextual_vgg_weights"] == "random" and meta["loss"]["adversarial_weight"] == 0.1
    assert meta["discriminator"]["head"] == "flatten" and meta["discriminator"]["receptive_field_px"] == [64, 64]
    assert set(m["final"]) >= {"iou", "dice", "recall", "precision", "marked_empty_frames"}
    assert m["final"]["loss"] is None  # val/loss is not computed unless asked for or monitored
    assert any((out / "tensorboard").iterdir())
    ckpt = torch.load(out / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)
    assert not any(k.startswith("seg_loss.") for k in ckpt["state_dict"])  # VGG19 is not saved


def test_resume_mid_phase_two_matches_uninterrupted_run(sim_dataset, tmp_path):
    common = ("phases.supervised_epochs=1", "phases.adversarial_epochs=2", "trainer.limit_train_batches=2",
              "trainer.limit_val_batches=2", "logger=none", "val.loss=true")
    full = tmp_path / "full"
    train(make_cfg(full, sim_dataset, *common))
    cut = tmp_path / "cut"
    train(make_cfg(cut, sim_dataset, *common, "trainer.max_epochs=2"))  # killed after phase 2's first epoch
    assert _metrics(cut)["epochs_run"] == 2
    resumed = tmp_path / "resumed"
    train(make_cfg(resumed, sim_dataset, *common, f"ckpt_path={cut / 'checkpoints' / 'last.ckpt'}"))
    a, b = _metrics(full), _metrics(resumed)
    assert b["epochs_run"] == 3 and b["global_step"] == a["global_step"] == 2 + 4 + 4
    for k in ("iou", "dice", "recall", "precision", "loss"):
        assert b["final"][k] == pytest.approx(a["final"][k], rel=1e-6, abs=1e-9), k
    ga = torch.load(full / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)["state_dict"]
    gb = torch.load(resumed / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)["state_dict"]
    for k in ga:
        torch.testing.assert_close(ga[k], gb[k], rtol=1e-5, atol=1e-6)


def test_phase_two_from_a_phase_one_checkpoint(sim_dataset, tmp_path):
    p1 = tmp_path / "p1"
    train(make_cfg(p1, sim_dataset, "debug=fast", "phases.adversarial_epochs=0"))
    assert (p1 / "checkpoints" / "best_supervised.ckpt").exists()
    assert not (p1 / "checkpoints" / "best_adversarial.ckpt").exists()
    assert (p1 / "checkpoints" / "best.ckpt").resolve().name == "best_supervised.ckpt"  # a baseline's last phase
    p2 = tmp_path / "p2"
    cfg = make_cfg(p2, sim_dataset, "debug=fast", "phases.supervised_epochs=0",
                   f"init_ckpt={p1 / 'checkpoints' / 'best_supervised.ckpt'}")
    train(cfg)
    m = _metrics(p2)
    assert m["global_step"] == 2  # one adversarial batch: a G and a D step


def test_non_finite_loss_names_the_term_and_keeps_the_last_checkpoint(sim_dataset, tmp_path, monkeypatch):
    out = tmp_path / "nan"
    original = AdvSegModule.training_step

    def poisoned(self, batch, batch_idx):
        if self.current_epoch == 1:
            batch = dict(batch, image=batch["image"] * float("nan"))
        return original(self, batch, batch_idx)

    monkeypatch.setattr(AdvSegModule, "training_step", poisoned)
    with pytest.raises(NonFiniteLossError, match=r"loss term '\w+' is nan in the adversarial phase at epoch 1"):
        train(make_cfg(out, sim_dataset, "debug=fast"))
    ckpt = torch.load(out / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)
    assert ckpt["epoch"] == 0
    assert all(torch.isfinite(v).all() for v in ckpt["state_dict"].values() if v.is_floating_point())


def test_trainer_level_gradient_clipping_is_refused(sim_dataset, tmp_path):
    with pytest.raises(ValueError, match="optim.grad_clip"):
        train(make_cfg(tmp_path / "clip", sim_dataset, "debug=fast", "+trainer.gradient_clip_val=1.0"))


def test_unpadded_input_is_refused_for_unetplusplus(sim_dataset, tmp_path):
    with pytest.raises(ValueError, match="multiples of 32"):
        train(make_cfg(tmp_path / "upp", sim_dataset, "debug=fast", "generator=unetplusplus",
                       "generator.encoder=resnet18", "data.image_size=[80,80]", "data.multiple=16"))


@pytest.mark.parametrize("preset", ["quickstart", "paper", "unet_ce", "unet_fl", "unet_dice", "unet_fl_cl",
                                    "unet_dice_cl", "attention_unet_dice_cl", "unetplusplus_dice_cl",
                                    "deeplabv3plus_dice_cl", "advsegnet1", "advsegnet2"])
def test_experiment_presets_compose(preset, tmp_path):
    from advseg.config import CONFIG_DIR

    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("train", overrides=[f"experiment={preset}", f"paths.output_dir={tmp_path}"])
    assert cfg.run_name
    weights = {k: v.weight for k, v in cfg.loss.terms.items()}
    assert any(w > 0 for k, w in weights.items() if k != "adversarial")
    if preset in ("paper", "advsegnet2"):
        assert cfg.generator.arch == "unetplusplus" and cfg.generator.encoder == "resnet34"
        assert weights == {"bce": 0, "focal": 0, "dice": 1.0, "contextual": 0.001, "adversarial": 0.1}
        assert cfg.phases.supervised_epochs == 40 and cfg.phases.adversarial_epochs == 40
    if preset.startswith("unet_") or preset.endswith("_dice_cl"):
        assert cfg.phases.adversarial_epochs == 0  # the baselines of Table I are phase 1 only


@pytest.mark.slow
def test_ddp_code_path_with_two_cpu_processes(sim_dataset, tmp_path):
    out = tmp_path / "ddp"
    train(make_cfg(out, sim_dataset, "debug=fast", "trainer=ddp_cpu", "trainer.enable_progress_bar=false"))
    m = _metrics(out)
    assert m["epochs_run"] == 2 and m["global_step"] == 3
    assert (out / "checkpoints" / "best_adversarial.ckpt").exists()


def test_validation_reports_each_kind_of_frame(tmp_path):
    from advseg.sim import SimConfig, simulate_dataset

    data = tmp_path / "both"
    simulate_dataset(data, SimConfig(), n_sweeps=6, frames_per_sweep=4, image_size=(96, 96), seed=2, mode="both")
    out = tmp_path / "run"
    train(make_cfg(out, data, "debug=fast", "trainer.limit_val_batches=null", "data.val_fraction=0.34",
                   "data.image_size=[96,96]", "data.multiple=32"))
    final = _metrics(out)["final"]
    assert final["n_frames_insertion"] > 0 and final["n_frames_transverse"] > 0
    assert final["n_frames_insertion"] + final["n_frames_transverse"] == final["n_frames"]
    assert 0.0 <= final["iou_insertion"] <= 1.0 and 0.0 <= final["iou_transverse"] <= 1.0
    assert "iou_composite" not in final  # no composite frame in this dataset


def test_validation_loss_is_computed_when_monitored(sim_dataset, tmp_path):
    out = tmp_path / "vl"
    best = train(make_cfg(out, sim_dataset, "debug=fast", "monitor=val/loss", "monitor_mode=min"))
    m = _metrics(out)
    assert m["final"]["loss"] is not None and m["final"]["loss"] > 0 and best == pytest.approx(
        m["best_per_phase"]["adversarial"]["value"])


@pytest.mark.slow
def test_each_epoch_prints_one_progress_line_into_a_non_terminal_log(sim_dataset, tmp_path):
    """stdout redirected to a file (no terminal): one readable line per epoch there and in train.log."""
    import re
    import subprocess
    import sys

    out = tmp_path / "run"
    log = tmp_path / "stdout.log"
    args = [a for a in tiny_train_overrides(out, sim_dataset) if not a.startswith("trainer.enable_progress_bar")]
    args += ["phases.supervised_epochs=2", "phases.adversarial_epochs=1", "trainer.limit_train_batches=2",
             "trainer.limit_val_batches=1", "logger=none"]
    with log.open("w") as f:
        proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "train.py"), *args], stdout=f,
                              stderr=subprocess.STDOUT, cwd=tmp_path, env={**__import__("os").environ,
                                                                           "NO_ALBUMENTATIONS_UPDATE": "1"})
    text = log.read_text()
    assert proc.returncode == 0, text[-2000:]
    pattern = (r"epoch (\d)/3 (supervised|adversarial)  loss \d+\.\d{4}  val/iou \d\.\d{3} \(best \d\.\d{3} @\d\)  "
               r"\d+\.\d s  elapsed \d+:\d\d  left ~\d+:\d\d")
    found = re.findall(pattern, text)
    assert [(int(e), p) for e, p in found] == [(1, "supervised"), (2, "supervised"), (3, "adversarial")]
    assert "left ~0:00" in text.splitlines()[[i for i, l in enumerate(text.splitlines()) if "epoch 3/3" in l][0]]
    kept = (out / "train.log").read_text().splitlines()
    assert len(kept) == 3 and all(re.search(pattern, line) for line in kept)


def test_time_left_uses_each_phases_own_epoch_time():
    from advseg.training.progress import clock, remaining_seconds

    phases = {"supervised": 4, "adversarial": 2}
    # 2 of 4 phase-1 epochs at 10 and 20 s: 2 more at 15 s, and phase 2 (not begun) at the mean so far
    assert remaining_seconds({"supervised": [10.0, 20.0]}, phases, {"supervised": 2}) == pytest.approx(2 * 15 + 2 * 15)
    # phase 2 begun at 40 s an epoch: its own mean counts for its last epoch
    assert remaining_seconds({"supervised": [10.0] * 4, "adversarial": [40.0]}, phases,
                             {"supervised": 4, "adversarial": 1}) == pytest.approx(40.0)
    assert clock(0) == "0:00" and clock(125.4) == "2:05" and clock(3725) == "1:02:05"


@pytest.mark.slow
def test_hard_negative_mining_scores_the_mined_frames_after_every_epoch(sim_dataset, tmp_path):
    """data.mix mine=true: after each epoch the generator's marked share on every needle-free frame is
    measured (hard_negatives.json); the last record equals the saved model's own marked shares."""
    import numpy as np

    from advseg.data.datamodule import NeedleDataset
    from advseg.data.format import ImportedFrame, write_dataset
    from advseg.data.letterbox import Letterbox

    rng = np.random.default_rng(0)
    frames = ((f"neg{i}", ImportedFrame(rng.integers(0, 255, (70, 90), dtype=np.uint8), np.zeros((70, 90), bool),
                                        {"sweep": "neg", "frame": i})) for i in range(5))
    neg = write_dataset(tmp_path / "neg", frames, {"pixel_spacing_mm": [0.1, 0.1], "name": "negatives"})
    out = tmp_path / "run"
    train(make_cfg(out, sim_dataset, "debug=fast", f"data.mix=[{{root:{neg},share:0.3,mine:true}}]"))
    record = json.loads((out / "hard_negatives.json").read_text())
    assert [e["epoch"] for e in record["epochs"]] == [0, 1]  # one supervised, one adversarial epoch
    last = record["epochs"][-1]["folders"][0]
    assert last["frames"] == 5 and len(last["top"]) == 5
    shares = [t["marked_share"] for t in last["top"]]
    assert shares == sorted(shares, reverse=True) and last["mean_marked_share"] == pytest.approx(np.mean(shares))
    module = AdvSegModule.load_from_checkpoint(out / "checkpoints" / "last.ckpt", map_location="cpu").eval()
    ds = NeedleDataset(neg, [f"neg{i}" for i in range(5)], Letterbox((64, 64), 32))
    with torch.no_grad():
        own = {f"neg{i}": float((torch.sigmoid(module.generator(ds[i]["image"][None])) > 0.5).double().mean())
               for i in range(5)}
    assert {t["id"]: t["marked_share"] for t in last["top"]} == pytest.approx(own, abs=1e-9)


def test_training_learns_a_tiny_model_fits_its_own_frames(learned_run):
    """Training learns: after 16 short epochs the tiny model marks each of its 9 training needles at IoU >= 0.9."""
    from advseg.data.format import IMAGE_DIR, MASK_DIR, read_png
    from advseg.inference import Segmenter
    from advseg.metrics.pixel import mask_iou

    run, ds = learned_run
    splits = json.loads((run / "splits.json").read_text())
    seg = Segmenter.from_checkpoint(run / "checkpoints" / "last.ckpt")
    ious = [mask_iou(seg.predict(read_png(ds / IMAGE_DIR / f"{i}.png")).mask, read_png(ds / MASK_DIR / f"{i}.png") > 0)
            for i in splits["train"]]
    assert len(ious) == 9 and min(ious) >= 0.9, ious
    assert _metrics(run)["epochs_run"] == 16


def _target_frames(folder: Path, n: int = 6) -> Path:
    """Unlabelled 'real' frames: a plain PNG folder, no masks, another size than the training frames."""
    import cv2
    import numpy as np

    folder.mkdir(parents=True)
    rng = np.random.default_rng(5)
    for i in range(n):
        img = cv2.GaussianBlur(rng.integers(0, 255, (90, 110), dtype=np.uint8), (5, 5), 0)
        cv2.line(img, (5, 80), (100, 20 + 5 * i), 255, 2)  # a bright line the labelled frames never show
        cv2.imwrite(str(folder / f"t{i}.png"), img)
    return folder


@pytest.mark.slow
def test_unlabelled_frames_reach_phase_two_only_through_the_adversarial_term(sim_dataset, tmp_path):
    """data.unlabelled (output-space adaptation): phase 2 runs the generator on the target frames and the
    discriminator judges those predictions (train/d_fake_target). With lambda_Adv = 0, the control, the
    generator's weights equal the same run's without target frames, while its batch-norm statistics do not
    (the target frames pass through in training mode); with lambda_Adv > 0 the weights differ too."""
    target = _target_frames(tmp_path / "target")
    common = ("debug=fast", "logger=csv", "trainer.limit_train_batches=2", "phases.supervised_epochs=0",
              "phases.adversarial_epochs=1")
    state = {}
    for lam in (0.0, 0.1):
        for with_target in (False, True):
            out = tmp_path / f"lam{lam}-{with_target}"
            extra = [f"data.unlabelled={target}"] if with_target else []
            train(make_cfg(out, sim_dataset, *common, f"loss.terms.adversarial.weight={lam}", *extra))
            m = _metrics(out)
            assert m["global_step"] == 4  # 2 batches, a G and a D step each
            ck = torch.load(out / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)
            header = (out / "csv" / "metrics.csv").read_text().splitlines()[0].split(",")
            state[lam, with_target] = ({k[len("generator."):]: v for k, v in ck["state_dict"].items()
                                        if k.startswith("generator.")}, header)
    params = lambda sd: {k: v for k, v in sd.items() if "running_" not in k and "num_batches" not in k}  # noqa: E731
    stats = lambda sd: {k: v for k, v in sd.items() if "running_" in k}  # noqa: E731
    for lam in (0.0, 0.1):
        assert {"train/adversarial_target", "train/d_fake_target"} <= set(state[lam, True][1])
        assert "train/adversarial_target" not in state[lam, False][1]
    a, b = state[0.0, False][0], state[0.0, True][0]
    for k, v in params(a).items():
        torch.testing.assert_close(b[k], v, rtol=0, atol=0, msg=k)
    assert any(not torch.equal(a[k], b[k]) for k in stats(a))
    c, d = state[0.1, False][0], state[0.1, True][0]
    assert any(not torch.equal(c[k], d[k]) for k in params(c))


def test_unlabelled_frames_are_refused_by_name(sim_dataset, tmp_path):
    """data.unlabelled without a phase 2, an evaluation-only folder, colour and unreadable frames: one
    message naming the key, the file or both; the combined batch has both streams of equal length."""
    import cv2
    import numpy as np

    from advseg.config import ConfigError
    from advseg.data.datamodule import NeedleDataModule
    from advseg.data.format import DatasetError
    from advseg.training.validate import validate_train_config

    target = _target_frames(tmp_path / "target", n=3)
    with pytest.raises(ConfigError, match=r"data.unlabelled=.*phases.adversarial_epochs=0"):
        validate_train_config(make_cfg(tmp_path / "r", sim_dataset, "phases.adversarial_epochs=0",
                                       f"data.unlabelled={target}"))
    ref = tmp_path / "ref"
    (ref / "images").mkdir(parents=True)
    cv2.imwrite(str(ref / "images" / "a.png"), np.zeros((20, 20), np.uint8))
    (ref / "dataset.json").write_text(json.dumps({"pixel_spacing_mm": [0.1, 0.1], "evaluation_only": True}))
    bad = tmp_path / "bad"
    bad.mkdir()
    cv2.imwrite(str(bad / "c.png"), np.dstack([np.zeros((20, 20), np.uint8), np.full((20, 20), 200, np.uint8),
                                               np.zeros((20, 20), np.uint8)]))
    (bad / "d.png").write_bytes(b"not a png")
    for folder, pattern in ((ref, "evaluation_only"), (bad, r"c\.png: colour(.|\n)*d\.png"),
                            (tmp_path / "none", "no such folder")):
        dm = NeedleDataModule(sim_dataset, (64, 64), batch_size=4, unlabelled=folder, splits_out=None)
        with pytest.raises((ValueError, FileNotFoundError), match=pattern) as e:
            dm.setup()
        assert "data.unlabelled" in str(e.value) or isinstance(e.value, DatasetError)
    dm = NeedleDataModule(sim_dataset, (64, 64), batch_size=4, unlabelled=target, epoch_samples=10)
    dm.setup()
    loaders = dm.train_dataloader()
    assert len(loaders["labelled"]) == len(loaders["unlabelled"]) == 3  # 10 draws each, batches of 4
    batch = next(iter(loaders["unlabelled"]))
    assert batch["image"].shape == (4, 1, 64, 64) and set(batch) == {"image"}


def test_phase_two_with_a_conditional_discriminator_from_an_image_blind_checkpoint(sim_dataset, tmp_path):
    """The generator's weights are taken; the image-blind D's do not fit (2 input channels), so D starts fresh."""
    p1 = tmp_path / "p1"
    train(make_cfg(p1, sim_dataset, "debug=fast", "phases.adversarial_epochs=0"))
    ckpt = p1 / "checkpoints" / "best_supervised.ckpt"
    cfg = make_cfg(tmp_path / "p2", sim_dataset, "debug=fast", "phases.supervised_epochs=0",
                   "discriminator=conditional", f"init_ckpt={ckpt}")
    module = build_module(cfg, (64, 64))
    fresh_d = {k: v.clone() for k, v in module.discriminator.state_dict().items()}
    loaded = load_generator_weights(module, str(ckpt))
    assert loaded["reinitialised"] == ["discriminator"]
    saved = torch.load(ckpt, map_location="cpu", weights_only=True)["state_dict"]
    for k, v in module.generator.state_dict().items():
        torch.testing.assert_close(v, saved[f"generator.{k}"])
    for k, v in module.discriminator.state_dict().items():
        torch.testing.assert_close(v, fresh_d[k])
    train(cfg)
    assert _metrics(tmp_path / "p2")["global_step"] == 2


def test_validating_phase_one_every_second_epoch_leaves_training_and_best_unchanged(sim_dataset, tmp_path):
    """val.every_supervised=2 over 3 + 1 epochs validates epochs 2, 3 (phase 1's last) and 4 only; the weights
    after every epoch and the selected best checkpoint are those of validating every epoch."""
    import torch

    from advseg.training.run import train

    runs = {}
    for k in (1, 2):
        out = tmp_path / f"every{k}"
        train(compose_cfg("train", tiny_train_overrides(out, sim_dataset) + [
            "phases.supervised_epochs=3", "phases.adversarial_epochs=1", "trainer.limit_train_batches=2",
            "trainer.limit_val_batches=2", "logger=none", f"val.every_supervised={k}"]))
        runs[k] = out
    lines = (runs[2] / "train.log").read_text().splitlines()
    assert ["val/iou -" in ln for ln in lines] == [True, False, False, False], lines
    assert all("val/iou -" not in ln for ln in (runs[1] / "train.log").read_text().splitlines())
    for name in ("last.ckpt", "best.ckpt"):
        a, b = (torch.load(runs[k] / "checkpoints" / name, map_location="cpu", weights_only=False)["state_dict"]
                for k in (1, 2))
        assert a.keys() == b.keys() and all(torch.equal(a[n], b[n]) for n in a), name
    m1, m2 = (json.loads((runs[k] / "metrics.json").read_text()) for k in (1, 2))
    assert m1["best"]["epoch"] == m2["best"]["epoch"] and m1["best"]["value"] == m2["best"]["value"]
    assert m2["best_per_phase"]["supervised"]["epoch"] in (1, 2)  # 0-based: epochs 2 and 3 were validated


def test_every_supervised_is_checked_before_training(sim_dataset, tmp_path):
    import subprocess
    import sys

    base = tiny_train_overrides(tmp_path / "bad", sim_dataset)
    for extra, words in ((["val.every_supervised=0"], "val.every_supervised"),
                         (["val.every_supervised=2", "scheduler=plateau"], "ReduceLROnPlateau")):
        proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "train.py"), *base, *extra], capture_output=True,
                              text=True, cwd=tmp_path, env={**__import__("os").environ, "NO_ALBUMENTATIONS_UPDATE": "1"})
        assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1 and words in proc.stderr, proc.stderr
        assert not (tmp_path / "bad" / "checkpoints").exists()


def test_weight_average_is_the_ema_of_every_generator_step_and_what_a_checkpoint_serves(sim_dataset, tmp_path):
    """optim.ema_decay: a step of the average is lerp(avg, raw, 1 - min(decay, (1+n)/(10+n))) per tensor; the
    saved generator.* is the average (inference reads it), generator_avg.* the raw weights, and loading the
    checkpoint puts them back where they were."""
    from advseg.inference import Segmenter

    module = build_module(make_cfg(tmp_path / "m", sim_dataset, "optim.ema_decay=0.5"), (64, 64))
    before = {k: v.clone() for k, v in module.generator_avg.state_dict().items()}
    with torch.no_grad():
        for p in module.generator.parameters():
            p.add_(1.0)
    module._update_average()  # n = 1: keep min(0.5, 2/11)
    keep = 2 / 11
    raw = module.generator.state_dict()
    for k, v in module.generator_avg.state_dict().items():
        if v.is_floating_point():
            torch.testing.assert_close(v, keep * before[k] + (1 - keep) * raw[k])
    assert int(module.ema_updates) == 1
    module.ema_updates.fill_(20)  # n = 21: the ramp (22/31) is past the decay, which caps it
    before = {k: v.clone() for k, v in module.generator_avg.state_dict().items()}
    with torch.no_grad():
        for p in module.generator.parameters():
            p.add_(1.0)
    module._update_average()
    raw = module.generator.state_dict()
    for k, v in module.generator_avg.state_dict().items():
        if v.is_floating_point():
            torch.testing.assert_close(v, 0.5 * before[k] + 0.5 * raw[k])
    ckpt = {"state_dict": dict(module.state_dict())}
    module.on_save_checkpoint(ckpt)
    w = "decoder.blocks.0.conv1.0.weight"
    assert torch.equal(ckpt["state_dict"][f"generator.{w}"], module.generator_avg.state_dict()[w])
    assert torch.equal(ckpt["state_dict"][f"generator_avg.{w}"], module.generator.state_dict()[w])

    out = tmp_path / "run"
    train(make_cfg(out, sim_dataset, "optim.ema_decay=0.9", "phases.supervised_epochs=1", "phases.adversarial_epochs=1",
                   "trainer.limit_train_batches=3", "trainer.limit_val_batches=2", "logger=none"))
    saved = torch.load(out / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)["state_dict"]
    assert int(saved["ema_updates"]) == 6  # 3 supervised + 3 adversarial generator steps; D steps do not count
    assert not torch.equal(saved[f"generator.{w}"], saved[f"generator_avg.{w}"])
    loaded = AdvSegModule.load_from_checkpoint(out / "checkpoints" / "last.ckpt", map_location="cpu")
    torch.testing.assert_close(loaded.generator_avg.state_dict()[w], saved[f"generator.{w}"])
    torch.testing.assert_close(loaded.generator.state_dict()[w], saved[f"generator_avg.{w}"])
    seg = Segmenter.from_checkpoint(out / "checkpoints" / "last.ckpt")
    torch.testing.assert_close(seg.generator.state_dict()[w], saved[f"generator.{w}"])


@pytest.mark.slow  # three short runs; the swap on load is also checked by the test above
def test_resume_with_a_weight_average_matches_the_uninterrupted_run(sim_dataset, tmp_path):
    common = ("optim.ema_decay=0.8", "phases.supervised_epochs=1", "phases.adversarial_epochs=2",
              "trainer.limit_train_batches=2", "trainer.limit_val_batches=2", "logger=none")
    full, cut, resumed = tmp_path / "full", tmp_path / "cut", tmp_path / "resumed"
    train(make_cfg(full, sim_dataset, *common))
    train(make_cfg(cut, sim_dataset, *common, "trainer.max_epochs=2"))
    train(make_cfg(resumed, sim_dataset, *common, f"ckpt_path={cut / 'checkpoints' / 'last.ckpt'}"))
    assert _metrics(resumed)["final"]["iou"] == pytest.approx(_metrics(full)["final"]["iou"], rel=1e-6, abs=1e-9)
    ga = torch.load(full / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)["state_dict"]
    gb = torch.load(resumed / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)["state_dict"]
    assert any(k.startswith("generator_avg.") for k in ga) and ga.keys() == gb.keys()
    for k in ga:
        torch.testing.assert_close(ga[k], gb[k], rtol=1e-5, atol=1e-6)
