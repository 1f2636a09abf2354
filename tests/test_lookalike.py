"""The look-alike target (``lookalikes/``, ``loss.lookalike``): composites, the format, the dataset and the head."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from conftest import compose_cfg, tiny_train_overrides

from advseg.data.check import check_dataset
from advseg.data.crop import CropBox
from advseg.data.datamodule import NeedleDataset
from advseg.data.format import ImportedFrame, write_dataset
from advseg.data.letterbox import Letterbox
from advseg.sim import SimConfig
from advseg.sim.backgrounds import Background
from advseg.sim.composite import composite_frame


def _lined_background(shape=(300, 400), row=150) -> Background:
    """Speckle-free grey with one bright band marked as a hard negative (a stand-in for an aponeurosis)."""
    img = np.full(shape, 60, np.uint8)
    img[row - 3:row + 4] = 230
    hard = np.zeros(shape, bool)
    hard[row - 3:row + 4] = True
    return Background(img, hard, "synthetic", "lined.png", CropBox.whole(shape))


def _cfg(parallel: float = 0.0) -> SimConfig:
    cfg = SimConfig()
    bc = cfg.background
    bc.no_needle_fraction, bc.out_of_plane_fraction, bc.hard_negative_fraction = 0.0, 0.0, parallel
    bc.window_scale = 1.0
    return cfg


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_composites_lookalike_is_its_hard_negative_mask_minus_the_needle(seed):
    """On a band background the look-alike is the band (hard_negative_px of it) minus any needle pixel; where
    every pixel is marked hard the look-alike is exactly the complement of the needle mask."""
    fr = composite_frame(_lined_background(), _cfg(0.0), np.random.default_rng(seed), (128, 128))
    look, mask = fr.lookalike, fr.mask.astype(bool)
    assert look is not None and look.dtype == bool and look.shape == mask.shape
    assert not (look & mask).any()
    hard_px = fr.record["hard_negative_px"]
    assert hard_px > 0 and hard_px - mask.sum() <= look.sum() <= hard_px
    assert np.ptp(np.nonzero(look.any(axis=1))[0]) <= 6  # one band, a few rows thick at 128 px
    bg = _lined_background()
    everywhere = Background(bg.image, np.ones_like(bg.hard_negative), "synthetic", "all.png", bg.crop)
    fr = composite_frame(everywhere, _cfg(0.0), np.random.default_rng(seed), (128, 128))
    assert fr.mask.any()
    np.testing.assert_array_equal(fr.lookalike, ~fr.mask.astype(bool))
    plain = Background(bg.image, None, "synthetic", "plain.png", bg.crop)
    assert composite_frame(plain, _cfg(0.0), np.random.default_rng(seed), (128, 128)).lookalike is None


def _frame(seed: int, look: bool) -> ImportedFrame:
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 255, (40, 56), dtype=np.uint8)
    mask = np.zeros((40, 56), bool)
    mask[10:14, 5:30] = True
    la = None
    if look:
        la = np.zeros((40, 56), bool)
        la[25:28, 8:50] = True
    return ImportedFrame(img, mask, {"sweep": "s0", "frame": seed}, la)


def test_lookalikes_round_trip_through_the_dataset_format(tmp_path):
    """Only frames with a look-alike get a file, bit for bit; a dataset without any has no lookalikes/ folder."""
    out = write_dataset(tmp_path / "ds", [("f0", _frame(0, True)), ("f1", _frame(1, False))],
                        {"pixel_spacing_mm": [0.1, 0.1], "name": "t"})
    assert sorted(p.name for p in (out / "lookalikes").iterdir()) == ["f0.png"]
    back = cv2.imread(str(out / "lookalikes" / "f0.png"), cv2.IMREAD_UNCHANGED) > 0
    np.testing.assert_array_equal(back, _frame(0, True).lookalike)
    assert check_dataset(out).ok
    plain = write_dataset(tmp_path / "plain", [("f0", _frame(0, False))], {"pixel_spacing_mm": [0.1, 0.1], "name": "t"})
    assert not (plain / "lookalikes").exists() and check_dataset(plain).ok
    # overwriting a dataset that had lookalikes with one that has none leaves no stale files
    again = write_dataset(tmp_path / "ds", [("f0", _frame(0, False))], {"pixel_spacing_mm": [0.1, 0.1], "name": "t"},
                          overwrite=True)
    assert not (again / "lookalikes").exists()


def test_the_checker_names_a_lookalike_of_the_wrong_size_or_without_an_image(tmp_path):
    out = write_dataset(tmp_path / "ds", [("f0", _frame(0, True)), ("f1", _frame(1, False))],
                        {"pixel_spacing_mm": [0.1, 0.1], "name": "t"})
    cv2.imwrite(str(out / "lookalikes" / "f1.png"), np.zeros((20, 56), np.uint8))
    cv2.imwrite(str(out / "lookalikes" / "ghost.png"), np.zeros((40, 56), np.uint8))
    cv2.imwrite(str(out / "lookalikes" / "f0.png"), np.arange(40 * 56).reshape(40, 56).astype(np.uint8) % 3)
    problems = check_dataset(out).problems
    assert any("lookalikes/f1.png: size (20, 56) differs from image f1.png (40, 56)" in p for p in problems)
    assert any("lookalikes/ghost.png: look-alike mask without an image" in p for p in problems)
    assert any("lookalikes/f0.png: look-alike mask has 3 values" in p for p in problems)
    assert len(problems) == 3


def test_a_dataset_item_flips_its_lookalike_with_its_mask(tmp_path):
    """Through a flip the look-alike stays aligned with the image; a frame without one is marked unknown."""
    import albumentations as A

    out = write_dataset(tmp_path / "ds", [("f0", _frame(0, True)), ("f1", _frame(1, False))],
                        {"pixel_spacing_mm": [0.1, 0.1], "name": "t"})
    box = Letterbox((64, 64), 32)
    plain = NeedleDataset(out, ["f0", "f1"], box)
    flipped = NeedleDataset(out, ["f0", "f1"], box, A.Compose([A.HorizontalFlip(p=1.0)], seed=0))
    a, b = plain[0], flipped[0]
    assert float(a["lookalike_known"]) == 1.0 and a["lookalike"].sum() > 0
    assert not torch.equal(a["lookalike"], a["mask"])
    p = box.params((40, 56))
    top, left, (h, w) = p.pad_top, p.pad_left, p.resized_shape
    for key in ("image", "mask", "lookalike"):
        torch.testing.assert_close(b[key][0, top:top + h, left:left + w], a[key][0, top:top + h, left:left + w].flip(-1))
    c = plain[1]
    assert float(c["lookalike_known"]) == 0.0 and c["lookalike"].shape == c["mask"].shape and not c["lookalike"].any()


def _tiny_module(weight: float):
    from advseg.training.run import build_module

    cfg = compose_cfg("train", tiny_train_overrides("/tmp/unused", "/tmp/unused") + [f"loss.lookalike.weight={weight}"])
    torch.manual_seed(0)
    return build_module(cfg, (64, 64))


def test_the_lookalike_head_learns_only_from_known_frames_and_leaves_the_generator_as_it_is():
    """No known frame: loss 0 and no gradient for the head; known frames: a positive loss and a gradient. The
    generator (weights, output) is the same with or without the head."""
    with_head, without = _tiny_module(1.0), _tiny_module(0.0)
    assert without.lookalike is None
    for (k, v), (k2, v2) in zip(with_head.generator.state_dict().items(), without.generator.state_dict().items()):
        assert k == k2 and torch.equal(v, v2), k
    x = torch.rand(2, 1, 64, 64)
    with_head.eval(), without.eval()
    with torch.no_grad():
        torch.testing.assert_close(with_head.generator(x), without.generator(x), rtol=0, atol=0)
    assert with_head.lookalike._features is None  # nothing is kept from an evaluation forward
    needle, lk = with_head.lookalike.predict(with_head.generator, x)
    with torch.no_grad():
        torch.testing.assert_close(needle, torch.sigmoid(without.generator(x)), rtol=0, atol=0)
        dec = with_head.generator.decoder(with_head.generator.encoder(x))
        torch.testing.assert_close(lk, torch.sigmoid(with_head.lookalike.head(dec)))
    look = torch.zeros(2, 1, 64, 64)
    look[:, :, 40:43, 5:60] = 1
    with_head.train()
    for known, expect_grad in ((torch.zeros(2), False), (torch.tensor([1.0, 0.0]), True)):
        with_head.zero_grad(set_to_none=True)
        with_head.generator(x)
        loss = with_head.lookalike.loss({"lookalike": look, "lookalike_known": known})
        (loss + 0.0).backward()
        grads = [p.grad for p in with_head.lookalike.head.parameters()]
        if expect_grad:
            assert float(loss.detach()) > 0.1 and all(g is not None and g.abs().sum() > 0 for g in grads)
        else:
            assert float(loss.detach()) == 0.0 and all(g is None for g in grads)
    with_head.lookalike.weight = 2.5  # the trainer adds weight x the head's loss to the generator's total
    with_head.generator(x)
    parts: dict = {}
    total = with_head._with_lookalike(torch.tensor(1.0), parts, {"lookalike": look, "lookalike_known": torch.ones(2)})
    assert float(parts["lookalike"]) > 0.1
    torch.testing.assert_close(total, 1.0 + 2.5 * parts["lookalike"])


def test_a_generator_without_a_segmentation_head_is_refused_by_key():
    from advseg.training.lookalike import LookalikeHead

    with pytest.raises(ValueError, match=r"loss.lookalike.weight=1: the generator Conv2d has no segmentation_head"):
        LookalikeHead(torch.nn.Conv2d(1, 1, 3), 1.0)


def test_training_with_the_lookalike_head_logs_it_and_deploys_the_generator_alone(tmp_path):
    """A run with loss.lookalike trains the head (train/lookalike in the log, its weights in the checkpoint)
    and the deployed Segmenter loads the generator alone, predicting as the run's own generator does."""
    from advseg.inference import Segmenter
    from advseg.training.run import train

    frames = [(f"f{i}", _frame(i, i % 2 == 0)) for i in range(8)]
    for i, (_, fr) in enumerate(frames):
        fr.record = {"sweep": f"s{i // 2}", "frame": i % 2}
    ds = write_dataset(tmp_path / "ds", frames, {"pixel_spacing_mm": [0.1, 0.1], "name": "t"})
    out = tmp_path / "run"
    train(compose_cfg("train", tiny_train_overrides(out, ds) + [
        "debug=fast", "logger=csv", "loss.lookalike.weight=1.0", "phases.supervised_epochs=1",
        "phases.adversarial_epochs=1"]))
    header = (out / "csv" / "metrics.csv").read_text().splitlines()[0].split(",")
    assert "train/lookalike" in header
    ck = torch.load(out / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)
    assert any(k.startswith("lookalike.head.") for k in ck["state_dict"])
    seg = Segmenter.from_checkpoint(out / "checkpoints" / "last.ckpt")
    gen_state = {k[len("generator."):]: v for k, v in ck["state_dict"].items() if k.startswith("generator.")}
    for k, v in seg.generator.state_dict().items():
        assert torch.equal(v.cpu(), gen_state[k]), k
    assert json.loads((out / "metrics.json").read_text())["global_step"] > 0
    assert Path(out / "checkpoints" / "last.ckpt").stat().st_size > 0
