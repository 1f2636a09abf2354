"""DetectedNeedle determination, the paper's metrics and the monitor on analytic cases."""

import math

import cv2
import numpy as np
import pytest

from advseg.needle import (
    DetectionConfig,
    MisalignmentMonitor,
    MonitorConfig,
    evaluate_frame,
    find_needle,
    summarise,
)
from advseg.needle.metrics import continuity


def band(shape, p0_rc, p1_rc, half_width):
    """Boolean band of pixels within half_width of the segment p0-p1 (flat ends)."""
    rows, cols = np.mgrid[: shape[0], : shape[1]]
    p0, p1 = np.array(p0_rc, float), np.array(p1_rc, float)
    v = p1 - p0
    L = np.hypot(*v)
    u = v / L
    rel_r, rel_c = rows - p0[0], cols - p0[1]
    t = rel_r * u[0] + rel_c * u[1]
    d = np.abs(rel_r * u[1] - rel_c * u[0])
    return (t >= 0) & (t <= L) & (d <= half_width)


@pytest.mark.parametrize("angle", [5.0, 20.0, 45.0, 70.0, 89.0])
@pytest.mark.parametrize("side", ["left", "right"])
def test_drawn_line_gives_its_angle_and_tip(angle, side):
    shape = (300, 320)
    a = math.radians(angle)
    L = 180.0
    if side == "left":
        entry = (0.0 if angle > 45 else 40.0, 0.0)  # enters at the top-left or the left border
        tip = (entry[0] + L * math.sin(a), entry[1] + L * math.cos(a))
        expected = angle
    else:
        entry = (0.0 if angle > 45 else 40.0, shape[1] - 1.0)
        tip = (entry[0] + L * math.sin(a), entry[1] - L * math.cos(a))
        expected = 180.0 - angle
    m = band(shape, entry, tip, 0.5)
    n = find_needle(m)
    assert n is not None
    assert n.angle_deg == pytest.approx(expected % 180, abs=0.5)
    assert math.hypot(n.tip[0] - tip[0], n.tip[1] - tip[1]) < 1.5
    assert n.length_mm == pytest.approx(L, abs=2.0)


def test_vertical_needle_and_anisotropic_spacing():
    m = np.zeros((200, 100), bool)
    m[0:150, 49:52] = True
    n = find_needle(m, spacing=(0.1, 0.2))
    assert n.angle_deg == pytest.approx(90.0, abs=0.1)
    assert n.tip[0] == pytest.approx(149.0, abs=0.5)
    assert n.length_mm == pytest.approx(149 * 0.1, abs=0.05)
    # 45 degrees in pixels is not 45 degrees in mm when rows and columns differ in size.
    d = band((200, 200), (0, 0), (150, 150), 0.6)
    n = find_needle(d, spacing=(0.1, 0.2))
    assert n.angle_deg == pytest.approx(math.degrees(math.atan2(0.1, 0.2)), abs=0.5)


def test_tip_rules():
    m = band((200, 200), (150, 20), (40, 180), 1.0)  # rising to the right, entering nowhere near a border
    deep = find_needle(m, cfg=DetectionConfig(tip_rule="deepest"))
    assert deep.tip[0] == pytest.approx(150, abs=1.5)
    left = find_needle(m, cfg=DetectionConfig(tip_rule="entry_left"))
    assert left.tip[1] == pytest.approx(180, abs=1.5)
    right = find_needle(m, cfg=DetectionConfig(tip_rule="entry_right"))
    assert right.tip[1] == pytest.approx(20, abs=1.5)
    with pytest.raises(ValueError, match="tip_rule"):
        DetectionConfig(tip_rule="left")


def test_broken_needle_parts_join_and_outliers_drop():
    m = band((200, 300), (20, 0), (120, 250), 2.0)
    gap = band((200, 300), (60, 100), (80, 150), 4.0)
    m &= ~gap  # two collinear parts
    m[170:190, 20:40] = True  # a blob off the axis: an outlier
    n = find_needle(m)
    assert n.n_parts == 2
    assert n.angle_deg == pytest.approx(math.degrees(math.atan2(100, 250)), abs=0.5)
    assert n.tip[1] == pytest.approx(250, abs=2.0)


def test_empty_and_noise_masks_are_no_needle():
    assert find_needle(np.zeros((64, 64), bool)) is None
    rng = np.random.default_rng(0)
    noise = rng.uniform(size=(64, 64)) > 0.995  # isolated pixels
    assert find_needle(noise) is None
    r = evaluate_frame(noise, np.zeros((64, 64), bool), (0.1, 0.1))
    assert r.metrics["false_positive"] == 0.0 and math.isnan(r.metrics["iou"])
    line = np.zeros((64, 64), bool)
    line[30:32, 5:60] = True  # a needle-like line on a needle-free frame: a false positive
    assert evaluate_frame(line, np.zeros((64, 64), bool), (0.1, 0.1)).metrics["false_positive"] == 1.0
    assert evaluate_frame(line, line, (0.1, 0.1)).metrics["false_positive"] == 0.0


def test_a_crossing_too_small_to_determine_is_missed_only_without_overlap():
    gt = np.zeros((64, 64), bool)
    gt[30:32, 40:42] = True  # a transverse crossing: 4 px, under needle.min_area_px = 8
    assert find_needle(gt) is None
    on = np.zeros_like(gt)
    on[30:33, 40:43] = True  # found: 4 of its 9 pixels on the crossing
    off = np.roll(on, 10, axis=1)  # the same blob 10 px to the side
    assert evaluate_frame(on, gt, (0.4, 0.4)).metrics["missed"] == 0.0
    assert evaluate_frame(off, gt, (0.4, 0.4)).metrics["missed"] == 1.0
    assert evaluate_frame(np.zeros_like(gt), gt, (0.4, 0.4)).metrics["missed"] == 1.0
    needle = band((64, 64), (20, 5), (20, 55), 1.5)  # a determinable needle: it must be determined in the prediction
    assert find_needle(needle) is not None
    speck = np.zeros_like(needle)
    speck[20:22, 30:32] = True  # 4 px on it: too small to be a needle
    assert evaluate_frame(speck, needle, (0.4, 0.4)).metrics["missed"] == 1.0
    assert evaluate_frame(needle, needle, (0.4, 0.4)).metrics["missed"] == 0.0


def test_shifted_mask_gives_tip_error_k_times_spacing():
    gt = band((200, 300), (100, 0), (100, 200), 3.0)
    k = 7
    pred = np.roll(gt, k, axis=1)
    r = evaluate_frame(pred, gt, spacing=(0.08, 0.05)).metrics
    assert r["tip_error_mm"] == pytest.approx(k * 0.05, abs=1e-6)
    assert r["angle_error_deg"] == pytest.approx(0.0, abs=1e-6)
    pred_v = np.roll(gt, 4, axis=0)
    r = evaluate_frame(pred_v, gt, spacing=(0.08, 0.05)).metrics
    assert r["center_error_mm"] == pytest.approx(4 * 0.08, abs=1e-6)


def test_continuity_with_gaps_of_known_length():
    gt = np.zeros((100, 200), bool)
    gt[40:50, 20:180] = True  # long axis 160 px (centres span 159)
    assert continuity(gt, gt) == pytest.approx(1.0, abs=0.01)
    pred = gt.copy()
    pred[:, 60:80] = False  # a 20-pixel gap
    assert continuity(pred, gt) == pytest.approx(1 - 20 / 159, abs=0.01)
    thin = gt.copy()
    thin[40:44] = False  # 6 of 10 rows predicted: below T_con = 70 %
    assert continuity(thin, gt) == pytest.approx(0.0, abs=0.01)
    thick = gt.copy()
    thick[40:42] = False  # 8 of 10: above
    assert continuity(thick, gt) == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize("angle", [0, 10, 30, 45, 60, 80])
@pytest.mark.parametrize("width_px", [1, 2, 3])
def test_continuity_of_ground_truth_against_itself_is_one_at_any_angle(angle, width_px):
    a = math.radians(angle)
    centre, half = np.array([100.0, 100.0]), 70.0
    d = np.array([-math.sin(a), math.cos(a)])  # (row, col) direction of the band
    gt = band((200, 200), centre - half * d, centre + half * d, width_px / 2)
    assert gt.sum() > 60
    assert continuity(gt, gt) == pytest.approx(1.0, abs=0.01)
    # A 20 % gap in the middle costs about 20 % of the lines, at every angle.
    t = (np.mgrid[:200, :200][0] - centre[0]) * d[0] + (np.mgrid[:200, :200][1] - centre[1]) * d[1]
    gap = gt & ~((t > -0.1 * 2 * half) & (t < 0.1 * 2 * half))
    assert continuity(gap, gt) == pytest.approx(0.8, abs=0.03)


def test_recall_and_precision_are_not_swapped():
    gt = np.zeros((50, 50), bool)
    gt[20:24, 5:45] = True  # 160 px
    pred = np.zeros_like(gt)
    pred[20:24, 5:25] = True  # half of the needle, nothing else: precision 1, recall 0.5
    r = evaluate_frame(pred, gt, (1, 1)).metrics
    assert r["precision"] == pytest.approx(1.0) and r["recall"] == pytest.approx(0.5)
    big = np.zeros_like(gt)
    big[18:26, 5:45] = True  # all of it and as much again: recall 1, precision 0.5
    r = evaluate_frame(big, gt, (1, 1)).metrics
    assert r["recall"] == pytest.approx(1.0) and r["precision"] == pytest.approx(0.5)


def test_ground_truth_as_prediction_is_perfect(sim_dataset):
    from advseg.data.format import list_stems, parse_info, read_png

    spacing = parse_info(sim_dataset / "dataset.json").pixel_spacing_mm
    rows = []
    for stem, path in list_stems(sim_dataset / "masks").items():
        gt = read_png(path) > 0
        rows.append(evaluate_frame(gt, gt, spacing).metrics)
    s = summarise(rows)
    assert s["n_frames"] == 36 and s["n_frames_with_needle"] > 20
    assert s["iou"]["mean"] == 1.0 and s["recall"]["mean"] == 1.0 and s["precision"]["mean"] == 1.0
    assert s["tip_error_mm"]["mean"] == 0.0 and s["angle_error_deg"]["mean"] == 0.0
    # Each line is judged against the ground truth's own cross-section, so the rounded ends are full too.
    assert s["center_error_mm"]["mean"] == 0.0 and s["continuity"]["mean"] == 1.0
    assert s["false_positive_frames"] == 0


def test_needle_fit_agrees_with_the_simulator_geometry(sim_dataset):
    from advseg.data.format import parse_info, read_manifest, read_png

    spacing = parse_info(sim_dataset / "dataset.json").pixel_spacing_mm
    for r in read_manifest(sim_dataset):
        if r["has_needle"] != "True" or float(r["visible_length_mm"]) < 10:
            continue
        n = find_needle(read_png(sim_dataset / "masks" / f"{r['id']}.png") > 0, spacing)
        assert abs((n.angle_deg - float(r["angle_deg"]) + 90) % 180 - 90) < 2.0
        if r["tip_visible"] == "True":
            err = math.hypot((n.tip[0] - float(r["tip_row"])) * spacing[0], (n.tip[1] - float(r["tip_col"])) * spacing[1])
            assert err < float(r["needle_diameter_mm"])  # the mask's round cap is half a diameter past the tip


def test_monitor_flags_misalignment_and_not_steady_insertion():
    mon = MisalignmentMonitor(MonitorConfig(n_ring=25, t_mis=0.4))
    shape = (200, 300)
    flags = []
    for f in range(60):
        length = 40 + 2 * f  # steady insertion: the shaft grows
        if f >= 40:
            length = max(10.0, 120 - 30 * (f - 40))  # the probe turns away: the visible shaft collapses
        m = band(shape, (20, 0), (20 + length * 0.5, length), 2.0)
        flags.append(mon.update(m).misaligned)
    assert not any(flags[:40])
    assert any(flags[40:44])  # flagged within a few frames
    assert all(flags[44:])  # and held while the needle is lost



def test_many_parts_some_joining_some_not():
    m = np.zeros((120, 200), bool)
    for c0 in range(10, 190, 30):  # six collinear dashes
        m[60:63, c0 : c0 + 15] = True
    m[5:9, 5:9] = m[100:104, 150:154] = m[20:23, 100:104] = True  # three off-axis blobs
    n = find_needle(m)
    assert n.n_parts == 6 and n.angle_deg == pytest.approx(0.0, abs=0.5)


def test_axis_found_along_a_partial_reference_and_not_off_it():
    """A prediction on the reference's axis counts even where the reference covers only part of the
    shaft; 3 mm beside it, or turned by 6 degrees, it does not (limits: 3 degrees and 2 mm)."""
    shape, sp = (200, 300), (0.1, 0.1)
    ref = band(shape, (60, 40), (120, 160), 2)  # the outline covers only the shaft's first part
    along = band(shape, (90, 100), (150, 220), 2)  # the same axis, further along
    r = evaluate_frame(along, ref, sp).metrics
    assert r["axis_found"] == 1.0 and r["iou"] < 0.4
    beside = band(shape, (60 + 30 * 2 / math.sqrt(5), 40 - 30 / math.sqrt(5)),
                  (120 + 30 * 2 / math.sqrt(5), 160 - 30 / math.sqrt(5)), 2)  # 30 px = 3 mm off the axis
    assert evaluate_frame(beside, ref, sp).metrics["axis_found"] == 0.0
    t = math.radians(6)
    c, s = math.cos(t), math.sin(t)
    d = np.array([60.0, 120.0])  # (row, col) direction of the reference
    d2 = np.array([d[0] * c + d[1] * s, -d[0] * s + d[1] * c])
    turned = band(shape, (90 - d2[0] / 2, 100 - d2[1] / 2), (90 + d2[0] / 2, 100 + d2[1] / 2), 2)
    assert evaluate_frame(turned, ref, sp).metrics["axis_found"] == 0.0
    assert evaluate_frame(np.zeros(shape, bool), ref, sp).metrics["axis_found"] == 0.0  # nothing found
    assert math.isnan(evaluate_frame(along, np.zeros(shape, bool), sp).metrics["axis_found"])  # no reference
    assert summarise([evaluate_frame(along, ref, sp).metrics, evaluate_frame(beside, ref, sp).metrics]
                     )["axis_found"]["mean"] == 0.5


def _layered(angle_deg: float, shape=(200, 300), period_px: float = 12.0, seed: int = 0) -> np.ndarray:
    """Speckle-like noise over bright stripes (tissue layers) at ``angle_deg`` (from +column towards +row)."""
    rr, cc = np.mgrid[: shape[0], : shape[1]].astype(float)
    t = np.radians(angle_deg)
    across = -cc * np.sin(t) + rr * np.cos(t)
    layers = 0.5 + 0.5 * np.cos(2 * np.pi * across / period_px)
    return (120 * layers + np.random.default_rng(seed).normal(0, 10, shape)).clip(0, 255).astype(np.uint8)


def _line_mask(angle_deg: float, shape=(200, 300), length_px: float = 160, width_px: int = 3,
               centre=(100, 150)) -> np.ndarray:
    t = np.radians(angle_deg)
    d = np.array([np.cos(t), np.sin(t)]) * length_px / 2
    a = (int(centre[1] - d[0]), int(centre[0] - d[1]))
    b = (int(centre[1] + d[0]), int(centre[0] + d[1]))
    return cv2.line(np.zeros(shape, np.uint8), a, b, 1, width_px) > 0


def test_shape_check_accepts_a_needle_across_the_layers():
    from advseg.geometry import orientation_diff_deg
    from advseg.needle.shape import check_needle_shape

    res = check_needle_shape(_line_mask(25), _layered(0), spacing=(0.1, 0.1))
    assert res.ok, res.reasons
    assert res.length_mm == pytest.approx(16.0, abs=0.6) and res.width_mm == pytest.approx(0.45, abs=0.1)
    assert res.angle_deg == pytest.approx(25, abs=1) and orientation_diff_deg(res.layer_angle_deg, 0) < 3
    assert res.bend_mm < 0.1


def test_shape_check_rejects_a_layer_parallel_line():
    from advseg.geometry import orientation_diff_deg
    from advseg.needle.shape import check_needle_shape

    res = check_needle_shape(_line_mask(20), _layered(20), spacing=(0.1, 0.1))
    assert not res.ok and any("parallel to the tissue layers" in r for r in res.reasons)
    assert orientation_diff_deg(res.layer_angle_deg, 20) < 3
    assert check_needle_shape(_line_mask(40), _layered(20), spacing=(0.1, 0.1)).ok  # 20 deg apart: a needle


def test_shape_check_rejects_a_curved_band_and_other_shapes():
    from advseg.needle.shape import check_needle_shape

    img = _layered(0)
    arc = cv2.ellipse(np.zeros((200, 300), np.uint8), (150, 200), (120, 120), 0, 180, 270, 1, 3) > 0
    res = check_needle_shape(arc, img, spacing=(0.1, 0.1))
    assert not res.ok and any("off straight" in r for r in res.reasons) and res.bend_mm > 0.5
    wide = check_needle_shape(_line_mask(25, width_px=40), img, spacing=(0.1, 0.1))
    assert any("width" in r for r in wide.reasons)
    short = check_needle_shape(_line_mask(25, length_px=30), img, spacing=(0.1, 0.1))
    assert any("length" in r for r in short.reasons)
    steep = check_needle_shape(_line_mask(85), img, spacing=(0.1, 0.1))
    assert any("insertion range" in r for r in steep.reasons)
    two = _line_mask(25, centre=(60, 150)) | _line_mask(25, centre=(150, 150))
    res = check_needle_shape(two, img, spacing=(0.1, 0.1))
    assert res.reasons == ["1 part(s) off the needle's line (needs one needle alone)"] and res.failed == ["parts"]
    assert not check_needle_shape(np.zeros((200, 300), bool), img).ok


def test_shape_check_judges_the_collinear_pieces_of_a_broken_shaft_as_one_needle():
    """A model often breaks a faint shaft into pieces along its line: needle determination joins them,
    and so does the gate; gaps over half the length do not pass."""
    from advseg.needle.shape import check_needle_shape

    img, whole = _layered(0), _line_mask(25)
    rows, cols = np.nonzero(whole)
    t = (cols - cols.min()) / (cols.max() - cols.min())  # position along the shaft, 0..1
    broken = whole.copy()
    for a, b in ((0.2, 0.3), (0.55, 0.62)):  # two gaps, 17 % of the length
        broken[rows[(t >= a) & (t < b)], cols[(t >= a) & (t < b)]] = False
    res = check_needle_shape(broken, img, spacing=(0.1, 0.1))
    assert res.ok, res.reasons
    assert res.n_parts == 3 and res.gap_share == pytest.approx(0.17, abs=0.04)
    assert res.length_mm == pytest.approx(check_needle_shape(whole, img, spacing=(0.1, 0.1)).length_mm, abs=0.3)
    sparse = np.zeros_like(whole)
    for a in (0.0, 0.3, 0.6, 0.91):  # four pieces, 9 % of the length each: 64 % gaps
        sel = (t >= a) & (t <= a + 0.09)
        sparse[rows[sel], cols[sel]] = True
    res = check_needle_shape(sparse, img, spacing=(0.1, 0.1))
    assert res.failed == ["gaps"] and res.n_parts == 4 and res.gap_share == pytest.approx(0.64, abs=0.05)
