"""The runtime's allocation-free evaluator equals the reference Kuhn interpolation."""

import math

import numpy as np
import pytest

from asmpc.numerics import GridSpec, SimplexInterpolator
from asmpc.online.cloud_values import CloudValues, HaloTable, halo_table, se2_grid_bounds

GRIDS = [
    GridSpec((-1.0,), (3.0,), (7,), (False,)),
    GridSpec((0.0,), (2 * math.pi,), (9,), (True,)),
    GridSpec((-1.0, -2.0), (3.0, 2.5), (5, 9), (False, True)),
    GridSpec((-2.0, -2.0, -math.pi), (2.0, 2.0, math.pi), (9, 7, 12), (False, False, True)),
    GridSpec((0.0, 0.0, -1.0, 0.0), (1.0, 2.0, 1.0, 1.0), (4, 5, 3, 6), (False, True, False, True)),
]


def _reference(grid, V, g):
    """SimplexInterpolator (clamp + wrap) at grid-unit coordinates g (n, N)."""
    it = SimplexInterpolator(grid)
    return it.interpolate_grid_units(it.pad(V), g)


@pytest.mark.parametrize("grid", GRIDS, ids=lambda g: f"{g.ndim}d-{''.join('p' if p else 'b' for p in g.periodic)}")
def test_equals_reference_interpolation_for_random_affine_maps(grid):
    """Random V, random cloud, random affine maps that push points well outside the bounds
    (clamped axes) and around the period (wrapped axes): J equals cost + the reference."""
    rng = np.random.default_rng(grid.ndim)
    n, N = grid.ndim, 300
    V = rng.normal(size=grid.shape)
    pts = rng.uniform(-1.5, 1.5, size=(N, n))
    cost = rng.uniform(0, 2, size=N)
    shape = np.asarray(grid.shape, float)
    # maps: random linear part with entries in [-2, 2], offset anywhere in [-1, n_i]
    lin_bound = 2.0 * 1.5 * n
    g_low = np.full(n, -1.0 - lin_bound)
    g_high = shape + lin_bound
    cv = CloudValues(HaloTable(grid, V, g_low, g_high), pts, cost, g_low, g_high, chunk_size=128)
    assert len(cv.bounds) == 3
    for _ in range(20):
        A = np.column_stack([rng.uniform(-2, 2, size=(n, n)), rng.uniform(-1, shape)])
        g = A @ np.vstack([pts.T, np.ones(N)])
        want = cost + _reference(grid, V, g)
        cv.set_map(A)
        got = np.concatenate([cv.values(k).copy() for k in range(len(cv.bounds))])
        np.testing.assert_allclose(got, want, atol=1e-12, rtol=0)


def test_exact_on_nodes_and_on_affine_values():
    """Points on nodes return the node values; an affine V is reproduced exactly inside."""
    g = GRIDS[3]
    rng = np.random.default_rng(5)
    V = rng.normal(size=g.shape)
    nodes = np.stack(np.meshgrid(*[np.arange(s, dtype=float) for s in g.shape], indexing="ij")).reshape(3, -1).T
    A = np.column_stack([np.eye(3), np.zeros(3)])
    lo, hi = [-1, -1, -1], np.asarray(g.shape, float) + 1
    cv = CloudValues(HaloTable(g, V, lo, hi), nodes, np.zeros(len(nodes)), lo, hi)
    cv.set_map(A)
    np.testing.assert_allclose(cv.values(0), V.ravel(), atol=1e-13, rtol=0)
    a, b = rng.normal(size=3), rng.normal()
    lin = (np.stack(np.meshgrid(*[np.arange(s, dtype=float) for s in g.shape], indexing="ij"), -1) @ a + b)
    g_nonper = GridSpec(g.lower, g.upper, g.shape, (False, False, False))
    inside = rng.uniform(0, np.asarray(g.shape) - 1.0, size=(400, 3))
    lo, hi = [-1, -1, -1], np.asarray(g.shape, float)
    cv = CloudValues(HaloTable(g_nonper, lin, lo, hi), inside, np.zeros(400), lo, hi)
    cv.set_map(A)
    np.testing.assert_allclose(cv.values(0), inside @ a + b, atol=1e-12, rtol=0)


def test_halo_table_is_edge_extension_and_periodic_copy():
    g = GridSpec((0.0, 0.0), (1.0, 1.0), (3, 4), (False, True))
    V = np.arange(12.0).reshape(3, 4)
    H = halo_table(g, V, [2, 1], [1, 3])
    assert H.shape == (3 + 3, 4 + 4)
    np.testing.assert_array_equal(H[2:5, 1:5], V)                 # the table itself
    np.testing.assert_array_equal(H[0, 1:5], V[0])                # edge copies on axis 0
    np.testing.assert_array_equal(H[5, 1:5], V[2])
    np.testing.assert_array_equal(H[2:5, 0], V[:, 3])             # periodic copies on axis 1
    np.testing.assert_array_equal(H[2:5, 5:8], V[:, 0:3])


def test_se2_bounds_cover_every_rotation_and_position():
    g = GRIDS[3]
    rng = np.random.default_rng(2)
    pts = rng.uniform(-0.8, 0.8, size=(200, 3))
    lo, hi = se2_grid_bounds(g, pts)
    inv = 1.0 / g.spacing
    for _ in range(200):
        phi = rng.uniform(-math.pi, math.pi)
        e = np.array([rng.uniform(g.lower[0], g.upper[0]), rng.uniform(g.lower[1], g.upper[1]),
                      rng.uniform(-math.pi, math.pi)])
        c, s = math.cos(phi), math.sin(phi)
        moved = np.column_stack([e[0] + c * pts[:, 0] - s * pts[:, 1], e[1] + s * pts[:, 0] + c * pts[:, 1],
                                 e[2] + pts[:, 2]])
        gu = (moved - np.asarray(g.lower)) * inv
        assert np.all(gu >= lo) and np.all(gu <= hi)


def test_bad_construction_is_refused():
    g = GRIDS[3]
    lo, hi = [0, 0, 0], [1, 1, 1]
    halo = HaloTable(g, np.zeros(g.shape), lo, hi)
    with pytest.raises(ValueError, match="cloud points"):
        CloudValues(halo, np.zeros((4, 2)), np.zeros(4), lo, hi)
    with pytest.raises(ValueError, match="cloud cost"):
        CloudValues(halo, np.zeros((4, 3)), np.zeros(5), lo, hi)
    with pytest.raises(ValueError, match="finite"):
        HaloTable(g, np.zeros(g.shape), [0, 0, -np.inf], hi)
    with pytest.raises(ValueError, match="3 entries"):
        HaloTable(g, np.zeros(g.shape), [0, 0], hi)


def test_one_halo_serves_several_clouds_and_refuses_a_wider_one():
    """A halo sized for the widest cloud serves a narrower one (same values as its own
    halo); a cloud reaching beyond the halo is refused at setup, not read out of bounds."""
    g = GRIDS[3]
    rng = np.random.default_rng(3)
    V = rng.normal(size=g.shape)
    wide_pts, narrow_pts = rng.uniform(-1.5, 1.5, (50, 3)), rng.uniform(-0.4, 0.4, (40, 3))
    wide, narrow = se2_grid_bounds(g, wide_pts), se2_grid_bounds(g, narrow_pts)
    shared = HaloTable(g, V, *wide)
    own = HaloTable(g, V, *narrow)
    assert shared.covers(*narrow) and not own.covers(*wide)
    a, b = CloudValues(shared, narrow_pts, np.zeros(40), *narrow), CloudValues(own, narrow_pts, np.zeros(40), *narrow)
    A = np.column_stack([np.diag(1.0 / g.spacing), [4.0, 3.0, 6.0]])
    a.set_map(A)
    b.set_map(A)
    np.testing.assert_allclose(a.values(0), b.values(0), atol=1e-13, rtol=0)
    with pytest.raises(ValueError, match="does not cover"):
        CloudValues(own, wide_pts, np.zeros(50), *wide)
