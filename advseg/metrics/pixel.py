"""Per-image pixel metrics (IoU, Dice, recall, precision) and an accumulator for validation.

Policy for frames whose ground truth has no needle: they are left out of the overlap metrics and
counted as false-positive frames when anything is predicted.
"""

from __future__ import annotations

import math

import torch

FIELDS = ("n_pos", "iou", "dice", "recall", "precision", "n_neg", "n_fp")


def confusion(pred: torch.Tensor, gt: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per-image true positives, false positives and false negatives of boolean (N, ..., H, W) masks."""
    pred, gt = pred.flatten(1).bool(), gt.flatten(1).bool()
    tp = (pred & gt).sum(1).double()
    fp = (pred & ~gt).sum(1).double()
    fn = (~pred & gt).sum(1).double()
    return tp, fp, fn


def per_image(pred: torch.Tensor, gt: torch.Tensor) -> dict[str, torch.Tensor]:
    """IoU, Dice, recall and precision per image (precision 0 when nothing is predicted)."""
    tp, fp, fn = confusion(pred, gt)
    return {
        "iou": tp / (tp + fp + fn).clamp_min(1),
        "dice": 2 * tp / (2 * tp + fp + fn).clamp_min(1),
        "recall": tp / (tp + fn).clamp_min(1),
        "precision": tp / (tp + fp).clamp_min(1),
        "has_gt": (tp + fn) > 0,
        "has_pred": (tp + fp) > 0,
    }


class MaskStats:
    """Running sums of per-image metrics; ``summarise`` gives means over frames with a needle."""

    def __init__(self, threshold: float = 0.5):
        self.threshold = threshold
        self.reset()

    def reset(self) -> None:
        self.sums = torch.zeros(len(FIELDS), dtype=torch.float64)

    def update(self, probs: torch.Tensor, gt: torch.Tensor) -> None:
        m = per_image(probs.detach().cpu() > self.threshold, gt.detach().cpu() > 0.5)
        pos, neg = m["has_gt"], ~m["has_gt"]
        self.sums += torch.tensor([
            pos.sum(), m["iou"][pos].sum(), m["dice"][pos].sum(), m["recall"][pos].sum(), m["precision"][pos].sum(),
            neg.sum(), (m["has_pred"] & neg).sum(),
        ], dtype=torch.float64)

    def tensor(self, device) -> torch.Tensor:
        return self.sums.to(device)

    @staticmethod
    def summarise(sums: torch.Tensor) -> dict[str, float]:
        s = dict(zip(FIELDS, (float(v) for v in sums)))
        n = s["n_pos"]
        out = {k: (s[k] / n if n else math.nan) for k in ("iou", "dice", "recall", "precision")}
        out["fp_frames"] = s["n_fp"] / s["n_neg"] if s["n_neg"] else math.nan
        out["n_frames"] = s["n_pos"] + s["n_neg"]
        return out
