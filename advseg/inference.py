"""Frame-by-frame inference: a trained generator with its run's pre-processing, at native resolution."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

from .checkpoint import load_state_into, load_training_checkpoint
from .data.crop import CROP_MODES, CropBox, find_imaging_region
from .data.datamodule import normalise
from .data.letterbox import Letterbox, LetterboxParams
from .models import build_generator


@dataclass
class Prediction:
    prob: np.ndarray  # float32, native grid
    mask: np.ndarray  # bool, native grid
    pre_ms: float
    net_ms: float
    post_ms: float
    crop: CropBox  # the part of the frame the network saw (the whole frame without crop=auto)


class Segmenter:
    """[Crop to the imaging field] -> normalise -> letterbox -> generator -> sigmoid -> back to the
    native grid -> threshold. With ``crop="auto"`` the result is placed back into the full frame."""

    def __init__(self, generator: nn.Module, letterbox: Letterbox, normalisation: str = "minmax",
                 threshold: float = 0.5, device: str = "cpu", crop: str = "none"):
        if crop not in CROP_MODES:
            raise ValueError(f"crop={crop!r}: must be one of {list(CROP_MODES)}")
        self.generator = generator.to(device).eval()
        self.letterbox, self.normalisation, self.threshold = letterbox, normalisation, float(threshold)
        self.crop = crop
        self.device = torch.device(device)

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str = "cpu", threshold: float | None = None,
                        crop: str | None = None) -> Segmenter:
        """Rebuild the generator and its pre-processing from an AdvSeg training checkpoint (``crop``: the run's by default)."""
        ckpt = load_training_checkpoint(path)
        hp = ckpt["hyper_parameters"]
        gen_cfg = dict(hp["generator"], encoder_weights=None, init=None)  # the checkpoint holds the weights
        generator = build_generator(**gen_cfg)
        state = {k[len("generator."):]: v for k, v in ckpt["state_dict"].items() if k.startswith("generator.")}
        load_state_into(generator, state, "ckpt_path", path)
        pre = hp.get("preprocess") or {}
        size = pre.get("image_size")
        lb = Letterbox(tuple(size) if size else None, int(pre.get("multiple", 32)))
        thr = threshold if threshold is not None else (hp.get("val") or {}).get("threshold", 0.5)
        return cls(generator, lb, pre.get("normalisation", "minmax"), thr, device, crop or pre.get("crop") or "none")

    def _sync(self) -> None:
        if self.device.type == "cuda":
            torch.cuda.synchronize()

    def prepare(self, image: np.ndarray) -> tuple[torch.Tensor, LetterboxParams]:
        """The network input for one native frame (normalise, resize, pad) and the letterbox used."""
        x = normalise(image, self.normalisation)
        p = self.letterbox.params(x.shape)
        x = self.letterbox.pad(self.letterbox.resize(x, p), p)
        return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))[None, None].to(self.device), p

    @torch.inference_mode()
    def predict(self, image: np.ndarray) -> Prediction:
        """Segment one native grayscale frame (uint8 or uint16)."""
        t0 = time.perf_counter()
        box = find_imaging_region(image) if self.crop == "auto" else CropBox.whole(image.shape)
        xt, p = self.prepare(box.crop(image))
        self._sync()
        t1 = time.perf_counter()
        logits = self.generator(xt)
        self._sync()
        t2 = time.perf_counter()
        prob = torch.sigmoid(logits)[0, 0].float().cpu().numpy()
        prob = box.uncrop(self.letterbox.to_native(prob, p, nearest=False).astype(np.float32))
        mask = prob > self.threshold
        t3 = time.perf_counter()
        return Prediction(prob, mask, 1000 * (t1 - t0), 1000 * (t2 - t1), 1000 * (t3 - t2), box)
