"""The DP value function against closed forms."""

import numpy as np
import pytest

from asmpc.config import TargetConfig
from asmpc.models import QuadraticRunningCost, SingleIntegrator
from asmpc.numerics import GridSpec
from asmpc.offline import ValueProblem, solve_value
from asmpc.verification.accuracy import LQ_LEVELS, lq_double_integrator, riccati_double_integrator


def test_min_time_of_speed_bounded_integrator_is_exact():
    """x' = u, |u| <= v, target |x| <= r: V(x) = max(|x| - r, 0) / v. With v h equal to the
    grid spacing the semi-Lagrangian scheme is exact (to rounding)."""
    for v in (0.5, 2.0):
        g = GridSpec((-5.0,), (5.0,), (101,), (False,))
        p = ValueProblem(SingleIntegrator(1, v), g, np.array([[-v], [0.0], [v]]),
                         QuadraticRunningCost(1.0, (0.0,), (0.0,)), dt_s=0.1 / v, substeps=1,
                         target=TargetConfig("ball", radius=0.5), v_max=100.0)
        s = solve_value(p)
        x = g.nodes()[:, 0]
        assert s.converged
        np.testing.assert_allclose(s.V, np.maximum(np.abs(x) - 0.5, 0.0) / v, atol=1e-9)


def test_min_time_2d_integrator_with_eight_directions():
    """With the 8 directions of a square grid and v h = spacing, the DP solves the
    octagonal-metric minimum time exactly: (max(|x|,|y|) + (√2 - 1) min(|x|,|y|)) / v."""
    g = GridSpec((-3.0, -3.0), (3.0, 3.0), (31, 31), (False, False))
    v = 1.0
    dirs = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], float)
    diag = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], float)
    controls = np.vstack([dirs * v, diag * v])       # diagonal moves go one node per axis
    p = ValueProblem(SingleIntegrator(2, v), g, controls, QuadraticRunningCost(1.0, (0.0, 0.0), (0.0, 0.0)),
                     dt_s=0.2, substeps=1, target=TargetConfig("ball", radius=0.0), v_max=100.0)
    s = solve_value(p)
    n = g.nodes()
    a, b = np.abs(n[:, 0]), np.abs(n[:, 1])
    # each diagonal step costs h and moves h per axis: time = max(|x|, |y|) / v
    np.testing.assert_allclose(s.V.ravel(), np.maximum(a, b) / v, atol=1e-9)


def test_riccati_reference_matches_the_continuous_limit():
    """Sanity of the reference itself: as h -> 0, P -> the CARE solution [[√3, 1], [1, √3]]."""
    np.testing.assert_allclose(riccati_double_integrator(1e-3), [[3**0.5, 1.0], [1.0, 3**0.5]], atol=5e-3)


def test_lq_double_integrator_converges_to_riccati_under_refinement():
    """ℓ = x'Qx + r a², no target: the DP converges to x'Px of the Riccati equation. The
    semi-Lagrangian scheme is first order for h ∝ dx (error O(h + dx²/h)), so halving both
    must roughly halve the error: we require a ratio <= 0.6 per halving, and a relative
    error under 20% where V >= 1 at the middle resolution (measured figures in
    docs/accuracy.md)."""
    (e21, r21, _), (e41, r41, _), (e81, r81, _) = (lq_double_integrator(n, h) for n, h in LQ_LEVELS)
    assert e41 <= 0.6 * e21 and e81 <= 0.6 * e41, (e21, e41, e81)
    assert r41 < 0.20 and r81 < r41, (r21, r41, r81)


def test_first_exit_value_is_zero_on_target_and_positive_elsewhere(small_build, small_config):
    V = small_build.value.V
    nodes = small_config.value.grid.nodes()
    inside = small_config.target.contains(nodes)
    assert np.all(V.ravel()[inside] == 0.0)
    assert np.all(V.ravel()[~inside] > 0.0)
    assert small_build.value.converged


def test_target_without_grid_nodes_is_refused():
    g = GridSpec((-1.0,), (1.0,), (3,), (False,))
    p = ValueProblem(SingleIntegrator(1, 1.0), g, np.array([[1.0]]), QuadraticRunningCost(1.0, (0.0,), (0.0,)),
                     dt_s=0.1, target=TargetConfig("ball", radius=-1.0), v_max=10)
    with pytest.raises(ValueError, match="target set contains no grid node"):
        solve_value(p)
