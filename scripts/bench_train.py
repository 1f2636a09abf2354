"""Training benchmarks: Lightning step overhead and generator throughput.

1. One training step of each phase inside ``lightning.pytorch.Trainer`` against a bare PyTorch
   loop doing the same forward, losses, backward and optimizer steps on the same batch, side by
   side in this process (target ratio <= 1.05).
2. Images/s of each generator (training step and inference) at the given sizes.
3. Inference latency at batch 1 (UNet++/resnet34; the paper: 6.4 ms on an RTX 4080 laptop GPU).

    python scripts/bench_train.py [--device cpu|cuda] [--size 128] [--steps 20]
                                  [--precision fp32|bf16] [--channels-last] [--out benchmarks]

Results go to ``<out>/train_<device>.md`` and ``.json`` (linked from the README).
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
from contextlib import nullcontext
from pathlib import Path

import lightning.pytorch as pl
import torch
from torch.utils.data import DataLoader, Dataset

from advseg.losses import discriminator_loss, generator_adversarial_loss
from advseg.models import build_generator
from advseg.report.benchmark import median_seconds, produced_by, provenance, timed_calls, write_report
from advseg.training.module import AdvSegModule

ROOT = Path(__file__).resolve().parents[1]
ARCHS = ("unet", "attention_unet", "unetplusplus", "deeplabv3plus")


class SameBatch(Dataset):
    """The same batch over and over (the comparison is about per-step overhead)."""

    def __init__(self, batch: dict, n: int):
        self.batch, self.n = batch, n

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> dict:
        return self.batch


def module_config(arch: str, encoder: str, phase1: int, phase2: int) -> dict:
    return dict(
        generator={"arch": arch, "encoder": encoder},
        discriminator={},
        loss={"terms": {"dice": {"weight": 1.0}, "contextual": {"weight": 0.001, "vgg_weights": None,
                                                                 "layers": ["relu2_2"]}, "adversarial": {"weight": 0.1}}},
        optim={"supervised": {"_target_": "torch.optim.Adam", "lr": 1e-4, "betas": [0.5, 0.999]},
               "generator": {"_target_": "torch.optim.Adam", "lr": 5e-5, "betas": [0.5, 0.999]},
               "discriminator": {"_target_": "torch.optim.Adam", "lr": 1e-5, "betas": [0.5, 0.999]}},
        scheduler={"supervised": None,
                   "generator": {"_target_": "torch.optim.lr_scheduler.StepLR", "step_size": 8, "gamma": 0.5},
                   "discriminator": {"_target_": "torch.optim.lr_scheduler.StepLR", "step_size": 8, "gamma": 0.5}},
        phases={"supervised_epochs": phase1, "adversarial_epochs": phase2},
    )


class StepTimer(pl.Callback):
    def __init__(self, sync):
        self.times: list[float] = []
        self.sync = sync

    def on_train_batch_start(self, trainer, module, batch, batch_idx):
        self.sync()
        self._t = time.perf_counter()

    def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx):
        self.sync()
        self.times.append(time.perf_counter() - self._t)


def lightning_step_times(cfg: dict, batch: dict, steps: int, phase: str, device: str, precision: str) -> list[float]:
    module = AdvSegModule(**copy.deepcopy(cfg))
    if phase == "adversarial":
        module.supervised_epochs = 0
    loader = DataLoader(SameBatch(batch, steps), batch_size=None)
    timer = StepTimer(_sync(device))
    trainer = pl.Trainer(accelerator="gpu" if device == "cuda" else "cpu", devices=1, max_epochs=1, logger=False,
                         enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
                         callbacks=[timer], precision="bf16-mixed" if precision == "bf16" else "32-true",
                         num_sanity_val_steps=0, limit_val_batches=0)
    trainer.fit(module, train_dataloaders=loader)
    return timer.times


def bare_step_times(cfg: dict, batch: dict, steps: int, phase: str, device: str, precision: str) -> list[float]:
    module = AdvSegModule(**copy.deepcopy(cfg)).to(device)
    module.train()
    g, d, seg = module.generator, module.discriminator, module.seg_loss
    o = cfg["optim"]
    betas = (0.5, 0.999)
    opt_sup = torch.optim.Adam(g.parameters(), lr=o["supervised"]["lr"], betas=betas)
    opt_g = torch.optim.Adam(g.parameters(), lr=o["generator"]["lr"], betas=betas)
    opt_d = torch.optim.Adam(d.parameters(), lr=o["discriminator"]["lr"], betas=betas)
    x, y = batch["image"].to(device), batch["mask"].to(device)
    lam = module.lambda_adv
    sync = _sync(device)
    amp = torch.autocast(device_type=device, dtype=torch.bfloat16) if precision == "bf16" else nullcontext()
    def step() -> None:
        if phase == "supervised":
            with amp:
                total, _ = seg(g(x), y)
            opt_sup.zero_grad(set_to_none=True)
            total.backward()
            opt_sup.step()
            return
        for p in d.parameters():
            p.requires_grad_(False)
        with amp:
            logits = g(x)
            s, _ = seg(logits, y)
            total = s + lam * generator_adversarial_loss(d(torch.sigmoid(logits)))
        opt_g.zero_grad(set_to_none=True)
        total.backward()
        opt_g.step()
        for p in d.parameters():
            p.requires_grad_(True)
        probs = torch.sigmoid(logits).detach()
        with amp:
            dl = discriminator_loss(d(y), d(probs))
        opt_d.zero_grad(set_to_none=True)
        dl.backward()
        opt_d.step()

    return timed_calls(step, steps, sync=sync)[1]


def _sync(device: str):
    return torch.cuda.synchronize if device == "cuda" else (lambda: None)


def throughput(arch: str, encoder: str, size: int, batch: int, device: str, precision: str, channels_last: bool,
               steps: int) -> dict[str, float]:
    g = build_generator(arch, encoder).to(device)
    x = torch.rand(batch, 1, size, size, device=device)
    if channels_last:
        g = g.to(memory_format=torch.channels_last)
        x = x.to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(g.parameters(), 1e-4)
    amp = torch.autocast(device_type=device, dtype=torch.bfloat16) if precision == "bf16" else nullcontext()
    sync = _sync(device)
    skip = min(2, steps - 1)

    def train_step() -> None:
        with amp:
            loss = torch.sigmoid(g(x)).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    train_s = median_seconds(train_step, steps - skip, warmup=skip, sync=sync)
    g.eval()

    def infer() -> None:
        with torch.inference_mode(), amp:
            g(x)

    infer_s = median_seconds(infer, steps - skip, warmup=skip, sync=sync)
    return {"train_images_per_s": batch / train_s, "infer_images_per_s": batch / infer_s}


def latency_ms(arch: str, encoder: str, size: int, device: str, precision: str, channels_last: bool, n: int) -> float:
    g = build_generator(arch, encoder).to(device).eval()
    x = torch.rand(1, 1, size, size, device=device)
    if channels_last:
        g, x = g.to(memory_format=torch.channels_last), x.to(memory_format=torch.channels_last)
    amp = torch.autocast(device_type=device, dtype=torch.bfloat16) if precision == "bf16" else nullcontext()
    sync = _sync(device)
    skip = min(5, n - 1)

    def infer() -> None:
        with torch.inference_mode(), amp:
            g(x)

    return 1000 * median_seconds(infer, n - skip, warmup=skip, sync=sync)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cpu", choices=("cpu", "cuda"))
    ap.add_argument("--size", type=int, default=128, help="image side for the overhead comparison")
    ap.add_argument("--throughput-sizes", type=int, nargs="+", default=[128, 256])
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--arch", default="unet")
    ap.add_argument("--encoder", default="resnet18")
    ap.add_argument("--precision", default="fp32", choices=("fp32", "bf16"))
    ap.add_argument("--channels-last", action="store_true")
    ap.add_argument("--latency-size", type=int, default=512)
    ap.add_argument("--tag", default="")
    ap.add_argument("--out", default=str(ROOT / "benchmarks"))
    args = ap.parse_args()
    torch.manual_seed(0)
    dev = args.device
    batch = {"image": torch.rand(args.batch, 1, args.size, args.size),
             "mask": (torch.rand(args.batch, 1, args.size, args.size) > 0.97).float()}
    cfg = module_config(args.arch, args.encoder, phase1=1, phase2=1)
    res: dict = {**provenance("scripts/bench_train.py"), "device": dev, "torch_threads": torch.get_num_threads(),
                 "precision": args.precision,
                 "channels_last": args.channels_last, "torch": torch.__version__, "overhead": {}}
    skip = min(3, args.steps - 1)
    for phase in ("supervised", "adversarial"):
        # Interleave the two loops twice so that drift on a noisy machine hits both alike.
        lt, bt = [], []
        for _ in range(2):
            bt += bare_step_times(cfg, batch, args.steps, phase, dev, args.precision)[skip:]
            lt += lightning_step_times(cfg, batch, args.steps, phase, dev, args.precision)[skip:]
        lm, bm = statistics.median(lt), statistics.median(bt)
        res["overhead"][phase] = {"lightning_step_s": lm, "bare_step_s": bm, "ratio": lm / bm}
    res["throughput"] = {}
    for arch in ARCHS:
        for size in args.throughput_sizes:
            res["throughput"][f"{arch}/{args.encoder}@{size}"] = throughput(
                arch, args.encoder, size, args.batch, dev, args.precision, args.channels_last, max(args.steps // 2, 4))
    res["latency_ms_unetplusplus_resnet34_b1"] = latency_ms("unetplusplus", "resnet34", args.latency_size, dev,
                                                            args.precision, args.channels_last, 30 if dev == "cuda" else 8)
    res["latency_size"] = args.latency_size
    stem = f"train_{dev}{args.tag}"
    lines = [f"# Training benchmarks ({dev}{args.tag})", "",
             f"{produced_by(res)} Torch {res['torch']}, precision {args.precision}, channels_last "
             f"{args.channels_last}.", "",
             f"## Lightning step vs a bare PyTorch loop ({args.arch}/{args.encoder}, batch {args.batch}, "
             f"{args.size} x {args.size}; target ratio <= 1.05)", "",
             "| phase | Lightning step (s) | bare loop step (s) | ratio |", "|---|---|---|---|"]
    for phase, r in res["overhead"].items():
        lines.append(f"| {phase} | {r['lightning_step_s']:.4f} | {r['bare_step_s']:.4f} | {r['ratio']:.3f} |")
    lines += ["", f"## Generator throughput (batch {args.batch})", "", "| generator @ size | train images/s | "
              "inference images/s |", "|---|---|---|"]
    for k, r in res["throughput"].items():
        lines.append(f"| {k} | {r['train_images_per_s']:.1f} | {r['infer_images_per_s']:.1f} |")
    lines += ["", f"Inference latency, UNet++/resnet34, batch 1, {args.latency_size} x {args.latency_size}: "
              f"{res['latency_ms_unetplusplus_resnet34_b1']:.1f} ms (paper: 6.4 ms on an RTX 4080 laptop GPU)."]
    write_report(Path(args.out), stem, "\n".join(lines), res)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
