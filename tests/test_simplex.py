"""Kuhn simplex interpolation: exactness on affine functions, continuity, periodic wrap."""

import itertools

import numpy as np
import pytest

from asmpc.numerics import GridSpec, SimplexInterpolator, simplex_interpolate

GRIDS = [
    GridSpec((-1.0,), (3.0,), (7,), (False,)),
    GridSpec((-1.0, -2.0), (3.0, 2.5), (5, 9), (False, False)),
    GridSpec((-1.0, -2.0, 0.0), (3.0, 2.0, 1.0), (5, 7, 4), (False, False, False)),
    GridSpec((0.0, 0.0, -1.0, 0.0, 2.0), (1.0, 2.0, 1.0, 1.0, 3.0), (3, 4, 5, 3, 4), (False,) * 5),
]


@pytest.mark.parametrize("grid", GRIDS, ids=lambda g: f"{g.ndim}d")
def test_reproduces_random_affine_functions_exactly(grid):
    rng = np.random.default_rng(grid.ndim)
    for _ in range(5):
        a, b = rng.normal(size=grid.ndim), rng.normal()
        V = (grid.nodes() @ a + b).reshape(grid.shape)
        pts = rng.uniform(grid.lower, grid.upper, size=(500, grid.ndim))
        np.testing.assert_allclose(simplex_interpolate(V, grid, pts), pts @ a + b, atol=1e-12, rtol=0)


def test_reproduces_node_values_and_weights_are_a_partition_of_unity():
    g = GRIDS[2]
    rng = np.random.default_rng(0)
    V = rng.normal(size=g.shape)
    np.testing.assert_allclose(simplex_interpolate(V, g, g.nodes()), V.ravel(), atol=1e-12)
    it = SimplexInterpolator(g)
    flat, w = it.stencil(rng.uniform(g.lower, g.upper, size=(200, 3)).T)
    assert np.all(w >= -1e-15)
    np.testing.assert_allclose(w.sum(axis=0), 1.0, atol=1e-14)
    assert flat.min() >= 0 and flat.max() < it.padded_size


def test_continuous_across_cell_faces_and_simplex_boundaries():
    """Points straddling a face (or a diagonal inside a cell) by ±1e-9 get values within
    the Lipschitz bound of the interpolant: no jump anywhere."""
    g = GRIDS[2]
    rng = np.random.default_rng(1)
    V = rng.normal(size=g.shape)
    lip = np.abs(np.diff(V, axis=0)).max() / g.spacing[0] + np.abs(np.diff(V, axis=1)).max() / g.spacing[1] \
        + np.abs(np.diff(V, axis=2)).max() / g.spacing[2]
    h = 1e-9
    base = rng.uniform(g.lower, g.upper, size=(300, 3))
    # snap axis 0 to a node (a cell face) and make fractions 1 and 2 equal (a simplex face)
    face = base.copy()
    face[:, 0] = g.lower[0] + g.spacing[0] * rng.integers(1, g.shape[0] - 1, 300)
    frac1 = (face[:, 1] - g.lower[1]) / g.spacing[1] % 1
    face[:, 2] = g.lower[2] + g.spacing[2] * (np.floor((face[:, 2] - g.lower[2]) / g.spacing[2]) + frac1)
    face = np.clip(face, g.lower, g.upper)
    for d in itertools.product([-h, h], repeat=3):
        diff = np.abs(simplex_interpolate(V, g, face + np.array(d)) - simplex_interpolate(V, g, face))
        assert diff.max() <= 2 * lip * h * 3


def test_periodic_axis_wraps():
    g = GridSpec((0.0, -np.pi), (2.0, np.pi), (3, 8), (False, True))
    rng = np.random.default_rng(2)
    V = rng.normal(size=g.shape)
    pts = np.column_stack([rng.uniform(0, 2, 100), rng.uniform(-np.pi, np.pi, 100)])
    v0 = simplex_interpolate(V, g, pts)
    for k in (-2, -1, 1, 3):
        shifted = pts + np.array([0.0, 2 * np.pi * k])
        np.testing.assert_allclose(simplex_interpolate(V, g, shifted), v0, atol=1e-10)
    # across the seam, between the last node (3π/4) and node 0 (= π = -π), it is linear
    x = 1.0
    th = np.linspace(3 * np.pi / 4, np.pi, 7)
    got = simplex_interpolate(V, g, np.column_stack([np.full(7, x), th]))
    t = (th - 3 * np.pi / 4) / (np.pi / 4)
    want = (1 - t) * V[1, 7] + t * V[1, 0]
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_outside_the_grid_extends_the_boundary_values():
    g = GRIDS[1]
    V = np.random.default_rng(3).normal(size=g.shape)
    inside = np.array([[3.0, 0.3], [-1.0, 2.5], [1.2, -2.0]])
    outside = inside + np.array([[5.0, 0.0], [-1.0, 4.0], [0.0, -3.0]])
    np.testing.assert_allclose(simplex_interpolate(V, g, outside), simplex_interpolate(V, g, inside), atol=1e-12)


def test_numpy_and_jax_give_the_same_values():
    import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    g = GridSpec((-1.0, -2.0, -np.pi), (3.0, 2.0, np.pi), (5, 7, 8), (False, False, True))
    rng = np.random.default_rng(4)
    V = rng.normal(size=g.shape)
    pts = rng.uniform(-4, 4, size=(300, 3))
    got = np.asarray(simplex_interpolate(jnp.asarray(V), g, jnp.asarray(pts), jnp))
    np.testing.assert_allclose(got, simplex_interpolate(V, g, pts), atol=1e-13)


def test_grid_rejects_degenerate_axes():
    with pytest.raises(ValueError, match="at least 2 points"):
        GridSpec((0.0,), (1.0,), (1,), (False,))
    with pytest.raises(ValueError, match="must exceed"):
        GridSpec((1.0,), (1.0,), (3,), (False,))


PERIODIC = [
    GridSpec((-1.0, -2.0, -np.pi), (3.0, 2.0, np.pi), (5, 7, 8), (False, False, True)),
    GridSpec((-3.0, -3.0, -np.pi, 0.8, -0.6), (3.0, 3.0, np.pi, 1.9, 0.6), (5, 6, 6, 4, 5),
             (False, False, True, False, False)),
]


@pytest.mark.parametrize("grid", GRIDS + PERIODIC, ids=lambda g: f"{g.ndim}d{'p' if any(g.periodic) else ''}")
def test_one_point_in_python_floats_is_the_numpy_pass_to_the_bit(grid):
    """interpolate_point (the runtime's value() and small values() batches) does the numpy
    pass's operations in its order: the same bits, on random points inside and outside the
    grid, on nodes and on cell faces (tied fractions), and across the periodic seam."""
    rng = np.random.default_rng(7 + grid.ndim)
    it = SimplexInterpolator(grid)
    table = it.pad(rng.normal(size=grid.shape))
    lo, hi, h = np.asarray(grid.lower), np.asarray(grid.upper), np.asarray(grid.spacing)
    pts = lo + (hi - lo) * rng.uniform(-0.2, 1.2, (600, grid.ndim))
    pts[:100] = lo + h * rng.integers(0, 3, (100, grid.ndim))                  # nodes
    pts[100:200] = lo + h * (rng.integers(0, 3, (100, grid.ndim)) + 0.5)       # all fractions tied
    pts[200:250, 0] = pts[200:250, 1 % grid.ndim]                                # some ties across axes
    ref = it(table, np.ascontiguousarray(pts.T))
    one = np.array([it.interpolate_point(table, p) for p in pts])
    assert np.array_equal(ref, one)


def test_the_runtime_values_of_a_few_states_are_its_values_of_many(small_tables):
    """Controller.values: point by point up to VALUES_BY_POINT states, one numpy pass beyond;
    the same numbers either way, and value() agrees."""
    from asmpc.online import Controller
    c = Controller(small_tables)
    rng = np.random.default_rng(3)
    S = np.column_stack([rng.uniform(-4, 4, 40), rng.uniform(-4, 4, 40), rng.uniform(-3, 3, 40)])
    t = (1.0, -0.5, 0.3)
    many = c.values(S, t)
    few = np.concatenate([c.values(S[k:k + 4], t) for k in range(0, 40, 4)])
    one = np.array([c.value(s, t) for s in S])
    assert len(S) > Controller.VALUES_BY_POINT >= 4
    assert np.array_equal(many, few, equal_nan=True) and np.array_equal(many, one, equal_nan=True)
    assert np.isfinite(many).sum() > 30
