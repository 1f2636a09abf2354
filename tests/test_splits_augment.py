"""Sweep-grouped splits, augmentation of image and mask together, letterbox round trips, datamodule."""

from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from advseg.data.augment import build_augmentation
from advseg.data.datamodule import NeedleDataModule
from advseg.data.format import DatasetError
from advseg.data.letterbox import Letterbox
from advseg.data.normalise import normalise, normalise_resized
from advseg.data.splits import load_splits, make_splits, save_splits, sweep_of
from advseg.metrics.pixel import mask_iou

ROOT = Path(__file__).resolve().parents[1]


def _sweeps(n_sweeps=10, frames=5):
    return {f"s{s}_f{f}": f"s{s}" for s in range(n_sweeps) for f in range(frames)}


def test_splits_are_grouped_by_sweep_and_seeded():
    sw = _sweeps()
    sp = make_splits(sw, val_fraction=0.2, test_fraction=0.2, seed=3)
    groups = {k: {sw[i] for i in v} for k, v in sp.items()}
    assert not groups["train"] & groups["val"] and not groups["train"] & groups["test"]
    assert not groups["val"] & groups["test"]
    assert len(groups["val"]) == 2 and len(groups["test"]) == 2 and len(groups["train"]) == 6
    assert sum(len(v) for v in sp.values()) == 50
    assert make_splits(sw, 0.2, 0.2, seed=3) == sp
    assert make_splits(sw, 0.2, 0.2, seed=4) != sp


def test_kfold_covers_every_sweep_once():
    sw = _sweeps(9)
    seen = []
    for fold in range(3):
        sp = make_splits(sw, seed=0, n_folds=3, fold=fold)
        seen += sorted({sw[i] for i in sp["val"]})
    assert sorted(seen) == sorted(set(sw.values()))
    with pytest.raises(ValueError, match="fold must be"):
        make_splits(sw, n_folds=3, fold=3)


def test_splits_round_trip(tmp_path):
    sp = make_splits(_sweeps(), seed=1)
    save_splits(sp, tmp_path / "splits.json", {"seed": 1})
    assert load_splits(tmp_path / "splits.json") == sp
    (tmp_path / "bad.json").write_text('{"train": []}')
    with pytest.raises(ValueError, match="bad.json: missing split"):
        load_splits(tmp_path / "bad.json")


def test_flip_moves_image_and_mask_together():
    aug = build_augmentation([{"name": "HorizontalFlip", "p": 1.0}], seed=0)
    img = np.zeros((8, 10), np.float32)
    img[2, 1] = 1.0
    mask = (img > 0).astype(np.uint8)
    out = aug(image=img, mask=mask)
    assert out["image"][2, 8] == 1.0 and out["mask"][2, 8] == 1 and out["mask"].sum() == 1


def test_paper_pipeline_keeps_mask_aligned_and_binary():
    spec = yaml.safe_load((ROOT / "configs" / "augment" / "paper.yaml").read_text())["transforms"]
    spec = [dict(s, p=1.0) for s in spec]
    aug = build_augmentation(spec, seed=0)
    rng = np.random.default_rng(0)
    img = rng.uniform(0, 0.3, (64, 64)).astype(np.float32)
    mask = np.zeros((64, 64), np.uint8)
    mask[30:33, 5:20] = 1
    img[mask > 0] = 1.0
    out = aug(image=img, mask=mask)
    m = out["mask"]
    assert set(np.unique(m)) <= {0, 1}
    assert m[30:33, 44:59].all() and m.sum() == mask.sum()  # flipped with the image
    assert out["image"][m > 0].mean() > out["image"][m == 0].mean() + 0.3
    assert not np.allclose(out["image"][m == 0], np.fliplr(img)[m == 0])  # noise/blur applied


def test_unknown_transform_is_named():
    with pytest.raises(ValueError, match=r"augment\[0\]: unknown transform 'Flipp'"):
        build_augmentation([{"name": "Flipp"}])
    with pytest.raises(ValueError, match=r"augment\[0\]: unknown transform 'usaugment.Nope'"):
        build_augmentation([{"name": "usaugment.Nope"}])


def test_augmentation_is_a_function_of_seed_epoch_and_item(sim_dataset):
    from advseg.data.datamodule import EpochSampler, NeedleDataset

    spec = [{"name": "GaussNoise", "std_range": [0.1, 0.1], "p": 1.0}]
    ids = sorted(p.stem for p in (sim_dataset / "images").iterdir())[:6]
    ds = NeedleDataset(sim_dataset, ids, Letterbox((64, 64)), build_augmentation(spec), seed=3)

    def run(num_workers, epoch):
        sampler = EpochSampler(len(ds), seed=3)
        sampler.set_epoch(epoch)
        dl = torch.utils.data.DataLoader(ds, batch_size=2, sampler=sampler, num_workers=num_workers)
        return {i: img for b in dl for i, img in zip(b["id"], b["image"])}

    a, b, c = run(0, epoch=1), run(2, epoch=1), run(0, epoch=2)
    assert all(torch.equal(a[i], b[i]) for i in ids)  # workers change nothing
    assert not any(torch.equal(a[i], c[i]) for i in ids)  # a new epoch draws new augmentations
    s1, s2 = EpochSampler(6, 3), EpochSampler(6, 3)
    s2.set_epoch(1)
    assert sorted(k % 6 for k in s1) == list(range(6)) and [k % 6 for k in s1] != [k % 6 for k in s2]


@pytest.mark.parametrize("native,size,multiple", [((657, 671), (256, 256), 32), ((128, 128), None, 32),
                                                    ((100, 70), (64, 64), 16)])
def test_letterbox_round_trip(native, size, multiple):
    lb = Letterbox(size, multiple)
    p = lb.params(native)
    assert p.padded_shape[0] % multiple == 0 and p.padded_shape[1] % multiple == 0
    sy, sx = p.scale
    assert sy == pytest.approx(sx, rel=0.02)  # aspect ratio kept
    rows, cols = np.array([0.0, 10.5, native[0] - 1.0]), np.array([3.0, 20.0, native[1] - 1.0])
    r2, c2 = p.to_native_points(*p.to_network_points(rows, cols))
    np.testing.assert_allclose(r2, rows, atol=1e-9)
    np.testing.assert_allclose(c2, cols, atol=1e-9)
    mask = np.zeros(native, bool)
    mask[native[0] // 3 : native[0] // 2, native[1] // 4 : native[1] // 2] = True
    net = lb.pad((lb.resize(mask.astype(np.float32), p) >= 0.5).astype(np.float32), p)
    back = lb.to_native(net > 0.5, p)
    assert back.shape == native
    # overlap of the mask itself (pixel accuracy over the frame would hide losing half of a small mask)
    assert mask_iou(back, mask) > 0.9
    assert abs(int(back.sum()) - int(mask.sum())) <= 0.1 * mask.sum()


def test_datamodule_batches_and_splits(sim_dataset, tmp_path):
    spec = yaml.safe_load((ROOT / "configs" / "augment" / "paper.yaml").read_text())["transforms"]
    dm = NeedleDataModule(sim_dataset, image_size=(96, 96), multiple=32, batch_size=4, augment=spec,
                          splits_out=tmp_path / "splits.json", seed=0)
    dm.setup("fit")
    b = next(iter(dm.train_dataloader()))
    assert b["image"].shape == (4, 1, 96, 96) and b["mask"].shape == (4, 1, 96, 96)
    assert set(torch.unique(b["mask"]).tolist()) <= {0.0, 1.0}
    sw = sweep_of(sim_dataset)
    sp = load_splits(tmp_path / "splits.json")
    assert not {sw[i] for i in sp["train"]} & {sw[i] for i in sp["val"]}
    dm2 = NeedleDataModule(sim_dataset, image_size=(96, 96), splits_file=tmp_path / "splits.json")
    dm2.setup("fit")
    assert dm2.splits == dm.splits
    assert dm.pixel_spacing_mm == pytest.approx((50 / 128, 51.3 / 128))


def test_datamodule_refuses_a_broken_dataset(sim_dataset, tmp_path):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(sim_dataset, bad)
    first = sorted((bad / "masks").iterdir())[0]
    first.unlink()
    with pytest.raises(DatasetError, match="image without a mask"):
        NeedleDataModule(bad).setup("fit")


def test_epoch_samples_walk_a_stream_of_permutations():
    """epoch_samples=N: each epoch is the next N items; every frame once before any repeats; seeded."""
    from advseg.data.datamodule import EpochSampler

    n, k = 10, 4
    s = EpochSampler(n, seed=3, samples=k)
    epochs = []
    for e in range(5):  # 20 draws = two whole passes over 10 frames
        s.set_epoch(e)
        keys = list(s)
        assert len(keys) == len(s) == k and all(key // n == e for key in keys)  # the epoch stays in the key
        epochs.append([key % n for key in keys])
    flat = [i for ep in epochs for i in ep]
    assert sorted(flat[:10]) == list(range(10)) and sorted(flat[10:]) == list(range(10))
    assert flat[:10] != flat[10:]  # a new permutation each pass
    again = EpochSampler(n, seed=3, samples=k)
    again.set_epoch(2)
    assert [key % n for key in again] == epochs[2]
    assert len(EpochSampler(n, seed=3, shuffle=False, samples=k)) == n  # validation ignores it


def _negatives(root, n=3, size=(80, 100)):
    """``n`` needle-free frames, each a constant grey level 10 * (i + 1), with empty masks."""
    from advseg.data.format import ImportedFrame, write_dataset

    frames = ((f"neg{i}", ImportedFrame(np.full(size, 10 * (i + 1), np.uint8), np.zeros(size, bool), {"sweep": "neg", "frame": i}))
              for i in range(n))
    return write_dataset(root, frames, {"pixel_spacing_mm": [0.1, 0.1], "name": "negatives"})


def test_mix_adds_its_share_of_every_epoch_to_training_only(sim_dataset, tmp_path):
    """data.mix: share 0.25 of each epoch's frames come from the extra folder, cycled evenly, never in val."""
    neg = _negatives(tmp_path / "neg")
    dm = NeedleDataModule(sim_dataset, image_size=(64, 64), batch_size=4, seed=0, mix=[{"root": str(neg), "share": 0.25}])
    dm.setup("fit")
    n_main = len(dm.splits["train"])
    train = dm.datasets["train"]
    assert len(train) - n_main == round(0.25 * n_main / 0.75)
    ids = [b for batch in dm.train_dataloader() for b in batch["id"]]
    assert sum(i.startswith("neg") for i in ids) / len(ids) == pytest.approx(0.25, abs=0.02)
    assert not any(i.startswith("neg") for i in dm.splits["val"])
    # three epochs cycle the three frames equally often, each draw with its own key
    draws = [train[e * len(train) + i]["id"] for e in range(3) for i in range(n_main, len(train))]
    counts = {f"neg{k}": draws.count(f"neg{k}") for k in range(3)}
    assert max(counts.values()) - min(counts.values()) <= 1 and sum(counts.values()) == len(draws)
    item = train[n_main]
    assert item["mask"].sum() == 0 and item["image"].shape == (1, 64, 64)


@pytest.mark.parametrize("mix, match", [
    ([{"root": "X", "share": 1.2}], r"data.mix\[0\].share=1.2"),
    ([{"root": "X", "share": 0.6}, {"root": "X", "share": 0.5}], "shares sum to 1.1"),
    ([{"share": 0.2}], r"data.mix\[0\]="),
    ([{"root": "X", "share": True}], r"data.mix\[0\].share=True"),
    ([{"root": "X", "share": 0.2, "mine": "yes"}], r"data.mix\[0\].mine='yes'"),
])
def test_mix_refuses_bad_entries(sim_dataset, mix, match):
    with pytest.raises(ValueError, match=match):
        NeedleDataModule(sim_dataset, mix=mix)


def test_mined_negatives_are_drawn_by_weight_with_a_key_per_draw(sim_dataset, tmp_path):
    """data.mix mine=true: uniform draws until weights are set, then in proportion to them, reproducibly."""
    neg = _negatives(tmp_path / "neg", n=4)
    dm = NeedleDataModule(sim_dataset, image_size=(64, 64), batch_size=4, seed=0,
                          mix=[{"root": str(neg), "share": 0.4, "mine": True}])
    dm.setup("fit")
    train, n_main = dm.datasets["train"], len(dm.splits["train"])
    assert train.weights[0].is_shared() and train.weights[0].tolist() == [1.0] * 4

    def draws(epochs):
        return [train[e * len(train) + i]["id"] for e in epochs for i in range(n_main, len(train))]

    first = draws(range(20))
    assert {f"neg{k}" for k in range(4)} == set(first)  # uniform: every frame drawn
    train.weights[0].copy_(torch.tensor([1.0, 1.0, 1.0, 97.0]))  # what the mining callback writes, in place
    later = draws(range(20, 40))
    assert later.count("neg3") / len(later) == pytest.approx(0.97, abs=0.03)
    assert draws(range(20, 40)) == later  # the same epochs draw the same frames
    # each draw reaches the folder with its own key (its augmentation seed), whose index is the frame drawn
    from advseg.data.datamodule import NeedleDataset

    keys, plain = [], NeedleDataset.__getitem__
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(NeedleDataset, "__getitem__", lambda self, key: (keys.append((self.root, key)), plain(self, key))[1])
        got = draws(range(20, 23))
    mined = [k for root, k in keys if root == neg]
    assert len(mined) == len(got) == len(set(mined)) and [f"neg{k % 4}" for k in mined] == got


def test_mining_refuses_a_folder_with_needles(sim_dataset):
    dm = NeedleDataModule(sim_dataset, image_size=(64, 64), mix=[{"root": str(sim_dataset), "share": 0.2, "mine": True}])
    with pytest.raises(ValueError, match=r"data.mix\[0\].mine=true: .* has a needle"):
        dm.setup("fit")


def test_evaluation_only_folders_are_never_trained_on(sim_dataset, tmp_path):
    """An outlined reference (evaluation_only) is refused as data.root and in data.mix, allowed as test_root."""
    import json
    import shutil

    ref = tmp_path / "ref"
    shutil.copytree(sim_dataset, ref)
    info = json.loads((ref / "dataset.json").read_text())
    (ref / "dataset.json").write_text(json.dumps({**info, "evaluation_only": True}))
    with pytest.raises(ValueError, match=r"data.root=.*evaluation_only"):
        NeedleDataModule(ref).setup("fit")
    with pytest.raises(ValueError, match=r"data.mix\[0\].root=.*evaluation_only"):
        NeedleDataModule(sim_dataset, mix=[{"root": str(ref), "share": 0.2}]).setup("fit")
    dm = NeedleDataModule(sim_dataset, test_root=ref, image_size=(64, 64))
    dm.setup("test")
    assert len(dm.datasets["test"]) == len(list((ref / "images").iterdir()))


@pytest.mark.parametrize("dtype,mode", [(np.uint8, "minmax"), (np.uint16, "minmax"), (np.uint8, "unit"),
                                        (np.uint16, "unit"), (np.uint8, "zscore")])
@pytest.mark.parametrize("native", [(860, 1080), (131, 97), (128, 128)])
def test_normalising_after_the_resize_equals_normalising_before_it(dtype, mode, native):
    """Inference normalises the small frame (the extremes from the native one): the network input equals
    resize(normalise(frame)) to float rounding, for every mode, depth and size (also no resize at all)."""
    rng = np.random.default_rng(7)
    top = 4000 if dtype == np.uint16 else 230
    img = rng.integers(17, top, size=native).astype(dtype)
    img[native[0] // 2, 3] = top + 9  # one bright pixel: minmax's maximum, averaged away by the resize
    lb = Letterbox((128, 128), 32)
    p = lb.params(native)
    ref = lb.resize(normalise(img, mode), p)
    got = normalise_resized(img, mode, lambda a: lb.resize(a, p))
    assert got.dtype == np.float32 and got.shape == ref.shape
    np.testing.assert_allclose(got, ref, atol=2e-6, rtol=0)
    flat = np.full(native, 40, dtype)  # one grey level: minmax gives zeros, not a division by zero
    np.testing.assert_allclose(normalise_resized(flat, mode, lambda a: lb.resize(a, p)),
                               lb.resize(normalise(flat, mode), p), atol=2e-6, rtol=0)


def _dim_line_beside_a_bright_layer(shape=(200, 260)) -> np.ndarray:
    """Dark speckle, a faint oblique line in the upper third and a bright band across the lower half:
    the recording's problem, a needle fainter than a tissue layer elsewhere in the frame."""
    rng = np.random.default_rng(3)
    img = rng.normal(22, 4, shape)
    rr, cc = np.mgrid[: shape[0], : shape[1]]
    img[np.abs(rr - (20 + 0.25 * cc)) < 1.5] = 60            # the faint line
    img[np.abs(rr - (140 - 0.1 * cc)) < 8] = 250             # the bright layer
    return np.clip(img, 0, 255).astype(np.uint8), np.abs(rr - (20 + 0.25 * cc)) < 1.5


@pytest.mark.parametrize("native", [(860, 1080), (128, 128)])
def test_clahe_is_opencvs_clahe_of_the_min_max_frame_at_the_input_size(native):
    """``clahe`` = cv2 CLAHE (clip 2, 8 x 8 tiles) on the resized min-max frame quantised to 8 bits; the
    training path (normalise, resize, at_input_size) and the inference path (normalise_resized) agree."""
    import cv2

    from advseg.data.normalise import at_input_size

    rng = np.random.default_rng(5)
    img = rng.integers(10, 200, size=native).astype(np.uint8)
    lb = Letterbox((128, 128), 32)
    p = lb.params(native)
    small = lb.resize(normalise(img, "minmax"), p)
    ref = cv2.createCLAHE(clipLimit=2.0, tileGridSize=(8, 8)).apply(np.rint(small * 255).astype(np.uint8)) / 255.0
    train = at_input_size(lb.resize(normalise(img, "clahe"), p), "clahe")
    infer = normalise_resized(img, "clahe", lambda a: lb.resize(a, p))
    assert train.dtype == infer.dtype == np.float32 and train.shape == ref.shape
    for got in (train, infer):  # float rounding may move a pixel across one 8-bit level
        assert np.mean(np.abs(got - ref) < 1e-6) > 0.995 and np.abs(got - ref).max() <= 3 / 255 + 1e-6
    assert at_input_size(small, "minmax") is small


def test_clahe_lifts_a_faint_line_that_min_max_leaves_below_a_bright_layer():
    img, line = _dim_line_beside_a_bright_layer()
    minmax, clahe = normalise(img, "minmax"), normalise_resized(img, "clahe", lambda a: a)
    # min-max: the line at under a quarter of the range, the layer at the top; CLAHE: judged in its own tiles
    assert np.median(minmax[line]) < 0.25
    assert np.median(clahe[line]) > 1.5 * np.median(minmax[line])
    assert np.median(clahe[line]) > np.quantile(clahe, 0.9)
    assert 0.0 <= clahe.min() and clahe.max() <= 1.0


def test_a_clahe_dataset_item_is_the_segmenters_network_input(tmp_path):
    """Training and deployment see the same pixels: a folder frame through NeedleDataset equals
    Segmenter.prepare on the native frame, with ``clahe``."""
    import cv2

    from advseg.data.datamodule import NeedleDataset
    from advseg.inference import Segmenter
    from advseg.models import build_generator

    img, line = _dim_line_beside_a_bright_layer((300, 420))
    for sub, a in (("images", img), ("masks", line.astype(np.uint8) * 255)):
        (tmp_path / "d" / sub).mkdir(parents=True)
        cv2.imwrite(str(tmp_path / "d" / sub / "f0.png"), a)
    lb = Letterbox((128, 128), 32)
    item = NeedleDataset(tmp_path / "d", ["f0"], lb, normalisation="clahe")[0]["image"][0].numpy()
    x, _ = Segmenter(build_generator("unet", "resnet18"), lb, normalisation="clahe").prepare(img)
    diff = np.abs(item - x[0, 0])
    assert np.mean(diff < 1e-6) > 0.995 and diff.max() <= 3 / 255 + 1e-6
    assert not np.allclose(item, NeedleDataset(tmp_path / "d", ["f0"], lb)[0]["image"][0].numpy(), atol=0.05)
