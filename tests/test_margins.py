"""Cloud margins (asmpc/offline/margins.py): distance to the cloud's boundary, on synthetic
dense grid clouds with a closed-form boundary distance."""

import numpy as np
import pytest

from asmpc.offline.margins import boundary_mask, cloud_margins, metric_coordinates, unit_directions

H = 0.1   # grid spacing


def _grid(*axes):
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def _disk(r, h=H, centre=(0.0, 0.0)):
    g = np.arange(-2.0, 2.0 + 1e-9, h)
    p = _grid(g, g)
    p = p[np.hypot(p[:, 0], p[:, 1]) <= r + 1e-9]
    return p + np.asarray(centre), r - np.hypot(p[:, 0], p[:, 1])


@pytest.mark.parametrize("r", [1.5, 1.23, 0.97])
def test_disk_margin_is_distance_to_circle_within_one_spacing(r):
    p, true = _disk(r, centre=(3.0, -7.0))
    m, b = cloud_margins(p, (0, 1), return_boundary=True)
    assert m.shape == (len(p),) and np.all(m >= 0) and np.all(np.isfinite(m))
    assert np.all(m[b] == 0)
    assert b.sum() > 20
    # boundary points lie within one spacing of the circle, the outermost points are boundary points
    assert true[b].max() <= H
    assert np.all(b[true < 0.5 * H])
    # every point's margin equals its distance to the circle within one spacing
    assert np.abs(m - true).max() <= H
    assert m.max() == pytest.approx(r, abs=H)


def test_disk_margins_grow_toward_the_centre():
    p, true = _disk(1.5)
    m = cloud_margins(p, (0, 1))
    for direction in ((1, 0), (0, -1), (1, 1), (-1, 1)):
        d = np.asarray(direction, float) / np.hypot(*direction)
        on = np.abs(p @ np.array([-d[1], d[0]])) < 1e-9
        on &= p @ d >= -1e-9
        order = np.argsort(p[on] @ d)          # centre outward
        assert on.sum() >= 8
        assert np.all(np.diff(m[on][order]) <= 1e-12)
    # rings: the mean margin falls with the radius
    ring = np.floor(np.hypot(p[:, 0], p[:, 1]) / (2 * H)).astype(int)
    means = [m[ring == k].mean() for k in range(ring.max() + 1)]
    assert np.all(np.diff(means) < 0)


def test_box_grid_outer_layer_and_exact_face_distance():
    """A 3-D box (x, y, heading) with heading weighted by heading_scale_m: the boundary is
    exactly the outer layer and the margin the exact distance to the nearest face."""
    scale = 2.0
    gx = np.arange(0.0, 1.0 + 1e-9, H)
    gy = np.arange(0.0, 0.6 + 1e-9, H)
    gt = np.arange(-0.2, 0.2 + 1e-9, H / scale)            # metric spacing H on the heading too
    p = _grid(gx, gy, gt)
    m, b = cloud_margins(p, (0, 1, 2), heading_axes=(2,), heading_scale_m=scale, return_boundary=True)
    true = np.minimum.reduce([p[:, 0], 1.0 - p[:, 0], p[:, 1], 0.6 - p[:, 1], scale * (0.2 - np.abs(p[:, 2]))])
    assert np.array_equal(b, true < 1e-9)
    np.testing.assert_allclose(m, true, atol=1e-9)


def test_cylinder_with_weighted_heading_within_one_spacing():
    """A disk in the plane times a heading band; margins in metres (heading × scale)."""
    scale = 0.5
    g = np.arange(-1.0, 1.0 + 1e-9, H)
    gt = np.arange(-1.0, 1.0 + 1e-9, H / scale)            # ±1 rad = ±0.5 m
    p = _grid(g, g, gt)
    p = p[np.hypot(p[:, 0], p[:, 1]) <= 1.0 + 1e-9]
    m, b = cloud_margins(p, (0, 1, 2), heading_axes=(2,), heading_scale_m=scale, return_boundary=True)
    true = np.minimum(1.0 - np.hypot(p[:, 0], p[:, 1]), scale * (1.0 - np.abs(p[:, 2])))
    assert np.all(m >= 0) and np.all(m[b] == 0)
    assert true[b].max() <= H
    assert np.abs(m - true).max() <= H


def test_full_heading_circle_has_no_heading_boundary():
    """Headings all around the circle: the heading is periodic (wrapped), so θ = ±π is no
    boundary and the margin is the planar distance to the box's edges."""
    gx = np.arange(0.0, 1.0 + 1e-9, H)
    gt = np.arange(-np.pi, np.pi - 1e-9, 2 * np.pi / 32)    # metric spacing 0.3 · 2π/32 ≈ 0.06 m
    p = _grid(gx, gx, gt)
    m, b = cloud_margins(p, (0, 1, 2), heading_axes=(2,), heading_scale_m=0.3, return_boundary=True)
    true = np.minimum.reduce([p[:, 0], 1 - p[:, 0], p[:, 1], 1 - p[:, 1]])
    assert np.array_equal(b, true < 1e-9)
    np.testing.assert_allclose(m, true, atol=1e-9)


def test_heading_band_across_pi_is_wrapped():
    """A heading band straddling ±π (stored wrapped to [-π, π)) has the margins of the same
    band around 0: the heading differences are wrapped."""
    scale = 1.0
    gx = np.arange(0.0, 0.8 + 1e-9, H)
    gt = np.arange(-0.3, 0.3 + 1e-9, H)
    base = _grid(gx, gx, gt)
    across = base.copy()
    across[:, 2] = (across[:, 2] + np.pi + np.pi) % (2 * np.pi) - np.pi      # band around π, wrapped
    assert across[:, 2].min() < -3.0 and across[:, 2].max() > 3.0
    m0 = cloud_margins(base, (0, 1, 2), heading_axes=(2,), heading_scale_m=scale)
    m1 = cloud_margins(across, (0, 1, 2), heading_axes=(2,), heading_scale_m=scale)
    np.testing.assert_allclose(m1, m0, atol=1e-9)
    true = np.minimum.reduce([base[:, 0], 0.8 - base[:, 0], base[:, 1], 0.8 - base[:, 1],
                              scale * (0.3 - np.abs(base[:, 2]))])
    np.testing.assert_allclose(m0, true, atol=1e-9)
    # without wrapping, the stored headings would split the band in two at ±π
    m_flat = cloud_margins(across, (0, 1, 2), heading_axes=(), heading_scale_m=scale)
    assert np.abs(m_flat - m0).max() > 2 * H


def test_sliced_cloud_pose_axes_only_and_shapes():
    """(P, N, n) points: one margin per slice and point, over the given (pose) axes only (a
    velocity axis does not enter); slices are independent. A set flat in the metric (all
    headings 0 with the heading in the metric) has no interior: every margin is 0."""
    p, true = _disk(1.0)
    P = 3
    pts = np.zeros((P, len(p), 4))
    for k in range(P):
        pts[k, :, :2] = p * (1 + k)               # slice k: a disk of radius 1 + k
        pts[k, :, 3] = np.random.default_rng(k).uniform(-5, 5, len(p))    # a velocity axis, ignored
    m = cloud_margins(pts, (0, 1))
    assert m.shape == (P, len(p))
    for k in range(P):
        assert np.abs(m[k] - (1 + k) * true).max() <= (1 + k) * H
    flat = cloud_margins(pts, (0, 1, 2), heading_axes=(2,), heading_scale_m=1.0)
    assert flat.shape == (P, len(p)) and np.all(flat == 0)


def test_heading_scale_zero_gives_planar_margins():
    p, true = _disk(1.0)
    pts = np.concatenate([p, np.random.default_rng(0).uniform(-1, 1, (len(p), 1))], axis=1)
    c, per = metric_coordinates(pts, (0, 1, 2), (2,), 0.0)
    assert c.shape == (len(p), 2) and not per.any()
    m = cloud_margins(pts, (0, 1, 2), heading_axes=(2,), heading_scale_m=0.0)
    assert np.abs(m - true).max() <= H


def test_degenerate_clouds():
    assert cloud_margins(np.zeros((1, 3)), (0, 1, 2)).tolist() == [0.0]
    two = np.array([[0.0, 0, 0], [0.1, 0, 0]])
    assert cloud_margins(two, (0, 1, 2)).tolist() == [0.0, 0.0]
    line = np.stack([np.arange(0, 1, H), np.zeros(10)], axis=1)       # a segment has no interior in 2-D
    assert np.all(cloud_margins(line, (0, 1)) == 0)
    dup = np.concatenate([_disk(0.5)[0]] * 2)                          # duplicated points: same margins
    m = cloud_margins(dup, (0, 1))
    np.testing.assert_allclose(m[: len(dup) // 2], m[len(dup) // 2:])
    assert boundary_mask(np.zeros((0, 2)), np.zeros(2), 1.0).shape == (0,)


def test_unit_directions_cover_the_sphere():
    for dim in (1, 2, 3, 5):
        d = unit_directions(dim)
        np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
        probe = np.random.default_rng(1).standard_normal((2000, dim))
        probe /= np.linalg.norm(probe, axis=1, keepdims=True)
        worst = np.degrees(np.arccos(np.clip((probe @ d.T).max(axis=1), -1, 1))).max()
        if dim <= 3:
            assert worst < 45.0        # < 90° − the cone half-angle: a flat face is always found


# --- [cloud] margins = true: the artifact's /clouds/<name>/margin -------------------------------

def _with_margins(text, value="true"):
    assert "\n[cloud]\n" in text
    return text.replace("\n[cloud]\n", f"\n[cloud]\nmargins = {value}\n", 1)


def test_config_margins_key(small_config_text):
    from asmpc.config import ConfigError, load_vehicle_config
    base = load_vehicle_config("a.toml", text=small_config_text)
    assert base.cloud.margins is False
    on = load_vehicle_config("b.toml", text=_with_margins(small_config_text))
    assert on.cloud.margins is True and on.canonical_sha256 != base.canonical_sha256
    off = load_vehicle_config("c.toml", text=_with_margins(small_config_text, "false"))
    assert off.cloud.margins is False and off.canonical_sha256 == base.canonical_sha256   # the default spelt out
    with pytest.raises(ConfigError, match="margins"):
        load_vehicle_config("d.toml", text=_with_margins(small_config_text, "1"))


def test_tiny_unicycle_build_with_margins(small_config_text, small_tables, tmp_path):
    from asmpc.config import load_vehicle_config
    from asmpc.offline import build_tables
    from asmpc.offline.margins import margins_for
    from asmpc.online import load_tables
    assert small_tables.cloud.margin is None                       # the default build stores none
    cfg = load_vehicle_config("m.toml", text=_with_margins(small_config_text))
    build_tables(cfg, tmp_path / "m.h5")
    for lazy in (False, True):
        c = load_tables(tmp_path / "m.h5", lazy=lazy).cloud
        assert c.margin is not None and c.margin.shape == (1, c.n_points)
        assert np.all(np.isfinite(c.margin)) and np.all(c.margin >= 0)
        np.testing.assert_allclose(c.margin, margins_for(cfg, np.asarray(c.points)))
