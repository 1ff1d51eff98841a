"""The DUNE adapter: frames (NED <-> asmpc's east-north plane), and a synthesised EstimatedState
stream replayed through asmpc-serve --dry-run: the messages out, their fields, units and rates."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from asmpc.onboard import DuneAdapter, heading_to_psi, imc, psi_to_heading
from asmpc.onboard.synth import AutopilotVehicle, straight_log
from asmpc import serve_cli

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tables_path(request):
    p = ROOT / "build" / "unicycle.h5"
    return str(p) if p.exists() else str(request.getfixturevalue("small_build").path)


@pytest.fixture(scope="module")
def tables(tables_path):
    from asmpc.online import load_tables
    return load_tables(tables_path)


def test_heading_conversion():
    assert psi_to_heading(0.0) == pytest.approx(math.pi / 2)        # north = +y
    assert psi_to_heading(math.pi / 2) == pytest.approx(0.0)        # east = +x
    assert psi_to_heading(math.pi) == pytest.approx(-math.pi / 2)   # south
    for h in np.linspace(-3.1, 3.1, 13):
        assert math.cos(heading_to_psi(psi_to_heading(h)) - h) == pytest.approx(1.0)


def test_state_frames_positions_heading_and_rates():
    class T:                                  # just what the adapter reads of Tables
        state_names = ("x", "y", "psi", "u", "v", "r")
        control_names = ("propeller", "rudder")
        model_parameters = {"alpha_u": -0.0364, "beta_u": 0.01}
        symmetry = {"pose_axes": (0, 1, 2)}
        channels = {}
    ad = DuneAdapter(T())
    es = imc.EstimatedState(lat=0.7, lon=-0.15, x=10.0, y=-4.0, psi=math.radians(30), u=1.5, v=0.2, r=0.05)
    s, d = ad.state_from(es)
    assert d is None
    x, y, h, u, v, r = s
    assert (x, y) == (pytest.approx(-4.0), pytest.approx(10.0))     # x east, y north
    assert h == pytest.approx(math.radians(60))                     # 30° east of north = 60° from east, CCW
    assert (u, v, r) == (pytest.approx(1.5), pytest.approx(-0.2), pytest.approx(-0.05))
    # kinematics agree: NED velocity of (u, psi) == the asmpc plane's (u cos h, u sin h) rotated
    vn, ve = 1.5 * math.cos(es.psi), 1.5 * math.sin(es.psi)
    assert (1.5 * math.cos(h), 1.5 * math.sin(h)) == (pytest.approx(ve), pytest.approx(vn))
    # DUNE moves its reference point north by 100 m and east by 50 m: the same vehicle, the same state
    M, N = ad._M, ad._N
    es2 = imc.EstimatedState(lat=0.7 + 100.0 / M, lon=-0.15 + 50.0 / (N * math.cos(0.7)), x=-90.0, y=-54.0,
                             psi=es.psi, u=1.5, v=0.2, r=0.05)
    s2, _ = ad.state_from(es2)
    assert s2[:2] == (pytest.approx(-4.0, abs=1e-6), pytest.approx(10.0, abs=1e-6))
    lat, lon = ad.latlon_of(100.0, 50.0)
    assert (lat, lon) == (pytest.approx(es2.lat, abs=1e-12), pytest.approx(es2.lon, abs=1e-12))
    # a non-finite field is rejected, not passed on
    assert ad.state_from(imc.EstimatedState(lat=0.7, lon=-0.15, x=float("nan"))) is None and ad.rejected == 1
    assert ad.speed_of((2.625, 0.0), s) == pytest.approx(2.625 * math.sqrt(0.01 / 0.0364))   # steady LAUV speed


def _replay(tmp_path, tables_path, log: bytes, *extra):
    (tmp_path / "in.lsf").write_bytes(log)
    out = tmp_path / "out.lsf"
    rc = serve_cli.main([tables_path, "--dry-run", str(tmp_path / "in.lsf"), "--out", str(out), "--json", *extra])
    assert rc == 0
    return [(h, m) for h, m in imc.iter_frames(out.read_bytes(), strict=True)]


def test_replay_rates_units_and_frames(tmp_path, tables_path, tables, capsys):
    # 30 s of a vehicle heading north at 20 Hz; the target 6 m north, 5 m east (in reach of the table)
    seconds = 30.0
    frames = _replay(tmp_path, tables_path, straight_log(seconds, 20.0, vehicle=AutopilotVehicle(u=0.5)),
                     "--target", "6,5", "--depth", "4", "--rate", "10")
    summary = json.loads(capsys.readouterr().out)
    assert summary["samples"] == 601 and summary["estimated_state_frames"] == 601
    by = {}
    for h, m in frames:
        by.setdefault(type(m).__name__, []).append((h, m))
    ticks = int(round(seconds * 10)) + 1
    for name in ("DesiredHeading", "DesiredSpeed", "DesiredZ"):
        assert len(by[name]) == ticks, name                            # one per tick: 10 Hz
        ts = np.array([h.timestamp for h, _ in by[name]])
        assert np.allclose(np.diff(ts), 0.1, atol=1e-6), name
    assert "DesiredPath" not in by
    for h, _ in frames:
        assert (h.src, h.dst) == (0x4001, 0x0016)                      # to the vehicle that sent the state
    speeds = [m for _, m in by["DesiredSpeed"]]
    assert {m.speed_units for m in speeds} == {imc.SPEED_MPS}
    lo, hi = tables.model_parameters["min_speed_mps"], tables.model_parameters["max_speed_mps"]
    assert all(lo - 1e-9 <= m.value <= hi + 1e-9 for m in speeds)      # m/s: the unicycle's speed control
    assert {(m.value, m.z_units) for _, m in by["DesiredZ"]} == {(4.0, imc.Z_DEPTH)}
    psi = np.array([m.value for _, m in by["DesiredHeading"]])
    assert np.all(np.abs(psi) <= math.pi)
    # frames: the first set-point turns from north (psi 0) towards the target 40° east of north,
    # never west; an east/north mix-up would point it to ~50° or west of north
    assert 0.0 <= psi[0] <= math.radians(60)
    assert summary["timing"]["steps"] >= 1 and summary["rates_hz"]["DesiredHeading"] == pytest.approx(10.0, rel=0.05)


def test_replay_closed_loop_reaches_the_target(tables, tables_path):
    """The adapter and the synthetic autopilot in closed loop: the set-points bring the vehicle to the
    target (6 m north, 5 m east): frames, signs and units all agree."""
    from asmpc.online import Controller
    from asmpc.onboard import FixedRateLoop
    loop = FixedRateLoop(Controller(tables), rate_hz=10.0)
    ad = DuneAdapter(tables)
    loop.set_target(ad.target_from_ned(6.0, 5.0), depth_m=None)
    v = AutopilotVehicle(u=0.5, psi=math.radians(-60))
    best = 1e9
    for k in range(600):
        t = k * 0.1
        s, _ = ad.state_from(v.state())
        loop.feed(t, s)
        v.follow(ad.messages(loop.tick(t)), 0.1)
        best = min(best, math.hypot(v.north - 6.0, v.east - 5.0))
    assert best < 1.0, best


def test_rpm_units_and_desired_path(tmp_path, tables_path, tables):
    log = straight_log(10.0, 20.0, vehicle=AutopilotVehicle(u=0.5))
    frames = _replay(tmp_path, tables_path, log, "--target", "6,5", "--speed-units", "rpm", "--rpm-per-unit", "1000")
    sp = [m for _, m in frames if isinstance(m, imc.DesiredSpeed)]
    assert sp and {m.speed_units for m in sp} == {imc.SPEED_RPM}
    assert all(200.0 - 1e-6 <= m.value <= 1000.0 + 1e-6 for m in sp)   # 1000 RPM per m/s x [0.2, 1] m/s
    assert not [m for _, m in frames if isinstance(m, imc.DesiredZ)]    # no --depth: no DesiredZ
    frames = _replay(tmp_path, tables_path, log, "--target", "6,5", "--path")
    paths = [m for _, m in frames if isinstance(m, imc.DesiredPath)]
    assert paths and not [m for _, m in frames if isinstance(m, (imc.DesiredHeading, imc.DesiredSpeed))]
    assert [m.path_ref for m in paths] == list(range(1, len(paths) + 1))
    p = paths[0]
    assert p.flags == imc.PATH_START | imc.PATH_NO_Z and p.speed_units == imc.SPEED_MPS
    assert p.end_lat > p.start_lat                                       # towards the target, north...
    assert p.end_lon > p.start_lon - 1e-9                                # ...and not west


LAUV_DEPTH = ROOT / "build" / "lauv_depth.h5"


@pytest.mark.skipif(not LAUV_DEPTH.exists(), reason="build/lauv_depth.h5 not built (make demo-depth)")
def test_replay_lauv_with_its_depth_channel(tmp_path, capsys):
    log = straight_log(20.0, 20.0, vehicle=AutopilotVehicle(u=1.2, depth=3.0))
    frames = _replay(tmp_path, str(LAUV_DEPTH), log, "--target", "40,10", "--depth", "60", "--speed-units", "percent")
    summary = json.loads(capsys.readouterr().out)
    z = [m for _, m in frames if isinstance(m, imc.DesiredZ)]
    assert z and {(m.value, m.z_units) for m in z} == {(50.0, imc.Z_DEPTH)}     # clamped into the 1..50 m band
    sp = [m for _, m in frames if isinstance(m, imc.DesiredSpeed)]
    assert {m.speed_units for m in sp} == {imc.SPEED_PERCENT} and all(49.9 <= m.value <= 100.0 for m in sp)
    assert summary["timing"].get("depth_us", {}).get("n", 0) >= 15             # the channel every 1 s


def test_a_sample_that_is_no_position_is_rejected_never_raised(tables):
    """A reference point in degrees (41.2 "rad") used to raise ValueError from set_origin: in
    asmpc-serve's sensor thread that killed the thread, in --dry-run a traceback."""
    ad = DuneAdapter(tables)
    for es in (imc.EstimatedState(lat=41.185, lon=-8.706), imc.EstimatedState(lat=0.7, lon=400.0),
               imc.EstimatedState(lat=float("nan"), lon=0.1)):
        assert ad.state_from(es) is None
    assert ad.rejected == 3 and ad.origin is None
    assert ad.state_from(imc.EstimatedState(lat=0.7188, lon=-0.1519)) is not None


def test_frames_never_raise_and_desired_z_fits_its_field(tables):
    from asmpc.online import Controller
    from asmpc.onboard import FixedRateLoop
    loop = FixedRateLoop(Controller(tables), rate_hz=10.0)
    ad = DuneAdapter(tables)
    s, _ = ad.state_from(AutopilotVehicle().state())
    loop.feed(0.0, s)
    loop.set_target((3.0, 2.0, 0.0))
    cmd = loop.tick(0.0)
    z = [imc.decode(f)[1] for f in ad.frames(cmd, 0.0, 1e308)]       # was OverflowError (fp32)
    assert [m.value for m in z if isinstance(m, imc.DesiredZ)] == [12000.0]
    assert [m.value for m in ad.messages(cmd, -5.0) if isinstance(m, imc.DesiredZ)] == [0.0]
    with pytest.raises(imc.ImcError):                                  # the codec's one exception
        imc.encode(imc.DesiredZ(1e39))


def test_replay_to_a_far_target_flies_the_carrot(tmp_path, tables_path, capsys):
    """--target 300 m away (the unicycle's grid covers ±12 m): was out_of_table on every tick."""
    log = straight_log(6.0, 20.0, vehicle=AutopilotVehicle(u=0.5))
    _replay(tmp_path, tables_path, log, "--target", "300,100")
    s = json.loads(capsys.readouterr().out)
    assert set(s["timing"]["statuses"]) <= {"ok", "budget_exceeded", "margin_relaxed"}, s["timing"]["statuses"]
    assert s["carrot_steps"] >= 1 and s["timing"]["fallback_ticks"] == 0
