"""Where the needle ranks: a checkpoint's probabilities on the reference needle against the rest of the frame.

Threshold-free: for each checkpoint and test set, the pixel ROC AUC of the probabilities (reference
needle pixels against a sample of the others; 0.5 = no better than chance, below 0.5 = the needle
scores lower than the background), the mean probability on and off the needle, the median over
frames of the highest probability on the needle, and the median share of off-needle pixels that
score above that highest one. It tells a model that sees the needle but misses the threshold from
one that does not see it. The sets are ``bench_domain.py``'s folders ((d) the real recording
against its reference outlines, (b) composites on the held-out scanner as the control).

``--gains``: each frame also multiplied by these gains and clipped to its grey range before the model's own
pre-processing (a diagnostic of contrast, not a deployed setting): a gain of 2 saturates everything above half
the frame's range, as a brighter display setting would. ``touched``: the share of frames whose thresholded mask
has a pixel on the reference needle.

    python scripts/bench_rank.py --ckpts RUN/checkpoints/best.ckpt ... [--sets d_real_needle=DIR ...] [--every 4]
                                 [--gains 1 2]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

WORK = ROOT / "outputs" / "bench_domain"
SETS = {"d_real_needle": WORK / "test_d_real_needle", "b_heldout_source": WORK / "test_b_usgra_ccby"}
OFF_SAMPLE = 2000  # off-needle pixels drawn per frame for the AUC (a 1080 x 860 frame has 0.9 M)


def with_gain(image: np.ndarray, gain: float) -> np.ndarray:
    """``image`` times ``gain``, clipped to its integer type's range (1: the image itself)."""
    if gain == 1.0:
        return image
    top = float(np.iinfo(image.dtype).max)
    return np.clip(image.astype(np.float32) * np.float32(gain), 0.0, top).round().astype(image.dtype)


def rank_scores(segmenter, root: Path, every: int, rng: np.random.Generator, gain: float = 1.0) -> dict:
    """The threshold-free scores of one model on the frames with a needle of one dataset folder."""
    from sklearn.metrics import roc_auc_score

    from advseg.data.format import frame_folder, list_stems, read_png

    images = list_stems(frame_folder(root)[0])
    masks = list_stems(root / "masks")
    on, off, best_on, above, touched = [], [], [], [], []
    for stem in sorted(images)[::every]:
        mask = read_png(masks[stem]) > 0
        if not mask.any():
            continue
        pred = segmenter.predict(with_gain(read_png(images[stem]), gain))
        prob = pred.prob
        p_on, p_off = prob[mask], prob[~mask]
        touched.append(bool((pred.mask & mask).any()))
        on.append(p_on)
        off.append(rng.choice(p_off, min(OFF_SAMPLE, p_off.size), replace=False))
        best_on.append(float(p_on.max()))
        above.append(float((p_off > p_on.max()).mean()))
    a, b = np.concatenate(on), np.concatenate(off)
    auc = roc_auc_score(np.r_[np.ones(a.size), np.zeros(b.size)], np.r_[a, b])
    return {"frames": len(on), "pixel_auc": float(auc), "mean_on": float(a.mean()), "mean_off": float(b.mean()),
            "median_best_on": float(np.median(best_on)), "median_share_above": float(np.median(above)),
            "touched": float(np.mean(touched)), "gain": float(gain)}


def report(res: dict) -> str:
    from advseg.provenance import describe_hardware
    from advseg.report.benchmark import md_table

    rows = [[f"`{r['ckpt']}`", r["set"], f"{r.get('gain', 1.0):g}", r["frames"], f"{r['pixel_auc']:.3f}",
             f"{r['mean_on']:.2g}", f"{r['mean_off']:.2g}", f"{r['median_best_on']:.2g}", f"{r['median_share_above']:.3f}",
             f"{r['touched']:.2f}" if "touched" in r else "n/a"]
            for r in res["rows"]]
    return "\n".join([
        "# Where the needle ranks: threshold-free scores on the reference needle",
        "",
        f"Produced by `{res['command']}` at commit `{res['commit']}` on {describe_hardware(res['hardware'])}.",
        "",
        f"Every {res['every']}th frame with a needle; {OFF_SAMPLE} off-needle pixels drawn per frame for the AUC "
        "(seed 0). `pixel AUC`: reference needle pixels against the others (0.5 = chance, below = the needle "
        "scores lower than the background); `best on needle`: the median over frames of the highest probability "
        "on the needle; `share above`: the median share of off-needle pixels scoring above it.",
        "",
        *md_table(["checkpoint", "set", "gain", "frames", "pixel AUC", "mean p on needle", "mean p off",
                   "best on needle", "share above", "touched"], rows),
    ])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ckpts", type=Path, nargs="+", required=True)
    ap.add_argument("--sets", nargs="+", default=[f"{k}={v}" for k, v in SETS.items()], help="NAME=DATASET_DIR")
    ap.add_argument("--every", type=int, default=4)
    ap.add_argument("--gains", type=float, nargs="+", default=[1.0], help="each frame times these, clipped")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks")
    args = ap.parse_args()
    if any(not g > 0 for g in args.gains):
        print(f"bench_rank: --gains {args.gains}: each gain must be > 0", file=sys.stderr)
        raise SystemExit(2)
    bad = [s for s in args.sets if "=" not in s or not s.split("=", 1)[0]]
    if bad:
        print(f"bench_rank: --sets {bad[0]!r}: give NAME=DATASET_DIR", file=sys.stderr)
        raise SystemExit(2)
    sets = dict(s.split("=", 1) for s in args.sets)
    for path in [*args.ckpts, *map(Path, sets.values())]:
        if not path.exists():
            print(f"bench_rank: {path} does not exist (the sets are bench_domain.py's: run it first)", file=sys.stderr)
            raise SystemExit(2)

    from advseg.inference import Segmenter
    from advseg.report.benchmark import provenance, write_report

    res = {**provenance("scripts/bench_rank.py"), "every": args.every, "gains": args.gains, "rows": []}
    for ckpt in args.ckpts:
        seg = Segmenter.from_checkpoint(ckpt)
        for name, root in sets.items():
            for gain in args.gains:
                row = rank_scores(seg, Path(root), args.every, np.random.default_rng(0), gain)
                res["rows"].append({"ckpt": str(ckpt.relative_to(ROOT) if ckpt.is_relative_to(ROOT) else ckpt),
                                    "set": name, **row})
                print(res["rows"][-1], flush=True)
    print(f"wrote {write_report(args.out, 'rank', report(res), res)}")


if __name__ == "__main__":
    main()
