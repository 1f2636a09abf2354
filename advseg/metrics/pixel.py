"""Per-image pixel metrics (IoU, Dice, recall, precision) and an accumulator for validation.

Policy for frames whose ground truth has no needle: they are left out of the overlap metrics, and
``marked_empty_frames`` is the share of them where any pixel is predicted. That is a pixel count for
validation, not a false-positive frame: a false positive is a needle found by needle determination
on a frame without one (:func:`advseg.needle.metrics.is_false_positive`), what ``eval.py`` reports.
"""

from __future__ import annotations

import math

import torch

FIELDS = ("n_pos", "iou", "dice", "recall", "precision", "n_neg", "n_marked_empty")


def confusion(pred: torch.Tensor, gt: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per-image true positives, false positives and false negatives of boolean (N, ..., H, W) masks."""
    pred, gt = pred.flatten(1).bool(), gt.flatten(1).bool()
    tp = (pred & gt).sum(1).double()
    fp = (pred & ~gt).sum(1).double()
    fn = (~pred & gt).sum(1).double()
    return tp, fp, fn


def iou(tp: torch.Tensor, fp: torch.Tensor, fn: torch.Tensor) -> torch.Tensor:
    """Intersection over union from the confusion counts: the one IoU (0 where both masks are empty)."""
    return tp / (tp + fp + fn).clamp_min(1)


def mask_iou(a, b) -> float:
    """IoU of two boolean masks (numpy or torch) that are two predictions of one frame: 1.0 when both
    are empty (they agree), else :func:`iou`."""
    tp, fp, fn = confusion(torch.as_tensor(a)[None], torch.as_tensor(b)[None])
    return float(iou(tp, fp, fn)[0]) if float(tp[0] + fp[0] + fn[0]) else 1.0


def per_image(pred: torch.Tensor, gt: torch.Tensor) -> dict[str, torch.Tensor]:
    """IoU, Dice, recall and precision per image (precision 0 when nothing is predicted)."""
    tp, fp, fn = confusion(pred, gt)
    return {
        "iou": iou(tp, fp, fn),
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
        out["marked_empty_frames"] = s["n_marked_empty"] / s["n_neg"] if s["n_neg"] else math.nan
        out["n_frames"] = s["n_pos"] + s["n_neg"]
        return out
