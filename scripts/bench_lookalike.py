"""What the look-alike head marks beside the needle head, on real frames (bench_domain's sets (d) and (c)).

For each seed of a recipe trained with ``loss.lookalike`` (default ``quickstart+real+neg+look``), both
heads of its best checkpoint segment every ``--every``-th frame of the shared real recording (d) and of
the real needle-free frames (c): pixels each head marks per frame, the share of the needle head's pixels
that the look-alike head marks too, and on (d) the share of the reference needle each head marks.
Writes ``benchmarks/lookalike.md`` and ``.json`` whole (commentary kept) and ``lookalike.png`` (seed
0: two frames of each set; green needle head, red look-alike head, cyan the reference it missed).

    python scripts/bench_lookalike.py [--recipe quickstart+real+neg+look] [--seeds 0 1 2]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SETS = {"d_real_needle": "test_d_real_needle", "c_real_needle_free": "test_c_real"}


def load(ckpt: Path):
    """The trained module (generator and look-alike head) of a checkpoint, in eval mode."""
    from advseg.training.module import AdvSegModule

    module = AdvSegModule.load_from_checkpoint(ckpt, map_location="cpu", strict=False).eval()
    if module.lookalike is None:
        raise ValueError(f"{ckpt}: trained without loss.lookalike (no look-alike head)")
    return module


def frames(module, root: Path, every: int, ids: list[str] | None = None):
    """(image, reference mask, needle prob, look-alike prob) of every ``every``-th frame, at the model's input size."""
    from advseg.data.datamodule import NeedleDataset
    from advseg.data.format import list_stems
    from advseg.data.letterbox import Letterbox

    pre = module.hparams.preprocess
    ids = ids or sorted(list_stems(root / "images"))[::every]
    ds = NeedleDataset(root, ids, Letterbox(tuple(pre["image_size"]), pre["multiple"]), None, pre["normalisation"],
                       0, pre.get("crop") or "none")
    for i in range(len(ds)):
        item = ds[i]
        needle, look = module.lookalike.predict(module.generator, item["image"][None])
        yield item["image"][0].numpy(), item["mask"][0].numpy() > 0.5, needle[0, 0].numpy() > 0.5, look[0, 0].numpy() > 0.5


def summarise(rows: list[tuple[np.ndarray, ...]]) -> dict:
    needle = np.array([n.sum() for _, _, n, _ in rows], float)
    look = np.array([lk.sum() for _, _, _, lk in rows], float)
    both = sum(int((n & lk).sum()) for _, _, n, lk in rows)
    ref = sum(int(g.sum()) for _, g, _, _ in rows)
    out = {"frames": len(rows), "needle_px": float(needle.mean()), "lookalike_px": float(look.mean()),
           "needle_px_also_lookalike": both / max(needle.sum(), 1), "frames_needle": float((needle > 0).mean())}
    if ref:
        out["reference_by_needle"] = sum(int((g & n).sum()) for _, g, n, _ in rows) / ref
        out["reference_by_lookalike"] = sum(int((g & lk).sum()) for _, g, _, lk in rows) / ref
    return out


def tile(img: np.ndarray, ref: np.ndarray, needle: np.ndarray, look: np.ndarray) -> np.ndarray:
    grey = np.stack([(img * 255).astype(np.uint8)] * 3, -1)
    over = grey.copy()
    over[look] = (0.5 * over[look] + [0, 0, 127]).astype(np.uint8)  # BGR: red
    over[needle] = [0, 255, 0]
    over[ref & ~needle] = [255, 255, 0]
    return np.concatenate([grey, over], 1)


def main() -> None:
    from advseg.data.format import list_stems
    from advseg.provenance import describe_hardware
    from advseg.report.benchmark import md_table, provenance, write_report

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recipe", default="quickstart+real+neg+look")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--every", type=int, default=10, help="score every k-th frame of each set")
    ap.add_argument("--work", type=Path, default=ROOT / "outputs" / "bench_domain")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks")
    args = ap.parse_args()
    torch.set_num_threads(2)
    results = {**provenance("scripts/bench_lookalike.py"), "recipe": args.recipe, "seeds": {}}
    picture = []
    for seed in args.seeds:
        ckpt = args.work / f"{args.recipe}-seed{seed}" / "checkpoints" / "best.ckpt"
        if not ckpt.is_file():
            ap.error(f"{ckpt}: missing; train it with `python scripts/bench_domain.py --recipes {args.recipe}` first")
        try:
            module = load(ckpt)
        except ValueError as e:
            ap.error(str(e))
        results["seeds"][seed] = {name: summarise(list(frames(module, args.work / folder, args.every)))
                                  for name, folder in SETS.items()}
        if not picture:
            for folder in SETS.values():
                ids = sorted(list_stems(args.work / folder / "images"))
                picture += [tile(*f) for f in frames(module, args.work / folder, 1, [ids[len(ids) // 3],
                                                                                        ids[2 * len(ids) // 3]])]
    cv2.imwrite(str(args.out / "lookalike.png"), cv2.resize(np.concatenate(picture, 0), None, fx=2, fy=2,
                                                            interpolation=cv2.INTER_NEAREST))
    header = ["seed", "set", "frames", "needle px/frame", "look-alike px/frame", "needle px also look-alike",
              "frames with needle pixels", "reference by needle head", "reference by look-alike head"]
    rows = [[seed, name, s["frames"], f"{s['needle_px']:.1f}", f"{s['lookalike_px']:.1f}",
             f"{s['needle_px_also_lookalike']:.3f}", f"{s['frames_needle']:.3f}",
             f"{s['reference_by_needle']:.3f}" if "reference_by_needle" in s else "-",
             f"{s['reference_by_lookalike']:.3f}" if "reference_by_lookalike" in s else "-"]
            for seed, sets in results["seeds"].items() for name, s in sets.items()]
    lines = ["# The look-alike head on real frames", "",
             f"Produced by `{results['command']}` at commit `{results['commit']}` on "
             f"{describe_hardware(results['hardware'])}; recipe `{args.recipe}` (its best checkpoints, "
             f"[domain.md](domain.md)); every {args.every}th frame of (d) the shared real recording and (c) the real "
             "needle-free frames, at the model's 128 px input. Pixels at 0.5.", "",
             *md_table(header, rows), "",
             "![seed 0: green needle head, red look-alike head, cyan the reference needle it missed](lookalike.png)"]
    write_report(args.out, "lookalike", "\n".join(lines), results)


if __name__ == "__main__":
    main()
