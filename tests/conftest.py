import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")
os.environ["HF_HUB_OFFLINE"] = "1"  # nothing is downloaded in tests
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


@pytest.fixture(scope="session")
def sim_dataset(tmp_path_factory):
    """A small simulated dataset (6 insertion sweeps x 6 frames, 128 x 128)."""
    from advseg.sim import SimConfig, simulate_dataset

    out = tmp_path_factory.mktemp("sim") / "ds"
    simulate_dataset(out, SimConfig(), n_sweeps=6, frames_per_sweep=6, image_size=(128, 128), seed=1)
    return out


def compose_cfg(config_name: str, overrides: list[str]):
    from hydra import compose, initialize_config_dir

    from advseg.config import CONFIG_DIR
    from advseg.jobs.schemas import register_schemas

    register_schemas()
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose(config_name, overrides=overrides)


def tiny_train_overrides(out, data_root) -> list[str]:
    """A small generator (3 M parameters) keeps each test checkpoint near 40 MB."""
    return [
        f"paths.output_dir={out}", f"data.root={data_root}", "data.simulate=null", "data.image_size=[64,64]",
        "data.batch_size=4", "generator=unet", "generator.encoder=mobilenet_v2",
        "generator.decoder_channels=[64,32,16,16,8]", "loss=dice_cl_adv",
        "loss.terms.contextual.vgg_weights=null", "loss.terms.contextual.layers=[relu1_2]",
        "trainer.enable_progress_bar=false", "trainer.accelerator=cpu", "seed=3",
    ]


@pytest.fixture(scope="session")
def tiny_run(sim_dataset, tmp_path_factory):
    """A run folder trained with debug=fast (one batch per phase)."""
    from advseg.training.run import train

    out = tmp_path_factory.mktemp("tiny_run")
    train(compose_cfg("train", tiny_train_overrides(out, sim_dataset) + ["debug=fast"]))
    return out


@pytest.fixture(scope="session")
def learned_run(tmp_path_factory):
    """A tiny model trained until it has learned its 9 training frames (4 sweeps x 3 frames, both modes, 64 x 64).

    Returns the run folder and its dataset. Dice + BCE at 3e-3, no augmentation, 16 epochs of 32
    frames: about 30 s on 2 cores.
    """
    from advseg.sim import SimConfig, simulate_dataset
    from advseg.training.run import train

    base = tmp_path_factory.mktemp("learned")
    ds = simulate_dataset(base / "ds", SimConfig(), n_sweeps=4, frames_per_sweep=3, image_size=(64, 64), seed=1,
                          mode="both")
    train(compose_cfg("train", tiny_train_overrides(base / "run", ds) + [
        "phases.supervised_epochs=16", "phases.adversarial_epochs=0", "augment=none", "loss=dice",
        "loss.terms.bce.weight=1.0", "data.epoch_samples=32", "optim.supervised.lr=3e-3", "logger=none"]))
    return base / "run", ds


TINY_ADV = ["generator.encoder=mobilenet_v2", "generator.decoder_channels=null"]


def tiny_suite(tmp_path, data_root, seeds=(0,)) -> dict:
    """A 3-row ablation suite (a baseline, an AdvSeg row, its lambda_Adv = 0 control) on tiny data."""
    return {
        "name": "tiny", "seeds": list(seeds), "baseline": "U-Net Dice",
        "test_data": {"root": str(data_root), "allow_train_frames": True},
        "common": [o for o in tiny_train_overrides(tmp_path, data_root) if not o.startswith(("paths.", "generator=", "loss="))]
        + ["debug=fast", "data.image_size=[64,64]", "data.num_workers=0", "generator.encoder_weights=null"],
        "runs": [{"name": "U-Net Dice", "experiment": "unet_dice", "overrides": ["phases.adversarial_epochs=0"]},
                 {"name": "AdvSeg tiny", "experiment": "advsegnet2", "overrides": list(TINY_ADV)},
                 {"name": "AdvSeg tiny control", "experiment": "advsegnet2",
                  "overrides": TINY_ADV + ["loss.terms.adversarial.weight=0"]}],
    }
