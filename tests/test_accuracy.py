"""The unicycle LQ problem of thesis §5.6.1: DP V_T against the Pontryagin algorithm."""

import numpy as np
import pytest

from asmpc.models import Unicycle
from asmpc.numerics import rk4_integrate
from asmpc.verification.accuracy import (UNICYCLE_LQ_LEVELS, unicycle_lq_dp, unicycle_lq_reference,
                                         unicycle_lq_states)
from asmpc.verification.unicycle_lq import UnicycleLQ, value


def test_pontryagin_reference_is_consistent_with_our_unicycle():
    """Our model flown with the reference's optimal controls from our pose (target at the
    origin) pays exactly the reference's cost: the Isaacs mapping is right."""
    prob = UnicycleLQ()
    m = Unicycle(prob.w_min, prob.w_max, prob.u_max)
    dt = prob.horizon_s / prob.intervals
    for e in unicycle_lq_states(3, seed=5):
        J, U = value(prob, e)
        x = e.copy()
        for u in U:
            x = rk4_integrate(lambda z, uu, xp: m.f(z, uu, None, xp), x, u, dt, 10)
        ours = 0.5 * (prob.Q[0] * x[0] ** 2 + prob.Q[1] * x[1] ** 2 + prob.Q[2] * x[2] ** 2) + \
            0.5 * dt * np.sum(U ** 2 * np.array(prob.R))
        assert ours == pytest.approx(J, abs=1e-9)


@pytest.fixture(scope="module")
def reference():
    states = unicycle_lq_states(20)
    return states, unicycle_lq_reference(states)


@pytest.fixture(scope="module")
def reference10():
    """The first 10 of reference()'s 20 states (the Pontryagin solves are ~1 s each): they
    hold the largest error of all 20 at both levels (states 3 and 9), so the refinement ratio
    asserted below is the one of the 20; the 20 are checked by test_unicycle_lq_third_level."""
    states = unicycle_lq_states(20)[:10]
    return states, unicycle_lq_reference(states)


def test_unicycle_lq_dp_converges_to_the_pontryagin_value(reference10):
    """10 states; the error must fall under refinement (first order: ratio <= 0.6) and the DP
    may undercut the reference only by interpolation error (<= 0.05). The third, finer
    level is in docs/accuracy.md (make accuracy)."""
    states, ref = reference10
    errs = []
    for level in UNICYCLE_LQ_LEVELS[:2]:
        v, _ = unicycle_lq_dp(level, states)
        errs.append(np.abs(v - ref).max())
        assert np.all(v >= ref - 0.05)
    assert errs[1] <= 0.6 * errs[0], errs


@pytest.mark.slow
def test_unicycle_lq_third_level(reference):
    states, ref = reference
    vs = [unicycle_lq_dp(level, states)[0] for level in UNICYCLE_LQ_LEVELS]
    # the default test's undercut bound at its two levels, on all 20 states
    assert all(np.all(v >= ref - 0.05) for v in vs[:2])
    errs = [np.abs(v - ref).max() for v in vs]
    assert errs[2] <= 0.6 * errs[1] <= 0.36 * errs[0], errs
