"""AS-MPC formations and formation-compare (issue 13 items 5–6), on the small unicycle tables."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from asmpc.baselines.experiment import CommsConfig, situation_comms


@pytest.fixture(scope="module")
def setup(small_tables):
    from asmpc.formation import compare_scenario
    from asmpc.online import Controller
    sc = compare_scenario(duration_s=10.0)
    return sc, small_tables, [Controller(small_tables, budget_us=1e5) for _ in range(2)]


def _run(setup, comms, mean=0.0, var=0.0, run=0, **kw):
    from asmpc.formation import AsmpcFormationConfig, run_asmpc_formation
    sc, tb, ctls = setup
    return run_asmpc_formation(sc, comms, mean, var, 0, run, tables=tb, cfg=AsmpcFormationConfig(**kw),
                               controllers=ctls, record=True)


def test_a_two_vehicle_formation_converges_towards_its_slots(setup):
    """Started 0.8 m behind and 0.4 m apart from their slots (comms on, no noise), the vehicles close
    both the slot (tracking) and the formation error."""
    from asmpc.formation import AsmpcFormationConfig, run_asmpc_formation
    sc, tb, ctls = setup
    off = np.array([[-0.8, 0.4], [-0.8, -0.4]])
    r = run_asmpc_formation(sc, situation_comms("comms_on"), 0.0, 0.0, 0, 0, tables=tb, controllers=ctls,
                            cfg=AsmpcFormationConfig(), record=True, start_offsets=off)
    e = np.linalg.norm(r["positions"] - r["references"], axis=-1)         # (K, nv)
    f = np.linalg.norm(r["positions"][:, 1] - r["positions"][:, 0] - r["offsets"][:, 0], axis=-1)
    assert e[:5].mean() > 0.7 and e[-20:].mean() < 0.6 * e[:5].mean(), (e[:5].mean(), e[-20:].mean())
    assert f[:5].mean() > 0.6 and f[-20:].mean() < 0.5 * f[:5].mean(), (f[:5].mean(), f[-20:].mean())
    assert r["fallbacks"] == 0 and r["vehicle_collisions"] == 0


def test_comms_off_flies_and_is_deterministic_per_seed(setup):
    """Comms off (the neighbour believed on its reference) flies; the same seed gives the same run.
    (Comms off is *not* worse in FM for AS-MPC at (0, 0.02): docs/formations.md, "AS-MPC formations".)"""
    off = [_run(setup, situation_comms("comms_off"), 0.0, 0.02, 0)["FM"] for _ in range(2)]
    on = _run(setup, situation_comms("comms_on"), 0.0, 0.02, 0)["FM"]
    assert off[0] == off[1] and math.isfinite(on) and on != off[0]


def test_packet_loss_never_crashes_and_degrades_FM_gradually(setup):
    fms = []
    for loss in (0.0, 0.25, 0.5):
        rs = [_run(setup, CommsConfig(loss_prob=loss, delay_s=0.1), 0.0, 0.02, r) for r in range(2)]
        for r in rs:
            assert all(math.isfinite(r[k]) for k in ("TM", "FM", "CM"))
            assert r["channel"]["sent"] > 0
        fms.append(np.mean([r["FM"] for r in rs]))
    # gradual: no jump of more than 50 % between neighbouring loss levels, and 50 % loss stays within
    # 1.5x of the clean channel
    for a, b in zip(fms, fms[1:]):
        assert b <= 1.5 * a, fms
    assert fms[-1] <= 1.5 * fms[0], fms
    # seconds of extra delay (packets late: discarded) do not crash either
    r = _run(setup, CommsConfig(extra_delay_s=3.0), 0.0, 0.02, 0)
    assert math.isfinite(r["FM"]) and r["channel"]["late"] > 0


def test_prediction_forward_by_intent_and_by_model():
    from asmpc.formation.neighbour import make_payload, predict_position
    p = make_payload(0.0, 0.0, 0.0, 0.0, 0.5, (0.0, 0.0), end=(1.0, 0.0), end_t=2.0)
    assert predict_position(p, 0.0, 3.0, 0.1, 0.9, 0.095) == pytest.approx([1.5, 0.0])
    assert predict_position(p, 0.0, 3.0, 0.1, 0.9, 0.095, mode="model") == pytest.approx([1.5, 0.0])
    assert predict_position(p, 0.0, 3.0, 0.1, 0.9, 0.095, predict=False) == pytest.approx([0.0, 0.0])
    q = make_payload(0.0, 0.0, 0.0, 1.0, 1.0, (0.0, 0.0))                     # an arc of radius 1
    assert predict_position(q, 0.0, math.pi, 0.1, 0.9, 0.095, mode="model") == pytest.approx([0.0, 2.0], abs=1e-9)


def test_an_infeasible_reference_is_refused(setup):
    from asmpc.baselines.scenario import ScenarioError
    from asmpc.formation import check_reference_feasible
    from asmpc.baselines.scenario import FormationScenario
    with pytest.raises(ScenarioError, match="above"):
        check_reference_feasible(FormationScenario(), setup[1])      # Table 4.2's 1 m/s sinusoid


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "asmpc", "experiment", "formation-compare", *args],
                          capture_output=True, text=True, timeout=120)


def test_formation_compare_json_shape(small_build, tmp_path):
    sc = tmp_path / "sc.toml"
    sc.write_text("speed_mps = 0.5\nperiod_s = 18.0\nduration_s = 4.0\n")
    p = _cli("--json", "--runs", "2", "--tables", str(small_build.path), "--scenario", str(sc))
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout)
    for side in ("conventional", "asmpc"):
        for k in ("TM", "FM", "CM", "step_us_p50", "step_us_p99"):
            assert math.isfinite(r[side][k]) and r[side][k] >= 0
        assert len(r[side]["per_run"]["FM"]) == 2
    assert r["conventional"]["steps_per_mission_s"] == pytest.approx(20.0)
    assert r["asmpc"]["steps_per_mission_s"] == pytest.approx(4.0, rel=0.2)
    assert set(r["comparison"]["must_show"]) == {"FM_within_2x", "step_p50_10x_lower", "holds"}
    t = _cli("--runs", "1", "--tables", str(small_build.path), "--scenario", str(sc))
    assert t.returncode == 0 and "conventional MPC" in t.stdout and "AS-MPC" in t.stdout


@pytest.mark.parametrize("args, option", [
    (["--runs", "0"], "--runs"),
    (["--loss", "1.5"], "--loss"),
    (["--replan-s", "-1"], "--replan-s"),
    (["--replan-s", "5"], "--replan-s"),
    (["--tables", "/nonexistent.h5"], "--tables"),
    (["--situation", "nope"], "--situation"),
])
def test_formation_compare_bad_options_exit_2(small_build, args, option):
    base = ["--tables", str(small_build.path)] if "--tables" not in args else []
    p = _cli(*base, *args)
    assert p.returncode == 2 and option in p.stderr, p.stderr


@pytest.mark.parametrize("body, reason", [
    ('vehicles = [{id = "a", slot = [0, 0.5]}, {id = "a", slot = [0, -0.5]}]\nedges = [["a", "a"]]\n', "duplicate"),
    ('vehicles = [{id = "a", slot = [0, 0.5]}, {id = "b", slot = [0, 0.4]}]\nedges = [["a", "b"]]\n', "overlap"),
    ('vehicles = [{id = "a", slot = [0, 1]}, {id = "b", slot = [0, 0]}, {id = "c", slot = [0, -1]}]\n'
     'edges = [["a", "b"]]\n', "not connected"),
    ("speed_mps = 1.0\n", "above"),                                         # too fast for a unicycle
])
def test_formation_compare_bad_scenario_exit_2(small_build, tmp_path, body, reason):
    sc = tmp_path / "bad.toml"
    sc.write_text(body)
    p = _cli("--tables", str(small_build.path), "--scenario", str(sc))
    assert p.returncode == 2 and "--scenario" in p.stderr and reason in p.stderr, p.stderr


@pytest.fixture(scope="module")
def lauv_tables(tmp_path_factory):
    """examples/lauv_pose.toml on a small grid (±24 m: the 8 s lead target is ~15 m ahead)."""
    from asmpc.config import load_vehicle_config
    from asmpc.offline import build_tables
    from asmpc.online import load_tables
    from tests.conftest import EXAMPLES, edit_toml
    text = edit_toml((EXAMPLES / "lauv_pose.toml").read_text(), levels="[3, 5]", points="[25, 25, 12]",
                     lower="[-24.0, -24.0, -3.141592653589793]", upper="[24.0, 24.0, 3.141592653589793]",
                     reference_levels="[3, 7]")
    d = tmp_path_factory.mktemp("lauv_formation")
    (d / "lauv.toml").write_text(text)
    return load_tables(build_tables(load_vehicle_config(d / "lauv.toml"), d / "lauv.h5").path)


def test_two_lauvs_keep_their_formation_over_the_acoustic_channel(lauv_tables):
    """LAUV formations (issue 13 item 5): the same loop on the LAUV's full state (x, y, ψ, u, r),
    its steady-state limits checked, every decision a cloud decision, and the formation kept:
    RMS formation error (FM / sqrt(duration)) under 15 % of the 10 m spacing, no collision."""
    from asmpc.baselines.experiment import situation_comms
    from asmpc.formation import LAUV_FORMATION, check_reference_feasible, lauv_scenario, run_asmpc_formation
    sc = lauv_scenario(duration_s=60.0)
    lim = check_reference_feasible(sc, lauv_tables)
    assert 1.1 < lim["slot_speed_min_mps"] < lim["slot_speed_max_mps"] < 1.5
    for situation, var in (("comms_on", 0.0), ("comms_on", 0.005), ("comms_off", 0.005)):
        res = run_asmpc_formation(sc, situation_comms(situation), 0.0, var, 0, 0, tables=lauv_tables,
                                  cfg=LAUV_FORMATION)
        assert res["fallbacks"] == 0 and set(res["statuses"]) == {"ok"}, (situation, res["statuses"])
        rms_fm = res["FM"] / math.sqrt(sc.duration_s)
        rms_tm = res["TM"] / math.sqrt(sc.duration_s)
        assert rms_fm < 1.5 and rms_tm < 1.5, (situation, var, rms_fm, rms_tm)
        assert res["vehicle_collisions"] == 0 and res["min_separation_m"] > 5.0


def test_a_reference_the_lauv_cannot_hold_is_refused(lauv_tables):
    from asmpc.baselines.scenario import ScenarioError
    from asmpc.formation import check_reference_feasible, compare_scenario, lauv_scenario
    with pytest.raises(ScenarioError, match="minimum"):
        check_reference_feasible(compare_scenario(), lauv_tables)          # 0.5 m/s: below the LAUV's 0.92
    with pytest.raises(ScenarioError, match="lauv's steady-state 1.8.* m/s maximum"):
        check_reference_feasible(lauv_scenario(amplitude_m=30.0, period_s=30.0, speed_mps=1.2), lauv_tables)


def test_formation_compare_cli_flies_lauv_tables_with_the_lauv_defaults(lauv_tables):
    r = subprocess.run([sys.executable, "-m", "asmpc", "experiment", "formation-compare", "--tables",
                        str(lauv_tables.path), "--runs", "1", "--json", "--noise-var", "0.005"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    js = json.loads(r.stdout)
    a = js["asmpc"]
    assert a["weights"] == {"track_weight": 2.0, "formation_weight": 2.0, "lead_s": 8.0}
    assert "CM_propeller" in a and "CM_rudder" in a and "CM_turn_rate" not in a
    assert a["collision_m"] == 2.0 and a["vehicle_collisions"] == 0 and a["fallbacks"] == 0
    assert js["scenario"]["speed_mps"] == 1.3 and js["scenario"]["duration_s"] == 120.0   # lauv_scenario
