"""Domain-shift benchmark: one model per training-data recipe and seed, scored on data it never saw.

Recipes:
  quickstart     the quickstart experiment as measured here (both phases, its own data and epochs; smp's
                 default decoder and 16 frames per sweep, pinned in QUICKSTART)
  quickstart-light  the quickstart of commits 1fe5d87 to 852ae1f: half-width decoder ([128,64,32,16,8]) and 12
                 frames per sweep, Dice without BCE (pinned in LIGHT; benchmarks/demo.md)
  quickstart-bce the quickstart of 1eb4bba to 5065793: quickstart-light with Dice + BCE
  quickstart-d4  the quickstart as it now is: quickstart-bce on four encoder stages, a quarter-width decoder
                 ([32,16,8,8]) and the contextual loss on 4x-pooled masks (benchmarks/demo.md)
  quickstart-d4+dr  quickstart-d4 with augment=domain (the sim-to-real randomisation: gain, TGC, gamma, dynamic
                 range, speckle size, screen-capture look), chosen after rank.md found the real needle seen once
                 its frames' contrast is doubled (a screen: seed 0 only)
  quickstart-d4+clahe, +depthgain, +clahe+depthgain, +depthgain+neg, +thin  the input normalisation, a random
                 gain versus depth, both, the gain with mined real negatives, 18G-25G needles (see RECIPES)
  quickstart-d4+plain  quickstart-d4 with needles that cast almost no shadow and little comet tail, as on the
                 recording (sim.needle.shadow_factor=[0.85,1], sim.needle.reverb_ratio=[0,0.25])
  quickstart-d4+plain+faint+thin  +plain with thinner (18G-25G), fainter (-30..0 dB) needles and a dim tip
  quickstart-d4+plain+faint+thin+neg  the same frames with +neg's mined real negatives and batch Dice
  quickstart+real  the same with composites rendered like the real recording (speckle-sized PSF, gaps, 3 blends)
  quickstart+real+neg  the same, a quarter of every epoch real needle-free frames (the training sources'
                 train files, empty masks), drawn by hard-negative mining (data.mix mine: true), and
                 Dice pooled over the batch (loss.terms.dice.reduction=batch)
  quickstart+real+neg@192  the same at 192 x 192 px
  quickstart+real+rot+neg  the same with each composite's real tissue turned by -40..40 degrees
                 (sim.background.tissue_rotation_deg), so bright layers lie at needle-like angles
  quickstart+real+neg+faint  +neg with the composites' needle echo 30 dB to 0 dB below the simulated shaft's
                 (sim.background.needle_gain_db=[-30,0]; the default -10..+4 dB makes every composite needle
                 brighter than the real bright layers around it, so "the brightest line" sufficed)
  quickstart+real+neg+look  +neg with the look-alike head (loss.lookalike.weight=1): the aponeurosis masks
                 of dltrack_apache (composites on its frames and its mined negatives) as a second target
  sim            pure simulation, the paper's augmentation            } the older, cheaper budget:
  composite      half the sweeps composites on real backgrounds       } supervised phase only,
  composite+dr   composites + augment=domain                          } --epochs on --sweeps x --frames
  composite+dr+pt  the same, the generator initialised by scripts/pretrain.py on unlabelled frames
Training backgrounds exclude one source entirely (default: usgra_ccby, a Mindray scanner).
Test sets: (a) pure simulation, other seed; (b) composites on the held-out source only;
(c) real needle-free frames never used in training (held-out files of the training sources and
all of the held-out source), where any detected needle is a false positive (the false-needle share);
(d) the shared real recording (../shared/real): its raw frames scored against the filled reference
outlines of its outlined copy (advseg.data.importers.outlined), also with adapt=bn; (f) the frames of
(c) turned by -30 and +30 degrees, the false-needle share.

    python scripts/bench_domain.py [--seeds 0 1 2] [--recipes quickstart] [--hold-out usgra_ccby]
    python scripts/bench_domain.py --render      # rewrite benchmarks/domain.md from domain.json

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

BUDGET = "budget"  # recipes trained at the --epochs/--sweeps/--frames budget, supervised phase only
REALISTIC = ["sim.background.needle_psf=speckle", "sim.background.shaft_gaps=[0,3]",
             "sim.background.blend=[envelope,max,screen]"]
# The quickstart as these recipes were measured (U-Net/resnet18 with smp's default decoder, 40 x 16 frames): the
# quickstart itself moved to a lighter decoder and 12 frames per sweep (benchmarks/demo.md); pinned so that
# every seed of a row trains the same network on the same frames.
# Both without the quickstart's later BCE term (loss.terms.bce.weight, benchmarks/demo.md).
# The network and contextual loss of the quickstart until 5065793 (all five encoder stages, VGG19 on 2x-pooled masks).
FIVE_STAGES = ["generator.encoder_depth=5", "loss.terms.contextual.downsample=2"]
QUICKSTART = ["experiment=quickstart", *FIVE_STAGES, "generator.decoder_channels=null", "data.simulate.frames_per_sweep=16",
              "loss.terms.bce.weight=0.0"]
LIGHT_NETWORK = ["experiment=quickstart", *FIVE_STAGES, "generator.decoder_channels=[128,64,32,16,8]",
                 "data.simulate.frames_per_sweep=12"]
LIGHT = [*LIGHT_NETWORK, "loss.terms.bce.weight=0.0"]
# The quickstart as it now is: quickstart-bce's frames and losses on four encoder stages, a quarter-width decoder
# and the contextual loss on 4x-pooled masks.
D4 = ["experiment=quickstart", "generator.encoder_depth=4", "generator.decoder_channels=[32,16,8,8]",
      "loss.terms.contextual.downsample=4", "data.simulate.frames_per_sweep=12", "loss.terms.bce.weight=1.0"]
# The composite needle made more like the recording's (benchmarks/domain.md): almost no shadow or comet tail (PLAIN),
# and also thinner, fainter and with a dim tip (LIKE_REAL)
PLAIN = ["sim.needle.shadow_factor=[0.85,1.0]", "sim.needle.reverb_ratio=[0.0,0.25]"]
LIKE_REAL = [*PLAIN, "sim.background.needle_gain_db=[-30,0]", "sim.needle.gauge=[18,25]", "sim.needle.tip_amplitude=[5.0,20.0]"]
RECIPES = {
    "quickstart": QUICKSTART,
    "quickstart-light": LIGHT,  # its own data folder: sim.yaml's data.root names the frames per sweep
    "quickstart-bce": [*LIGHT_NETWORK, "loss.terms.bce.weight=1.0"],  # quickstart-light's network and frames
    "quickstart-d4": D4,
    # quickstart-d4 with the sim-to-real intensity randomisation (augment=domain): the real needle is seen by these
    # models only at twice its recorded contrast (benchmarks/rank.md), so train over a range of scanner settings
    "quickstart-d4+dr": [*D4, "augment=domain"],
    # quickstart-d4 with CLAHE after the resize (data.normalisation=clahe, OpenCV's usual clip 2 and 8 x 8 tiles):
    # a structure judged against its own neighbourhood, not against the frame's brightest echo (rank.md's
    # finding that the real needle sits below the frame's top tenth after min-max)
    "quickstart-d4+clahe": [*D4, "data.normalisation=clahe"],
    # quickstart-d4 with a random display gain versus depth (augment=depth_gain): a needle dimmed together with
    # the tissue around it, below bright layers at other depths; the labels stay visible, unlike +faint's
    "quickstart-d4+depthgain": [*D4, "augment=depth_gain"],
    # both: each moved the real needle's threshold-free score on its own seed-0 screen (rank: touched frames with
    # clahe, pixel AUC with depth_gain), neither enough
    "quickstart-d4+clahe+depthgain": [*D4, "data.normalisation=clahe", "augment=depth_gain"],
    # the depth gain with +neg's mined real negatives (the one change that brought false needles under 0.10): the
    # depth-gain screen ranked the real needle above the background but lifted the real tissue lines with it
    "quickstart-d4+depthgain+neg": [*D4, "augment=depth_gain", "loss.terms.dice.reduction=batch"],
    # quickstart-d4 with needles from 18G to 25G (1.27-0.51 mm; the default 18-22G) in both the simulated and the
    # composite frames, simulated into its own folder: the real shaft's echo is about 1 px at 128 px
    "quickstart-d4+thin": [*D4, "sim.needle.gauge=[18,25]",
                           "data.root=${paths.data_dir}/quickstart-d4-thin-seed${data.simulate.seed}"],
    # quickstart-d4 with needles that cast almost no shadow and little comet tail (shadow factor 0.85-1 instead of
    # 0.3-0.7, reverberation ratio 0-0.25 instead of 0.3-0.6), simulated and composite frames, its own folder: on the
    # recording the tissue under the real shaft is unshadowed and has no tail, while the bright oblique interface
    # the models mark has a dark band beneath it
    "quickstart-d4+plain": [*D4, *PLAIN, "data.root=${paths.data_dir}/quickstart-d4-plain-seed${data.simulate.seed}"],
    # +plain with every other way the composites' needle differs from the real one at 128 px at once: thinner
    # (+thin's 18G-25G), fainter (+faint's -30..0 dB) and without the bright bulb at the tip (tip echo 5-20
    # instead of 20-50): each alone left (d) at 0; at 128 px the composites show a thick glowing rod, the recording
    # a faint thin line
    "quickstart-d4+plain+faint+thin": [*D4, *LIKE_REAL,
                                       "data.root=${paths.data_dir}/quickstart-d4-plain-faint-thin-seed${data.simulate.seed}"],
    # the same frames with +neg's mined real needle-free frames and batch Dice: rank.md found +plain+faint+thin
    # lifting the real shaft to the threshold at a gain of 1.4 together with the real tissue lines, which the mined
    # negatives are the one measured way to lower
    "quickstart-d4+plain+faint+thin+neg": [*D4, *LIKE_REAL, "loss.terms.dice.reduction=batch",
                                           "data.root=${paths.data_dir}/quickstart-d4-plain-faint-thin-seed${data.simulate.seed}"],
    # the quickstart with realistic composites (benchmarks/realism.md), simulated into its own folder
    "quickstart+real": [*QUICKSTART, *REALISTIC,
                        "data.root=${paths.data_dir}/quickstart-real-seed${data.simulate.seed}"],
    # + a quarter of each epoch mined real needle-free frames (main() adds the data.mix), with Dice pooled
    # over the batch: per-image Dice made an empty mask the cheapest answer (seed 0 at 9d1c39e: validation
    # IoU 0.000 from epoch 3 on, the loss flat at 0.588, the share of frames with a needle)
    "quickstart+real+neg": [*QUICKSTART, *REALISTIC,  # the same simulated folder as quickstart+real
                            "data.root=${paths.data_dir}/quickstart-real-seed${data.simulate.seed}",
                            "loss.terms.dice.reduction=batch"],
    # the same at 192 px (a 1.3 mm needle is about 1 px at 128 px on the recording); the contextual loss pools
    # by 3 so VGG sees the same 64 x 64 grid (its cost grows with the square of the positions)
    "quickstart+real+neg@192": [*QUICKSTART, *REALISTIC,
                                "data.root=${paths.data_dir}/quickstart-real-192px-seed${data.simulate.seed}",
                                "loss.terms.dice.reduction=batch", "data.image_size=[192,192]",
                                "data.simulate.image_size=[192,192]", "loss.terms.contextual.downsample=3"],
    # + the composites' tissue turned by up to 40 degrees either way: real bright layers at needle-like angles
    # as negatives (the +neg model finds a needle on 0.52 of (f)'s turned frames, on 0.095 of them unturned)
    "quickstart+real+rot+neg": [*QUICKSTART, *REALISTIC, "sim.background.tissue_rotation_deg=[-40,40]",
                                "data.root=${paths.data_dir}/quickstart-real-rot-seed${data.simulate.seed}",
                                "loss.terms.dice.reduction=batch"],
    # + faint needles: composite needles 94 grey levels over the frame's median (their 90th percentile inside the
    # mask, 128 px) against 52 on the recording's labelled first part, so the real bright layers are brighter
    "quickstart+real+neg+faint": [*QUICKSTART, *REALISTIC, "sim.background.needle_gain_db=[-30,0]",
                                  "data.root=${paths.data_dir}/quickstart-real-faint-seed${data.simulate.seed}",
                                  "loss.terms.dice.reduction=batch"],
    # + a second head marking the real aponeuroses (lookalikes/): the same frames as +neg (the look-alike masks
    # draw no random numbers), simulated into a folder of its own because the older folders have no lookalikes/
    "quickstart+real+neg+look": [*QUICKSTART, *REALISTIC,
                                 "data.root=${paths.data_dir}/quickstart-real-look-seed${data.simulate.seed}",
                                 "loss.terms.dice.reduction=batch", "loss.lookalike.weight=1.0"],
    "sim": ["data.simulate.composite_fraction=0.0", "augment=paper"],
    "composite": ["data.simulate.composite_fraction=0.5", "augment=paper"],
    "composite+dr": ["data.simulate.composite_fraction=0.5", "augment=domain"],
    "composite+dr+pt": ["data.simulate.composite_fraction=0.5", "augment=domain"],
}
TURNS = (-30.0, 30.0)  # (f): (c)'s frames turned so that their level layers lie at needle-like angles
METRICS = ("iou", "tip_error_mm", "recall", "precision", "axis_found")
REAL = ROOT.parent / "shared" / "real"


def shared_args(ap: argparse.ArgumentParser, render: bool = True) -> None:
    """The options every real-recording benchmark takes: held-out source, work and output folders, the recording."""
    ap.add_argument("--hold-out", default="usgra_ccby")
    ap.add_argument("--work", type=Path, default=ROOT / "outputs" / "bench_domain")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks")
    ap.add_argument("--real", type=Path, default=REAL, help="folder with the shared real recording's two copies")
    if render:
        ap.add_argument("--render", action="store_true", help="only rewrite the md from the json")


def _sources_list(sources: list[str]) -> str:
    return "[" + ",".join(sources) + "]"


def recipe_size(recipe: str, budget_size: int) -> int:
    """The frame size a recipe trains at: ``@<px>`` in its name, else 128 for the quickstart recipes."""
    if "@" in recipe:
        return int(recipe.rsplit("@", 1)[1])
    return 128 if recipe.startswith("quickstart") else budget_size


def build_test_sets(work: Path, train_sources: list[str], held: str, size: int, real: Path) -> dict[str, Path]:
    """(a) simulation, (b) composites on the held-out source, (c) real needle-free frames (empty masks),
    (d) the real recording with its reference outlines. (a) and (b) are rendered at ``size`` (their folders
    name it when it is not 128); (c) and (d) are real frames at their own size."""
    from advseg.data.importers.outlined import import_outlined
    from advseg.sim import SimConfig, simulate_spec
    from advseg.sim.backgrounds import library_sources

    spec = {"n_sweeps": 6, "frames_per_sweep": 10, "image_size": [size, size], "seed": 5000, "mode": "insertion"}
    px = "" if size == 128 else f"-{size}px"
    sets = {"a_sim": work / f"test_a_sim{px}", "b_heldout_source": work / f"test_b_{held}{px}",
            "c_real_needle_free": work / "test_c_real", "d_real_needle": work / "test_d_real_needle"}
    if not (sets["d_real_needle"] / "dataset.json").exists():
        import_outlined(real / "clarius_needle_outlined.mp4", real / "clarius_needle_raw.mp4", sets["d_real_needle"])
    if not (sets["a_sim"] / "dataset.json").exists():
        simulate_spec(sets["a_sim"], SimConfig(), {**spec, "composite_fraction": 0.0})
    if not (sets["b_heldout_source"] / "dataset.json").exists():
        sim = SimConfig()
        sim.background.sources, sim.background.split = [held], "all"
        sim.background.no_needle_fraction = 0.0
        simulate_spec(sets["b_heldout_source"], sim, {**spec, "composite_fraction": 1.0})
    meta = library_sources()
    needle_free_folder(sets["c_real_needle_free"], "real needle-free frames",
                       {src: meta[src]["held_out"] if src != held else meta[src]["train"] + meta[src]["held_out"]
                        for src in train_sources + [held]})
    sets["f_turned_needle_free"] = turned_folder(sets["c_real_needle_free"], work / "test_f_real_turned")
    return sets


def turned_folder(src: Path, out: Path, angles: tuple[float, ...] = TURNS) -> Path:
    """(f): each frame of the needle-free folder ``src`` turned by each angle about its centre, cropped to the
    largest window of its aspect that lies inside the frame (no padded corners), with empty masks."""
    from advseg.sim.composite import sample_turned, turned_window

    if not (out / "dataset.json").exists():
        (out / "images").mkdir(parents=True, exist_ok=True)
        (out / "masks").mkdir(exist_ok=True)
        for f in sorted((src / "images").glob("*.png")):
            img = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
            for a in angles:
                rng = np.random.default_rng(0)  # the window is as large as fits, so its place barely varies
                (_, _, h, w), m = turned_window(img.shape, rng, 1.0, img.shape[1] / img.shape[0], a)
                turned = sample_turned(img, m, (h, w))
                cv2.imwrite(str(out / "images" / f"{f.stem}_turned{a:+.0f}.png"), turned)
                cv2.imwrite(str(out / "masks" / f"{f.stem}_turned{a:+.0f}.png"), np.zeros_like(turned))
        info = json.loads((src / "dataset.json").read_text())
        (out / "dataset.json").write_text(json.dumps({**info, "name": f"{info['name']}, turned by {list(angles)} deg"}))
    return out


def needle_free_folder(out: Path, name: str, picks: dict[str, list[str]]) -> Path:
    """A dataset folder of background-library frames (``picks``: source -> file names) with empty masks; a
    source's ``masks/`` (real bright lines) become the frames' ``lookalikes/``, added where they are missing."""
    from advseg.sim.backgrounds import LIBRARY

    for src, names in picks.items():
        for n in names:
            look, dest = LIBRARY / src / "masks" / n, out / "lookalikes" / f"{src}__{Path(n).stem}.png"
            if look.is_file() and not dest.exists():
                dest.parent.mkdir(parents=True, exist_ok=True)
                mask = cv2.imread(str(look), cv2.IMREAD_GRAYSCALE)
                cv2.imwrite(str(dest), ((mask > 0) * 255).astype(np.uint8))
    if not (out / "dataset.json").exists():
        (out / "images").mkdir(parents=True, exist_ok=True)
        (out / "masks").mkdir(exist_ok=True)
        for src, names in picks.items():
            for n in names:
                img = cv2.imread(str(LIBRARY / src / "images" / n), cv2.IMREAD_GRAYSCALE)
                stem = f"{src}__{Path(n).stem}"
                cv2.imwrite(str(out / "images" / f"{stem}.png"), img)
                cv2.imwrite(str(out / "masks" / f"{stem}.png"), np.zeros_like(img))
        # Spacing is unpublished: 40 mm over ~500 rows, so the detector's mm thresholds are plausible.
        (out / "dataset.json").write_text(json.dumps({"name": name, "pixel_spacing_mm": [0.08, 0.08]}))
    return out


def negatives_folder(work: Path, train_sources: list[str]) -> Path:
    """Real needle-free training frames: the training sources' train files with empty masks (never in (c))."""
    from advseg.sim.backgrounds import library_sources

    meta = library_sources()
    return needle_free_folder(work / "train_negatives", "real needle-free training frames",
                              {src: meta[src]["train"] for src in train_sources})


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


def recipe_overrides(recipe: str, seed: int, work: Path, train_sources: list[str],
                     mix: tuple[str, ...] = ()) -> list[str]:
    """``train.py`` overrides of a quickstart-budget recipe for one seed (training sources only, no logger);
    ``mix``: more ``data.mix`` entries (``{root:DIR,share:S}``) beside the recipe's own."""
    entries = list(mix)
    if "+neg" in recipe.split("@")[0]:
        entries.insert(0, f"{{root:{negatives_folder(work, train_sources)},share:0.25,mine:true}}")
    extra = [f"data.mix=[{','.join(entries)}]"] if entries else []
    return [*RECIPES[recipe], f"seed={seed}", f"data.simulate.seed={seed}",
            f"sim.background.sources={_sources_list(train_sources)}", "sim.background.split=train",
            f"paths.data_dir={work / 'data'}", "logger=none", "trainer.enable_progress_bar=false", *extra]


def run(cmd: list[str], log: Path) -> float:
    t0 = time.time()
    with log.open("w") as f:
        proc = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, cwd=ROOT,
                              env={**__import__("os").environ, "NO_ALBUMENTATIONS_UPDATE": "1"})
    if proc.returncode:
        raise RuntimeError(f"{' '.join(cmd)} failed (rc {proc.returncode}); see {log}")
    return time.time() - t0


def score(ckpt: Path, data: Path, out: Path, adapt: str = "none", **options) -> dict:
    """``metrics.json`` of ``ckpt`` on ``data`` (reused when ``out`` has one); ``options``: more EvalRequest fields."""
    from advseg.evaluation import EvalRequest, evaluate

    if (out / "metrics.json").exists() and (not options.get("shape_gate") or _has_column(out / "per_image.csv", "shape_ok")):
        return json.loads((out / "metrics.json").read_text())
    return evaluate(EvalRequest(data, out, ckpt_path=ckpt, n_overlays=4, adapt=adapt, **options))


def _has_column(csv_file: Path, name: str) -> bool:
    with csv_file.open() as f:
        return name in f.readline().strip().split(",")


def kept_row(row: dict | None, ckpt: Path, trained: bool, eval_dirs: list[Path]) -> dict | None:
    """The earlier json ``row`` of a (recipe, seed) when nothing of it would be produced anew: the same
    checkpoint, not trained now, every set's ``metrics.json`` already there. It keeps the commit, CPU and
    training time that produced it; ``None`` when the row must be made again."""
    if trained or row is None or row.get("ckpt") != str(ckpt):
        return None
    return row if all((d / "metrics.json").exists() for d in eval_dirs) else None


TRAINING = ("train_wall_s", "trained_at", "trained_on")


def recorded_training(row: dict) -> dict:
    """Who trained a json row's checkpoint, as the row records it; an older row without ``trained_at`` was
    trained by the run that wrote it when it has a training time, else elsewhere (unknown, not guessed)."""
    if "trained_at" in row:
        return {k: row.get(k) for k in TRAINING}
    if row.get("train_wall_s") is None:
        return dict.fromkeys(TRAINING)
    return {"train_wall_s": row["train_wall_s"], "trained_at": row.get("commit"),
            "trained_on": (row.get("hardware") or {}).get("processor")}


def training_of(row: dict | None, ckpt: Path, wall: float | None, commit: str, cpu: str) -> dict:
    """Who trained ``ckpt``: now (``wall`` seconds at ``commit`` on ``cpu``), or the earlier json ``row`` of the
    same checkpoint (its time, commit and CPU kept when only its scores are made anew); unknown otherwise."""
    if wall is not None:
        return {"train_wall_s": wall, "trained_at": commit, "trained_on": cpu}
    if row is None or row.get("ckpt") != str(ckpt):
        return dict.fromkeys(TRAINING)
    return recorded_training(row)


def recipe_hash(run_dir: Path) -> str:
    """The run's config hash without its seeds: one value for every seed of a recipe."""
    import yaml

    from advseg.training.runkey import config_hash

    cfg = yaml.safe_load((run_dir / "config.yaml").read_text())
    cfg.pop("seed", None)
    data = cfg.get("data") or {}
    for key in ("seed", "root", "splits_out"):  # the seed, and the folders named after it
        data.pop(key, None)
    (data.get("simulate") or {}).pop("seed", None)
    return config_hash(cfg)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--epochs", type=int, default=8)
    ap.add_argument("--pretrain-epochs", type=int, default=15)
    ap.add_argument("--sweeps", type=int, default=24)
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--recipes", nargs="+", default=list(RECIPES))
    shared_args(ap)
    ap.add_argument("--merge", action="store_true",
                    help="keep the other recipes' rows of the existing domain.json (each row names its commit and CPU)")
    args = ap.parse_args()
    unknown = [r for r in args.recipes if r not in RECIPES]
    if unknown:
        ap.error(f"--recipes: unknown {unknown}; choose from {list(RECIPES)}")
    if args.render:
        write_markdown(json.loads((args.out / "domain.json").read_text()), args.out)
        return
    missing = [n for n in ("clarius_needle_outlined.mp4", "clarius_needle_raw.mp4") if not (args.real / n).is_file()]
    if missing:
        ap.error(f"--real {args.real}: missing {', '.join(missing)} (the shared real recording)")

    from advseg.sim.backgrounds import library_sources
    from advseg.provenance import git_commit, hardware

    train_sources = [s for s in library_sources() if s != args.hold_out]
    work = args.work
    work.mkdir(parents=True, exist_ok=True)
    py = sys.executable
    results: dict = {"recipes": {}, "train_sources": train_sources, "held_out_source": args.hold_out,
                     "seeds": args.seeds, "epochs": args.epochs, "commit": git_commit(ignore=("benchmarks/",)), "hardware": hardware(),
                     "test_sets": {}}
    old = json.loads((args.out / "domain.json").read_text()) if (args.out / "domain.json").is_file() else None
    # a row whose checkpoint and scores are all reused keeps the commit, CPU and time that produced them
    previous = {(recipe, r["seed"]): {"commit": old["commit"], "hardware": old["hardware"], **r}
                for recipe, rows in (old or {}).get("recipes", {}).items() for r in rows}
    if args.merge and old:
        for recipe, rows in old["recipes"].items():
            if recipe not in args.recipes:
                results["recipes"][recipe] = [previous[(recipe, r["seed"])] for r in rows]
    for recipe in args.recipes:
        sets = build_test_sets(work, train_sources, args.hold_out, recipe_size(recipe, args.size), args.real)
        results["test_sets"][recipe] = {k: str(v) for k, v in sets.items()}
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
            budget = [] if recipe.startswith("quickstart") else [
                *QUICKSTART, "loss=dice_cl", f"phases.supervised_epochs={args.epochs}",
                "phases.adversarial_epochs=0", f"data.simulate.n_sweeps={args.sweeps}",
                f"data.simulate.frames_per_sweep={args.frames}", f"data.simulate.image_size=[{args.size},{args.size}]",
                f"data.image_size=[{args.size},{args.size}]"]
            if not (run_dir / "checkpoints" / "best.ckpt").exists():
                wall = run([py, "scripts/train.py", *budget, *recipe_overrides(recipe, seed, work, train_sources),
                            f"paths.output_dir={run_dir}", *extra], work / f"{recipe}-seed{seed}.log")
            ckpt = run_dir / "checkpoints" / "best.ckpt"
            kept = kept_row(previous.get((recipe, seed)), ckpt, wall is not None,
                            [run_dir / f"eval_{n}" for n in [*sets, "d_real_needle_bn"]])
            if kept is not None:
                per_seed.append(kept)
                print(json.dumps({"recipe": recipe, "seed": seed, "reused": kept["commit"]}), flush=True)
                continue
            scores = {name: score(ckpt, root, run_dir / f"eval_{name}") for name, root in sets.items()}
            scores["d_real_needle_bn"] = score(ckpt, sets["d_real_needle"], run_dir / "eval_d_real_needle_bn", "bn")
            row = {"seed": seed, "ckpt": str(ckpt), "config_hash": recipe_hash(run_dir),
                   **training_of(previous.get((recipe, seed)), ckpt, wall, results["commit"],
                                 results["hardware"].get("processor", "?")),
                   "commit": results["commit"], "hardware": results["hardware"]}
            for name, s in scores.items():
                row[name] = {m: s[m]["mean"] for m in METRICS}
                row[name]["false_needle_share"] = s["false_positive_frames"] / max(s["n_frames"], 1)
                row[name]["n_frames"] = s["n_frames"]
            per_seed.append(row)
            print(json.dumps({"recipe": recipe, **row}), flush=True)
        results["recipes"][recipe] = merged_seeds(per_seed, (old or {}).get("recipes", {}).get(recipe, []), previous,
                                                  recipe) if args.merge else per_seed
        write_markdown(results, args.out)


def merged_seeds(rows: list[dict], old_rows: list[dict], previous: dict, recipe: str) -> list[dict]:
    """``rows`` of this run and, for ``--merge``, the recipe's earlier rows of the seeds it did not run (each
    with its own commit and CPU), by seed: running seeds 1 and 2 of a recipe keeps its seed 0."""
    ran = {r["seed"] for r in rows}
    kept = [previous[(recipe, r["seed"])] for r in old_rows if r["seed"] not in ran]
    return sorted(kept + rows, key=lambda r: r["seed"])


def _short(commit: str | None) -> str:
    return f"`{commit[:7]}`" if commit else "-"


def _ms(values: list[float]) -> str:
    v = np.array([x for x in values if x is not None and np.isfinite(x)], float)
    if not len(v):
        return "n/a"
    return f"{v.mean():.3f} +- {v.std(ddof=1) if len(v) > 1 else 0.0:.3f}"


def seeds_of(results: dict) -> list[int]:
    """Every seed with a row, over all recipes (a --merge run's own --seeds may be fewer)."""
    return sorted({int(r["seed"]) for rows in results["recipes"].values() for r in rows})


def write_markdown(results: dict, out: Path) -> None:
    """``domain.md`` (generated part + the kept commentary) and ``domain.json``, written whole."""
    from advseg.report.benchmark import md_table, write_report
    from advseg.provenance import describe_hardware

    held = results["held_out_source"]
    lines = [
        "# Domain-shift benchmark",
        "",
        f"Produced by `python scripts/bench_domain.py` at commit `{results['commit']}` on "
        f"{describe_hardware(results['hardware'])}; rows kept from an earlier run (`--merge`) name their own commit "
        f"and CPU in the per-seed table. Seeds {seeds_of(results)} (model, split and data seed; the per-seed "
        "table lists each recipe's); "
        f"mean +- std over seeds; best checkpoint by validation IoU. The `quickstart` recipes are the quickstart "
        "experiment with smp's default decoder and 40 x 16 frames (`QUICKSTART` in the script), except "
        "`quickstart-light` (`LIGHT`: half-width decoder, 40 x 12 frames, [demo.md](demo.md); the quickstart until "
        "`852ae1f`), `quickstart-bce` (the same with Dice + BCE, the quickstart until `5065793`) and `quickstart-d4` "
        "(the quickstart as it now is: four encoder stages, decoder [32,16,8,8], contextual loss on 4x-pooled masks), "
        f"with their changes; `sim` and `composite*` are the older budget ({results['epochs']} supervised epochs, "
        "no adversarial phase).",
        "",
        f"Training backgrounds: {', '.join(results['train_sources'])} (their `train` files). Held out entirely: "
        f"**{held}**.",
        "",
        "- (a) pure simulation, scenes of another seed;",
        f"- (b) composites on **{held}** backgrounds only (a scanner no model saw); (a) and (b) are rendered at "
        "the recipe's frame size (`@192`: the same scenes at 192 x 192 px);",
        "- (c) = the issue's (e): real needle-free frames never used in training; the share of frames where a "
        "needle is found (false needles);",
        "- (d) the shared real recording (`../shared/real`, Clarius, in-plane insertion): its raw frames against "
        "the filled reference outlines of its outlined copy (another network's output, a rough reference), every "
        "outlined frame; `axis` is the share whose fitted needle lies within 3 degrees and 2 mm of the "
        "reference's axis; `+bn` re-estimates the batch-norm statistics on 64 of the recording's frames "
        "(`adapt=bn`);",
        f"- (f) (c)'s frames turned by {' and '.join(f'{a:+.0f}' for a in TURNS)} degrees (cropped inside the frame): "
        "their level bright layers at needle-like angles; the false-needle share.",
        "",
    ]
    header = ["recipe", "config hash", "(a) IoU", "(b) IoU", "(b) tip error (mm)", "(c)/(e) false-needle share",
              "(d) IoU", "(d) recall", "(d) precision", "(d) axis", "(d)+bn IoU", "(d)+bn axis", "(f) false-needle share, turned"]
    cols = [("a_sim", "iou"), ("b_heldout_source", "iou"), ("b_heldout_source", "tip_error_mm"),
            ("c_real_needle_free", "false_needle_share"), ("d_real_needle", "iou"), ("d_real_needle", "recall"),
            ("d_real_needle", "precision"), ("d_real_needle", "axis_found"), ("d_real_needle_bn", "iou"),
            ("d_real_needle_bn", "axis_found"), ("f_turned_needle_free", "false_needle_share")]

    def cell(rows: list[dict], k: str, m: str) -> str:
        return _ms([r[k][m] if k in r else None for r in rows])

    table, per_seed = [], []
    for recipe, rows in results["recipes"].items():
        hashes = sorted({r.get("config_hash", "?") for r in rows})
        table.append([recipe, ", ".join(f"`{h}`" for h in hashes)] + [cell(rows, k, m) for k, m in cols])
        per_seed += [[recipe, r["seed"], f"`{r.get('commit', results['commit'])[:7]}`",
                      _short(recorded_training(r)["trained_at"]),
                      r.get("hardware", results["hardware"]).get("processor", "?")]
                     + [cell([r], k, m).split(" ")[0] for k, m in cols] for r in rows]
    lines += md_table(header, table)
    lines += ["", "Targets (issue #26): (d) IoU >= 0.3 and axis >= 0.8 out of the box; (c)/(e) <= 0.10; "
              "(b) >= 0.6; (a) within 0.05 of the `sim` recipe.", "", "Per seed:", ""]
    lines += md_table(["recipe", "seed", "scored at", "trained at", "CPU"] + header[2:], per_seed)
    n_d = {r.get("d_real_needle", {}).get("n_frames") for rows in results["recipes"].values() for r in rows}
    lines += ["", f"(d) frames scored: {', '.join(str(n) for n in sorted(v for v in n_d if v))}. Checkpoints and "
              "each set's `per_image.csv` and overlays under `outputs/bench_domain/<recipe>-seed<k>/`; the numbers "
              "per seed in `benchmarks/domain.json`."]
    write_report(out, "domain", "\n".join(lines), results)


if __name__ == "__main__":
    main()
