"""Robot geometry: frames, the 3-D needle fit, Eq. (6) and simulated repositioning trials."""

import csv
import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
from conftest import compose_cfg
from scipy.spatial.transform import Rotation

from advseg.robot import (
    NeedleNotFound,
    ProbeCalibration,
    eq6,
    eq6_as_printed,
    fit_needle_3d,
    plane_errors,
    reposition,
)
from advseg.robot.trial import (
    NoiseConfig,
    SearchConfig,
    TrialConfig,
    evaluate_trial,
    prepare_trial,
)
from advseg.sim import Renderer, SimConfig, misaligned_pose
from advseg.transforms import ImageGrid, apply, invert, make_transform, rot_z

ROOT = Path(__file__).resolve().parents[1]


def _random_pose(rng):
    return make_transform(Rotation.from_rotvec(rng.normal(0, 1, 3)), rng.normal(0, 100, 3))


def test_transform_round_trips_are_exact():
    rng = np.random.default_rng(0)
    for _ in range(10):
        T = _random_pose(rng)
        np.testing.assert_allclose(invert(T) @ T, np.eye(4), atol=1e-12)
        p = rng.normal(0, 50, (20, 3))
        np.testing.assert_allclose(apply(invert(T), apply(T, p)), p, atol=1e-9)
    np.testing.assert_allclose(rot_z(90.0)[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_pixels_to_base_round_trip_through_the_calibration_chain():
    rng = np.random.default_rng(1)
    cal = ProbeCalibration(ImageGrid(657, 671, 51.3, 50.0, 1.5), T_flange_probe=_random_pose(rng))
    T_bf = _random_pose(rng)
    rows, cols = rng.uniform(0, 656, 50), rng.uniform(0, 670, 50)
    pts = cal.pixels_to_base(rows, cols, T_bf)
    r2, c2, y = cal.base_to_pixels(pts, T_bf)
    np.testing.assert_allclose(r2, rows, atol=1e-9)
    np.testing.assert_allclose(c2, cols, atol=1e-9)
    np.testing.assert_allclose(y, 0.0, atol=1e-9)
    # The image centre column on the first row is the probe origin shifted by the lens offset.
    p = cal.grid.to_probe(0.0, 335.0)
    np.testing.assert_allclose(p, [0.0, 0.0, 1.5], atol=1e-12)
    np.testing.assert_allclose(cal.flange_for_probe(cal.base_from_probe(T_bf)), T_bf, atol=1e-9)


def test_3d_line_recovered_from_noisy_points_with_outliers():
    rng = np.random.default_rng(2)
    d = np.array([0.8, 0.1, 0.59])
    d /= np.linalg.norm(d)
    p0 = np.array([10.0, -5.0, 20.0])
    t = np.linspace(-10, 10, 40)
    pts = p0 + np.outer(t, d) + rng.normal(0, 0.15, (40, 3))
    outliers = p0 + rng.uniform(-15, 15, (8, 3))
    line = fit_needle_3d(np.vstack([pts, outliers]), eps_mm=1.5, residual_mm=0.6, seed=0)
    assert abs(line.direction @ d) > math.cos(math.radians(1.0))
    assert line.distance(p0[None])[0] < 0.1
    assert line.inliers[:40].mean() > 0.9 and line.inliers[40:].mean() < 0.3
    assert line.rms_mm < 0.3
    with pytest.raises(NeedleNotFound, match="at least 5 needed"):
        fit_needle_3d(pts[:3])
    with pytest.raises(NeedleNotFound, match="DBSCAN"):
        fit_needle_3d(rng.uniform(-100, 100, (10, 3)), eps_mm=0.5)


@pytest.mark.parametrize("phi", [10.0, -10.0, 25.0, -25.0])
@pytest.mark.parametrize("c", [3.0, -3.0])
def test_eq6_signed_angle_and_offset_in_all_quadrants(phi, c):
    u = np.array([math.cos(math.radians(phi)), math.sin(math.radians(phi)), 0.0])
    p0 = np.array([0.0, c, 12.0])  # the needle's projection crosses x = 0 at y = c
    p1, p2 = p0 - 7 * u, p0 + 9 * u
    dp, dth = eq6(p1, p2)
    assert dp == pytest.approx(c, abs=1e-9) and dth == pytest.approx(phi, abs=1e-9)
    assert eq6(p2, p1) == pytest.approx((dp, dth))  # the points are ordered internally
    assert eq6_as_printed(p1, p2) == pytest.approx(abs(phi), abs=1e-9)  # the printed form loses the sign


def test_eq6_offset_is_not_minus_the_shift():
    # A 3 mm shift with a 10 degree rotation needs a 3 / cos(10 deg) move along the short axis.
    T = misaligned_pose(10.0, 3.0)
    adj = reposition(np.array([0.0, 0.0, 20.0]), np.array([1.0, 0.0, 0.0]), T)
    assert abs(adj.dp_mm) == pytest.approx(3.0 / math.cos(math.radians(10.0)), rel=1e-9)
    assert adj.dtheta_deg == pytest.approx(-10.0, abs=1e-9)
    e_p, e_th = plane_errors(np.array([5.0, 0.0, 20.0]), np.array([1.0, 0.0, 0.0]), adj.T_new)
    assert e_p < 1e-9 and e_th < 1e-9


GT = ["segmentation=ground_truth"]  # ground-truth masks + noise: the network path is tested in test_export.py


def test_the_short_line_is_told_from_layers_and_located_to_a_sub_pixel():
    from advseg.robot.localize import short_line_mask, short_line_point

    sp = (0.4, 0.4)
    m = np.zeros((80, 80), bool)
    m[10:13, 5:60] = True  # a fascia seen side-on: 22 mm long
    m[30:34, 40:70] = True  # a piece of a layer: 12 mm, horizontal
    m[50:53, 20:27] = True  # 2.8 mm, horizontal: a layer fragment, not the crossing
    m[60:68, 50:53] = True  # the crossing: 3.2 mm along the depth axis
    keep = short_line_mask(m, sp, 6.0)
    assert keep.sum() == 24 and keep[60:68, 50:53].all()
    assert short_line_point(m, sp, max_length_mm=6.0) == pytest.approx((63.5, 51.0))
    dot = np.zeros((80, 80), bool)
    dot[20:23, 30:34] = True  # a shallow crossing: wider than tall, but only 1.6 mm: any orientation
    assert short_line_mask(dot, sp, 6.0).sum() == 12
    # With the network's probabilities the centre moves with them inside the part (grown by one pixel).
    prob = np.where(dot, 0.9, 0.0)
    prob[20:23, 34] = 0.9  # below the threshold's mask but inside the grown part: pulls the centre right
    r, c = short_line_point(dot, sp, max_length_mm=6.0, prob=prob)
    assert r == pytest.approx(21.0) and c == pytest.approx(32.0)
    assert short_line_point(m & False, sp, max_length_mm=6.0) is None
    only_layers = m.copy()
    only_layers[60:68, 50:53] = False
    only_layers[50:53, 20:27] = False
    assert short_line_point(only_layers, sp, max_length_mm=6.0) is None and short_line_point(only_layers, sp) is not None


def test_short_line_agreement_counts_found_crossings_and_their_distance():
    from types import SimpleNamespace

    from advseg.robot.study import short_line_agreement

    net = SimpleNamespace(detections=[None, (1.0, 1.0), (2.0, 2.0), (9.0, 9.0)])
    gt = SimpleNamespace(detections=[(1.0, 1.0), (1.0, 1.0), (2.0, 5.0), None])  # the last frame shows no needle
    a = short_line_agreement(net, gt, (0.5, 0.5))
    assert a["short_line_recall"] == pytest.approx(2 / 3) and a["short_line_error_mm"] == pytest.approx(0.75)


def test_noise_free_simulated_trial_repositions_exactly():
    sim = SimConfig()
    r = Renderer(sim, 512, 512)
    zero = NoiseConfig(**{k: 0.0 for k in asdict(NoiseConfig())})
    trial, search = TrialConfig(), SearchConfig()
    for theta, dp in ((15.0, 6.0), (-10.0, 3.0)):
        data = prepare_trial(7, theta, dp, sim, r, trial, search)
        res = evaluate_trial(data, zero, search, trial, r, noise_seed=1)
        assert res["found"] and res["success"] and data.monitor_flagged
        assert res["e_p_mm"] < 0.1 and res["e_theta_deg"] < 0.1, res


def test_reposition_cli_table_and_reproducibility(tmp_path):
    over = ["grid.theta_deg=[5,15]", "grid.dp_mm=[0,6]", "grid.trials=2", "sensitivity.scales=[0,1]"]
    a = compose_cfg("reposition", GT + over + [f"paths.output_dir={tmp_path / 'a'}"])
    b = compose_cfg("reposition", GT + over + [f"paths.output_dir={tmp_path / 'b'}"])
    from advseg.cli.reposition import run_reposition

    ra, rb = run_reposition(a), run_reposition(b)
    ja = json.loads((tmp_path / "a" / "results.json").read_text())
    assert ja["n_trials"] == 8 and set(ja["e_p_mm"]) >= {"mean", "std"} and len(ja["cells"]) == 4
    assert ja["n_success"] >= 7  # realistic noise can lose one; the committed 45-trial table has 45/45
    assert (tmp_path / "a" / "table2.md").read_text() == (tmp_path / "b" / "table2.md").read_text()
    assert ra["e_p_mm"] == rb["e_p_mm"]
    for f in ("table2.csv", "errors.png", "trials.csv", "sensitivity.md"):
        assert (tmp_path / "a" / f).exists()
    # With every noise source off the errors vanish; the sensitivity study shows it.
    zero = ja["sensitivity"]["calibration"]["x0"]
    assert zero["e_p_mm"]["mean"] < 0.1 and zero["e_theta_deg"]["mean"] < 0.2




def test_failures_are_named_per_cell_and_each_cell_has_a_3d_figure(tmp_path):
    from advseg.cli.reposition import run_reposition

    out = tmp_path / "few"
    over = ["grid.theta_deg=[5]", "grid.dp_mm=[0,3]", "grid.trials=2", "sensitivity.enabled=false",
            "search.range_mm=1.0", f"paths.output_dir={out}"]  # 3 transverse frames: fewer than the 5 points a fit needs
    s = run_reposition(compose_cfg("reposition", GT + over))
    assert s["n_success"] == 0 and s["failures"] == {"too_few_points": 4}
    assert all(c["failures"] == {"too_few_points": 2} for c in s["cells"].values())
    assert "Failures: too_few_points 4" in (out / "table2.md").read_text()
    rows = list(csv.DictReader((out / "trials.csv").open()))
    assert {r["failure"] for r in rows} == {"too_few_points"} and all("at least 5 needed" in r["reason"] for r in rows)
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["trial_theta5_dp0.png", "trial_theta5_dp3.png"]
    ok = run_reposition(compose_cfg("reposition", GT + ["grid.theta_deg=[10]", "grid.dp_mm=[3]", "grid.trials=1",
                                                   "sensitivity.enabled=false", f"paths.output_dir={tmp_path / 'ok'}"]))
    assert ok["n_success"] == 1 and ok["failures"] == {}
    assert (tmp_path / "ok" / "figures" / "trial_theta10_dp3.png").stat().st_size > 10000


def test_table2_with_a_trained_network_in_the_loop_matches_its_recorded_count(learned_run, tmp_path):
    """The paper's loop with a network segmenting the transverse frames: a 1-cell grid, 2 trials.

    The counts were recorded from this tiny model (64 x 64, 9 training frames) and pin the whole
    path: its transverse crossings are partly missed (short-line recall 0.36), so one trial fails,
    where ground-truth masks reposition both. Which named failure that borderline trial meets
    depends on the CPU's kernels, through the tiny model's training: too few points to fit on an
    Intel Xeon (AVX-512, no VNNI), the needle not visible after the move on an AMD EPYC (AVX-512
    with VNNI and BF16), no cluster of crossing points on an AMD EPYC with AVX2 only. Each is a
    failure of the network's transverse segmentation, never of the ground-truth path. The short-line
    recall was 0.36 on both AVX-512 machines and 0.28 on the AVX2 one; a broken path gives 0 or 1.
    """
    from advseg.cli.reposition import run_reposition
    from advseg.robot import FAILURES

    run, _ = learned_run
    s = run_reposition(compose_cfg("reposition", [
        f"ckpt_path={run / 'checkpoints' / 'last.ckpt'}", "grid.theta_deg=[10]", "grid.dp_mm=[3]", "grid.trials=2",
        "sensitivity.enabled=false", "figures=false", f"paths.output_dir={tmp_path}"]))
    assert list(s["config"]["trial"]["image_size"]) == [64, 64]  # frames rendered at the model's input size
    assert s["n_trials"] == 2 and s["n_detected_by_monitor"] == 2
    assert s["n_success"] == 1 and sum(s["failures"].values()) == 1
    assert set(s["failures"]) <= {"too_few_points", "not_visible_after", "no_cluster"} <= set(FAILURES)
    assert 0.2 < s["short_lines"]["recall"]["mean"] < 0.5
    assert s["ground_truth"]["n_success"] == 2 and s["ground_truth"]["failures"] == {}
    assert "1/2" in (tmp_path / "table2.md").read_text()


@pytest.mark.parametrize("s0,s1", [(0.0, 50.0), (10.0, 40.0), (25.0, 50.0)])
def test_a_straight_fit_through_a_bent_needle_has_the_analytic_bias(s0, s1):
    from advseg.geometry import fit_line
    from advseg.robot.nonrigid import (
        cantilever_deflection,
        straight_fit_slope,
        tip_deflection_mm,
    )

    L = 50.0
    tip = tip_deflection_mm(2.0, L)
    assert tip == 2.0 and tip_deflection_mm(2.0, 25.0) == pytest.approx(0.25)  # grows as the cube of the length
    assert cantilever_deflection(L, L, tip) == pytest.approx(tip) and cantilever_deflection(0.0, L, tip) == 0.0
    s = np.linspace(s0, s1, 20001)  # the shaft along x, bent along y
    pts = np.column_stack([s, cantilever_deflection(s, L, tip), np.zeros_like(s)])
    _, d = fit_line(pts)
    measured = math.degrees(math.atan2(abs(d[1]), abs(d[0])))
    expected = math.degrees(math.atan(straight_fit_slope(L, tip, s0, s1)))
    assert measured == pytest.approx(expected, abs=1e-3)
    assert expected > 0.5  # 2 mm of tip deflection tilts the fitted line by a degree or more


def test_bending_and_compression_bias_the_repositioning(tmp_path):
    from advseg.cli.reposition import run_reposition

    off = [f"noise.{k}=0" for k in ("tracking_mm", "tracking_deg", "calibration_mm", "calibration_deg", "latency_ms",
                                     "segmentation_jitter_mm", "outlier_rate", "dropout_rate", "deformation_per_mm")]
    grid = ["grid.theta_deg=[10]", "grid.dp_mm=[3]", "grid.trials=3", "figures=false", "sensitivity.scales=[0,1,3]"]
    s = run_reposition(compose_cfg("reposition", GT + grid + off + [f"paths.output_dir={tmp_path}"]))
    bend = s["sensitivity"]["bending"]
    e = [bend[k]["e_theta_deg"]["mean"] for k in ("x0", "x1", "x3")]
    assert e[0] < 0.1 < e[1] < e[2]  # no bending: exact; 1 mm and 3 mm of tip deflection: growing angle errors
    # Axial compression tilts the fitted line in depth only: the plane (e_p, e_theta) does not notice.
    comp = s["sensitivity"]["compression"]
    assert comp["x3"]["fit_angle_error_deg"]["mean"] > comp["x0"]["fit_angle_error_deg"]["mean"] + 0.3
    assert abs(comp["x3"]["e_theta_deg"]["mean"] - comp["x0"]["e_theta_deg"]["mean"]) < 0.05
    assert bend["x3"]["fit_angle_error_deg"]["mean"] > bend["x1"]["fit_angle_error_deg"]["mean"]
    assert "| bending |" in (tmp_path / "sensitivity.md").read_text()


def test_tissue_drag_turns_the_needle_about_its_skin_entry():
    sim = SimConfig()
    r = Renderer(sim, 256, 256)
    only_drag = NoiseConfig(**{**{k: 0.0 for k in asdict(NoiseConfig())}, "deformation_per_mm": 0.2})
    trial, search = TrialConfig(), SearchConfig()
    data = prepare_trial(11, 15.0, 6.0, sim, r, trial, search)
    x: dict = {}
    res = evaluate_trial(data, only_drag, search, trial, r, noise_seed=3, details=x)
    nd, after = data.scene.needle, x["needle_after"]
    assert np.allclose(after.entry, nd.entry) and after.length == pytest.approx(nd.length)  # the entry stays
    d, a = np.asarray(nd.direction), np.asarray(after.direction)
    side = a - (a @ d) * d  # the new direction is the half shaft plus the drag, normalised
    drag = float(np.linalg.norm(side) / (a @ d) * 0.5 * nd.length)  # the drag at the middle of the shaft, mm
    assert abs(side[2]) < 1e-12  # the drag is level: sideways, no depth change
    # Seen from above the shaft turned by atan(drag / half its horizontal length).
    h0, h1 = np.asarray(nd.direction)[:2], np.asarray(after.direction)[:2]
    turn = math.degrees(math.acos(min(1.0, h0 @ h1 / np.linalg.norm(h0) / np.linalg.norm(h1))))
    alpha = math.asin(abs(nd.direction[2]))
    assert drag > 0.1 and turn == pytest.approx(math.degrees(math.atan(drag / (0.5 * nd.length * math.cos(alpha)))), rel=1e-3)
    assert res["e_theta_deg"] == pytest.approx(turn, abs=0.15)  # the rest of e_theta: the fit on noise-free masks


MIN_SPEARMAN = 0.5


def test_calibration_picks_the_closest_qualifying_level_set(tmp_path):
    from advseg.cli.reposition import run_reposition

    over = ["grid.theta_deg=[5,15]", "grid.dp_mm=[0,6]", "grid.trials=2", "figures=false", "sensitivity.scales=[0,1]",
            "calibrate.enabled=true", "calibrate.deformation_per_mm=[0.03,0.3]", "calibrate.drag_rotation_per_deg=[0,0.2]",
            "calibrate.calibration_mm=[0.2]", "calibrate.calibration_deg=[0.2]", "calibrate.bend_mm=[0]",
            f"calibrate.min_spearman={MIN_SPEARMAN}", "calibrate.noise_repeats=3", f"paths.output_dir={tmp_path}"]
    run_reposition(compose_cfg("reposition", GT + over))
    report = json.loads((tmp_path / "calibrated" / "calibration.json").read_text())
    assert report["n_level_sets"] == 4 and report["noise_repeats"] == 3
    # the rule, recomputed from the grid: qualifying sets have both rho above the threshold, the closest wins
    qualifying = [x for x in report["grid"] if min(x["spearman"].values()) > MIN_SPEARMAN]
    assert report["n_qualifying"] == len(qualifying) and 0 < len(qualifying) < 4  # the threshold must bite
    closest = min(qualifying, key=lambda x: x["max_relative_difference"])
    assert report["best"]["noise"] == closest["noise"]
    closest_overall = min(report["grid"], key=lambda x: x["max_relative_difference"])
    assert closest_overall["noise"] != closest["noise"]  # so the trend rule, not closeness alone, decides here
    assert all(x["e_p_mm"]["n"] == 3 * 8 for x in report["grid"])  # 8 trials, each with 3 noise draws
    assert (tmp_path / "calibrated" / "table2.md").read_text().count("/6)") == 4  # each cell: 2 trials x 3 draws
    best = report["best"]
    by = {(x["noise"]["deformation_per_mm"], x["noise"]["drag_rotation_per_deg"]): x for x in report["grid"]}
    assert by[(0.3, 0.0)]["e_p_mm"]["mean"] > by[(0.03, 0.0)]["e_p_mm"]["mean"]  # more drag, larger e_p
    assert by[(0.03, 0.2)]["e_theta_deg"]["mean"] > by[(0.03, 0.0)]["e_theta_deg"]["mean"]  # turning, larger e_theta
    table = (tmp_path / "calibrated" / "table2.md").read_text()  # the table is the winner's, not another set's
    assert f"e_p {best['e_p_mm']['mean']:.2f} +- {best['e_p_mm']['std']:.2f} mm" in table
    for f in ("calibration.md", "table2.md", "sensitivity.md"):
        assert (tmp_path / "calibrated" / f).is_file()


def test_slice_thickness_study_shape():
    from advseg.sim.slice_thickness import analytic_length, slice_thickness_study

    rows = slice_thickness_study(np.array([0.0, 5.0, 30.0, 60.0, 85.0]), beam_width_mm=1.2, image_size=(164, 168))
    s = [r["ssim"] for r in rows]
    assert s[0] < s[2] < s[3] < s[4]
    assert abs(s[1] - s[0]) < 0.05  # nearly flat for small misalignment
    assert analytic_length(90.0, 30.0, 1.2) == pytest.approx(1.2 * math.tan(math.radians(30.0)))
    r85 = rows[-1]
    assert r85["visible_length_mm"] == pytest.approx(r85["analytic_length_mm"], rel=0.05)
