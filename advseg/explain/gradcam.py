"""Grad-CAM of needle predictions (paper Fig. 6), with a number for each map.

pytorch-grad-cam's ``GradCAM`` with ``SemanticSegmentationTarget`` on the predicted needle pixels,
at a target layer per generator (default: the last decoder block). Each map also gets
``mass_in_needle``, the share of its mass inside the ground-truth needle mask, so the visual
comparison between checkpoints becomes a number. Frames where nothing is predicted have no
target: they are reported, and their cell says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn as nn
from pytorch_grad_cam import GradCAM
from pytorch_grad_cam.utils.model_targets import SemanticSegmentationTarget

from ..inference import Segmenter


def default_target_layer(model: nn.Module) -> str:
    """Dotted name of the default layer: the last decoder block of the architecture."""
    arch = getattr(model, "advseg_arch", "")
    if arch == "unetplusplus":
        return f"decoder.blocks.{list(model.decoder.blocks.keys())[-1]}"
    if arch in ("deeplabv3plus",):
        return "decoder.block2"
    if hasattr(model, "decoder") and hasattr(model.decoder, "blocks"):
        return f"decoder.blocks.{len(model.decoder.blocks) - 1}"
    convs = [n for n, m in model.named_modules() if isinstance(m, nn.Conv2d) and n.startswith("decoder")]
    if not convs:
        raise ValueError(f"target_layer=null: no decoder convolution in the {type(model).__name__} generator; give "
                         "target_layer=<dotted module name> (one of its named_modules())")
    return convs[-1]


def get_layer(model: nn.Module, name: str) -> nn.Module:
    try:
        return model.get_submodule(name)
    except AttributeError:
        raise ValueError(f"gradcam.target_layer: the model has no module '{name}'") from None


@dataclass
class CamResult:
    cam: np.ndarray  # native grid, [0, 1]
    pred: np.ndarray  # native boolean mask
    mass_in_needle: float
    has_prediction: bool


def gradcam_frame(seg: Segmenter, image: np.ndarray, gt: np.ndarray | None, layer_name: str | None = None) -> CamResult:
    """Grad-CAM of one native frame for the segmenter's predicted needle."""
    model = seg.generator
    layer = get_layer(model, layer_name or default_target_layer(model))
    x, p = seg.prepare(image)
    xt = torch.from_numpy(x).to(seg.device)
    with torch.no_grad():
        prob_net = torch.sigmoid(model(xt))[0, 0].cpu().numpy()
    pred_net = (prob_net > seg.threshold).astype(np.float32)
    pred = seg.letterbox.to_native(pred_net > 0.5, p)
    if not pred_net.any():
        return CamResult(np.zeros(image.shape[:2], np.float32), pred, float("nan"), False)
    with GradCAM(model=model, target_layers=[layer]) as cam:
        grey = cam(input_tensor=xt, targets=[SemanticSegmentationTarget(0, pred_net)])[0]
    grey = seg.letterbox.to_native(grey.astype(np.float32), p, nearest=False)
    grey = np.clip(grey, 0, None)
    mass = float((grey * gt).sum() / grey.sum()) if gt is not None and grey.sum() > 0 else float("nan")
    return CamResult(grey, pred, mass, True)


def overlay(image: np.ndarray, cam: np.ndarray, label: str) -> np.ndarray:
    """Colour map of the CAM over the B-mode frame, with a label."""
    img = cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    heat = cv2.applyColorMap(np.uint8(255 * np.clip(cam, 0, 1)), cv2.COLORMAP_JET)
    out = cv2.addWeighted(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), 0.55, heat, 0.45, 0)
    scale = max(1, 256 // out.shape[1])  # small frames are enlarged so that the label fits
    if scale > 1:
        out = cv2.resize(out, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    for k, line in enumerate(label.split("\n")):
        cv2.putText(out, line, (4, 14 + 14 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return out
