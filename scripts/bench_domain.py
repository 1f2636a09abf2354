"""Domain-shift benchmark: one model per training-data recipe and seed, scored on data it never saw.

Recipes (quickstart model: U-Net/resnet18 at 128 x 128, Dice + CL, supervised phase only):
  sim            pure simulation, the paper's augmentation
  composite      half the sweeps composites on real backgrounds, the paper's augmentation
  composite+dr   composites + augment=domain
  composite+dr+pt  the same, the generator initialised by scripts/pretrain.py on unlabelled frames
Training backgrounds exclude one source entirely (default: usgra_ccby, a Mindray scanner).
Test sets: (a) pure simulation, other seed; (b) composites on the held-out source only;
(c) real needle-free frames never used in training (held-out files of the training sources and
all of the held-out source), where any detected needle is a false positive.

    python scripts/bench_domain.py [--seeds 0 1 2] [--epochs 8] [--hold-out usgra_ccby]

Finished runs are reused (their folders under --work), so an interrupted benchmark resumes.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RECIPES = {
    "sim": ["data.simulate.composite_fraction=0.0", "augment=paper"],
    "composite": ["data.simulate.composite_fraction=0.5", "augment=paper"],
    "composite+dr": ["data.simulate.composite_fraction=0.5", "augment=domain"],
    "composite+dr+pt": ["data.simulate.composite_fraction=0.5", "augment=domain"],
}
METRICS = ("iou", "tip_error_mm", "recall", "precision")


def _sources_list(sources: list[str]) -> str:
    return "[" + ",".join(sources) + "]"


def build_test_sets(work: Path, train_sources: list[str], held: str, size: int) -> dict[str, Path]:
    """(a) simulation, (b) composites on the held-out source, (c) real needle-free frames (empty masks)."""
    from advseg.sim import SimConfig, simulate_spec
    from advseg.sim.backgrounds import LIBRARY, library_sources

    spec = {"n_sweeps": 6, "frames_per_sweep": 10, "image_size": [size, size], "seed": 5000, "mode": "insertion"}
    sets = {"a_sim": work / "test_a_sim", "b_heldout_source": work / f"test_b_{held}",
            "c_real_needle_free": work / "test_c_real"}
    if not (sets["a_sim"] / "dataset.json").exists():
        simulate_spec(sets["a_sim"], SimConfig(), {**spec, "composite_fraction": 0.0})
    if not (sets["b_heldout_source"] / "dataset.json").exists():
        sim = SimConfig()
        sim.background.sources, sim.background.split = [held], "all"
        sim.background.no_needle_fraction = 0.0
        simulate_spec(sets["b_heldout_source"], sim, {**spec, "composite_fraction": 1.0})
    c = sets["c_real_needle_free"]
    if not (c / "dataset.json").exists():
        (c / "images").mkdir(parents=True, exist_ok=True)
        (c / "masks").mkdir(exist_ok=True)
        meta = library_sources()
        for src in train_sources + [held]:
            names = meta[src]["held_out"] if src != held else meta[src]["train"] + meta[src]["held_out"]
            for n in names:
                img = cv2.imread(str(LIBRARY / src / "images" / n), cv2.IMREAD_GRAYSCALE)
                stem = f"{src}__{Path(n).stem}"
                cv2.imwrite(str(c / "images" / f"{stem}.png"), img)
                cv2.imwrite(str(c / "masks" / f"{stem}.png"), np.zeros_like(img))
        # Spacing is unpublished: 40 mm over ~500 rows, so the detector's mm thresholds are plausible.
        (c / "dataset.json").write_text(json.dumps({"name": "real needle-free frames", "pixel_spacing_mm": [0.08, 0.08]}))
    return sets


def pretrain_folder(work: Path, train_sources: list[str]) -> Path:
    """Unlabelled frames for pretraining: the training split of the training sources only."""
    from advseg.sim.backgrounds import LIBRARY, library_sources

    out = work / "pretrain_frames"
    if not out.is_dir():
        out.mkdir(parents=True)
        meta = library_sources()
        for src in train_sources:
            for n in meta[src]["train"]:
                shutil.copy(LIBRARY / src / "images" / n, out / f"{src}__{n}")
    return out


def run(cmd: list[str], log: Path) -> float:
    t0 = time.time()
    with log.open("w") as f:
        proc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, cwd=ROOT,
                              env={**__import__("os").environ, "NO_ALBUMENTATIONS_UPDATE": "1"})
    if proc.returncode:
        raise RuntimeError(f"{' '.join(cmd)} failed (rc {proc.returncode}); see {log}")
    return time.time() - t0


def score(ckpt: Path, data: Path, out: Path) -> dict:
    from advseg.config import compose_config
    from advseg.evaluation import evaluate

    if (out / "metrics.json").exists():
        return json.loads((out / "metrics.json").read_text())
    return evaluate(compose_config("eval", [f"ckpt_path={ckpt}", f"data.root={data}", f"paths.output_dir={out}",
                                            "n_overlays=0"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--pretrain-epochs", type=int, default=15)
    ap.add_argument("--sweeps", type=int, default=24)
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--hold-out", default="usgra_ccby")
    ap.add_argument("--recipes", nargs="+", default=list(RECIPES))
    ap.add_argument("--work", type=Path, default=ROOT / "outputs" / "bench_domain")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks")
    args = ap.parse_args()

    from advseg.sim.backgrounds import library_sources
    from advseg.training.meta import git_commit, hardware

    train_sources = [s for s in library_sources() if s != args.hold_out]
    work = args.work
    work.mkdir(parents=True, exist_ok=True)
    sets = build_test_sets(work, train_sources, args.hold_out, args.size)
    py = sys.executable
    results: dict = {"recipes": {}, "train_sources": train_sources, "held_out_source": args.hold_out,
                     "seeds": args.seeds, "epochs": args.epochs, "commit": git_commit(), "hardware": hardware(),
                     "test_sets": {k: str(v) for k, v in sets.items()}}
    for recipe in args.recipes:
        per_seed = []
        for seed in args.seeds:
            run_dir = work / f"{recipe}-seed{seed}"
            extra = []
            if recipe.endswith("+pt"):
                pt_dir = work / f"pretrain-seed{seed}"
                if not (pt_dir / "pretrain.ckpt").exists():
                    run([py, "scripts/pretrain.py", f"data.root={pretrain_folder(work, train_sources)}",
                         "generator.encoder=resnet18", f"epochs={args.pretrain_epochs}", f"seed={seed}",
                         f"paths.output_dir={pt_dir}", "overwrite=true"], work / f"pretrain-seed{seed}.log")
                extra = [f"generator.init={pt_dir / 'pretrain.ckpt'}"]
            wall = None
            if not (run_dir / "metrics.json").exists():
                wall = run([py, "scripts/train.py", "experiment=quickstart", "loss=dice_cl",
                            f"phases.supervised_epochs={args.epochs}", "phases.adversarial_epochs=0",
                            f"seed={seed}", f"data.simulate.seed={seed}", f"data.simulate.n_sweeps={args.sweeps}",
                            f"data.simulate.frames_per_sweep={args.frames}",
                            f"data.simulate.image_size=[{args.size},{args.size}]",
                            f"data.image_size=[{args.size},{args.size}]",
                            f"sim.background.sources={_sources_list(train_sources)}", "sim.background.split=train",
                            f"paths.data_dir={work / 'data'}", f"paths.output_dir={run_dir}", "logger=none",
                            "trainer.enable_progress_bar=false", *RECIPES[recipe], *extra], work / f"{recipe}-seed{seed}.log")
            ckpt = run_dir / "checkpoints" / "best.ckpt"
            scores = {name: score(ckpt, root, run_dir / f"eval_{name}") for name, root in sets.items()}
            row = {"seed": seed, "train_wall_s": wall, "ckpt": str(ckpt)}
            for name, s in scores.items():
                row[name] = {m: s[m]["mean"] for m in METRICS}
                row[name]["false_needle_share"] = s["false_positive_frames"] / max(s["n_frames"], 1)
            per_seed.append(row)
            print(json.dumps({"recipe": recipe, **row}), flush=True)
        results["recipes"][recipe] = per_seed
        (args.out / "domain.json").write_text(json.dumps(results, indent=1, default=float))
    write_markdown(results, args.out / "domain.md")


def _ms(values: list[float]) -> str:
    v = np.array([x for x in values if x is not None and np.isfinite(x)], float)
    if not len(v):
        return "n/a"
    return f"{v.mean():.3f} +- {v.std(ddof=1) if len(v) > 1 else 0.0:.3f}"


def write_markdown(results: dict, path: Path) -> None:
    hw = results["hardware"]
    lines = [
        "# Domain-shift benchmark",
        "",
        f"Produced by `python scripts/bench_domain.py` at commit `{results['commit']}` on "
        f"{hw.get('processor', 'cpu')}, {hw.get('platform', '')} ({hw.get('cpu_threads', '?')} torch threads, no GPU). "
        f"Quickstart model (U-Net/resnet18, 128 x 128, Dice + CL), {results['epochs']} supervised epochs, best "
        f"checkpoint by val IoU; seeds {results['seeds']} (model, split and data seed); mean +- std over seeds.",
        "",
        f"Training backgrounds: {', '.join(results['train_sources'])} (their `train` files). Held out entirely: "
        f"**{results['held_out_source']}**.",
        "",
        "- (a) pure simulation, scenes of another seed;",
        f"- (b) composites on **{results['held_out_source']}** backgrounds only (a scanner no model saw);",
        "- (c) real needle-free frames never used in training: any needle found is a false positive.",
        "",
        "| recipe | (a) IoU | (b) IoU | (b) tip error (mm) | (b) recall | (c) frames with a false needle |",
        "|---|---|---|---|---|---|",
    ]
    for recipe, rows in results["recipes"].items():
        a = [r["a_sim"]["iou"] for r in rows]
        b = [r["b_heldout_source"]["iou"] for r in rows]
        tip = [r["b_heldout_source"]["tip_error_mm"] for r in rows]
        rec = [r["b_heldout_source"]["recall"] for r in rows]
        c = [r["c_real_needle_free"]["false_needle_share"] for r in rows]
        lines.append(f"| {recipe} | {_ms(a)} | {_ms(b)} | {_ms(tip)} | {_ms(rec)} | {_ms(c)} |")
    lines += ["", "Targets (issue #10): (b) IoU >= 0.6 and tip error <= 1 mm; (a) no worse than 0.05 below `sim`; "
              "(c) at most 0.05.", "", "Per seed: `benchmarks/domain.json` (checkpoints under `outputs/bench_domain/`)."]
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
