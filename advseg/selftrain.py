"""Self-training on an unlabelled recording (``scripts/selftrain.py``).

Each round: the current model segments every frame; a prediction becomes a pseudo-label only when
it passes the needle-shape check (:mod:`advseg.needle.shape`); the pseudo-labelled frames join the
starting run's own training data as a share of every epoch (``data.mix``), and the model is
fine-tuned from its current weights. Frames whose prediction fails the check are left out (not
made negatives: a missed needle is not a needle-free frame); known needle-free frames stay in the
run's own data and ``data.mix``. The run's recipe is its ``config.yaml``, with ``finetune`` merged on.
"""

from __future__ import annotations

import collections
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from .config import ConfigError, to_dict
from .data.format import (
    INFO_FILE,
    ImportedFrame,
    frame_folder,
    parse_info,
    read_png,
    refuse_evaluation_only,
    write_dataset,
)
from .inference import Segmenter
from .jsonio import write_json
from .needle.shape import ShapeLimits, check_needle_shape
from .training.run import train
from .training.validate import untrusted_targets

log = logging.getLogger(__name__)


def frames_and_spacing(frames: Path, given: Any) -> tuple[list[Path], tuple[float, float]]:
    """The frame files of a folder (``images/`` of a dataset, or PNGs) and their spacing (given, or ``dataset.json``)."""
    if not frames.is_dir():
        raise FileNotFoundError(f"frames={frames}: no such folder")
    info = parse_info(frames / INFO_FILE) if (frames / INFO_FILE).is_file() else None
    refuse_evaluation_only(frames, "frames", info)  # not even through pseudo-labels
    files = frame_folder(frames)[1]
    if not files:
        raise ValueError(f"frames={frames}: holds no PNG frames")
    if given is not None:
        try:
            sp = (float(given[0]), float(given[1]))
        except (TypeError, ValueError, IndexError, KeyError):
            sp = (0.0, 0.0)
        if not all(np.isfinite(sp)) or min(sp) <= 0 or len(given) != 2:
            raise ValueError(f"pixel_spacing_mm={list(given) if hasattr(given, '__iter__') else given}: must be "
                             "[row_mm, col_mm], finite and > 0")
        return files, sp
    if info is None:
        raise ValueError(f"pixel_spacing_mm: needed for frames={frames} (it has no {INFO_FILE}); the shape check "
                         "works in mm")
    return files, info.pixel_spacing_mm


def pseudo_label(seg: Segmenter, files: list[Path], spacing: tuple[float, float], limits: ShapeLimits,
                 out: Path, about: dict) -> dict:
    """Segment ``files``, write those whose prediction passes the shape check as a dataset in ``out``."""
    kept: list[tuple[str, ImportedFrame]] = []
    reasons: collections.Counter = collections.Counter()
    for i, f in enumerate(files):
        img = read_png(f)
        mask = seg.predict(img).mask
        res = check_needle_shape(mask, img, spacing, limits)
        if res.ok:
            kept.append((f.stem, ImportedFrame(img, mask, {"sweep": "pseudo", "frame": i})))
        else:
            reasons.update(res.failed)
    stats = {"frames": len(files), "accepted": len(kept), "rejected_by": dict(reasons.most_common())}
    if kept:
        write_dataset(out, iter(kept), {"pixel_spacing_mm": list(spacing), "name": "pseudo-labels",
                                        "pseudo_labels": {**about, **stats}})
    return stats


def round_config(base: DictConfig, finetune: dict, init_ckpt: Path, pseudo: Path, share: float, out: Path,
                 base_run: Path) -> DictConfig:
    """The starting run's recipe, ``finetune`` merged on, from ``init_ckpt``, with the pseudo-labels mixed in."""
    cfg = OmegaConf.merge(base, OmegaConf.create(finetune))
    mix = list(to_dict(cfg.data).get("mix") or [])
    cfg.data.mix = mix + [{"root": str(pseudo), "share": float(share)}]
    cfg.init_ckpt, cfg.ckpt_path = str(init_ckpt), None
    cfg.paths.output_dir = str(out)
    cfg.data.splits_out = str(out / "splits.json")
    if (base_run / "splits.json").is_file():  # the starting run's validation frames stay validation frames
        cfg.data.splits_file = str(base_run / "splits.json")
    return cfg


def selftrain(cfg: DictConfig) -> dict:
    """Run ``cfg.rounds`` rounds; write ``selftrain.json``; return it."""
    ckpt, out = Path(cfg.ckpt_path), Path(cfg.paths.output_dir)
    run_cfg = ckpt.resolve().parent.parent / "config.yaml"
    if not ckpt.is_file():
        raise FileNotFoundError(f"ckpt_path={ckpt}: no such file")
    if not run_cfg.is_file():
        raise FileNotFoundError(f"ckpt_path={ckpt}: its run folder has no config.yaml (self-training fine-tunes with "
                                "the run's own recipe)")
    base = OmegaConf.load(run_cfg)
    bad = untrusted_targets(to_dict(base))
    if bad and not cfg.get("trust_run_config"):
        raise ConfigError(f"{run_cfg}: {bad[0][0]}._target_={bad[0][1]} is outside torch.optim, Lightning and advseg; "
                          "pass trust_run_config=true to run it")
    rounds, share = cfg.rounds, cfg.share
    if isinstance(rounds, bool) or not isinstance(rounds, int) or rounds < 1:
        raise ValueError(f"rounds={rounds!r}: must be a whole number >= 1")
    if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0 < share < 1:
        raise ValueError(f"share={share!r}: must be a number between 0 and 1 (exclusive)")
    if (out / "selftrain.json").exists():
        raise FileExistsError(f"paths.output_dir={out}: holds a finished self-training; choose another folder")
    files, spacing = frames_and_spacing(Path(cfg.frames), cfg.get("pixel_spacing_mm"))
    limits = ShapeLimits(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in to_dict(cfg.shape).items()})
    finetune = to_dict(cfg.finetune)
    summary: dict = {"start": str(ckpt), "frames": str(cfg.frames), "pixel_spacing_mm": list(spacing),
                     "share": float(share), "shape": to_dict(cfg.shape), "finetune": finetune, "rounds": []}
    current = ckpt
    out.mkdir(parents=True, exist_ok=True)
    for r in range(1, rounds + 1):
        rdir = out / f"round{r}"
        seg = Segmenter.from_checkpoint(current, threshold=cfg.get("threshold"))
        stats = pseudo_label(seg, files, spacing, limits, rdir / "pseudo",
                             {"round": r, "model": str(current)})
        entry = {"round": r, "model": str(current), **stats}
        summary["rounds"].append(entry)
        log.info("round %d: %d of %d frames pass the shape check", r, stats["accepted"], stats["frames"])
        if stats["accepted"] < max(1, int(cfg.min_pseudo)):
            entry["stopped"] = f"{stats['accepted']} pseudo-labels < min_pseudo={cfg.min_pseudo}"
            break
        train(round_config(base, finetune, current, rdir / "pseudo", share, rdir / "run", ckpt.resolve().parent.parent),
              overrides=[])
        current = rdir / "run" / "checkpoints" / "last.ckpt"
        entry["trained"] = str(current)
    summary["model"] = str(current)
    write_json(out / "selftrain.json", summary)
    print(json.dumps({"model": summary["model"], "rounds": [{k: e.get(k) for k in ("round", "frames", "accepted")}
                                                            for e in summary["rounds"]]}))
    return summary
