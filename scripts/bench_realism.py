"""Realism check: can a small classifier tell composite needle patches from real ones?

Real needle patches come from the shared recording's raw frames (``../shared/real``, the reference
outlines only say where the needle is), at the scale the quickstart model sees them (the frame
letterboxed to 128 px); composite patches from composites rendered at 128 x 128 on the library's
backgrounds, once per rendering recipe. Patches are 24 x 24 px centred on needle pixels. A small
CNN is trained on the recording's first two thirds and the training backgrounds, and scored on
the last third and the held-out backgrounds: held-out accuracy 0.5 means indistinguishable.
A control row does the same with needle-free patches (tissue only): if it is as high, the
classifier tells the tissue apart, not the needle.

    python scripts/bench_realism.py [--seeds 0 1 2]
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from bench_domain import build_test_sets, shared_args  # noqa: E402
from bench_fewshot import frames_by_time  # noqa: E402

PATCH, SIZE = 24, 128
RECIPES = {
    "simulator PSF (the default)": {},
    "speckle PSF + gaps + 3 blends": {"needle_psf": "speckle", "shaft_gaps": [0, 3],
                                      "blend": ["envelope", "max", "screen"]},
}


def patches(image: np.ndarray, where: np.ndarray, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``n`` PATCH x PATCH crops of the min-max normalised frame centred on random True pixels of ``where``."""
    from advseg.data.normalise import normalise

    img = normalise(image, "minmax")
    h = PATCH // 2
    rows, cols = np.nonzero(where[h:-h, h:-h])
    if not len(rows):
        return []
    pick = rng.integers(0, len(rows), size=n)
    return [img[r:r + PATCH, c:c + PATCH].astype(np.float32) for r, c in zip(rows[pick], cols[pick])]


def real_patches(ref: Path, ids: list[str], needle: bool, per_frame: int, rng) -> list[np.ndarray]:
    """Patches of the raw frames letterboxed to SIZE, on the needle or well away from it (tissue only)."""
    from advseg.data.format import read_png

    out = []
    for fid in ids:
        img, mask = read_png(ref / "images" / f"{fid}.png"), read_png(ref / "masks" / f"{fid}.png") > 0
        s = SIZE / max(img.shape)
        shape = (round(img.shape[1] * s), round(img.shape[0] * s))
        small, m = cv2.resize(img, shape, interpolation=cv2.INTER_AREA), cv2.resize(mask.astype(np.uint8), shape) > 0
        where = m if needle else ~cv2.dilate(m.astype(np.uint8), np.ones((31, 31), np.uint8)).astype(bool)
        where[: int(0.05 * where.shape[0])] = False  # not the skin line
        where[:, int(0.9 * where.shape[1]):] = False  # not the depth ruler
        out += patches(small, where, per_frame, rng)
    return out


def composite_patches(overrides: dict, split: str, sources: list[str], n_frames: int, needle: bool, seed: int,
                      per_frame: int) -> list[np.ndarray]:
    from advseg.sim import SimConfig, composite_frame, load_backgrounds

    cfg = SimConfig()
    bc = replace(cfg.background, sources=sources, split=split, no_needle_fraction=0.0, out_of_plane_fraction=0.0,
                 **overrides)
    cfg = replace(cfg, background=bc)
    bgs = load_backgrounds(bc)
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n_frames):
        fr = composite_frame(bgs[i % len(bgs)], cfg, rng, (SIZE, SIZE))
        where = fr.mask if needle else ~cv2.dilate(fr.mask.astype(np.uint8), np.ones((31, 31), np.uint8)).astype(bool)
        out += patches(fr.image, where, per_frame, rng)
    return out


def classify(train: tuple[list, list], test: tuple[list, list], seed: int, epochs: int = 20) -> float:
    """Held-out balanced accuracy of a small CNN telling class 1 (real) from class 0 (composite)."""
    import torch
    from torch import nn

    torch.manual_seed(seed)

    def stack(a, b):
        x = torch.from_numpy(np.stack(a + b))[:, None]
        y = torch.cat([torch.zeros(len(a)), torch.ones(len(b))])
        return x, y

    (xtr, ytr), (xte, yte) = stack(*train), stack(*test)
    net = nn.Sequential(nn.Conv2d(1, 16, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
                        nn.Conv2d(16, 32, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
                        nn.Conv2d(32, 32, 3, padding=1), nn.ReLU(), nn.AdaptiveAvgPool2d(1), nn.Flatten(),
                        nn.Linear(32, 1))
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    weight = torch.where(ytr > 0, len(ytr) / (2 * ytr.sum()), len(ytr) / (2 * (1 - ytr).sum()))
    for _ in range(epochs):
        for idx in torch.randperm(len(ytr)).split(64):
            loss = nn.functional.binary_cross_entropy_with_logits(net(xtr[idx])[:, 0], ytr[idx], weight=weight[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        pred = net(xte)[:, 0] > 0
    acc = [float((pred[yte == c] == bool(c)).float().mean()) for c in (0, 1)]
    return 0.5 * (acc[0] + acc[1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--frames", type=int, default=300, help="composite frames per recipe and split")
    ap.add_argument("--per-frame", type=int, default=4)
    shared_args(ap, render=False)
    args = ap.parse_args()
    from advseg.sim.backgrounds import library_sources
    from advseg.provenance import git_commit, hardware

    train_sources = [s for s in library_sources() if s != args.hold_out]
    ref = build_test_sets(args.work, train_sources, args.hold_out, SIZE, args.real)["d_real_needle"]
    ids = frames_by_time(ref)
    cut = 2 * len(ids) // 3
    results: dict = {"commit": git_commit(ignore=("benchmarks/",)), "hardware": hardware(), "seeds": args.seeds, "patch": PATCH,
                     "size": SIZE, "frames": args.frames, "held_out_source": args.hold_out, "rows": []}
    for needle in (True, False):
        rng = np.random.default_rng(100)
        real = (real_patches(ref, ids[:cut], needle, args.per_frame, rng),
                real_patches(ref, ids[cut:], needle, args.per_frame, rng))
        for name, over in RECIPES.items():
            if not needle and over:
                continue  # tissue-only patches do not depend on the needle's rendering
            comp = (composite_patches(over, "train", train_sources, args.frames, needle, 1, args.per_frame),
                    composite_patches(over, "all", [args.hold_out], args.frames, needle, 2, args.per_frame))
            accs = [classify((comp[0], real[0]), (comp[1], real[1]), seed) for seed in args.seeds]
            row = {"patches": "needle" if needle else "tissue only (control)", "recipe": name if needle else "-",
                   "accuracy": accs, "n_train": [len(comp[0]), len(real[0])], "n_test": [len(comp[1]), len(real[1])]}
            results["rows"].append(row)
            print(json.dumps(row), flush=True)
    write_markdown(results, args.out)


def write_markdown(results: dict, out: Path) -> None:
    from advseg.report.benchmark import md_table, write_report
    from advseg.provenance import describe_hardware

    lines = [
        "# Realism check: composite needle patches against the real recording's",
        "",
        f"Produced by `python scripts/bench_realism.py` at commit `{results['commit']}` on "
        f"{describe_hardware(results['hardware'])}. A 3-layer CNN per seed ({results['seeds']}) learns to tell "
        f"{results['patch']} x {results['patch']} px patches of composites ({results['size']} x {results['size']}, "
        "training backgrounds) from patches of the shared recording's raw frames letterboxed to the same size "
        "(its first two thirds); it is scored on composites over the held-out source "
        f"({results['held_out_source']}) and the recording's last third. Balanced accuracy; 0.5 = "
        "indistinguishable. The control row uses patches away from any needle: what the classifier gets from the "
        "tissue alone.",
        "",
    ]
    rows = [[r["patches"], r["recipe"], f"{np.mean(r['accuracy']):.3f} +- {np.std(r['accuracy'], ddof=1):.3f}",
             " ".join(f"{a:.3f}" for a in r["accuracy"]), f"{r['n_train'][0]} / {r['n_train'][1]}",
             f"{r['n_test'][0]} / {r['n_test'][1]}"] for r in results["rows"]]
    lines += md_table(["patches", "composite rendering", "held-out accuracy", "per seed",
                       "train patches (composite / real)", "test patches"], rows)
    lines += ["", "Target (issue #26): near 0.5 for the needle patches, and no higher than the tissue-only control."]
    write_report(out, "realism", "\n".join(lines), results)


if __name__ == "__main__":
    main()
