"""torch.compile for the quickstart's training step: eager against compiled, side by side in one process.

The quickstart's generator (``make demo``'s network) and its phase-1 losses (Dice + BCE + the contextual
loss) on a batch of its shape, with Adam: eager, then ``torch.compile`` of the generator (its first steps
include the compilation, into an empty cache as on a fresh clone), then eager again to bracket the host's
drift. The saving for one ``make demo`` is (eager - compiled) x its optimiser steps, less the compilation.

    python scripts/bench_compile.py [--steps 15] [--threads 2] [--out benchmarks]

Results go to ``<out>/compile.md`` and ``.json`` (written whole; the "## Commentary" section is kept).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
from pathlib import Path

# An empty inductor cache, so the compilation timed is the one a fresh clone pays (a warm cache takes seconds).
os.environ["TORCHINDUCTOR_CACHE_DIR"] = tempfile.mkdtemp(prefix="bench_compile_inductor_")

import torch  # noqa: E402

from advseg.report.benchmark import md_table, produced_by, provenance, timed_calls, write_report  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
WARMUP = 3  # steps before timing; the compiled generator compiles in the first


def quickstart_step(work: Path):
    """The quickstart module, a batch of its shape and its optimiser steps per ``make demo``."""
    from advseg.config import compose_config
    from advseg.data.splits import make_splits
    from advseg.jobs.schemas import register_schemas
    from advseg.training.run import build_module

    register_schemas()
    cfg = compose_config("demo", [f"paths.output_dir={work}"])
    h, w = (int(v) for v in cfg.data.image_size)
    module = build_module(cfg, (h, w))
    module.train()
    g = torch.Generator().manual_seed(0)
    batch = {"image": torch.rand(int(cfg.data.batch_size), 1, h, w, generator=g),
             "mask": torch.zeros(int(cfg.data.batch_size), 1, h, w)}
    batch["mask"][:, :, h // 2 - 1:h // 2 + 1, w // 4:3 * w // 4] = 1.0  # a thin horizontal shaft
    x, y = module._inputs(batch)
    sim = cfg.data.simulate
    sweeps = {f"{s}_{f}": str(s) for s in range(int(sim.n_sweeps)) for f in range(int(sim.frames_per_sweep))}
    train = make_splits(sweeps, float(cfg.data.val_fraction), float(cfg.data.test_fraction))["train"]
    epochs = int(cfg.phases.supervised_epochs) + int(cfg.phases.adversarial_epochs)
    return module, x, y, epochs * (len(train) // int(cfg.data.batch_size))


def time_steps(module, gen, x, y, steps: int) -> tuple[float, float]:
    """(seconds for the first WARMUP steps, median seconds of the next ``steps``)."""
    opt = torch.optim.Adam(module.generator.parameters(), 1e-4)

    def step() -> None:
        opt.zero_grad(set_to_none=True)
        module.seg_loss(gen(x), y)[0].backward()
        opt.step()

    warm, ts = timed_calls(step, steps, WARMUP)
    return warm, statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=15)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks")
    args = ap.parse_args()
    for key in ("steps", "threads"):
        if getattr(args, key) < 1:
            ap.error(f"--{key}={getattr(args, key)}: must be at least 1")
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    module, x, y, steps_per_run = quickstart_step(ROOT / "outputs" / "bench_compile")
    rows = {}
    for name, gen in (("eager", module.generator), ("torch.compile", torch.compile(module.generator)),
                      ("eager again", module.generator)):
        warm, med = time_steps(module, gen, x, y, args.steps)
        rows[name] = {"first_steps_s": warm, "median_step_s": med}
        print(name, rows[name], flush=True)
    eager = (rows["eager"]["median_step_s"] + rows["eager again"]["median_step_s"]) / 2
    comp = rows["torch.compile"]
    compile_s = comp["first_steps_s"] - WARMUP * comp["median_step_s"]
    res = {**provenance("scripts/bench_compile.py", threads=torch.get_num_threads()), "torch": torch.__version__,
           "batch_shape": list(x.shape), "rows": rows, "compile_s": compile_s, "steps_per_demo": steps_per_run,
           "saving_per_demo_s": (eager - comp["median_step_s"]) * steps_per_run - compile_s}
    table = md_table(["step", f"first {WARMUP} steps (s)", "median step (s)"],
                     [[k, f"{v['first_steps_s']:.2f}", f"{v['median_step_s']:.3f}"] for k, v in rows.items()])
    body = "\n".join([
        "# torch.compile for the quickstart's training step", "",
        f"{produced_by(res)} Torch {res['torch']}, batch {list(x.shape)}.", "",
        "The quickstart's phase-1 step (its generator, Dice + BCE + contextual loss, Adam; `make demo`'s network), "
        f"median of {args.steps} steps after {WARMUP}; the compiled generator compiles during its first steps, "
        "into an empty inductor cache.", "",
        *table, "",
        f"Compilation: {compile_s:.1f} s. Per `make demo` ({steps_per_run} optimiser steps): "
        f"{res['saving_per_demo_s']:+.1f} s saved (negative: compiling costs more than it saves).", ""])
    write_report(args.out, "compile", body, res)


if __name__ == "__main__":
    main()
