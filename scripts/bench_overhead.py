"""End-to-end framework overhead: ``scripts/train.py`` as users run it against a bare PyTorch script.

Both are whole commands in their own process (imports, config, data module, model, both phases,
validation IoU every epoch, checkpoints), timed from launch to exit, alternated A B A B over the
same simulated dataset (simulated once beforehand, outside both timings):

- ``train.py experiment=quickstart phases.supervised_epochs=S phases.adversarial_epochs=A`` with its
  defaults: callbacks, the TensorBoard logger with image overlays, the per-phase best checkpoints
  and ``last.ckpt``;
- ``bench_overhead.py --bare``: the same data module, generator, discriminator, losses, Adam
  optimizers and step schedules from the same composed config, a plain loop, ``MaskStats``
  validation each epoch and one ``torch.save`` of the state dicts per epoch.

A third, profiled ``train.py`` run (cProfile) attributes the difference: checkpoint writes,
TensorBoard, validation, optimizer toggling, data checks. Target: ratio <= 1.05.

    python scripts/bench_overhead.py [--supervised 2] [--adversarial 1] [--reps 2] [--out benchmarks]
"""

from __future__ import annotations

import argparse
import json
import os
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "NO_ALBUMENTATIONS_UPDATE": "1", "PYTHONPATH": str(ROOT)}
# Where the profiled run's time goes: (label, substrings of "file:function" that identify it).
BUCKETS = [
    ("checkpoint writes (torch.save)", ("serialization.py:save",)),
    ("TensorBoard (scalars, images, hparams)", ("tensorboard", "summary_writer")),
    ("validation loop", ("evaluation_loop.py:run",)),
    ("optimizer toggling", ("toggle_optimizer",)),
    ("resize check before training", ("check_resize",)),
    ("training steps (model work)", ("module.py:training_step",)),
]


def overrides(args, out: Path) -> list[str]:
    return ["experiment=quickstart", f"phases.supervised_epochs={args.supervised}",
            f"phases.adversarial_epochs={args.adversarial}", "trainer.enable_progress_bar=false",
            f"paths.output_dir={out}"]


def bare(args) -> None:
    """The same job without Lightning: what train.py would cost with no framework at all."""
    import numpy as np
    import torch
    from hydra.utils import instantiate

    from advseg.config import compose_config, to_dict
    from advseg.data.datamodule import NeedleDataModule
    from advseg.losses import (
        SegmentationLoss,
        discriminator_loss,
        generator_adversarial_loss,
    )
    from advseg.metrics.pixel import MaskStats
    from advseg.models import Discriminator, build_generator
    from advseg.training.optim import build_scheduler
    from advseg.training.run import DATAMODULE_KEYS, ensure_data

    out = Path(args.bare_out)
    cfg = compose_config("train", overrides(args, out))
    torch.manual_seed(int(cfg.seed))
    np.random.seed(int(cfg.seed))
    data = to_dict(cfg.data)
    ensure_data(data, to_dict(cfg.sim))
    dm = NeedleDataModule(augment=to_dict(cfg.augment).get("transforms"), **{k: data[k] for k in DATAMODULE_KEYS
                                                                            if k in data})
    dm.setup("fit")
    train_dl, val_dl = dm.train_dataloader(), dm.val_dataloader()
    gen = build_generator(**to_dict(cfg.generator))
    shape = dm.letterbox.params(dm.datasets["train"].load(0)[0].shape).padded_shape
    disc_cfg = {k: v for k, v in to_dict(cfg.discriminator).items() if not k.startswith("real_")}
    disc = Discriminator(**{**disc_cfg, "input_size": list(shape)})
    seg = SegmentationLoss(to_dict(cfg.loss)["terms"])
    fmt = torch.channels_last if cfg.get("channels_last", False) else torch.contiguous_format  # as the module does
    gen.to(memory_format=fmt)
    seg.to(memory_format=fmt)
    o = to_dict(cfg.optim)
    opts = {k: instantiate({**o[k], "params": list((disc if k == "discriminator" else gen).parameters())})
            for k in ("supervised", "generator", "discriminator")}
    sch = to_dict(cfg.scheduler)
    n_sup, n_adv = int(cfg.phases.supervised_epochs), int(cfg.phases.adversarial_epochs)
    scheds = {k: build_scheduler(sch.get(k), opts[k], n_sup if k == "supervised" else n_adv, len(train_dl), f"scheduler.{k}")
              for k in opts}  # the trainer's own schedules (the quickstart's: cosine in phase 1, steps in phase 2)
    stats = MaskStats(0.5)
    out.mkdir(parents=True, exist_ok=True)
    for epoch in range(n_sup + n_adv):
        train_dl.sampler.set_epoch(epoch)
        gen.train(), disc.train()
        for batch in train_dl:
            x, y = batch["image"].contiguous(memory_format=fmt), batch["mask"]
            if epoch < n_sup:
                loss, _ = seg(gen(x), y)
                opts["supervised"].zero_grad(set_to_none=True)
                loss.backward()
                opts["supervised"].step()
                continue
            logits = gen(x)
            loss = seg(logits, y)[0] + seg.adversarial_weight * generator_adversarial_loss(disc(torch.sigmoid(logits)))
            opts["generator"].zero_grad(set_to_none=True)
            loss.backward()
            opts["generator"].step()
            d_loss = discriminator_loss(disc(y), disc(torch.sigmoid(logits).detach()))
            opts["discriminator"].zero_grad(set_to_none=True)
            d_loss.backward()
            opts["discriminator"].step()
        for k in (("supervised",) if epoch < n_sup else ("generator", "discriminator")):
            scheds[k].step()  # once per epoch of its phase: the quickstart's schedules are per epoch
        gen.eval()
        stats.reset()
        with torch.no_grad():
            for batch in val_dl:
                stats.update(torch.sigmoid(gen(batch["image"].contiguous(memory_format=fmt))), batch["mask"])
        iou = MaskStats.summarise(stats.sums)["iou"]
        torch.save({"generator": gen.state_dict(), "discriminator": disc.state_dict(), "epoch": epoch, "iou": iou},
                   out / "last.pt")
        print(f"epoch {epoch}: val iou {iou:.4f}", flush=True)


def timed(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=ENV, cwd=ROOT, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:3])} failed:\n{proc.stderr[-3000:]}")
    return dt


def profile_buckets(prof: Path) -> tuple[float, list[tuple[str, float]]]:
    st = pstats.Stats(str(prof))
    total = max(ct for (_, _, _), (_, _, _, ct, _) in st.stats.items())
    out = []
    for label, keys in BUCKETS:
        best = 0.0
        for (file, _, func), (_, _, _, ct, _) in st.stats.items():
            name = f"{Path(file).name}:{func}"
            if any(k in name or k in file for k in keys):
                best = max(best, ct)  # cumulative time of the outermost matching frame
        out.append((label, best))
    return total, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--supervised", type=int, default=2)
    ap.add_argument("--adversarial", type=int, default=1)
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks")
    ap.add_argument("--bare", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--bare-out", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--no-profile", action="store_true")
    args = ap.parse_args()
    from advseg.jobs.schemas import register_schemas

    register_schemas()  # both paths compose configs outside the CLI
    if args.bare:
        bare(args)
        return

    sys.path.insert(0, str(ROOT))
    from advseg.config import compose_config, to_dict
    from advseg.report.benchmark import produced_by, provenance, write_report
    from advseg.training.run import ensure_data

    work = Path(tempfile.mkdtemp(prefix="bench_overhead_"))
    cfg = compose_config("train", overrides(args, work / "probe"))
    ensure_data(to_dict(cfg.data), to_dict(cfg.sim))  # simulated once, outside both timings
    py = sys.executable
    times: dict[str, list[float]] = {"train.py": [], "bare": []}
    for rep in range(args.reps):
        times["train.py"].append(timed([py, "scripts/train.py", *overrides(args, work / f"train{rep}")]))
        times["bare"].append(timed([py, "scripts/bench_overhead.py", "--bare", "--bare-out", str(work / f"bare{rep}"),
                                    f"--supervised={args.supervised}", f"--adversarial={args.adversarial}"]))
        print(f"rep {rep}: train.py {times['train.py'][-1]:.1f} s, bare {times['bare'][-1]:.1f} s", flush=True)
    med = {k: statistics.median(v) for k, v in times.items()}
    ratio = med["train.py"] / med["bare"]
    report = {**provenance("scripts/bench_overhead.py"), "times_s": times, "median_s": med, "ratio": ratio,
              "target": 1.05, "epochs": {"supervised": args.supervised, "adversarial": args.adversarial},
              "train_seconds_in_metrics": [json.loads((work / f"train{r}" / "metrics.json").read_text())["train_seconds"]
                                           for r in range(args.reps)]}
    if not args.no_profile:
        prof = work / "train.prof"
        timed([py, "-m", "cProfile", "-o", str(prof), "scripts/train.py", *overrides(args, work / "profiled")])
        total, buckets = profile_buckets(prof)
        report["profile"] = {"total_s": total, "buckets": dict(buckets)}
    lines = [
        "# Framework overhead, end to end (train.py vs a bare PyTorch script)", "",
        produced_by(report), "",
        "Each command is timed from launch to exit in its own process (imports, config, data module, model, both "
        "phases, validation every epoch, checkpoints), alternated over the same simulated dataset (simulated "
        "beforehand, in neither timing). The bare script uses the same data module, generator, discriminator, "
        "losses, optimizers and schedules from the same composed config, with one `torch.save` per epoch.", "",
        "| command | runs (s) | median (s) |", "|---|---|---|",
        *[f"| {k} | {', '.join(f'{v:.1f}' for v in times[k])} | {med[k]:.1f} |" for k in times],
        "", f"**Ratio train.py / bare: {ratio:.3f}** (target <= 1.05).", "",
    ]
    if "profile" in report:
        lines += ["Where train.py's time goes (cProfile of a third run; cumulative seconds of the outermost call, "
                  "profiling inflates Python-heavy parts):", "", "| part | s | share |", "|---|---|---|"]
        for label, sec in report["profile"]["buckets"].items():
            lines.append(f"| {label} | {sec:.2f} | {100 * sec / report['profile']['total_s']:.1f} % |")
        lines.append(f"| whole command | {report['profile']['total_s']:.2f} | 100 % |")
    write_report(args.out, "overhead", "\n".join(lines), report)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
