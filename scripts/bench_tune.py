"""Pruned search vs the paper's full random search, at equal trial counts, on a small quickstart.

Both studies use the same random sampler seed, so they propose the same hyperparameters; the
pruned one (median pruner on val/iou per epoch of the adversarial phase) stops unpromising trials
early. Reported: the best value each reached and the compute each used (wall time and training
epochs).

    python scripts/bench_tune.py [--trials 8] [--out benchmarks]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import optuna

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from advseg.report.benchmark import produced_by, provenance, write_report  # noqa: E402


# The pruner judges only the adversarial phase (advseg.tune.pruning), after a warm-up of WARMUP of its
# epochs: with no judged epoch after the warm-up no trial could be pruned, and the two searches would
# be the same search.
WARMUP, STARTUP = 1, 2  # pruner warm-up (epochs of the judged phase) and start-up trials
SMALL = ["phases.supervised_epochs=2", "phases.adversarial_epochs=3", "data.simulate.n_sweeps=12",
         "data.simulate.frames_per_sweep=12"]


def study_config(out: Path, trials: int, pruner: str, extra: list[str]):
    """The composed ``tune`` config of one study and its command-line overrides."""
    from advseg.config import compose_config
    from advseg.jobs.schemas import register_schemas

    over = ["experiment=quickstart", f"n_trials={trials}", f"paths.output_dir={out}", f"pruner.name={pruner}",
            f"pruner.n_startup_trials={STARTUP}", f"pruner.n_warmup_steps={WARMUP}", "logger=none", "trainer.enable_progress_bar=false",
            *extra]
    register_schemas()  # sim=, needle=, ... are structured configs: composing outside the CLI needs them registered
    return compose_config("tune", over), over


def run(out: Path, trials: int, pruner: str, extra: list[str]) -> dict:
    from advseg.jobs.tuning import run_tune

    cfg, over = study_config(out, trials, pruner, extra)
    t0 = time.time()
    report = run_tune(cfg, over)
    return summarise(out, pruner, report, time.time() - t0)


def summarise(out: Path, pruner: str, report: dict, wall: float) -> dict:
    """Best value, trial states, wall time and training epochs (finished runs' epochs, pruned runs' reports)."""
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(out / "study.journal")))
    study = optuna.load_study(study_name="paper", storage=storage)
    epochs = 0
    for t in study.trials:
        metrics = Path(t.user_attrs.get("run_dir", "")) / "metrics.json"
        epochs += json.loads(metrics.read_text())["epochs_run"] if metrics.exists() else len(t.intermediate_values)
    return {"pruner": pruner, "best_value": report.get("best", {}).get("value"), "states": report["states"],
            "wall_s": wall, "epochs_trained": epochs}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--out", default=str(ROOT / "benchmarks"))
    ap.add_argument("--work", default=str(ROOT / "outputs" / "bench_tune"))
    ap.add_argument("--recount", action="store_true", help="re-summarise finished studies in --work (keeps wall times)")
    args = ap.parse_args()
    work = Path(args.work)
    if args.recount:
        old = json.loads((Path(args.out) / "tune.json").read_text())
        res = {**old, **provenance("scripts/bench_tune.py")}
        for k in ("full", "pruned"):
            storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(work / k / "study.journal")))
            study = optuna.load_study(study_name="paper", storage=storage)
            rep = {"best": {"value": study.best_value},
                   "states": {s.name: sum(t.state == s for t in study.trials)
                              for s in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED,
                                        optuna.trial.TrialState.FAIL)}}
            res[k] = summarise(work / k, old[k]["pruner"], rep, old[k]["wall_s"])
    else:
        res = {**provenance("scripts/bench_tune.py"), "trials": args.trials, "setting": "experiment=quickstart " + " ".join(SMALL),
               "full": run(work / "full", args.trials, "none", SMALL),
               "pruned": run(work / "pruned", args.trials, "median", SMALL)}
    res["compute_ratio_pruned_over_full"] = res["pruned"]["wall_s"] / res["full"]["wall_s"]
    lines = ["# Pruned vs full random search", "", f"{res['trials']} trials each, random sampler seed 0 (same proposals), "
             f"`{res['setting']}`; the median pruner ({STARTUP} start-up trials, warm-up {WARMUP} epoch) judges the "
             f"adversarial phase's epochs. {produced_by(res)}", "",
             "| search | best val IoU | trials complete / pruned / failed | training epochs | wall time (s) |",
             "|---|---|---|---|---|"]
    for k in ("full", "pruned"):
        r = res[k]
        s = r["states"]
        lines.append(f"| {k} ({r['pruner']}) | {r['best_value']:.4f} | {s['COMPLETE']} / {s['PRUNED']} / {s['FAIL']} | "
                     f"{r['epochs_trained']} | {r['wall_s']:.0f} |")
    res["epoch_ratio_pruned_over_full"] = res["pruned"]["epochs_trained"] / max(res["full"]["epochs_trained"], 1)
    lines += ["", f"Compute of the pruned search: {res['compute_ratio_pruned_over_full']:.2f}x the full search's wall "
              f"time, {res['epoch_ratio_pruned_over_full']:.2f}x its training epochs."]
    write_report(Path(args.out), "tune", "\n".join(lines), res)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
