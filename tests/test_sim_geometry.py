"""Simulator geometry: masks against the analytic needle projection, misalignment, transverse view."""

import numpy as np
import pytest

from advseg.sim import Renderer, SimConfig, beam_width, misaligned_pose, sample_scene
from advseg.transforms import compose, rot_z, translation


def _scene(angle=30.0, length=45.0, w_focus=1.5, w_skin=1.5001, seed=0):
    cfg = SimConfig()
    rng = np.random.default_rng(seed)
    scene = sample_scene(rng, cfg, with_needle=True)
    nd = scene.needle
    a = np.radians(angle)
    nd.entry = np.array([-27.0, 0.0, 0.0])
    nd.direction = np.array([np.cos(a), 0.0, np.sin(a)])
    nd.insertion_angle_deg = angle
    nd.length = length
    scene.imaging.update(beam_width_focus_mm=w_focus, beam_width_skin_mm=w_skin, elevation_focus_mm=25.0)
    return cfg, scene


def _pixel_mm(renderer, rows, cols):
    g = renderer.grid
    return g.x_mm()[cols], g.z_mm()[rows]


def test_in_plane_mask_matches_analytic_projection():
    cfg, scene = _scene()
    r = Renderer(cfg, 256, 256)
    fr = r.render(scene, np.eye(4), np.random.default_rng(0))
    nd = scene.needle
    rows, cols = np.nonzero(fr.mask)
    x, z = _pixel_mm(r, rows, cols)
    # Distance of every mask pixel to the analytic segment entry -> tip (in the x-z plane).
    p0, p1 = nd.entry[[0, 2]], nd.tip[[0, 2]]
    v = p1 - p0
    t = np.clip(((x - p0[0]) * v[0] + (z - p0[1]) * v[1]) / (v @ v), 0, 1)
    dist = np.hypot(x - (p0[0] + t * v[0]), z - (p0[1] + t * v[1]))
    assert dist.max() <= nd.diameter / 2 + 1e-9
    # Every pixel whose centre lies within 0.8 r of the axis (and in view) is in the mask.
    X, Z = r.X, r.Z
    tt = np.clip(((X - p0[0]) * v[0] + (Z - p0[1]) * v[1]) / (v @ v), 0, 1)
    dd = np.hypot(X - (p0[0] + tt * v[0]), Z - (p0[1] + tt * v[1]))
    assert fr.mask[dd <= 0.8 * nd.diameter / 2].all()
    # Record: tip pixel, angle and visible length agree with the geometry.
    rec = fr.record
    row, col = r.grid.to_pixel(nd.tip[0], nd.tip[2])
    assert rec["tip_row"] == pytest.approx(float(row)) and rec["tip_col"] == pytest.approx(float(col))
    assert rec["angle_deg"] == pytest.approx(30.0, abs=1e-9)
    x_in = -cfg.probe.width_mm / 2  # needle enters the view at the left edge
    s_in = (x_in - nd.entry[0]) / np.cos(np.radians(30))
    assert rec["visible_length_mm"] == pytest.approx(nd.length - s_in, rel=0.01)
    assert rec["tip_visible"]


def test_visible_length_shrinks_with_misalignment():
    cfg, scene = _scene(w_focus=1.2, w_skin=3.0)
    r = Renderer(cfg, 192, 192)
    lengths, areas = [], []
    for theta in (0.0, 5.0, 10.0, 15.0):
        fr = r.render(scene, misaligned_pose(theta, 0.0), np.random.default_rng(0))
        lengths.append(fr.record["visible_length_mm"])
        areas.append(fr.mask.sum())
    assert all(a > b for a, b in zip(lengths, lengths[1:])), lengths
    assert all(a > b for a, b in zip(areas, areas[1:])), areas
    assert lengths[-1] < 0.35 * lengths[0]
    # A shift along the short axis larger than the beam hides the needle completely.
    fr = r.render(scene, misaligned_pose(0.0, 4.0), np.random.default_rng(0))
    assert not fr.mask.any() and fr.record["visible_length_mm"] == 0.0


@pytest.mark.parametrize("angle", [20.0, 30.0, 45.0])
def test_transverse_needle_is_a_short_line_of_length_W_tan_a(angle):
    W = 1.5
    cfg, scene = _scene(angle=angle, w_focus=W, w_skin=W * 1.0001)
    r = Renderer(cfg, 512, 512)
    pose = compose(translation(x=-5.0), rot_z(90.0))
    fr = r.render(scene, pose, np.random.default_rng(0))
    expected = W * np.tan(np.radians(angle))
    assert fr.record["visible_length_mm"] == pytest.approx(expected, rel=0.02)
    rows, cols = np.nonzero(fr.mask)
    z_extent = (rows.max() - rows.min() + 1) * r.grid.spacing[0]
    # The projected visible run is vertical (the needle points along the short axis) and the mask
    # ends where the needle leaves the beam; across it the mask is one needle diameter wide.
    assert z_extent == pytest.approx(expected, abs=2 * r.grid.spacing[0])
    x_extent = (cols.max() - cols.min() + 1) * r.grid.spacing[1]
    assert x_extent == pytest.approx(scene.needle.diameter, abs=2 * r.grid.spacing[1])
    # The short line sits where the needle crosses the plane (world x = -5 mm).
    nd = scene.needle
    s_cross = (-5.0 - nd.entry[0]) / nd.direction[0]
    z_cross = nd.entry[2] + s_cross * nd.direction[2]
    assert np.mean(r.grid.z_mm()[rows]) == pytest.approx(z_cross, abs=0.1)


def test_beam_width_is_narrowest_at_elevation_focus():
    im = {"elevation_focus_mm": 25.0, "beam_width_focus_mm": 1.0, "beam_width_skin_mm": 3.0}
    z = np.linspace(0, 50, 101)
    w = beam_width(z, im)
    assert w.min() == pytest.approx(1.0) and z[np.argmin(w)] == pytest.approx(25.0)
    assert w[0] == pytest.approx(3.0)


def test_needle_brighter_than_background_and_shadow_below():
    cfg, scene = _scene(angle=20.0)
    scene.fascia, scene.distractors, scene.hypoechoic, scene.boundaries = [], [], [], []
    scene.layer_db = np.zeros(1)
    scene.needle.shadow_factor = 0.3
    r = Renderer(cfg, 256, 256)
    fr = r.render(scene, np.eye(4), np.random.default_rng(1))
    img = fr.image.astype(float)
    assert img[fr.mask].mean() > img[~fr.mask].mean() + 40
    # Column through the middle of the shaft: tissue deep below the needle is darker than above.
    rows, cols = np.nonzero(fr.mask)
    c = int(np.median(cols))
    top = rows[cols == c].min()
    above = img[max(top - 40, 0) : top - 10, c - 2 : c + 3].mean()
    below = img[top + 40 : top + 70, c - 2 : c + 3].mean()
    assert below < above


def test_near_needle_fascia_run_alongside_the_shaft():
    base = SimConfig().to_dict()
    cfg = SimConfig.from_dict({**base, "fascia": {**base["fascia"], "needle_parallel_fraction": 1.0,
                                                  "near_needle_fraction": 1.0, "near_needle_mm": [0.5, 2.0]}})
    gaps = []
    for seed in range(20):
        scene = sample_scene(np.random.default_rng(seed), cfg)
        nd = scene.needle
        mid = nd.entry + 0.5 * nd.max_length * nd.direction
        for f in scene.fascia:
            gap = float(f.surface.height(np.array(mid[0]), np.array(0.0))) - mid[2]
            assert 0.5 - f.surface.amp - 1e-9 <= abs(gap) <= 2.0 + f.surface.amp + 1e-9  # waviness aside: the drawn offset
            assert f.x0 <= mid[0] <= f.x1
            gaps.append(gap)
    assert min(gaps) < 0 < max(gaps)  # above and below the shaft
    # Switched off, the sheets lie anywhere in depth: most are far from the shaft's middle.
    cfg_off = SimConfig.from_dict({**base, "fascia": {**base["fascia"], "needle_parallel_fraction": 1.0}})
    far = [abs(float(f.surface.height(np.array(m[0]), np.array(0.0))) - m[2]) > 3.0
           for s in range(20) for sc in [sample_scene(np.random.default_rng(s), cfg_off)]
           for m in [sc.needle.entry + 0.5 * sc.needle.max_length * sc.needle.direction] for f in sc.fascia]
    assert np.mean(far) > 0.6
