"""Output-space adaptation to the shared real recording: phase 2 with its unlabelled frames.

Each seed's checkpoint of a ``scripts/bench_domain.py`` recipe is trained further by phase 2 alone
(the paper's adversarial phase, the recipe's own settings) in four ways: without target frames
(what more adversarial epochs alone do); with the raw recording's frames before its test part as
``data.unlabelled`` (the discriminator also calls the generator's predictions on them fake, and
the generator learns to fool it there too); the same with lambda_Adv = 0, the control (the
target frames then only pass through the generator in training mode, moving its batch-norm
statistics); and with target frames and an image-conditioned discriminator
(``discriminator=conditional``, started fresh), which sees each frame beside its mask. The last
checkpoint of each is scored; nothing is selected on real frames.

Scored on the last third of the recording's outlined frames (the test part of
``scripts/bench_fewshot.py``; the unlabelled frames end before it), on (c) real needle-free frames
(false-needle share) and on (b) composites over the held-out scanner.

    python scripts/bench_domain.py --recipes quickstart+real+neg --seeds 0    # the checkpoint
    python scripts/bench_adapt.py [--recipe quickstart+real+neg] [--seeds 0]
    python scripts/bench_adapt.py --render
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

import cv2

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
from bench_fewshot import frames_by_time, parts, test_folder  # noqa: E402

VARIANTS = {  # name -> (with target frames, lambda_Adv override or None for the recipe's own, more overrides)
    "phase 2 again, no target frames": (False, None, []),
    "+ target frames (data.unlabelled)": (True, None, []),
    "+ target frames, lambda_Adv = 0 (control)": (True, 0.0, []),
    # an image-blind D calls a mask on the bright interface as real as one on the needle; this one sees the
    # frame beside the mask (it starts fresh: the checkpoint's image-blind D does not fit it)
    "+ target frames, image-conditioned D": (True, None, ["discriminator=conditional"]),
}


def unlabelled_folder(work: Path, raw_video: Path, before: int) -> Path:
    """The raw recording's frames 0 .. ``before - 1`` as grey PNGs, as they come (no masks, no outline)."""
    out = work / f"unlabelled_f0-{before - 1}"
    if out.is_dir() and len(list(out.glob("*.png"))) == before:
        return out
    from advseg.data.importers.sources import open_recording

    out.mkdir(parents=True, exist_ok=True)
    frames = itertools.islice(open_recording(raw_video, "video").frames(), before)  # grey, one decoded at a time
    n = 0
    for n, fr in enumerate(frames, 1):
        cv2.imwrite(str(out / f"{raw_video.stem}_f{fr.index:05d}.png"), fr.image)
    if n < before:
        raise RuntimeError(f"{raw_video}: ends at frame {n}, before frame {before}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recipe", default="quickstart+real+neg", choices=[r for r in RECIPES if r.startswith("quickstart")])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--epochs", type=int, default=3, help="phase-2 epochs of --epoch-samples frames")
    ap.add_argument("--epoch-samples", type=int, default=256)
    ap.add_argument("--merge", action="store_true",
                    help="keep the rows of adapt.json that this run does not make (other recipes or seeds)")
    shared_args(ap)
    args = ap.parse_args()
    if args.render:
        write_markdown(json.loads((args.out / "adapt.json").read_text()), args.out)
        return
    from advseg.provenance import git_commit, hardware
    from advseg.sim.backgrounds import library_sources

    train_sources = [s for s in library_sources() if s != args.hold_out]
    sets = build_test_sets(args.work, train_sources, args.hold_out, 128, args.real)
    ref = sets["d_real_needle"]
    first, gap, last = parts(frames_by_time(ref))
    fnum = lambda fid: int(fid.rsplit("_f", 1)[1])  # noqa: E731
    work = args.work / "adapt"
    targets = unlabelled_folder(work, args.real / "clarius_needle_raw.mp4", fnum(last[0]))
    score_sets = {"d_last": test_folder(args.work / "fewshot", ref, last),
                  "c_real_needle_free": sets["c_real_needle_free"], "b_heldout_source": sets["b_heldout_source"]}
    py = sys.executable
    commit, hw = git_commit(ignore=("benchmarks/",)), hardware()
    results: dict = {"commit": commit, "hardware": hw, "recipe": args.recipe,
                     "seeds": args.seeds, "epochs": args.epochs, "epoch_samples": args.epoch_samples,
                     "unlabelled_frames": [0, fnum(last[0]) - 1], "test_frames": [fnum(last[0]), fnum(last[-1])],
                     "rows": kept_rows(args.out / "adapt.json", args.recipe, args.seeds) if args.merge else []}
    for seed in args.seeds:
        base = args.work / f"{args.recipe}-seed{seed}"
        ckpt = base / "checkpoints" / "best.ckpt"
        if not ckpt.exists():
            ap.error(f"{ckpt}: missing; run `python scripts/bench_domain.py --recipes {args.recipe} --seeds {seed}` first")
        runs = {"checkpoint as it is": (base, ckpt, None)}
        for i, (name, (with_target, lam, more)) in enumerate(VARIANTS.items()):
            run_dir = work / f"{args.recipe}-seed{seed}-v{i}"
            wall = None
            if not (run_dir / "checkpoints" / "last.ckpt").exists():
                extra = [f"data.unlabelled={targets}"] if with_target else []
                extra += [f"loss.terms.adversarial.weight={lam}"] if lam is not None else []
                extra += more
                wall = run([py, "scripts/train.py", *recipe_overrides(args.recipe, seed, args.work, train_sources), f"init_ckpt={ckpt}",
                            "phases.supervised_epochs=0", f"phases.adversarial_epochs={args.epochs}",
                            f"data.epoch_samples={args.epoch_samples}", f"paths.output_dir={run_dir}", *extra],
                           work / f"{run_dir.name}.log")
            runs[name] = (run_dir, run_dir / "checkpoints" / "last.ckpt", wall)
        for name, (run_dir, ck, wall) in runs.items():
            row = {"recipe": args.recipe, "variant": name, "seed": seed, "ckpt": str(ck), "train_wall_s": wall,
                   "config_hash": recipe_hash(run_dir), "commit": commit, "hardware": hw}
            for key, data in score_sets.items():
                s = score(ck, data, work / f"eval-{run_dir.name}-{key}")
                row[key] = {**{m: s[m]["mean"] for m in METRICS}, "n_frames": s["n_frames"],
                            "false_needle_share": s["false_positive_frames"] / max(s["n_frames"], 1)}
            results["rows"].append(row)
            print(json.dumps(row), flush=True)
            write_markdown(results, args.out)


def kept_rows(json_file: Path, recipe: str, seeds: list[int]) -> list[dict]:
    """The rows of an earlier ``adapt.json`` this run does not make again, each naming its recipe, commit and CPU
    (older files name them once for all rows)."""
    if not json_file.is_file():
        return []
    old = json.loads(json_file.read_text())
    rows = [{"recipe": old.get("recipe"), "commit": old.get("commit"), "hardware": old.get("hardware"), **r}
            for r in old.get("rows", [])]
    return [r for r in rows if not (r["recipe"] == recipe and r["seed"] in seeds)]


def write_markdown(results: dict, out: Path) -> None:
    """``adapt.md`` (generated part + the kept commentary) and ``adapt.json``, written whole."""
    from advseg.provenance import describe_hardware
    from advseg.report.benchmark import md_table, write_report

    u, t = results["unlabelled_frames"], results["test_frames"]
    rows = [{"recipe": results["recipe"], **r} for r in results["rows"]]
    lines = [
        "# Output-space adaptation to the shared real recording",
        "",
        f"Produced by `python scripts/bench_adapt.py --recipe {results['recipe']}` at commit `{results['commit']}` on "
        f"{describe_hardware(results['hardware'])}; rows kept from an earlier run (`--merge`) name their own commit "
        "and CPU in the per-seed table. Each seed's checkpoint of its recipe in "
        f"`benchmarks/domain.md`, trained further by phase 2 only ({results['epochs']} epochs of "
        f"{results['epoch_samples']} frames, the recipe's own losses and rates), last checkpoint scored. Unlabelled "
        f"target frames: the raw recording's frames {u[0]}-{u[1]} (`data.unlabelled`); scored on its outlined "
        f"frames {t[0]}-{t[1]} against the filled reference outlines, on (c) real needle-free frames and on (b) "
        "composites over the held-out scanner.",
        "",
    ]
    header = ["recipe", "variant", "(d) last third IoU", "recall", "precision", "axis", "tip error (mm)",
              "(c)/(e) false-needle share", "(b) IoU"]
    cols = [("d_last", "iou"), ("d_last", "recall"), ("d_last", "precision"), ("d_last", "axis_found"),
            ("d_last", "tip_error_mm"), ("c_real_needle_free", "false_needle_share"), ("b_heldout_source", "iou")]
    groups = list(dict.fromkeys((r["recipe"], r["variant"]) for r in rows))
    table = [[rc, v] + [_ms([r[k][m] for r in rows if (r["recipe"], r["variant"]) == (rc, v)]) for k, m in cols]
             for rc, v in groups]
    lines += md_table(header, table)
    lines += ["", "Targets (issue #26, on the whole recording): (d) IoU >= 0.3 and axis >= 0.8 out of the box; "
              "(c)/(e) <= 0.10; (b) >= 0.6.", "", "Per seed:", ""]
    per_seed = [[r["recipe"], r["variant"], r["seed"], f"`{(r.get('commit') or results['commit'])[:7]}`",
                 (r.get("hardware") or results["hardware"])["processor"], f"`{r['config_hash']}`",
                 "-" if r["train_wall_s"] is None else f"{r['train_wall_s']:.0f}"]
                + [_ms([r[k][m]]).split(" ")[0] for k, m in cols] for r in rows]
    lines += md_table(["recipe", "variant", "seed", "commit", "CPU", "config hash", "train (s)"] + header[2:], per_seed)
    write_report(out, "adapt", "\n".join(lines), results)


if __name__ == "__main__":
    main()
