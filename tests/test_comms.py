"""asmpc.comms: delay and loss formulas, window, collisions, buffer, predictor, determinism, and
the closed loop under packet loss and long delays."""

import math

import numpy as np
import pytest

from asmpc.baselines.experiment import CommsConfig, run_formation
from asmpc.baselines.model import PlanarTauModel
from asmpc.baselines.scenario import FormationScenario
from asmpc.comms import PRESETS, AcousticChannel, NeighbourPredictor, ReceiverBuffer, dune_delivery_probability


def test_delay_is_propagation_plus_serialisation_plus_latency():
    m = PRESETS["micromodem-rate0"]
    ch = AcousticChannel(np.random.default_rng(0), m)
    assert math.isclose(ch.expected_delay_s(750.0, 32), 750 / 1500 + 8 * 32 / 80 + m.latency_s, rel_tol=1e-12)
    pk = ch.send("a", "b", 10.0, "x", 32, 750.0)
    assert math.isclose(pk.arrival_s, 10.0 + 0.5 + 3.2 + m.latency_s, rel_tol=1e-12)
    assert ch.receive("b", pk.arrival_s - 1e-3) == []
    assert [p.payload for p in ch.receive("b", pk.arrival_s)] == ["x"]
    fast = PRESETS["micromodem-rate5"]
    assert fast.bit_rate_bps > 5000 and fast.frame_bytes == 256 and m.frame_bytes == 32


def test_dune_probability_formula_and_empirical_rate():
    assert dune_delivery_probability(0, 0) == 1.0
    assert math.isclose(dune_delivery_probability(750, 800), math.exp(-0.5) ** 2, rel_tol=1e-12)
    ch = AcousticChannel(np.random.default_rng(7), PRESETS["ideal"], range_size_loss=True, loss_prob=0.2)
    n, d, b = 4000, 900.0, 400
    for k in range(n):
        ch.send("a", "b", float(k), k, b, d)
    got = len(ch.receive("b", 1e9))
    p = 0.8 * dune_delivery_probability(d, b)
    assert abs(got - n * p) < 4 * math.sqrt(n * p * (1 - p))


def test_window_discards_packets_far_from_the_expected_delay():
    ch = AcousticChannel(np.random.default_rng(0), PRESETS["ideal"], window_s=0.2, extra_delay_s=0.15)
    ch.send("a", "b", 0.0, 1, 10, 150.0)                  # expected 0.1 s, arrives at 0.25 s: outside ±0.1
    assert ch.receive("b", 1.0) == [] and ch.stats.late == 1
    ok = AcousticChannel(np.random.default_rng(0), PRESETS["ideal"], window_s=0.2, extra_delay_s=0.05)
    ok.send("a", "b", 0.0, 1, 10, 150.0)
    assert len(ok.receive("b", 1.0)) == 1


def test_simultaneous_transmissions_collide_at_the_receiver():
    ch = AcousticChannel(np.random.default_rng(0), PRESETS["micromodem-rate1"])
    ch.send("a", "c", 0.0, "from a", 32, 100.0)
    ch.send("b", "c", 0.1, "from b", 32, 100.0)            # overlaps a's 1.02 s reception
    ch.send("a", "d", 0.1, "to d", 32, 100.0)              # another receiver: no collision
    assert ch.receive("c", 100.0) == [] and ch.stats.collided == 2
    assert [p.payload for p in ch.receive("d", 100.0)] == ["to d"]
    nc = AcousticChannel(np.random.default_rng(0), PRESETS["micromodem-rate1"])
    nc.send("a", "c", 0.0, 1, 32, 100.0)
    nc.send("b", "c", 5.0, 2, 32, 100.0)                   # well apart
    assert len(nc.receive("c", 100.0)) == 2


def test_channel_is_deterministic_per_seed():
    def fates(seed):
        ch = AcousticChannel(np.random.default_rng(seed), PRESETS["ideal"], loss_prob=0.3, jitter_std_s=0.05)
        return [(p.fate, p.arrival_s) for p in (ch.send("a", "b", float(k), k, 20, 10.0) for k in range(200))]
    assert fates(3) == fates(3) and fates(3) != fates(4)


def test_buffer_orders_by_stamp_and_drops_stale_samples():
    b = ReceiverBuffer()
    for s in (0.3, 0.1, 0.2):
        assert b.push("j", s, s)
    assert b.stamps("j") == [0.1, 0.2, 0.3]
    assert b.latest("j", 0.25) == (0.2, 0.2) and b.stamps("j") == [0.3]
    assert not b.push("j", 0.15, 0.15)                      # older than the one handed over
    assert b.latest("j") == (0.3, 0.3) and len(b) == 0 and b.latest("j") is None


def test_predictor_runs_the_model_forward_or_holds():
    Phi, Psi = PlanarTauModel(1.0).discrete(0.1)
    x0 = np.array([0.0, 0.0, 1.0, 0.0])
    u = lambda k: (1.0, 0.5)
    p = NeighbourPredictor(Phi, Psi, x0, 0)
    x = x0
    for _ in range(3):
        x = Phi @ x + Psi @ np.array([1.0, 0.5])
    np.testing.assert_allclose(p.state_at(3, u), x, atol=1e-14)
    p.reset(x0, 2)                                          # a sample of step 2 arrives: rerun from it
    np.testing.assert_allclose(p.state_at(3, u), Phi @ x0 + Psi @ np.array([1.0, 0.5]), atol=1e-14)
    h = NeighbourPredictor(Phi, Psi, x0, 0, predict=False)
    np.testing.assert_allclose(h.state_at(5, u), x0)
    assert h.age_steps(5) == 5


def test_loss_and_delay_sweep_never_crashes_and_degrades_gradually():
    sc = FormationScenario()
    def fm(**kw):
        rs = [run_formation(sc, CommsConfig(**kw), 0.0, 0.05, seed=11, run=r) for r in range(3)]
        assert all(math.isfinite(r[k]) for r in rs for k in ("TM", "FM", "CM", "C"))
        return float(np.mean([r["FM"] for r in rs]))
    off = float(np.mean([run_formation(sc, CommsConfig(enabled=False), 0.0, 0.05, seed=11, run=r)["FM"]
                         for r in range(3)]))
    loss = [fm(loss_prob=p) for p in (0.0, 0.25, 0.5)]
    assert loss[0] <= loss[-1]                                     # worse with more loss ...
    assert all(b >= a - 0.05 * a for a, b in zip(loss, loss[1:]))  # ... step by step (within 5 %)
    # delays of up to several seconds (late packets fall outside the 0.5 s window: lost)
    delay = [fm(delay_s=0.1, extra_delay_s=e) for e in (0.0, 0.2, 1.0, 3.0)]
    for seq in (loss, delay):
        assert all(v >= seq[0] - 0.05 * seq[0] for v in seq)      # never better than the clean channel
        assert max(seq) <= 1.5 * off                               # gradual: never far past comms off
    # a window around the expected delay turns the late packets into losses, without a crash
    r = run_formation(sc, CommsConfig(delay_s=0.1, extra_delay_s=3.0, window_s=0.5), 0.0, 0.05, seed=11)
    assert r["channel"]["late"] > 0 and r["channel"]["delivered"] == 0 and math.isfinite(r["FM"])
    # without a window, 3 s old samples are used (run forward by the model): finite, no crash
    r = run_formation(sc, CommsConfig(delay_s=0.1, extra_delay_s=3.0, window_s=None), 0.0, 0.05, seed=11)
    assert r["channel"]["delivered"] > 0 and all(math.isfinite(r[k]) for k in ("TM", "FM", "CM", "C"))


def test_closed_loop_is_deterministic_per_seed():
    sc = FormationScenario()
    cc = CommsConfig(delay_s=0.1, loss_prob=0.3, jitter_std_s=0.02)
    a, b = (run_formation(sc, cc, 0.1, 0.02, seed=5, run=1) for _ in range(2))
    assert a == b
    assert run_formation(sc, cc, 0.1, 0.02, seed=6, run=1)["TM"] != a["TM"]
