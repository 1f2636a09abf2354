"""Unlabelled frames: masked-image pretraining and output-space adaptation (``data.unlabelled``).

A folder of frames with no masks (a dataset folder's ``images/`` or plain PNGs), decoded once,
checked and prepared as the network sees labelled frames: cropped to the imaging field
(``crop=auto``), normalised, resized (aspect kept); padding comes after augmentation, as for
:class:`advseg.data.datamodule.NeedleDataset`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from .crop import find_imaging_region
from .format import (
    INFO_FILE,
    DatasetError,
    frame_folder,
    is_colour,
    parse_info,
    read_png,
    refuse_evaluation_only,
)
from .letterbox import Letterbox, LetterboxParams
from .normalise import at_input_size, normalise
from .sampling import item_seed


def prepare_unlabelled(root: Path, letterbox: Letterbox, crop: str, normalisation: str = "minmax",
                       key: str = "data.root") -> list[tuple[np.ndarray, LetterboxParams]]:
    """Each frame of ``root`` resized for the network (float32, unpadded) with its letterbox parameters.

    The unreadable and colour frames are named together; a folder marked ``evaluation_only`` (an
    outlined reference) is refused: its pixels may carry the answer."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{key}={root}: no such folder")
    if (root / INFO_FILE).is_file():  # not even without its masks
        refuse_evaluation_only(root, key, parse_info(root / INFO_FILE))
    folder, files = frame_folder(root)
    if not files:
        raise DatasetError(folder, [f"{folder}: no PNG frames"], what=f"{key} folder")
    problems, frames = [], []
    for p in files:
        try:
            img = read_png(p)
        except ValueError as e:
            problems.append(str(e))
            continue
        if is_colour(img):
            problems.append(f"{p}: colour image; B-mode frames are grayscale")
            continue
        img = img if img.ndim == 2 else img[..., 0]
        if crop == "auto":
            img = find_imaging_region(img).crop(img)
        x = normalise(img, normalisation)
        lp = letterbox.params(x.shape)
        frames.append((np.ascontiguousarray(at_input_size(letterbox.resize(x, lp), normalisation),
                                            dtype=np.float32), lp))
    if problems:
        raise DatasetError(folder, problems, what=f"{key} folder")
    return frames


class UnlabelledFrames(Dataset):
    """Prepared unlabelled frames as ``{"image": 1xHxW float}``; the training augmentation per draw.

    Geometric transforms act as on labelled frames (an empty mask goes through with the image); keys
    ``epoch * len + index`` seed each draw's augmentation (:class:`advseg.data.datamodule.EpochSampler`).
    """

    def __init__(self, frames: list[tuple[np.ndarray, LetterboxParams]], augment=None, seed: int = 0):
        self.frames, self.augment, self.seed = frames, augment, int(seed)

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, key: int) -> dict[str, Any]:
        epoch, i = divmod(int(key), len(self.frames))
        img, p = self.frames[i]
        if self.augment is not None:
            self.augment.set_random_seed(item_seed(self.seed + 104729, epoch, i))
            img = self.augment(image=img, mask=np.zeros(img.shape, np.uint8))["image"]
        img = Letterbox.pad(np.ascontiguousarray(img, dtype=np.float32), p)
        return {"image": torch.from_numpy(img)[None]}
