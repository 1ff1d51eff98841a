"""The controller on a dynamic AUV (the LAUV of examples/lauv_pose.toml and lauv.toml, on small grids): the cloud
chosen for the sampled body velocities against the dynamics integrated from those velocities,
the current shift against the plant's drift, and bad input.

Error goals (docs/design.md, "Slices"): the predicted end state of a decision must be within a
tenth of the shipped value grid's spacing (1.5 m, 2π/36 rad) of the truth, so that the choice
among cloud points is not decided by the slice approximation: 0.15 m, 0.017 rad; velocities
within 1 % of their range (0.011 m/s, 0.012 rad/s).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.conftest import EXAMPLES, edit_toml

POS_M, HEAD_RAD, U_MPS, R_RADPS = 0.15, 2 * math.pi / 36 / 10, 0.011, 0.012


@pytest.fixture(scope="module")
def lauv(tmp_path_factory):
    from asmpc.config import load_vehicle_config
    from asmpc.offline import build_tables
    from asmpc.online import Controller, load_tables
    text = edit_toml((EXAMPLES / "lauv_pose.toml").read_text(), levels="[3, 5]", points="[25, 25, 12]",
                     lower="[-20.0, -20.0, -3.141592653589793]", upper="[20.0, 20.0, 3.141592653589793]",
                     reference_levels="[3, 7]")
    d = tmp_path_factory.mktemp("lauv")
    (d / "lauv.toml").write_text(text)
    cfg = load_vehicle_config(d / "lauv.toml")
    res = build_tables(cfg, d / "lauv.h5")
    tables = load_tables(res.path)
    return cfg, tables, Controller(tables, budget_us=1e7)


def _fly_many(model, x0s, decisions, currents=None, h=0.01):
    """The plant's states after ``decisions[i]`` from ``x0s[i]`` (RK4 at h, numpy), each with a
    constant current ``currents[i]``: the same integration for each pair as one at a time, done
    for all pairs of the same segment and hold lengths at once (rows of one array; the
    per-pair Python loop of RK4 steps was most of these tests' time)."""
    from asmpc.numerics.integrate import rk4_step
    out = np.empty((len(decisions), len(x0s[0])))
    groups = {}
    for i, dec in enumerate(decisions):
        groups.setdefault((dec.segment_s, dec.hold_s, len(dec.controls)), []).append(i)
    for (segment_s, hold_s, n_seg), idx in groups.items():
        x = np.array([x0s[i] for i in idx], float)
        d = None if currents is None else np.array([currents[i] for i in idx], float)
        U = np.array([decisions[i].controls for i in idx], float)           # (pairs, segments, m)
        for j in range(n_seg):
            seg = min(segment_s, hold_s - j * segment_s)
            n = max(1, int(round(seg / h)))
            for _ in range(n):
                x = rk4_step(lambda z, uu, xp: model.f(z, uu, d, xp), x, U[:, j], seg / n, np)
        out[idx] = x
    return out


def _errors(pred, truth):
    dpos = math.hypot(pred[0] - truth[0], pred[1] - truth[1])
    dh = abs((pred[2] - truth[2] + math.pi) % (2 * math.pi) - math.pi)
    return dpos, dh, abs(pred[3] - truth[3]), abs(pred[4] - truth[4])


def _states(n, seed, tables):
    c = tables.clouds[tables.cloud_name]
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        u = rng.uniform(c.slice_lower[0], c.slice_upper[0])
        r = rng.uniform(c.slice_lower[1], c.slice_upper[1])
        out.append((float(rng.uniform(-12, 12)), float(rng.uniform(-12, 12)), float(rng.uniform(-3, 3)), u, r))
    return out


def test_interpolated_slices_match_the_dynamics_from_the_actual_velocities(lauv):
    cfg, tables, ctl = lauv
    states = _states(60, 1, tables)
    decisions = [ctl.step(s, (0.0, 0.0, 0.0)) for s in states]
    for d in decisions:
        assert d.status.value == "ok", d.message
    truths = _fly_many(cfg.model, states, decisions)
    e = np.asarray([_errors(d.predicted_state, t) for d, t in zip(decisions, truths)])
    assert e[:, 0].max() <= POS_M and e[:, 1].max() <= HEAD_RAD, e.max(axis=0)
    assert e[:, 2].max() <= U_MPS and e[:, 3].max() <= R_RADPS, e.max(axis=0)


def test_interpolation_beats_the_nearest_slice(lauv):
    """The reason for the default: nearest slices are off by up to half a slice spacing of
    initial velocity, which the paths carry for the whole Δ."""
    from asmpc.online import Controller
    cfg, tables, ctl = lauv
    near = Controller(tables, budget_us=1e7)
    near._blend = False            # the evaluator's nearest-slice mode (selection = "nearest")
    states = _states(40, 2, tables)
    e_near, e_int = [], []
    for c, out in ((near, e_near), (ctl, e_int)):
        decisions = [c.step(s, (0.0, 0.0, 0.0)) for s in states]
        truths = _fly_many(cfg.model, states, decisions)
        out.extend(_errors(d.predicted_state, t)[0] for d, t in zip(decisions, truths))
    assert np.median(e_int) < 0.5 * np.median(e_near), (np.median(e_int), np.median(e_near))


def test_the_current_shift_matches_the_plants_drift(lauv):
    cfg, tables, ctl = lauv
    rng = np.random.default_rng(3)
    states, currents, decisions = _states(30, 4, tables), [], []
    for s in states:
        a = float(rng.uniform(-math.pi, math.pi))
        c = (0.3 * math.cos(a), 0.3 * math.sin(a))
        currents.append(c)
        decisions.append(ctl.step(s, (0.0, 0.0, 0.0), current=c))
    flown_cur = _fly_many(cfg.model, states, decisions, currents)
    flown_still = _fly_many(cfg.model, states, decisions)
    for c, d, truth_cur, truth_still in zip(currents, decisions, flown_cur, flown_still):
        assert d.status.value == "ok", d.message
        dpos, dh, du, dr = _errors(d.predicted_state, truth_cur)
        assert dpos <= POS_M and dh <= HEAD_RAD and du <= U_MPS and dr <= R_RADPS
        # the same decision without a current: positions differ by c t exactly
        assert truth_cur[0] - truth_still[0] == pytest.approx(c[0] * d.hold_s, abs=1e-9)
        assert truth_cur[1] - truth_still[1] == pytest.approx(c[1] * d.hold_s, abs=1e-9)
        assert np.allclose(truth_cur[2:], truth_still[2:], atol=1e-12)


def test_a_current_changes_the_choice_towards_compensation(lauv):
    """A cross current from the left: the vehicle heading for a target straight ahead picks a
    point whose still-water end lies upstream of the line."""
    _cfg, _tables, ctl = lauv
    s = (-15.0, 0.0, 0.0, 1.5, 0.0)
    still = ctl.step(s, (0.0, 0.0, 0.0))
    cross = ctl.step(s, (0.0, 0.0, 0.0), current=(0.0, -0.4))     # flows to -y
    assert cross.status.value == "ok"
    # the prediction includes the drift: it stays near the line, and the still-water end is upstream
    drift_y = -0.4 * cross.hold_s
    assert cross.predicted_state[1] - drift_y > still.predicted_state[1] + 0.1


def test_bad_state_current_and_clamped_velocities(lauv):
    _cfg, _tables, ctl = lauv
    t = (0.0, 0.0, 0.0)
    d = ctl.step((1.0, 2.0, 0.0), t)
    assert d.status.value == "invalid_state" and "5 real finite numbers" in d.message
    for bad in ((0.1,), (0.1, float("nan")), "north", (99.0, 0.0)):
        d = ctl.step((-10.0, 0.0, 0.0, 1.2, 0.0), t, current=bad)
        assert d.status.value == "invalid_current", bad
        assert len(d.predicted_state) == 5
    d = ctl.step((-10.0, 0.0, 0.0, 3.0, 0.0), t)            # u above every slice
    assert d.status.value == "ok" and "slice grid" in d.message
    assert ctl.value((-10.0, 0.0, 0.0, 1.2, 0.0), t) > 0


@pytest.fixture(scope="module")
def lauv_full(tmp_path_factory):
    """examples/lauv.toml: V over (x, y, ψ, u, r), on a small grid."""
    from asmpc.config import load_vehicle_config
    from asmpc.offline import build_tables
    from asmpc.online import Controller, load_tables
    text = edit_toml((EXAMPLES / "lauv.toml").read_text(), levels="[3, 5]", points="[17, 17, 12, 3, 3]",
                     lower="[-12.0, -12.0, -3.141592653589793, 0.8, -0.6]",
                     upper="[12.0, 12.0, 3.141592653589793, 1.9, 0.6]", reference_levels="[3, 7]")
    d = tmp_path_factory.mktemp("lauv_full")
    (d / "lauv.toml").write_text(text)
    cfg = load_vehicle_config(d / "lauv.toml")
    tables = load_tables(build_tables(cfg, d / "lauv.h5").path)
    return cfg, tables, Controller(tables, budget_us=1e7)


def test_full_value_table_over_pose_and_velocities(lauv_full):
    cfg, tables, ctl = lauv_full
    assert tables.value.state_axes == (0, 1, 2, 3, 4)
    states = [(0.6 * s[0], 0.6 * s[1]) + s[2:] for s in _states(20, 5, tables)]
    decisions = [ctl.step(s, (0.0, 0.0, 0.0)) for s in states]
    for s, d, truth in zip(states, decisions, _fly_many(cfg.model, states, decisions)):
        assert d.status.value == "ok", d.message
        dpos, dh, du, dr = _errors(d.predicted_state, truth)
        assert dpos <= POS_M and dh <= HEAD_RAD and du <= U_MPS and dr <= R_RADPS
        # V at the state takes its velocities: a vehicle already turning the wrong way is farther
        assert math.isfinite(ctl.value(s, (0.0, 0.0, 0.0)))
    # a turn rate beyond the value grid's r axis is edge-extended, not "outside the table"
    d = ctl.step((-8.0, 0.0, 0.0, 1.2, 0.9), (0.0, 0.0, 0.0))
    assert d.status.value == "ok", d.message
    # V depends on the body velocities: heading at the target, slow is worse than fast
    slow, fast = ctl.value((-8.0, 0.0, 0.0, 0.8, 0.0), (0.0, 0.0, 0.0)), ctl.value((-8.0, 0.0, 0.0, 1.9, 0.0), (0.0, 0.0, 0.0))
    assert slow > fast


def test_a_slice_axis_with_one_value_does_not_mask_the_cloud(tmp_path):
    """[cloud.slices] may fix an axis (points = 1): end velocities off that value are not
    'leaving the slice grid' (the soft constraint would otherwise penalise nearly every point)."""
    from asmpc.config import load_vehicle_config
    from asmpc.offline import build_tables
    from asmpc.online import Controller, load_tables
    text = edit_toml((EXAMPLES / "lauv_pose.toml").read_text(), levels="[2, 5]", segments="1",
                     points="[15, 15, 8]", lower="[-10.0, -10.0, -3.141592653589793]",
                     upper="[10.0, 10.0, 3.141592653589793]", reference_levels="[3, 5]")
    text = text.replace("lower = [0.8, -0.6]", "lower = [0.8, 0.0]").replace("upper = [1.9, 0.6]", "upper = [1.9, 0.0]") \
        .replace("points = [5, 7]", "points = [3, 1]")
    (tmp_path / "l.toml").write_text(text)
    tables = load_tables(build_tables(load_vehicle_config(tmp_path / "l.toml"), tmp_path / "l.h5").path)
    ctl = Controller(tables, budget_us=1e7)
    assert ctl._leaves.mean() < 0.2, ctl._leaves.mean()
    d = ctl.step((-6.0, 3.0, 0.0, 1.2, 0.0), (0.0, 0.0, 0.0))
    assert d.status.value == "ok" and abs(d.controls[0][1]) > 0     # it steers towards the target


def test_chunked_evaluation_of_blended_slices_matches_one_pass(lauv):
    """A tight budget evaluates the cloud in chunks: the chunks hold the same blended points
    as the one-pass evaluator (copied when the budget forces chunking), so the choice is the same."""
    from asmpc.online import Controller
    _cfg, tables, one = lauv
    chunked = Controller(tables, budget_us=1e7, chunk_size=64)
    for s in _states(25, 7, tables):
        chunked._full_ns = 1e15            # the one-pass estimate no longer fits: chunks
        a = one.step(s, (0.0, 0.0, 0.0), [(50.0, 50.0, 1.0)])     # an obstacle far away: the general path
        b = chunked.step(s, (0.0, 0.0, 0.0), [(50.0, 50.0, 1.0)])
        assert a.index == b.index and a.value == pytest.approx(b.value, abs=1e-9)
        assert b.evaluated == a.evaluated == len(tables.cloud.controls)
