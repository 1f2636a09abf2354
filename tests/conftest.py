import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


@pytest.fixture(scope="session")
def sim_dataset(tmp_path_factory):
    """A small simulated dataset (6 insertion sweeps x 6 frames, 128 x 128)."""
    from advseg.sim import SimConfig, simulate_dataset

    out = tmp_path_factory.mktemp("sim") / "ds"
    simulate_dataset(out, SimConfig(), n_sweeps=6, frames_per_sweep=6, image_size=(128, 128), seed=1)
    return out
