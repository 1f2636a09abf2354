"""Few-shot fine-tuning on the shared real recording: a learning curve for k labelled frames.

The recording's outlined frames are split by time into three parts: k frames spread over the
first part get a needle line (the reference outline's fitted axis, as a user would click the
needle's two ends) and go through ``scripts/import_data.py annotation_format=lines_csv``; the
middle part is a gap; the last part is the test set, scored against the filled outlines. Each
seed's quickstart checkpoint from ``scripts/bench_domain.py`` is fine-tuned with those k frames as
a share of every epoch (``data.mix``) beside the composites it was trained on, for a fixed number
of epochs, and its last checkpoint is scored (nothing is selected on the real frames). k = 0 is the
checkpoint as it is.

    python scripts/bench_domain.py --recipes quickstart      # the checkpoints (and the test sets)
    python scripts/bench_fewshot.py [--k 0 3 10] [--seeds 0 1 2]
    python scripts/bench_fewshot.py --render                 # rewrite benchmarks/fewshot.md from its json
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from bench_domain import (  # noqa: E402
    METRICS,
    RECIPES,
    _ms,
    build_test_sets,
    recipe_hash,
    recipe_overrides,
    run,
    score,
    shared_args,
)

# BCE beside Dice, at the quickstart's own phase-1 rate: on the faint real needle the checkpoint's
# logits are saturated (p ~ 1e-7), where Dice's gradient p (1 - p) vanishes. With Dice alone, or at
# 1e-4, a 4-epoch fine-tune did not fit even its own k labelled frames (IoU 0.000 on them); Dice + BCE
# at 1e-3 fits the 10 frames alone in 60 steps (IoU 0.66). Chosen on that fit, never on test frames.
FINETUNE = ["phases.adversarial_epochs=0", "optim.supervised.lr=1.0e-3", "data.epoch_samples=256",
            "checkpoint.select=supervised", "loss.terms.bce.weight=1.0"]


def frames_by_time(ref: Path) -> list[str]:
    """The reference's frame ids in recording order."""
    from advseg.data.format import read_manifest

    rows = read_manifest(ref) or []
    return [r["id"] for r in sorted(rows, key=lambda r: int(r["frame"]))]


def parts(ids: list[str]) -> tuple[list[str], list[str], list[str]]:
    """First, middle (the gap) and last third of the recording."""
    a, b = len(ids) // 3, 2 * len(ids) // 3
    return ids[:a], ids[a:b], ids[b:]


def spread(pool: list[str], k: int) -> list[str]:
    """``k`` ids evenly spaced over ``pool`` (its first and last included when k >= 2)."""
    if k <= 0:
        return []
    return [pool[int(round(i))] for i in np.linspace(0, len(pool) - 1, k)]


def reference_line(mask: np.ndarray, spacing: tuple[float, float]) -> tuple[float, float, float, float]:
    """The needle line a user would click: the fitted ends of the reference mask, as x0, y0, x1, y1."""
    from advseg.needle.determination import find_needle

    needle = find_needle(mask, spacing)
    if needle is None:
        raise ValueError("the reference mask holds no needle")
    (r0, c0), (r1, c1) = needle.tail, needle.tip
    return c0, r0, c1, r1


def labelled_folder(work: Path, ref: Path, ids: list[str], spacing: tuple[float, float], py: str) -> Path:
    """Import ``ids`` (raw frames + their reference lines) as a user's lines_csv annotation would be."""
    out = work / f"k{len(ids)}"
    if (out / "data" / "dataset.json").exists():
        return out / "data"
    src = out / "frames"
    src.mkdir(parents=True, exist_ok=True)
    rows = ["id,x0,y0,x1,y1"]
    for fid in ids:
        shutil.copy(ref / "images" / f"{fid}.png", src / f"{fid}.png")
        mask = cv2.imread(str(ref / "masks" / f"{fid}.png"), cv2.IMREAD_GRAYSCALE) > 0
        rows.append(",".join([fid] + [f"{v:.1f}" for v in reference_line(mask, spacing)]))
    (out / "lines.csv").write_text("\n".join(rows) + "\n")
    run([py, "scripts/import_data.py", f"src={src}", "format=folder", f"annotations={out / 'lines.csv'}",
         "annotation_format=lines_csv", f"pixel_spacing_mm=[{spacing[0]},{spacing[1]}]", "crop=none",
         f"out={out / 'data'}", "name=few-shot"], out / "import.log")
    return out / "data"


def test_folder(work: Path, ref: Path, ids: list[str]) -> Path:
    """The last part of the reference, frames and filled outlines as they are (evaluation only)."""
    from advseg.data.format import ImportedFrame, read_png, write_dataset

    out = work / "test_last"
    if (out / "dataset.json").exists():
        return out
    info = json.loads((ref / "dataset.json").read_text())
    frame_of = {fid: i for i, fid in enumerate(frames_by_time(ref))}
    frames = ((fid, ImportedFrame(read_png(ref / "images" / f"{fid}.png"), read_png(ref / "masks" / f"{fid}.png") > 0,
                                  {"sweep": "last", "frame": frame_of[fid]})) for fid in ids)
    return write_dataset(out, frames, {**info, "name": "outlined reference, last part"})


def gate(eval_dir: Path) -> dict:
    """The self-training gate on the scored frames (``per_image.csv`` of a ``shape_gate`` evaluation): the
    share of predictions that pass the needle-shape check (advseg.needle.shape), and the share of
    those on the reference's axis (pseudo-labels self-training would keep, and how many are right)."""
    with (eval_dir / "per_image.csv").open() as f:
        rows = list(csv.DictReader(f))
    passed = [r for r in rows if float(r["shape_ok"]) == 1.0]
    right = sum(float(r["axis_found"]) == 1.0 for r in passed)
    return {"gate_passed": len(passed) / max(len(rows), 1), "gate_on_axis": right / len(passed) if passed else None}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k", type=int, nargs="+", default=[0, 3, 10])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--epochs", type=int, default=6, help="fine-tuning epochs of --epoch-samples frames")
    ap.add_argument("--share", type=float, default=0.5, help="share of each epoch drawn from the k frames")
    ap.add_argument("--recipe", default="quickstart", choices=[r for r in RECIPES if r.startswith("quickstart")],
                    help="the bench_domain recipe whose checkpoints are fine-tuned (its own data and losses)")
    ap.add_argument("--merge", action="store_true",
                    help="keep the existing fewshot.json rows of other recipes, k values and seeds")
    shared_args(ap)
    args = ap.parse_args()
    if args.render:
        write_markdown(json.loads((args.out / "fewshot.json").read_text()), args.out)
        return
    from advseg.sim.backgrounds import library_sources
    from advseg.provenance import git_commit, hardware

    train_sources = [s for s in library_sources() if s != args.hold_out]
    ref = build_test_sets(args.work, train_sources, args.hold_out, 128, args.real)["d_real_needle"]
    spacing = tuple(json.loads((ref / "dataset.json").read_text())["pixel_spacing_mm"])
    first, gap, last = parts(frames_by_time(ref))
    work = args.work / "fewshot"
    test = test_folder(work, ref, last)
    runs = work if args.recipe == "quickstart" else work / args.recipe
    py = sys.executable
    fnum = lambda fid: int(fid.rsplit("_f", 1)[1])  # noqa: E731
    results: dict = {"commit": git_commit(ignore=("benchmarks/",)), "hardware": hardware(), "seeds": args.seeds, "epochs": args.epochs,
                     "share": args.share, "finetune": FINETUNE, "frames": {
                         "first": [fnum(first[0]), fnum(first[-1])], "gap": [fnum(gap[0]), fnum(gap[-1])],
                         "last": [fnum(last[0]), fnum(last[-1])]}, "rows": []}
    if args.merge and (args.out / "fewshot.json").is_file():
        old = json.loads((args.out / "fewshot.json").read_text())
        redo = {(args.recipe, k, seed) for k in args.k for seed in args.seeds}
        results["rows"] = [{"recipe": "quickstart", "commit": old["commit"], "hardware": old["hardware"], **r}
                           for r in old["rows"]]
        results["rows"] = [r for r in results["rows"] if (r["recipe"], r["k"], r["seed"]) not in redo]
    for k in args.k:
        labelled = spread(first, k)
        data = labelled_folder(work, ref, labelled, spacing, py) if k else None
        for seed in args.seeds:
            base = args.work / f"{args.recipe}-seed{seed}"
            ckpt = base / "checkpoints" / "best.ckpt"
            if not ckpt.exists():
                ap.error(f"{ckpt}: missing; run `python scripts/bench_domain.py --recipes {args.recipe}` first")
            run_dir, wall = base, None
            if k:
                run_dir = runs / f"k{k}-seed{seed}"
                if not (run_dir / "checkpoints" / "last.ckpt").exists():
                    mix = (f"{{root:{data},share:{args.share}}}",)
                    wall = run([py, "scripts/train.py",
                                *recipe_overrides(args.recipe, seed, args.work, train_sources, mix),
                                f"init_ckpt={ckpt}", f"paths.output_dir={run_dir}",
                                f"phases.supervised_epochs={args.epochs}", *FINETUNE], runs / f"k{k}-seed{seed}.log")
                ckpt = run_dir / "checkpoints" / "last.ckpt"
            scored = (runs / f"k{k}-seed{seed}") / "eval_last"
            s = score(ckpt, test, scored, shape_gate=True)
            fit = score(ckpt, data, run_dir / "eval_labelled", allow_train_frames=True)["iou"]["mean"] \
                if k else None
            row = {"recipe": args.recipe, "commit": results["commit"], "hardware": results["hardware"],
                   "k": k, "seed": seed, "labelled": [fnum(f) for f in labelled], "ckpt": str(ckpt),
                   "train_wall_s": wall, "config_hash": recipe_hash(run_dir) if k else None,
                   **{m: s[m]["mean"] for m in METRICS}, "n_frames": s["n_frames"], "labelled_iou": fit,
                   "false_needle_share": s["false_positive_frames"] / max(s["n_frames"], 1), **gate(scored)}
            results["rows"].append(row)
            print(json.dumps(row), flush=True)
            write_markdown(results, args.out)


def write_markdown(results: dict, out: Path) -> None:
    """``fewshot.md`` (generated part + the kept commentary) and ``fewshot.json``, written whole."""
    from advseg.report.benchmark import md_table, write_report
    from advseg.provenance import describe_hardware

    fr = results["frames"]
    lines = [
        "# Few-shot fine-tuning on the shared real recording",
        "",
        f"Produced by `python scripts/bench_fewshot.py` at commit `{results['commit']}` on "
        f"{describe_hardware(results['hardware'])}; rows kept from an earlier run (`--merge`) name their own "
        f"commit and CPU in the per-seed table. Each seed's checkpoint of its recipe in `benchmarks/domain.md`, fine-tuned with k labelled frames of the recording as "
        f"{results['share']:.0%} of every epoch (`data.mix`) beside its own composites (and, for `+neg`, its "
        f"mined real negatives), {results['epochs']} epochs "
        f"({' '.join(results['finetune'])}), last checkpoint scored. k = 0 is the checkpoint as it is.",
        "",
        f"Labels from frames {fr['first'][0]}-{fr['first'][1]} of the raw recording (k frames spread evenly; each "
        "label is the reference outline's fitted axis drawn as a 1.3 mm line through `import_data.py "
        f"annotation_format=lines_csv`); a gap of frames {fr['gap'][0]}-{fr['gap'][1]}; scored on frames "
        f"{fr['last'][0]}-{fr['last'][1]} against the filled outlines. At 60 fps the gap is "
        f"{(fr['gap'][1] - fr['gap'][0] + 1) / 60:.1f} s: the same probe, patient and needle, the needle further in; "
        "test frames are much like the labelled ones, so this measures adaptation to one recording, not to a "
        "new one.",
        "",
        "`gate passed`: the share of test frames whose prediction passes the needle-shape check that "
        "self-training uses for pseudo-labels (`advseg.needle.shape`: one thin straight part, 5-80 mm long, "
        "<= 2.5 mm wide, centre line within 0.5 mm of straight, 3-70 degrees, not within 6 degrees of the "
        "surrounding layers); `on axis`: the share of those within 3 degrees and 2 mm of the reference's axis.",
        "",
    ]
    header = ["recipe", "k", "IoU", "recall", "precision", "axis", "tip error (mm)", "gate passed",
              "gate passed on axis", "IoU on the k labelled frames"]
    keys = ["iou", "recall", "precision", "axis_found", "tip_error_mm", "gate_passed", "gate_on_axis", "labelled_iou"]
    rows = sorted(results["rows"], key=lambda r: (r.get("recipe", "quickstart"), r["k"], r["seed"]))
    groups = sorted({(r.get("recipe", "quickstart"), r["k"]) for r in rows})
    table = [[g[0], g[1]] + [_ms([r.get(m) for r in rows if (r.get("recipe", "quickstart"), r["k"]) == g])
                             for m in keys] for g in groups]
    lines += md_table(header, table)
    lines += ["", "Targets (issue #26): k = 0 IoU >= 0.3 and axis >= 0.8; k = 10 IoU >= 0.5.", "", "Per seed:", ""]
    lines += md_table(["recipe", "k", "seed", "commit", "CPU", "config hash", "labelled frames", "train (s)"]
                      + header[2:],
                      [[r.get("recipe", "quickstart"), r["k"], r["seed"], f"`{r.get('commit', results['commit'])[:7]}`",
                        r.get("hardware", results["hardware"]).get("processor", "?"),
                        f"`{r['config_hash']}`" if r["config_hash"] else "-",
                        " ".join(map(str, r["labelled"])) or "-",
                        f"{r['train_wall_s']:.0f}" if r["train_wall_s"] else "-"]
                       + [f"{r[m]:.3f}" if r.get(m) is not None else "-" for m in keys] for r in rows])
    write_report(out, "fewshot", "\n".join(lines), results)


if __name__ == "__main__":
    main()
