"""The paper's evaluation metrics (Section IV-B), per image and summarised.

Image-wise: recall, precision, IoU and continuity. Application-wise: tip error (mm), angle error
(degrees) and centre error (mm), from the needles fitted to the prediction and to the ground
truth with the same procedure, at native resolution with the dataset's (row, col) spacing.

Frames whose ground truth has no needle count in the detection rates (a needle found there is a
false-positive frame) and are left out of every other number; frames where the ground truth has
a needle and the prediction none have recall 0 and no geometric errors (counted as missed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from ..geometry import orientation_diff_deg
from ..metrics.pixel import per_image
from ..stats import mean_std
from .determination import DetectedNeedle, DetectionConfig, find_needle

T_CON = 0.7
SUMMARY_KEYS = ("recall", "precision", "iou", "continuity", "tip_error_mm", "angle_error_deg", "center_error_mm",
                "axis_found", "time_ms", "pipeline_time_ms")
# A fitted needle is on the reference's axis within these (a partial reference outline still has the
# shaft's axis, so this holds where IoU and tip error cannot).
AXIS_MAX_DEG, AXIS_MAX_MM = 3.0, 2.0


SUBSAMPLES = 4  # per pixel side: each mask pixel is a unit square of 4 x 4 sample points
_MARGIN = 0.75  # > sqrt(2)/2: every sample of a ground-truth pixel lies inside the ROI corridor


def continuity(pred: np.ndarray, gt: np.ndarray, t_con: float = T_CON) -> float:
    """Share of lines across the ground truth's minimum enclosing rectangle that are continuous.

    The ROI is the minimum-area rectangle of the ground-truth pixel centres. Along its long axis,
    in 1-pixel steps, the predicted mask inside the ROI's corridor is compared with the ground
    truth's own cross-section there; the line is continuous when the prediction fills at least
    ``t_con`` of it. Continuity = continuous lines / lines that hold ground truth.

    Pixels are unit squares sampled 4 x 4 (not their centres rounded to the nearest grid
    point), so ground truth against itself is exactly 1 at any angle and width; on a full
    rectangle the ratio is the paper's (predicted pixels / short-axis length).
    """
    rows, cols = np.nonzero(gt)
    if rows.size == 0:
        return math.nan
    rect = cv2.minAreaRect(np.column_stack([cols, rows]).astype(np.float32))
    box = cv2.boxPoints(rect).astype(np.float64)  # corners (x, y)
    e1, e2 = box[1] - box[0], box[3] - box[0]
    long_v, short_v = (e1, e2) if np.hypot(*e1) >= np.hypot(*e2) else (e2, e1)
    length, width = float(np.hypot(*long_v)), float(np.hypot(*short_v))
    lu = long_v / length if length > 0 else np.array([1.0, 0.0])
    su = np.array([-lu[1], lu[0]]) if width == 0 else short_v / width
    n_bins = int(math.floor(length + 2 * _MARGIN)) + 1
    offsets = (np.arange(SUBSAMPLES) + 0.5) / SUBSAMPLES - 0.5
    ox, oy = (a.ravel() for a in np.meshgrid(offsets, offsets))

    def mass_per_line(r: np.ndarray, c: np.ndarray) -> np.ndarray:
        x = (c[:, None] + ox[None, :]).ravel() - box[0][0]
        y = (r[:, None] + oy[None, :]).ravel() - box[0][1]
        u, v = x * lu[0] + y * lu[1], x * su[0] + y * su[1]
        inside = (v >= -_MARGIN) & (v <= width + _MARGIN) & (u >= -_MARGIN) & (u < n_bins - _MARGIN)
        bins = np.floor(u[inside] + _MARGIN).astype(int)
        return np.bincount(bins, minlength=n_bins)[:n_bins] / SUBSAMPLES ** 2

    gt_mass = mass_per_line(rows, cols)
    # Only predicted pixels near the ROI can fall in its corridor.
    pr, pc = np.nonzero(pred)
    dx, dy = pc - box[0][0], pr - box[0][1]
    pu, pv = dx * lu[0] + dy * lu[1], dx * su[0] + dy * su[1]
    near = (pv >= -2) & (pv <= width + 2) & (pu >= -2) & (pu <= length + 2)
    pred_mass = mass_per_line(pr[near], pc[near])
    lines = gt_mass > 0
    return float(np.mean(pred_mass[lines] >= t_con * gt_mass[lines] - 1e-9))


def _line_distance_mm(needle: DetectedNeedle, point_rc: tuple[float, float], spacing: tuple[float, float]) -> float:
    """Perpendicular distance (mm) from a pixel point to the needle's infinite line."""
    sy, sx = spacing
    px = np.array([point_rc[1] * sx, point_rc[0] * sy])
    c = np.array([needle.centroid[1] * sx, needle.centroid[0] * sy])
    d = np.array(needle.direction_mm)
    v = px - c
    return float(abs(v[0] * d[1] - v[1] * d[0]))


def on_axis(pred: DetectedNeedle, ref: DetectedNeedle, spacing: tuple[float, float],
            max_deg: float = AXIS_MAX_DEG, max_mm: float = AXIS_MAX_MM) -> bool:
    """Whether ``pred`` lies along ``ref``'s infinite axis: within ``max_deg`` of its orientation and
    both of its ends within ``max_mm`` of the line."""
    return (orientation_diff_deg(pred.angle_deg, ref.angle_deg) <= max_deg
            and max(_line_distance_mm(ref, pred.tip, spacing), _line_distance_mm(ref, pred.tail, spacing)) <= max_mm)


def point_distance_mm(a_rc, b_rc, spacing) -> float:
    sy, sx = spacing
    return float(math.hypot((a_rc[0] - b_rc[0]) * sy, (a_rc[1] - b_rc[1]) * sx))


@dataclass
class FrameResult:
    metrics: dict[str, float]
    pred_needle: DetectedNeedle | None
    gt_needle: DetectedNeedle | None


def is_false_positive(gt: np.ndarray, pred_needle: DetectedNeedle | None) -> bool:
    """The one false-positive frame: no needle in the truth, and needle determination finds one."""
    return not bool(np.asarray(gt).any()) and pred_needle is not None


def evaluate_frame(pred: np.ndarray, gt: np.ndarray, spacing: tuple[float, float], cfg: DetectionConfig | None = None,
                   t_con: float = T_CON, pred_needle: DetectedNeedle | None = None) -> FrameResult:
    """All metrics of one frame (boolean native-resolution masks)."""
    pred, gt = np.asarray(pred, bool), np.asarray(gt, bool)
    if pred.shape != gt.shape:
        raise ValueError(f"prediction {pred.shape} and ground truth {gt.shape} differ in size")
    px = per_image(torch.from_numpy(pred)[None], torch.from_numpy(gt)[None])
    gt_n = find_needle(gt, spacing, cfg)
    pr_n = pred_needle if pred_needle is not None else find_needle(pred, spacing, cfg)
    has_gt = bool(gt.any())
    m = {"has_needle": float(has_gt), "needle_found": float(pr_n is not None)}
    nan = math.nan
    if has_gt:
        m.update(recall=float(px["recall"][0]), precision=float(px["precision"][0]), iou=float(px["iou"][0]),
                 continuity=continuity(pred, gt, t_con))
    else:
        m.update(recall=nan, precision=nan, iou=nan, continuity=nan)
    if has_gt and gt_n is not None and pr_n is not None:
        centre = ((gt.shape[0] - 1) / 2, (gt.shape[1] - 1) / 2)
        m.update(tip_error_mm=point_distance_mm(pr_n.tip, gt_n.tip, spacing),
                 angle_error_deg=orientation_diff_deg(pr_n.angle_deg, gt_n.angle_deg),
                 center_error_mm=abs(_line_distance_mm(pr_n, centre, spacing) - _line_distance_mm(gt_n, centre, spacing)),
                 pred_length_mm=pr_n.length_mm, gt_length_mm=gt_n.length_mm,
                 axis_found=float(on_axis(pr_n, gt_n, spacing)))
    else:
        m.update(tip_error_mm=nan, angle_error_deg=nan, center_error_mm=nan,
                 pred_length_mm=pr_n.length_mm if pr_n else nan, gt_length_mm=gt_n.length_mm if gt_n else nan,
                 axis_found=0.0 if has_gt and gt_n is not None else nan)
    m["false_positive"] = float(is_false_positive(gt, pr_n))
    # A ground truth too small for the determination (a transverse crossing, a needle just entering)
    # cannot be "found" as a needle; such a frame is missed when no predicted pixel lies on it (recall 0).
    found = pr_n is not None if gt_n is not None else bool(has_gt and m["recall"] > 0)
    m["missed"] = float(has_gt and not found)
    return FrameResult(m, pr_n, gt_n)


def summarise(rows: list[dict[str, float]]) -> dict[str, object]:
    """``mean``/``std``/``median``/``n`` of each metric over the frames where it is defined, plus counts."""
    out: dict[str, object] = {}
    for k in SUMMARY_KEYS:
        out[k] = mean_std((r.get(k, math.nan) for r in rows), median=True)
    with_needle = [r for r in rows if r.get("has_needle")]
    out["n_frames"] = len(rows)
    out["n_frames_with_needle"] = len(with_needle)
    out["false_positive_frames"] = int(sum(r.get("false_positive", 0) for r in rows))
    out["missed_frames"] = int(sum(r.get("missed", 0) for r in rows))
    return out


def format_table(summary: dict[str, object]) -> str:
    """The summary as a plain-text table."""
    lines = [f"{'metric':<18}{'mean':>10}{'std':>10}{'median':>10}{'n':>7}"]
    for k in SUMMARY_KEYS:
        s = summary[k]
        lines.append(f"{k:<18}{s['mean']:>10.4f}{s['std']:>10.4f}{s['median']:>10.4f}{s['n']:>7d}")
    lines.append(f"frames: {summary['n_frames']}, with needle: {summary['n_frames_with_needle']}, "
                 f"false-positive frames: {summary['false_positive_frames']}, missed: {summary['missed_frames']}")
    return "\n".join(lines)
