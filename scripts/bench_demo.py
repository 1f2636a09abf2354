"""Where ``make demo``'s time goes, before and after, on this CPU: ``benchmarks/demo.md``.

Two parts, each measured in fresh processes:

1. **The whole command**, as users run it: ``scripts/demo.py`` from launch to exit with an empty
   data folder (simulation, training, held-out simulation and evaluation), for the current code
   and recipe (``after``), for the current code with the recipe just before its four-stage encoder and quarter-width
   decoder (``previous``) and for the code and quickstart recipe of ``--before-ref`` (a git worktree of that
   commit, ``before``). The held-out IoU of each run is reported beside its time.
2. **A breakdown** of each recipe (``before`` is that recipe's settings on the current code):
   simulation, data loading and augmentation (cProfile's top functions), the training step split
   into generator + Dice, the contextual loss's VGG19 work, phase 2's discriminator work,
   validation, checkpoint writes; a torch-profiler table of the step's heaviest operators; all
   scaled to the recipe's epochs and steps.

``--isa avx2`` limits torch, oneDNN and MKL to AVX2 kernels (as on a CPU without AVX-512; the clock
and memory stay this machine's). Every table names the CPU model, its SIMD flags and the threads.

    python scripts/bench_demo.py [--parts whole,breakdown] [--recipes before,previous,after] [--isa native,avx2]
                                 [--whole before:native,previous:native,after:native,after:avx2] [--before-ref 2b5f936]
                                 [--steps 6] [--out benchmarks]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# The quickstart recipe of --before-ref, expressed on the current code (its simulation was one process).
BEFORE_OVERRIDES = ["channels_last=false", "loss.terms.contextual.downsample=1", "generator.decoder_channels=null",
                    "generator.encoder_depth=5",
                    "data.simulate.n_sweeps=40", "data.simulate.frames_per_sweep=16", "phases.supervised_epochs=12",
                    "phases.adversarial_epochs=3", "loss.terms.bce.weight=0.0"]
# The quickstart just before its four-stage encoder, quarter-width decoder and 4x-pooled contextual loss
# (1eb4bba-5065793: Dice + BCE, five stages, the half-width decoder, 2x pooling), on the current code.
PREVIOUS_OVERRIDES = ["generator.encoder_depth=5", "generator.decoder_channels=[128,64,32,16,8]",
                      "loss.terms.contextual.downsample=2"]
# This commit's quickstart validating every phase-1 epoch, as it did before val.every_supervised.
EVERY_EPOCH_OVERRIDES = ["val.every_supervised=1"]
RECIPES = {"before": BEFORE_OVERRIDES, "previous": PREVIOUS_OVERRIDES, "after": [], "every-epoch-val": EVERY_EPOCH_OVERRIDES}
SIM_WORKERS = {"before": 1, "previous": None, "after": None, "every-epoch-val": None}
ISA_ENV = {"native": {}, "avx2": {"ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2",
                                  "MKL_ENABLE_INSTRUCTIONS": "AVX2"}}


def without_redundant_avx2(kernels: list[str], native_capability: str) -> tuple[list[str], bool]:
    """Drop the ``avx2`` kernel runs where torch's native kernels already are AVX2 (they would repeat ``native``)."""
    if native_capability.upper() != "AVX2":
        return kernels, False
    kept = [k for k in kernels if k.split(":")[-1] != "avx2"]
    return kept, len(kept) < len(kernels)


def env_for(isa: str, pythonpath: Path = ROOT) -> dict[str, str]:
    return {**os.environ, "NO_ALBUMENTATIONS_UPDATE": "1", "PYTHONHASHSEED": "0", "PYTHONPATH": str(pythonpath),
            **ISA_ENV[isa]}


# -- part 1: the whole command ---------------------------------------------------------------------
def whole_command(recipe: str, isa: str, work: Path, before_ref: str) -> dict:
    src = ROOT
    if recipe == "before":
        src = work / "before_src"
        if not src.exists():
            subprocess.run(["git", "worktree", "add", "--detach", str(src), before_ref], cwd=ROOT, check=True,
                           capture_output=True)
    out, data = work / f"{recipe}_{isa}_run", work / f"{recipe}_{isa}_data"
    cmd = [sys.executable, "scripts/demo.py", f"paths.output_dir={out}", f"paths.data_dir={data}",
           *([] if recipe == "before" else RECIPES[recipe])]  # before: its own code and recipe
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=src, env=env_for(isa, src), capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{recipe} demo failed:\n{proc.stderr[-3000:]}")
    iou = next(float(line.split()[1]) for line in proc.stdout.splitlines() if line.startswith("IoU:"))
    metrics = json.loads((out / "metrics.json").read_text())
    summary = json.loads((out / "demo_summary.json").read_text()) if (out / "demo_summary.json").is_file() else {}
    return {"recipe": recipe, "isa": isa, "wall_s": wall, "heldout_iou": iou, "train_s": metrics["train_seconds"],
            "stages": summary.get("stages"), "epochs": metrics["epochs_run"], "commit": _commit(src)}


def _commit(src: Path) -> str:
    from advseg.provenance import git_commit

    return git_commit(src)


# -- part 2: the breakdown (run in a subprocess per recipe and ISA) --------------------------------
def breakdown(recipe: str, work: Path, steps: int) -> dict:
    import torch

    from advseg.config import compose_config, to_dict
    from advseg.losses import discriminator_loss, generator_adversarial_loss
    from advseg.metrics.pixel import MaskStats
    from advseg.sim import SimConfig, simulate_spec
    from advseg.provenance import hardware
    from advseg.jobs.schemas import register_schemas
    from advseg.report.benchmark import median_seconds
    from advseg.training.run import build_datamodule, build_module

    register_schemas()
    cfg = compose_config("demo", RECIPES[recipe] + [f"paths.output_dir={work / 'probe'}",
                                                    f"paths.data_dir={work / f'data_{recipe}'}"])
    data = to_dict(cfg.data)
    t0 = time.perf_counter()
    simulate_spec(data["root"], SimConfig.from_dict(to_dict(cfg.sim)), data["simulate"], workers=SIM_WORKERS[recipe])
    sim_s = time.perf_counter() - t0
    n_frames = int(data["simulate"]["n_sweeps"]) * int(data["simulate"]["frames_per_sweep"])

    dm = build_datamodule(cfg)
    dm.setup("fit")
    loader = dm.train_dataloader()
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    batches = list(loader)
    prof.disable()
    data_epoch_s = time.perf_counter() - t0
    buf = io.StringIO()
    stats = pstats.Stats(prof, stream=buf)
    top = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:6]  # by own time
    data_top = [{"function": f"{Path(f).name}:{ln}({fn})", "own_s": tt} for (f, ln, fn), (_, _, tt, _, _) in top]

    shape = dm.letterbox.params(dm.datasets["train"].load(0)[0].shape).padded_shape
    module = build_module(cfg, shape)
    module.train()
    batch = batches[0]
    x, y = module._inputs(batch)
    gen, seg = module.generator, module.seg_loss
    opt = torch.optim.Adam(gen.parameters(), 1e-4)
    opt_d = torch.optim.Adam(module.discriminator.parameters(), 1e-5)
    dice = seg.terms["dice"]

    def step_dice():
        opt.zero_grad(set_to_none=True)
        dice(gen(x), y).backward()
        opt.step()

    def step_full():
        opt.zero_grad(set_to_none=True)
        seg(gen(x), y)[0].backward()
        opt.step()

    def step_adversarial():  # phase 2 as the module does it: G on L_Gen, then D on L_Adv
        opt.zero_grad(set_to_none=True)
        logits = gen(x)
        (seg(logits, y)[0] + module.lambda_adv * generator_adversarial_loss(module._d(torch.sigmoid(logits), x))).backward()
        opt.step()
        opt_d.zero_grad(set_to_none=True)
        discriminator_loss(module._d(module.real_masks(y), x), module._d(torch.sigmoid(logits).detach(), x)).backward()
        opt_d.step()

    # The contextual loss and the discriminator are timed on their own, not as differences of two step
    # medians: on a slow machine a step varies by more than the discriminator costs.
    with torch.no_grad():
        fixed_logits, real = gen(x), module.real_masks(y)
    fake = torch.sigmoid(fixed_logits)

    def step_contextual():  # VGG19 features of prediction and target, backward to the prediction
        seg.terms["contextual"](fixed_logits.clone().requires_grad_(True), y).backward()

    def step_discriminator():  # D's share of the G step (forward, backward to its input), then the D step
        generator_adversarial_loss(module._d(fake.clone().requires_grad_(True), x)).backward()
        opt_d.zero_grad(set_to_none=True)
        discriminator_loss(module._d(real, x), module._d(fake, x)).backward()
        opt_d.step()

    t_dice, t_full, t_adv, t_cl, t_d = (median_seconds(f, steps) for f in (step_dice, step_full, step_adversarial,
                                                                         step_contextual, step_discriminator))
    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as tp:
        for _ in range(3):
            step_full()
    ops = sorted(tp.key_averages(), key=lambda e: e.self_cpu_time_total, reverse=True)[:8]
    total_us = sum(e.self_cpu_time_total for e in tp.key_averages())
    op_rows = [{"op": e.key, "ms_per_step": e.self_cpu_time_total / 3e3, "share": e.self_cpu_time_total / total_us}
               for e in ops]

    val_loader = dm.val_dataloader()
    mstats = MaskStats(0.5)

    def validate():
        gen.eval()
        with torch.no_grad():
            for b in val_loader:
                vx, vy = module._inputs(b)
                mstats.update(torch.sigmoid(gen(vx)), vy)
        gen.train()

    val_s = median_seconds(validate, 1)
    ck = work / f"ckpt_{recipe}.pt"
    ckpt_s = median_seconds(lambda: torch.save({"state_dict": module.state_dict(), "optimizer_states": [
        opt.state_dict(), opt_d.state_dict()]}, ck), 2)
    sup, adv = int(cfg.phases.supervised_epochs), int(cfg.phases.adversarial_epochs)
    n_steps = len(batches)
    return {"recipe": recipe, "overrides": RECIPES[recipe], "hardware": hardware(),
            "frames": n_frames, "train_frames": len(dm.datasets["train"]), "val_frames": len(dm.datasets["val"]),
            "steps_per_epoch": n_steps, "epochs": {"supervised": sup, "adversarial": adv},
            "simulate_s": sim_s, "data_epoch_s": data_epoch_s, "data_top": data_top,
            "step_s": {"generator_dice": t_dice, "contextual": t_cl, "supervised": t_full,
                       "adversarial": t_adv, "discriminator": t_d},
            "validation_s": val_s, "checkpoint_s": ckpt_s, "ops": op_rows,
            # one run: every epoch loads data, steps, validates and writes last.ckpt (and sometimes a best file)
            "run_s": {"simulate": sim_s, "data": (sup + adv) * data_epoch_s,
                      "generator_dice": (sup + adv) * n_steps * t_dice, "contextual": (sup + adv) * n_steps * t_cl,
                      "discriminator": adv * n_steps * t_d, "validation": (sup + adv) * val_s,
                      "checkpoints": (sup + adv) * ckpt_s}}


# -- the report ------------------------------------------------------------------------------------
def fmt_s(v: float | None) -> str:
    return "n/a" if v is None else (f"{v:.1f}" if v >= 10 else f"{v:.2f}")


def report(res: dict, args) -> str:
    from advseg.report.benchmark import md_table
    from advseg.provenance import describe_hardware

    lines = ["# `make demo`: where the time goes, before and after", "",
             f"Produced by `python scripts/bench_demo.py --parts {args.parts} --recipes {args.recipes} --isa {args.isa} "
             f"--whole {args.whole} --before-ref {args.before_ref} --steps {args.steps}` at commit `{res['commit']}`.", "",
             f"CPU: {describe_hardware(res['hardware'])}. `avx2` rows limit torch, oneDNN and MKL to AVX2 kernels "
             "(`ATEN_CPU_CAPABILITY=avx2 ONEDNN_MAX_CPU_ISA=AVX2 MKL_ENABLE_INSTRUCTIONS=AVX2`), as on a CPU "
             "without AVX-512; the clock, caches and memory stay this machine's." +
             (" This CPU's native kernels already are AVX2, so its `avx2` runs were skipped as repeats of `native`."
              if res.get("avx2_skipped") else ""), "",
             "`before`: the quickstart recipe and code of commit `" + args.before_ref + "`; `after`: this commit's; "
             "`previous`: this commit's code with the quickstart's network and contextual loss just before its four-stage "
             "encoder ("
             + ", ".join(f"`{o}`" for o in PREVIOUS_OVERRIDES) + "); `every-epoch-val`: this commit's with "
             + ", ".join(f"`{o}`" for o in EVERY_EPOCH_OVERRIDES) + " (phase 1 validated after every epoch). "
             "Before's breakdown runs its settings (" + ", ".join(f"`{o}`" for o in BEFORE_OVERRIDES) +
             ", one simulation process) on the current code.", ""]
    whole = res.get("whole") or []
    if whole:
        lines += ["## The whole command", "",
                  "`python scripts/demo.py` from launch to exit with an empty data folder: simulation, both training "
                  "phases, held-out simulation, evaluation. Held-out IoU: 8 sweeps of seed 1000 (128 frames, half "
                  "composites on held-out real backgrounds), the same sweeps for every row.", ""]
        rows = []
        for w in whole:
            st = w.get("stages") or {}
            rows.append([w["recipe"], w["isa"], f"`{w['commit'][:10]}`", fmt_s(w["wall_s"]),
                         fmt_s(st.get("simulate_train_data_s")), fmt_s(w["train_s"]), fmt_s(w["train_s"] / w["epochs"]),
                         fmt_s(st.get("evaluate_s")), f"{w['heldout_iou']:.3f}"])
        lines += md_table(["recipe", "kernels", "commit", "whole command (s)", "simulation (s)", "training (s)",
                           "s / epoch", "evaluation (s)", "held-out IoU"], rows) + [""]
    for isa, parts in (res.get("breakdown") or {}).items():
        lines += [f"## Breakdown ({isa} kernels)", "",
                  *([f"Kept from the run at commit `{res['breakdown_commit']}` (this run timed the whole command only; "
                     "its CPU: " + describe_hardware(res["breakdown_hardware"]) + ").", ""]
                    if res.get("breakdown_commit") else []),
                  "Median of the repeated measurements on real batches of the recipe's data, scaled to its epochs "
                  "(the per-run column is what one `make demo` spends there). The contextual loss and the "
                  "discriminator are timed on their own; the other rows are whole steps and passes.", ""]
        rows = []
        keys = [("simulate", "simulation of the training data"), ("data", "data loading + augmentation"),
                ("generator_dice", "generator forward/backward + Dice + Adam"),
                ("contextual", "contextual loss: VGG19 features and their backward"),
                ("discriminator", "phase 2: discriminator in the G step + D step"),
                ("validation", "validation pass"), ("checkpoints", "checkpoint writes (last.ckpt)")]
        for key, label in keys:
            rows.append([label] + [fmt_s(parts[r]["run_s"][key]) for r in parts])
        rows.append(["**sum**"] + [f"**{fmt_s(sum(parts[r]['run_s'].values()))}**" for r in parts])
        lines += md_table(["per run (s)"] + list(parts), rows) + [""]
        rows = [[k] + [fmt_s(parts[r]["step_s"][k]) for r in parts]
                for k in ("generator_dice", "contextual", "supervised", "discriminator", "adversarial")]
        rows += [["frames (train / val)"] + [f"{parts[r]['frames']} ({parts[r]['train_frames']} / {parts[r]['val_frames']})"
                                            for r in parts],
                 ["steps per epoch x epochs"] + [f"{parts[r]['steps_per_epoch']} x {sum(parts[r]['epochs'].values())}"
                                                 for r in parts],
                 ["data loading per epoch (s)"] + [fmt_s(parts[r]["data_epoch_s"]) for r in parts],
                 ["validation per epoch (s)"] + [fmt_s(parts[r]["validation_s"]) for r in parts],
                 ["one checkpoint write (s)"] + [fmt_s(parts[r]["checkpoint_s"]) for r in parts]]
        lines += md_table(["per step (s)"] + list(parts), rows) + [""]
        for r in parts:
            lines += [f"Heaviest operators of one supervised step, `{r}` (torch profiler, self CPU time):", ""]
            lines += md_table(["operator", "ms / step", "share"],
                              [[f"`{o['op']}`", f"{o['ms_per_step']:.1f}", f"{o['share']:.0%}"] for o in parts[r]["ops"]])
            lines += ["", f"Data loading, `{r}`: cProfile's functions with the most own time over one epoch:", ""]
            lines += md_table(["function", "own time (s)"],
                              [[f"`{d['function']}`", f"{d['own_s']:.2f}"] for d in parts[r]["data_top"]]) + [""]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--parts", default="whole,breakdown")
    ap.add_argument("--recipes", default="before,after")
    ap.add_argument("--isa", default="native,avx2")
    ap.add_argument("--whole", default="before:native,after:native,after:avx2",
                    help="whole-command runs as RECIPE:KERNELS pairs")
    ap.add_argument("--before-ref", default="2b5f936")
    ap.add_argument("--steps", type=int, default=6)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks")
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)  # internal: RECIPE,WORK,JSON (one breakdown)
    args = ap.parse_args()
    if args.one:
        recipe, work, dest = args.one.split(",")
        Path(dest).write_text(json.dumps(breakdown(recipe, Path(work), args.steps)))
        return

    from advseg.report.benchmark import write_report
    from advseg.provenance import git_commit, hardware

    parts, recipes = args.parts.split(","), args.recipes.split(",")
    capability = str(hardware()["cpu_capability"])
    isas, skipped_b = without_redundant_avx2(args.isa.split(","), capability)
    wholes, skipped_w = without_redundant_avx2(args.whole.split(","), capability)
    work = Path(tempfile.mkdtemp(prefix="bench_demo_"))
    res: dict = {"commit": git_commit(ignore=("benchmarks/",)), "hardware": hardware(), "whole": [], "breakdown": {},
                 "avx2_skipped": skipped_b or skipped_w}
    previous = args.out / "demo.json"
    if "breakdown" not in parts and previous.is_file():  # the breakdown of the last run that measured it stays
        old = json.loads(previous.read_text())
        if old.get("breakdown"):
            res["breakdown"] = old["breakdown"]
            res["breakdown_commit"] = old.get("breakdown_commit") or old["commit"]
            res["breakdown_hardware"] = old.get("breakdown_hardware") or old["hardware"]
    try:
        if "breakdown" in parts:
            for isa in isas:
                res["breakdown"][isa] = {}
                for r in recipes:
                    dest = work / f"breakdown_{r}_{isa}.json"
                    sub = work / f"b_{r}_{isa}"
                    sub.mkdir()
                    subprocess.run([sys.executable, __file__, "--one", f"{r},{sub},{dest}", f"--steps={args.steps}"],
                                   cwd=ROOT, env=env_for(isa), check=True)
                    res["breakdown"][isa][r] = json.loads(dest.read_text())
                    print(f"breakdown {r} ({isa}): {sum(res['breakdown'][isa][r]['run_s'].values()):.0f} s", flush=True)
        if "whole" in parts:
            for pair in wholes:
                r, isa = pair.split(":")
                res["whole"].append(whole_command(r, isa, work, args.before_ref))
                w = res["whole"][-1]
                print(f"whole {r} ({isa}): {w['wall_s']:.0f} s, held-out IoU {w['heldout_iou']:.3f}", flush=True)
    finally:
        if (work / "before_src").exists():
            subprocess.run(["git", "worktree", "remove", "--force", str(work / "before_src")], cwd=ROOT,
                           capture_output=True)
        shutil.rmtree(work, ignore_errors=True)
    md = write_report(args.out, "demo", report(res, args), res)
    print(f"wrote {md}")


if __name__ == "__main__":
    main()
