"""Rebuild the vendored background library ``advseg/assets/backgrounds/`` from ``../shared/backgrounds/``.

Maintainer tool, run once when the library changes (it needs the shared folder, which users and
CI do not have). It takes a seeded subset of each source, converts colour PNGs to grayscale
(ITU-R 601 luma, as OpenCV does), keeps each source's licence file and attribution next to its
images, and writes ``sources.json`` with each source's train / held-out file lists.

    python scripts/vendor_backgrounds.py [--src ../shared/backgrounds] [--dst advseg/assets/backgrounds]
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import cv2
import numpy as np

# source -> (image folder, hard-negative mask folder or None, how many, held-out share, licence, attribution)
SOURCES = {
    "timtrack_cc0": dict(
        images="images", masks=None, n=85, held_out=0.2, licence="CC0-1.0",
        scanner="GE Logiq E9, linear", content="vastus lateralis (d1_*), gastrocnemius lateralis (d2_*, screen captures)",
        attribution="github.com/timvanderzee/ultrasound-automated-algorithm, 'Example images/raw/TimTrack paper/"
                    "dataset 1, 2'; investigator Tim van der Zee. CC0-1.0: no rights reserved."),
    "usgra_ccby": dict(
        images="images", masks=None, n=95, held_out=0.0, extra_held_out="test/images", n_extra=40, licence="CC-BY-4.0",
        scanner="Mindray TE7, L14-6Ns linear", content="regional-anaesthesia sites (interscalene, axillary, elbow, "
                                                        "femoral, popliteal)",
        attribution="github.com/tmkand/usgra-seg, dataset/ (T. M. K., 2025), licensed CC BY 4.0. Converted to "
                    "grayscale PNG and subsampled by AdvSeg; the nerve/vessel masks are not included."),
    "dltrack_apache": dict(
        images="images", masks="aponeurosis_masks", n=100, held_out=0.2, licence="Apache-2.0",
        scanner="several (screen captures with UI margins)", content="lower-limb muscle; the masks mark the bright "
                                                                       "aponeurosis lines (hard negatives)",
        attribution="github.com/njcronin/DL_Track, apo_images/, apo_masks/ (Cronin et al., DL_Track, arXiv "
                    "2009.04790), Apache License 2.0. Subsampled by AdvSeg; images unchanged."),
}


def _gray(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img.ndim == 3:
        img = cv2.cvtColor(img[..., :3], cv2.COLOR_BGR2GRAY)
    return img


def build(src: Path, dst: Path, seed: int = 0) -> dict:
    if dst.exists():
        shutil.rmtree(dst)
    dst.mkdir(parents=True)
    rng = np.random.default_rng(seed)
    index = {}
    for name, spec in SOURCES.items():
        files = sorted((src / name / spec["images"]).glob("*.png"))
        pick = sorted(rng.choice(len(files), size=min(spec["n"], len(files)), replace=False))
        chosen = [files[i] for i in pick]
        n_held = int(round(spec["held_out"] * len(chosen)))
        held = set(f.name for f in (chosen[i] for i in rng.choice(len(chosen), size=n_held, replace=False)))
        out_img = dst / name / "images"
        out_img.mkdir(parents=True)
        entries = {"train": [], "held_out": []}
        for f in chosen:
            cv2.imwrite(str(out_img / f.name), _gray(f), [cv2.IMWRITE_PNG_COMPRESSION, 9])
            entries["held_out" if f.name in held else "train"].append(f.name)
            if spec["masks"]:
                (dst / name / "masks").mkdir(exist_ok=True)
                m = _gray(src / name / spec["masks"] / f.name)
                cv2.imwrite(str(dst / name / "masks" / f.name), ((m > 0) * 255).astype(np.uint8),
                            [cv2.IMWRITE_PNG_COMPRESSION, 9])
        for f in sorted((src / name / spec.get("extra_held_out", "-")).glob("*.png"))[: spec.get("n_extra", 0)]:
            out = f"test_{f.name}"
            cv2.imwrite(str(out_img / out), _gray(f), [cv2.IMWRITE_PNG_COMPRESSION, 9])
            entries["held_out"].append(out)
        shutil.copy(src / name / "LICENSE", dst / name / "LICENSE")
        (dst / name / "ATTRIBUTION.md").write_text(
            f"# {name}\n\n{spec['attribution']}\n\nScanner / probe: {spec['scanner']}. Content: {spec['content']}.\n"
            f"Licence: {spec['licence']} (see LICENSE in this folder). No image shows a needle.\n")
        index[name] = {"licence": spec["licence"], "scanner": spec["scanner"], "content": spec["content"],
                       "hard_negative_masks": bool(spec["masks"]), "train": sorted(entries["train"]),
                       "held_out": sorted(entries["held_out"])}
    (dst / "sources.json").write_text(json.dumps(index, indent=1) + "\n")
    return index


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "backgrounds")
    ap.add_argument("--dst", type=Path, default=Path(__file__).resolve().parents[1] / "advseg" / "assets" / "backgrounds")
    args = ap.parse_args()
    index = build(args.src, args.dst)
    size = sum(p.stat().st_size for p in args.dst.rglob("*") if p.is_file())
    for name, e in index.items():
        print(f"{name}: {len(e['train'])} train, {len(e['held_out'])} held out")
    print(f"{args.dst}: {size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
