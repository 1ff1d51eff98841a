"""The attainable cloud: re-integration, ε-net merging, Hausdorff figures."""

import numpy as np

from asmpc.numerics import rk4_step
from asmpc.numerics.se2 import wrap_angle
from asmpc.offline.cloud import control_sequences, merge_epsilon_net


def _reintegrate(model, cost, seq, segment_s, substeps):
    x = np.zeros(3)
    c = 0.0
    states = [x]
    h = segment_s / substeps
    for u in seq:
        for _ in range(substeps):
            z = rk4_step(lambda z, u, xp: np.concatenate([model.f(z[:3], u, None, np), [cost(z[:3], u, np)]]),
                         np.concatenate([x, [0.0]]), u, h, np)
            x, c = z[:3], c + z[3]
            states.append(x)
    return np.array(states), c


def test_every_cloud_point_is_the_reintegration_of_its_own_controls(small_build, small_config):
    cloud, cfg = small_build.cloud, small_config
    h = cfg.horizon
    for i in range(len(cloud.cost)):
        path, c = _reintegrate(cfg.model, cfg.cost, cloud.controls[i], h.segment_s, h.substeps_per_segment)
        np.testing.assert_allclose(cloud.paths[i], path, atol=1e-12)
        np.testing.assert_allclose(cloud.points[i, :2], path[-1, :2], atol=1e-12)
        assert abs(wrap_angle(cloud.points[i, 2] - path[-1, 2])) < 1e-12
        np.testing.assert_allclose(cloud.cost[i], c, atol=1e-12)


def test_unicycle_straight_line_closed_form(small_build, small_config):
    """Full speed, no turn for Δ: the end point is (w Δ, 0, 0) with cost (1 + r_w w²) Δ."""
    cloud, cfg = small_build.cloud, small_config
    w = cfg.model.max_speed_mps
    i = int(np.argmax(cloud.points[:, 0]))
    np.testing.assert_allclose(cloud.points[i], [w * cfg.horizon.delta_s, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(cloud.controls[i], [[0.0, w]] * cfg.horizon.segments, atol=0)


def test_epsilon_net_keeps_the_cheapest_point_of_each_cell():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, size=(5000, 3))
    cost = rng.uniform(0, 1, 5000)
    res = (0.25, 0.25, 0.5)
    keep = merge_epsilon_net(pts, cost, res, heading_axes=(2,))
    cells = np.floor(np.column_stack([pts[:, :2], wrap_angle(pts[:, 2])]) / res).astype(int)
    kept_cells = {tuple(c) for c in cells[keep]}
    assert len(kept_cells) == len(keep)                          # one point per cell
    assert kept_cells == {tuple(c) for c in cells}               # every cell represented
    best = {}
    for i, c in enumerate(map(tuple, cells)):
        if c not in best or cost[i] < cost[best[c]]:
            best[c] = i
    assert set(keep.tolist()) == set(best.values())              # and by its cheapest point
    assert np.all(np.diff(cost[keep]) >= 0)                      # sorted cheapest first


def test_sequences_enumerate_every_combination():
    levels = np.array([[0.0], [1.0], [2.0]])
    seqs = control_sequences(levels, 3)
    assert seqs.shape == (27, 3, 1)
    assert len({tuple(s.ravel()) for s in seqs}) == 27


def test_hausdorff_estimate_is_recorded_and_within_the_bound(small_build):
    assert 0 < small_build.hausdorff_estimate <= small_build.hausdorff_bound
    assert small_build.reference_points > len(small_build.cloud.cost)
