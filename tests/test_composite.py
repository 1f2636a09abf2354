"""Composite scenes on real backgrounds, the imaging-region crop, domain randomisation and pretraining."""

import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import compose_cfg

from advseg.data.crop import CropBox, find_imaging_region
from advseg.data.format import DatasetError
from advseg.sim import (
    Background,
    SimConfig,
    composite_frame,
    load_backgrounds,
    simulate_dataset,
)

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "NO_ALBUMENTATIONS_UPDATE": "1", "PYTHONPATH": str(ROOT)}


def _speckle(rng, shape, grey=60.0):
    z = rng.standard_normal(shape) + 1j * rng.standard_normal(shape)
    return np.clip(grey + 18 * np.log(np.abs(cv2.GaussianBlur(z.real, (0, 0), 1.0) + 1j * cv2.GaussianBlur(
        z.imag, (0, 0), 1.0)) + 1e-3), 1, 255).astype(np.uint8)


def _background(shape=(160, 160), seed=0) -> Background:
    img = _speckle(np.random.default_rng(seed), shape)
    return Background(img, None, "synthetic", "b.png", CropBox.whole(img.shape))


def _in_plane_cfg(**background) -> SimConfig:
    cfg = SimConfig()
    bc = cfg.background
    bc.no_needle_fraction, bc.out_of_plane_fraction, bc.hard_negative_fraction = 0.0, 0.0, 0.0
    bc.window_scale = 1.0
    for k, v in background.items():
        setattr(bc, k, v)
    return cfg


def _segment_distance(p, a, b):
    d = b - a
    t = np.clip(((p - a) @ d) / (d @ d), 0, 1)
    return np.linalg.norm(p - (a + t[:, None] * d), axis=1)


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_composite_mask_is_the_needle_geometry(seed):
    fr = composite_frame(_background(), _in_plane_cfg(), np.random.default_rng(seed), (128, 128))
    rec = fr.record
    assert rec["kind"] == "composite" and rec["has_needle"] and fr.mask.any()
    sz, sx = rec["pixel_spacing_row_mm"], rec["pixel_spacing_col_mm"]
    r = rec["needle_diameter_mm"] / 2
    a = np.array([rec["vis_start_row"] * sz, rec["vis_start_col"] * sx])
    b = np.array([rec["vis_end_row"] * sz, rec["vis_end_col"] * sx])
    rows, cols = np.mgrid[0:128, 0:128]
    p = np.column_stack([rows.ravel() * sz, cols.ravel() * sx])
    dist = _segment_distance(p, a, b).reshape(128, 128)
    half_px = 0.5 * np.hypot(sz, sx)
    assert dist[fr.mask].max() <= r + half_px  # nothing outside the shaft is labelled
    core = dist <= max(r - half_px, 0.0)
    assert fr.mask[core].mean() >= 0.95  # and the shaft's core is labelled
    # The tip of the record is where the label ends.
    assert np.hypot(rec["tip_row"] - rec["vis_end_row"], rec["tip_col"] - rec["vis_end_col"]) < 1.0


@pytest.mark.parametrize("seed", [7, 8, 9, 10])
def test_shadow_darkens_only_below_the_needle(seed):
    bg = _background(seed=5)
    cfg = _in_plane_cfg(needle_gain_db=-400.0)  # no echo: what changes is the shadow alone
    fr = composite_frame(bg, cfg, np.random.default_rng(seed), (160, 160))
    assert fr.mask.any()
    diff = fr.image.astype(int) - bg.image.astype(int)
    assert diff.max() <= 0 and diff.min() < -10  # the shadow only darkens
    cols = np.flatnonzero(fr.mask.any(axis=0))
    top = {c: np.flatnonzero(fr.mask[:, c])[0] for c in cols}
    changed_r, changed_c = np.nonzero(diff)
    for rr, cc in zip(changed_r, changed_c):
        near = [top[c] for c in top if abs(c - cc) <= 3]  # the lateral PSF spreads the shadow by a few columns
        # Below the needle's upper wall (the axial PSF blurs the shadow's edge by at most a pixel).
        assert near and rr >= min(near) - 1, (rr, cc)
    far = np.ones(160, bool)
    far[max(cols.min() - 4, 0): cols.max() + 5] = False
    assert np.array_equal(fr.image[:, far], bg.image[:, far])


def _write_backgrounds(folder: Path, n=4):
    folder.mkdir(parents=True)
    for i in range(n):
        cv2.imwrite(str(folder / f"bg{i}.png"), _speckle(np.random.default_rng(i), (140, 150)))


def test_composite_dataset_same_seed_same_bytes(tmp_path):
    _write_backgrounds(tmp_path / "bgs")
    cfg = SimConfig()
    cfg.background.root = str(tmp_path / "bgs")
    a = simulate_dataset(tmp_path / "a", cfg, 4, 3, (64, 64), seed=9, composite_fraction=0.5)
    b = simulate_dataset(tmp_path / "b", cfg, 4, 3, (64, 64), seed=9, composite_fraction=0.5)
    files = sorted(p.relative_to(a) for p in a.rglob("*.png")) + [Path("manifest.csv")]
    assert len(files) == 2 * 12 + 1
    for f in files:
        assert (a / f).read_bytes() == (b / f).read_bytes(), f
    kinds = (a / "manifest.csv").read_text()
    assert kinds.count("composite") >= 6 and "synthetic" not in kinds and "bgs/bg" in kinds


def test_both_modes_survive_composites(tmp_path):
    """mode=both with half the sweeps composites: the simulated half still alternates insertion/transverse."""
    import csv

    _write_backgrounds(tmp_path / "bgs")
    cfg = SimConfig()
    cfg.background.root = str(tmp_path / "bgs")
    out = simulate_dataset(tmp_path / "d", cfg, 8, 1, (48, 48), seed=3, mode="both", composite_fraction=0.5)
    with (out / "manifest.csv").open() as f:
        rows = list(csv.DictReader(f))
    by_sweep = {r["sweep"]: r["mode"] for r in rows}
    assert sorted(by_sweep.values()) == ["composite"] * 4 + ["insertion"] * 2 + ["transverse"] * 2


def test_transverse_composites_show_the_needle_cross_section(tmp_path):
    """transverse_fraction=1: every needle frame is seen across the shaft, a compact short line on the tissue."""
    cfg = _in_plane_cfg()
    cfg.background.transverse_fraction = 1.0
    rng = np.random.default_rng(4)
    spans = []
    for _ in range(12):
        fr = composite_frame(_background(), cfg, rng, (128, 128))
        assert fr.record["transverse"] and not fr.record["out_of_plane"]
        rows, cols = np.nonzero(fr.mask)
        if rows.size:
            spans.append((np.ptp(rows) + 1, np.ptp(cols) + 1))
    assert len(spans) >= 10  # the plane is placed over the inserted shaft: it almost always cuts it
    # a cross-section: a few pixels wide (the needle's diameter), not an in-plane shaft tens of pixels long
    assert max(c for _, c in spans) <= 10 and max(r for r, _ in spans) <= 16
    cfg.background.transverse_fraction = 0.0
    assert not composite_frame(_background(), cfg, np.random.default_rng(4), (128, 128)).record["transverse"]


def _framed(rng, H, W, top, left, h, w, margin):
    img = np.full((H, W), margin, np.uint8)
    img[top:top + h, left:left + w] = _speckle(rng, (h, w))
    cv2.putText(img, "LOGIQ E9 MI 0.14", (5, max(top - 6, 12)), cv2.FONT_HERSHEY_SIMPLEX, 0.5, 255, 1)
    for r in range(top, top + h, 40):  # depth-ruler ticks beside the field
        img[r:r + 2, min(left + w + 6, W - 6):min(left + w + 12, W)] = 220
    if left > 30:  # grey-scale bar
        img[top + 20:top + 150, 8:20] = np.linspace(255, 0, 130).astype(np.uint8)[:, None]
    return img


@pytest.mark.parametrize("H,W,top,left,h,w,margin", [
    (600, 800, 60, 120, 420, 500, 0), (600, 800, 100, 50, 300, 600, 60), (480, 640, 40, 200, 420, 300, 30),
    (512, 512, 0, 0, 512, 512, 0)])
def test_imaging_region_recovered_and_mapped_back(H, W, top, left, h, w, margin):
    img = _framed(np.random.default_rng(H + left), H, W, top, left, h, w, margin)
    box = find_imaging_region(img)
    assert abs(box.top - top) <= 2 and abs(box.left - left) <= 2
    assert abs(box.top + box.height - (top + h)) <= 2 and abs(box.left + box.width - (left + w)) <= 2
    # Round trip: a mask drawn on the crop lands on the same full-frame pixels.
    crop = box.crop(img)
    mask = np.zeros(crop.shape, bool)
    mask[10:20, 30:60] = True
    full = box.uncrop(mask)
    assert full.shape == img.shape and full.sum() == mask.sum()
    assert np.array_equal(box.crop(full), mask)
    assert box.to_full(10, 30) == (10 + box.top, 30 + box.left) and full[box.to_full(10, 30)]
    assert CropBox.from_dict(box.to_dict()) == box


REAL = Path(__file__).resolve().parents[2] / "shared" / "real" / "clarius_needle_raw.mp4"


@pytest.mark.skipif(not REAL.is_file(), reason="needs the shared real recording beside the checkout")
def test_the_field_of_the_shared_recording_is_not_its_noisy_edge():
    """Frame 16 of the shared Clarius recording ends in 3 columns of encoder noise, the most textured
    columns of the frame: the field is the tissue (at least 900 of 1080 columns), not a 2-px strip there."""
    cap = cv2.VideoCapture(str(REAL))
    for _ in range(17):
        ok, frame = cap.read()
    cap.release()
    assert ok
    box = find_imaging_region(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY))
    assert box.left < 20 and box.width >= 900 and box.height >= 800, box


def test_bad_background_folder_names_every_faulty_file(tmp_path):
    d = tmp_path / "bgs"
    _write_backgrounds(d, n=2)
    (d / "broken.png").write_bytes(b"not a png at all")
    colour = np.zeros((100, 100, 3), np.uint8)
    colour[..., 2] = 200
    cv2.imwrite(str(d / "colour.png"), colour)
    cv2.imwrite(str(d / "tiny.png"), np.full((20, 30), 80, np.uint8))
    cfg = SimConfig().background
    cfg.root = str(d)
    with pytest.raises(DatasetError) as e:
        load_backgrounds(cfg)
    msg = str(e.value)
    assert len(e.value.problems) == 3
    for name in ("broken.png", "colour.png", "tiny.png"):
        assert name in msg
    assert "bg0.png" not in msg
    # The command line: one line, exit 2, every file named, nothing written.
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "simulate.py"), f"out={out}", "n_sweeps=2",
                           "frames_per_sweep=1", "image_size=[32,32]", "composite_fraction=1.0",
                           f"sim.background.root={d}"], capture_output=True, text=True, env=ENV, cwd=ROOT, check=False)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and all(n in lines[0] for n in ("broken.png", "colour.png", "tiny.png"))
    assert not (out / "dataset.json").exists()


def test_library_backgrounds_carry_licences_and_load():
    from advseg.sim.backgrounds import LIBRARY, library_sources

    meta = library_sources()
    assert set(meta) == {"timtrack_cc0", "usgra_ccby", "dltrack_apache"}
    size = sum(p.stat().st_size for p in LIBRARY.rglob("*") if p.is_file())
    assert size <= 40e6
    for src, m in meta.items():
        assert (LIBRARY / src / "LICENSE").is_file() and (LIBRARY / src / "ATTRIBUTION.md").is_file()
        assert not set(m["train"]) & set(m["held_out"])
    cfg = SimConfig().background
    cfg.sources, cfg.split = ["dltrack_apache"], "held_out"
    bgs = load_backgrounds(cfg)
    assert len(bgs) == len(meta["dltrack_apache"]["held_out"])
    assert all(b.image.ndim == 2 and b.hard_negative is not None and b.hard_negative.shape == b.image.shape for b in bgs)
    # The screen captures' grey UI margins are cropped away.
    assert all(b.crop.height * b.crop.width < np.prod(b.crop.full_shape) for b in bgs if b.crop.full_shape[1] > 700)


def test_domain_augmentation_is_seeded_and_moves_the_mask():
    from omegaconf import OmegaConf

    from advseg.data.augment import build_augmentation
    from advseg.data.domain import ScreenCapture

    spec = OmegaConf.to_container(OmegaConf.load(ROOT / "configs" / "augment" / "domain.yaml"))["transforms"]
    aug = build_augmentation(spec, seed=0)
    img = _speckle(np.random.default_rng(0), (96, 96)).astype(np.float32) / 255
    mask = np.zeros((96, 96), np.uint8)
    mask[40:44, 10:80] = 1
    outs = []
    for _ in range(2):
        aug.set_random_seed(11)
        outs.append(aug(image=img, mask=mask))
    assert np.array_equal(outs[0]["image"], outs[1]["image"]) and np.array_equal(outs[0]["mask"], outs[1]["mask"])
    assert outs[0]["image"].dtype == np.float32 and 0 <= outs[0]["image"].min() and outs[0]["image"].max() <= 1
    framing = ScreenCapture(scale=(0.5, 0.5), p=1.0)
    framing.set_random_seed(3)
    out = framing(image=img, mask=mask)
    rows, cols = np.nonzero(out["mask"])
    assert out["mask"].sum() < mask.sum() and rows.min() >= 0
    ys, xs = np.nonzero(mask)
    assert (cols.max() - cols.min()) == pytest.approx(0.5 * (xs.max() - xs.min()), abs=2)


def test_segmenter_crop_auto_predicts_in_the_full_frame():
    from advseg.data.letterbox import Letterbox
    from advseg.inference import Segmenter
    from advseg.models import build_generator

    img = _framed(np.random.default_rng(0), 300, 400, 40, 80, 220, 260, 0)
    seg = Segmenter(build_generator("unet", "resnet18"), Letterbox((64, 64), 32), threshold=0.0, crop="auto")
    pred = seg.predict(img)
    assert pred.prob.shape == img.shape and pred.mask.shape == img.shape
    b = pred.crop
    assert abs(b.top - 40) <= 2 and abs(b.left - 80) <= 2
    outside = np.ones(img.shape, bool)
    outside[b.slices] = False
    assert not pred.mask[outside].any() and pred.mask[b.slices].all()  # threshold 0: every field pixel is positive


def test_pretrain_then_generator_init_round_trip(tmp_path):
    import torch

    from advseg.models import build_generator
    from advseg.training.pretrain import pretrain

    _write_backgrounds(tmp_path / "frames", n=6)
    cfg = compose_cfg("pretrain", [f"data.root={tmp_path / 'frames'}", "data.image_size=[64,64]", "data.batch_size=3",
                                   "generator.encoder=resnet18", "epochs=1", f"paths.output_dir={tmp_path / 'pt'}",
                                   "trainer.accelerator=cpu"])
    path = pretrain(cfg)
    state = torch.load(path, weights_only=True)["state_dict"]
    g = build_generator("unet", "resnet18", init=str(path))
    for k, v in g.state_dict().items():
        assert torch.equal(v, state[f"generator.{k}"]), k
    fresh = build_generator("unet", "resnet18")
    assert not torch.equal(fresh.encoder.conv1.weight, g.encoder.conv1.weight)
    with pytest.raises(ValueError, match="generator.init"):
        build_generator("unet", "resnet34", init=str(path))  # another architecture: refused, named
    with pytest.raises(FileExistsError):
        pretrain(cfg)  # an existing result is never overwritten silently


def test_eval_uses_per_frame_spacing():
    from advseg.evaluation.engine import frame_spacing

    assert frame_spacing({"pixel_spacing_row_mm": "0.2", "pixel_spacing_col_mm": "0.25"}, (0.1, 0.1)) == (0.2, 0.25)
    assert frame_spacing({"pixel_spacing_row_mm": "", "pixel_spacing_col_mm": ""}, (0.1, 0.1)) == (0.1, 0.1)
    assert frame_spacing({}, (0.1, 0.1)) == (0.1, 0.1)


@pytest.mark.parametrize("override,needle", [
    ("sim.background.sources=[nope]", "nope"),
    ("sim.background.dynamic_range_db=[80,50]", "sim.background.dynamic_range_db"),
    ("sim.background.sources=3", "sim.background.sources"),
])
def test_bad_background_settings_exit_2_naming_them(tmp_path, override, needle):
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "simulate.py"), f"out={out}", "n_sweeps=2",
                           "frames_per_sweep=1", "image_size=[32,32]", "composite_fraction=1.0", override],
                          capture_output=True, text=True, env=ENV, cwd=ROOT, check=False)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], proc.stderr
    assert not (out / "dataset.json").exists()


def test_domain_pipeline_stays_finite_over_many_seeds():
    """Every transform of augment=domain, many draws: no NaN reaches the network (SpeckleReduction
    with sigma_color = 0 once did)."""
    from omegaconf import OmegaConf

    from advseg.data.augment import build_augmentation

    spec = OmegaConf.to_container(OmegaConf.load(ROOT / "configs" / "augment" / "domain.yaml"))["transforms"]
    aug = build_augmentation([{**t, "p": 1.0} if t["name"].startswith("usaugment.") else t for t in spec], seed=0)
    rng = np.random.default_rng(0)
    frames = [_speckle(rng, (64, 64)).astype(np.float32) / 255, np.zeros((64, 64), np.float32),
              np.ones((64, 64), np.float32)]
    for k in range(150):
        aug.set_random_seed(k)
        out = aug(image=frames[k % 3], mask=np.zeros((64, 64), np.uint8))["image"]
        assert np.isfinite(out).all() and 0 <= out.min() and out.max() <= 1, k


@pytest.mark.parametrize("fwhm", [(2.0, 3.0), (4.0, 8.0), (9.0, 5.0)])
def test_psf_estimate_recovers_the_speckle_psf(fwhm):
    """psf_fwhm_px of log-compressed speckle behind a known Gaussian PSF gives that PSF back (10 %)."""
    from advseg.sim.speckle import gaussian_speckle, psf_fwhm_px

    img = gaussian_speckle((400, 400), fwhm, np.random.default_rng(7), dynamic_range_db=55.0)
    assert psf_fwhm_px(img) == pytest.approx(fwhm, rel=0.1)


def _speckle_background(fwhm, seed=0, shape=(200, 200)) -> Background:
    from advseg.sim.speckle import gaussian_speckle

    img = gaussian_speckle(shape, fwhm, np.random.default_rng(seed))
    return Background(img, None, "synthetic", f"s{fwhm[0]}.png", CropBox.whole(img.shape))


def test_needle_psf_follows_the_background_speckle():
    """needle_psf=speckle: the echo's PSF is the background's, scaled to the window; a coarser grain
    spreads the same needle over more pixels; the mask is the same geometry either way."""
    fine, coarse = _speckle_background((2.0, 3.0)), _speckle_background((6.0, 9.0))
    cfg = _in_plane_cfg(needle_psf="speckle")
    frames = [composite_frame(bg, cfg, np.random.default_rng(3), (100, 100)) for bg in (fine, coarse)]
    for bg, fr in zip((fine, coarse), frames):
        assert fr.record["needle_psf_fwhm_px"] == pytest.approx([v * 100 / 200 for v in bg.psf_fwhm_px])
    assert frames[1].record["needle_psf_fwhm_px"][0] == pytest.approx(3 * frames[0].record["needle_psf_fwhm_px"][0],
                                                                      rel=0.2)
    np.testing.assert_array_equal(frames[0].mask, frames[1].mask)

    def grain_along_shaft(bg, fr):  # autocorrelation width of what the needle added, along its centre line
        from advseg.sim.speckle import _half_width

        tissue = cv2.resize(bg.image, (100, 100), interpolation=cv2.INTER_AREA).astype(float)
        d = fr.image.astype(float) - tissue
        x = np.array([d[int(round(np.nonzero(fr.mask[:, c])[0].mean())), c] for c in range(100) if fr.mask[:, c].any()])
        x -= x.mean()
        ac = np.correlate(x, x, "full")[len(x) - 1:]
        return 2 * _half_width(ac[: len(x) // 3] / ac[0])

    flat = _in_plane_cfg(needle_psf="speckle", needle_angle_deg=10.0, needle_gain_db=6.0)
    for seed in range(4):
        f, c = (composite_frame(bg, flat, np.random.default_rng(seed), (100, 100)) for bg in (fine, coarse))
        assert grain_along_shaft(coarse, c) > 1.8 * grain_along_shaft(fine, f)


def test_shaft_gaps_silence_stretches_of_the_echo_not_the_mask():
    from advseg.sim.composite import cut_gaps

    mask = np.zeros((40, 200), bool)
    mask[10:13, 20:180] = True
    echo = np.zeros((40, 200))
    echo[10:13, 20:180] = 1.0
    echo[20:22, 20:180] = 0.5  # a reverberation copy below the shaft
    out, gaps = cut_gaps(echo, mask, (0.1, 0.1), 1, 2.0, np.random.default_rng(0))
    (g0, g1), = gaps
    assert g1 - g0 == pytest.approx(2.0)
    silent = np.nonzero(out[11] == 0)[0]
    silent = silent[(silent >= 20) & (silent < 180)]
    assert len(silent) == 20 and silent.max() - silent.min() == 19  # one 2 mm stretch of 0.1 mm pixels
    assert (out[20, silent] == 0).all() and (out[20, 20:180] > 0).sum() == 140  # its reverberation too
    assert cut_gaps(echo, mask, (0.1, 0.1), 0, 2.0, np.random.default_rng(0))[0] is echo


def test_a_gap_longer_than_the_shaft_silences_all_of_it():
    from advseg.sim.composite import cut_gaps

    rng = np.random.default_rng(0)
    for _ in range(200):  # oblique shafts whose axis extent rounds: hi - (hi - lo) < lo for some
        mask = np.zeros((64, 64), bool)
        r0, c0 = rng.integers(5, 20, 2)
        angle, length = rng.uniform(0.2, 1.2), rng.uniform(10, 40)
        t = np.linspace(0, length, 200)
        r, c = (r0 + t * np.sin(angle)).astype(int), (c0 + t * np.cos(angle)).astype(int)
        keep = (r < 64) & (c < 64)
        mask[r[keep], c[keep]] = True
        out, gaps = cut_gaps(mask.astype(float), mask, (0.13, 0.17), 2, (100.0, 100.0), rng)
        assert len(gaps) == 2 and gaps[0][0] == pytest.approx(0.0, abs=1e-9)
        assert out[mask].max() == 0.0


@pytest.mark.parametrize("blend", ["envelope", "max", "screen"])
def test_every_blend_keeps_untouched_tissue_and_the_mask(blend):
    bg = _background()
    base = composite_frame(bg, _in_plane_cfg(), np.random.default_rng(5), (128, 128))
    fr = composite_frame(bg, _in_plane_cfg(blend=[blend]), np.random.default_rng(5), (128, 128))
    np.testing.assert_array_equal(fr.mask, base.mask)
    assert fr.record["blend"] == blend
    tissue = cv2.resize(bg.image, (128, 128), interpolation=cv2.INTER_AREA)
    far = ~cv2.dilate(base.mask.astype(np.uint8), np.ones((31, 31), np.uint8)).astype(bool)
    far[int(np.nonzero(base.mask)[0].min()):] = False  # above the needle: no echo, no shadow
    np.testing.assert_array_equal(fr.image[far], tissue[far])
    assert (fr.image != tissue).sum() > 50
    if blend == "envelope":
        np.testing.assert_array_equal(fr.image, base.image)  # the default is the envelope sum, unchanged


def test_bad_rendering_options_name_their_key():
    from advseg.config import ConfigError

    with pytest.raises(ConfigError, match=r"sim.background.blend=\['add'\]"):
        SimConfig.from_dict({"background": {"blend": ["add"]}})
    with pytest.raises(ConfigError, match="sim.background.needle_psf='fancy'"):
        SimConfig.from_dict({"background": {"needle_psf": "fancy"}})


def _ramp_background(shape=(300, 400), line_row=None) -> Background:
    """Grey rising left to right (0.5 per column); with ``line_row``, a bright row marked as a hard negative."""
    img = np.tile(20.0 + 0.5 * np.arange(shape[1]), (shape[0], 1)).astype(np.uint8)
    hard = None
    if line_row is not None:
        img[line_row - 2:line_row + 3] = 250
        hard = np.zeros(shape, bool)
        hard[line_row - 2:line_row + 3] = True
    return Background(img, hard, "synthetic", "ramp.png", CropBox.whole(img.shape))


def _gradient_angle(image: np.ndarray) -> tuple[float, float]:
    """The direction in which a planar grey ramp rises (degrees, counter-clockwise as displayed) and the
    plane fit's largest residual (grey levels)."""
    rows, cols = np.mgrid[: image.shape[0], : image.shape[1]]
    a = np.column_stack([cols.ravel(), rows.ravel(), np.ones(image.size)])
    coef, *_ = np.linalg.lstsq(a, image.ravel().astype(float), rcond=None)
    return float(np.degrees(np.arctan2(-coef[1], coef[0]))), float(np.abs(a @ coef - image.ravel()).max())


@pytest.mark.parametrize("angle", [30.0, -30.0, 45.0])
def test_turned_tissue_is_the_field_turned_by_the_angle(angle):
    """tissue_rotation_deg: the window is the field turned counter-clockwise by the angle, and every pixel
    comes from inside the field (a ramp stays one plane: reflected or padded borders would fold it), even
    when the whole field was asked for (window_scale 1)."""
    cfg = _in_plane_cfg(no_needle_fraction=1.0, tissue_rotation_deg=angle)
    for seed in range(3):
        fr = composite_frame(_ramp_background(), cfg, np.random.default_rng(seed), (128, 128))
        got, residual = _gradient_angle(fr.image)
        assert got == pytest.approx(angle, abs=1.0)
        assert residual < 2.0
        assert fr.record["tissue_rotation_deg"] == angle and not fr.mask.any()
    plain = composite_frame(_ramp_background(), _in_plane_cfg(no_needle_fraction=1.0), np.random.default_rng(0),
                            (128, 128))
    assert _gradient_angle(plain.image)[0] == pytest.approx(0.0, abs=0.5)
    assert plain.record["tissue_rotation_deg"] == 0.0


def test_turned_tissue_turns_its_hard_negative_mask_and_draws_angles_in_the_range():
    from advseg.geometry import fit_line
    from advseg.sim.composite import _tissue

    bg = _ramp_background(line_row=150)
    rng = np.random.default_rng(4)
    _, tissue, hard = _tissue(bg, rng, 0.6, (128, 128), 25.0)
    rows, cols = np.nonzero(hard)
    _, (dx, dz) = fit_line(np.column_stack([cols, rows]).astype(float))
    assert np.degrees(np.arctan2(-dz, dx)) % 180 == pytest.approx(25.0, abs=1.5)
    far = ~cv2.dilate(hard.astype(np.uint8), np.ones((7, 7))).astype(bool)
    assert np.median(tissue[hard]) > 240 and tissue[far].max() < 225  # the mask lies on the turned bright line
    cfg = _in_plane_cfg(tissue_rotation_deg=[-40.0, 40.0])
    angles = [composite_frame(bg, cfg, np.random.default_rng(s), (96, 96)).record["tissue_rotation_deg"]
              for s in range(12)]
    assert all(-40.0 <= a <= 40.0 for a in angles) and np.ptp(angles) > 30.0


def test_depth_gain_scales_each_depth_by_its_curve_and_keeps_the_needle_to_tissue_ratio():
    """DepthGain multiplies every row by one factor from its knots (10^(dB/20)), clipped to [0, 1]: a needle
    and the tissue beside it keep their ratio, a depth with a -6 dB knot ends at half its grey level."""
    from advseg.data.augment import build_augmentation
    from advseg.data.domain import DepthGain

    img = np.full((50, 40), 0.2, np.float32)
    img[10, 5:35] = 0.6                        # a needle row in the upper part
    img[40:44] = 0.9                           # a bright layer lower down
    t = DepthGain(p=1.0)
    out = t.apply(img, knots=[-6.0, -6.0, 0.0, 0.0])
    half = 10 ** (-6 / 20)
    np.testing.assert_allclose(out[0], img[0] * half, rtol=1e-6)
    np.testing.assert_allclose(out[10, 5:35] / out[10, 0], 3.0, rtol=1e-5)      # ratio kept within the row
    np.testing.assert_allclose(out[-1], img[-1], rtol=1e-6)                     # 0 dB at the bottom
    assert t.apply(img, knots=[12.0] * 4).max() == 1.0 and out.dtype == np.float32
    aug = build_augmentation([{"name": "DepthGain", "gain_db": [-9.0, 3.0], "p": 1.0}], seed=0)
    draws = []
    for s in (1, 1, 2):
        aug.set_random_seed(s)
        draws.append(aug(image=img)["image"])
    assert np.array_equal(draws[0], draws[1]) and not np.array_equal(draws[0], draws[2])
    ratio = draws[2][:, 0] / img[:, 0]
    assert ratio.min() >= 10 ** (-9 / 20) - 1e-6 and ratio.max() <= 10 ** (3 / 20) + 1e-6
