"""The closed loop of thesis §4.5 on a formation scenario, and the cells of Tables 4.2 / 4.3.

Each sample k (period T): every vehicle measures y = Cx + s, Kalman-filters it and sends its
estimate (time-stamped) to its neighbours; every vehicle takes the newest received sample of each
neighbour from its buffer (run forward to now by the neighbour's model when predicting) or, with
none, keeps predicting; solves OCP_i; applies its first control; the plant moves with noise v_k:
    x_{k+1} = Φx_k + Ψu_k + v_k,  v_k ~ N(mean, var) on the velocity components
(the thesis's "perturbations entering additively in the vehicle's velocity"), s_k ~ N(0, 0.16)
on the positions (none in the deterministic cell). If OSQP does not solve, the vehicle applies
the rest of its previous plan (the prediction horizon covers it), then zero.

Situations: ``comms_off`` (neighbours predicted from their initial state, nothing received),
``comms_on`` (delay 0), ``delay_predictor`` / ``delay_no_predictor`` (one-way delay 0.1 s at the
nominal spacing; the received sample run forward by the model, or used as is).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from asmpc.baselines.formation_mpc import FormationMpc
from asmpc.baselines.kalman import KalmanFilter
from asmpc.baselines.metrics import control_effort, formation_metric, run_cost, tracking_metric
from asmpc.baselines.model import PlanarTauModel
from asmpc.baselines.obstacles import inside_square, square_halfplane, steps_beside
from asmpc.baselines.scenario import FormationScenario
from asmpc.comms import PRESETS, AcousticChannel, ModemPreset, NeighbourPredictor, ReceiverBuffer

SITUATIONS = ("comms_off", "comms_on", "delay_predictor", "delay_no_predictor")
NOISE_LEVELS = ((0.0, 0.0), (0.0, 0.02), (0.0, 0.05), (0.0, 0.1), (0.0, 0.25), (0.1, 0.02), (0.2, 0.05))
TABLES = {"table-4.2": ("comms_off", "comms_on", "delay_predictor"),
          "table-4.3": ("delay_predictor", "delay_no_predictor")}
DELAY_S = 0.1
STATE_PACKET_BYTES = 25          # 4 float32 + an 8-byte stamp + a 1-byte id

#: the thesis's numbers, THESIS[situation][metric] over NOISE_LEVELS (Tables 4.2, 4.3)
THESIS = {
    "comms_off": {"TM": [0.75, 1.24, 3.17, 11.78, 33.51, 211.72, 207.64],
                  "FM": [0.19, 0.62, 1.42, 2.87, 4.85, 39.60, 77.07],
                  "CM": [8.21, 15.51, 27.59, 40.63, 48.28, 57.79, 58.81],
                  "C": [34.39, 87.86, 206.60, 524.90, 1158.00, 8197.00, 11862.00]},
    "comms_on": {"TM": [0.75, 0.76, 0.79, 0.83, 1.02, 1.11, 2.29],
                 "FM": [0.19, 0.21, 0.25, 0.31, 0.49, 0.47, 0.84],
                 "CM": [8.21, 8.85, 10.60, 14.70, 25.90, 17.65, 29.53],
                 "C": [34.39, 36.40, 41.59, 48.45, 70.30, 81.34, 157.61]},
    "delay_predictor": {"TM": [0.75, 0.77, 0.80, 0.88, 1.27, 1.67, 3.59],
                        "FM": [0.19, 0.22, 0.27, 0.34, 0.48, 0.82, 1.61],
                        "CM": [8.21, 10.92, 16.05, 24.51, 34.71, 18.36, 33.13],
                        "C": [34.39, 37.54, 44.19, 52.55, 74.95, 105.54, 208.25]},
    "delay_no_predictor": {"TM": [1.32, 1.32, 1.34, 1.38, 1.56, 1.61, 3.33],
                           "FM": [0.37, 0.39, 0.43, 0.49, 0.65, 0.71, 1.09],
                           "CM": [13.87, 14.93, 17.56, 22.53, 31.55, 19.22, 27.95],
                           "C": [63.77, 66.43, 71.17, 77.58, 97.31, 104.08, 177.50]},
}


@dataclass(frozen=True)
class CommsConfig:
    """The channel of a run. ``enabled=False``: comms off. ``delay_s``: the one-way delay at the
    nominal spacing (the modem latency is set to delay − spacing / sound speed; 0: instantaneous).
    The fault knobs (``loss_prob``, ``extra_delay_s``, ``jitter_std_s``, ``window_s``,
    ``range_size_loss``; ``window_s`` = 0.5 s: a packet more than 0.25 s off its expected delay is
    discarded, as in the thesis) and ``modem`` (a preset name; its latency replaces delay_s) are passed on
    to :class:`asmpc.comms.AcousticChannel`."""
    enabled: bool = True
    delay_s: float = 0.0
    predictor: bool = True
    loss_prob: float = 0.0
    extra_delay_s: float = 0.0
    jitter_std_s: float = 0.0
    window_s: float | None = 0.5
    range_size_loss: bool = False
    modem: str | None = None
    sound_speed_mps: float = 1500.0


def situation_comms(situation: str) -> CommsConfig:
    if situation == "comms_off":
        return CommsConfig(enabled=False)
    if situation == "comms_on":
        return CommsConfig(delay_s=0.0)
    if situation == "delay_predictor":
        return CommsConfig(delay_s=DELAY_S, predictor=True)
    if situation == "delay_no_predictor":
        return CommsConfig(delay_s=DELAY_S, predictor=False)
    raise ValueError(f"unknown situation {situation!r} (known: {', '.join(SITUATIONS)})")


def _channel(sc: FormationScenario, cc: CommsConfig, rng) -> AcousticChannel:
    if cc.modem is not None:
        modem = PRESETS[cc.modem]
    else:
        spacing = min(math.dist(a.slot, b.slot) for a in sc.vehicles for b in sc.vehicles if a is not b)
        lat = max(0.0, cc.delay_s - (spacing / cc.sound_speed_mps if cc.delay_s > 0 else 0.0))
        modem = ModemPreset("delay", math.inf, 1 << 30, lat)
    speed = cc.sound_speed_mps if (cc.delay_s > 0 or cc.modem is not None) else math.inf
    return AcousticChannel(rng, modem, sound_speed_mps=speed, loss_prob=cc.loss_prob,
                           range_size_loss=cc.range_size_loss, window_s=cc.window_s,
                           extra_delay_s=cc.extra_delay_s, jitter_std_s=cc.jitter_std_s)


def run_formation(sc: FormationScenario, comms: CommsConfig, noise_mean: float, noise_var: float,
                  seed: int, run: int = 0, formulation: str = "condensed", record: bool = False,
                  timings: bool = False) -> dict:
    """One closed-loop run; returns {TM, FM, CM, C, channel stats, qp failures[, trajectories]}
    (``timings``: and "step_us", the wall time of every vehicle's ``FormationMpc.solve`` call [µs]).
    The noise of run ``run`` is drawn from Generator([seed, run]) whatever the situation (common
    random numbers across situations); the channel draws from Generator([seed, run, 1])."""
    nv, T, N, K = len(sc.vehicles), sc.T_s, sc.horizon, sc.steps
    model = PlanarTauModel(sc.tau_s)
    Phi, Psi = model.discrete(T)
    C = model.C
    det = noise_mean == 0 and noise_var == 0
    sensor_var = 0.0 if det else sc.sensor_var
    rng = np.random.default_rng([int(seed), int(run)])
    w = np.zeros((K, nv, 4))
    w[:, :, 2:] = noise_mean + math.sqrt(noise_var) * rng.standard_normal((K, nv, 2))
    W = np.diag([0, 0, noise_var, noise_var]).astype(float)
    s = math.sqrt(sensor_var) * rng.standard_normal((K, nv, 2))
    chan = _channel(sc, comms, np.random.default_rng([int(seed), int(run), 1])) if comms.enabled else None
    ids = sc.ids
    nbrs = [sc.neighbours(i) for i in range(nv)]
    Qm, Rm, Lm = sc.q * np.eye(2), sc.r * np.eye(2), sc.l * np.eye(2)
    mpcs = [FormationMpc(Phi, Psi, C, 1 + len(nbrs[i]), N, Qm, Rm, Lm, sc.u_max, formulation=formulation,
                         obstacle=bool(sc.obstacles)) for i in range(nv)]
    ref0 = sc.references(0.0)
    x = np.zeros((nv, 4))
    x[:, :2] = ref0
    kfs = [KalmanFilter(Phi, Psi, C, W, sensor_var * np.eye(2), x[v]) for v in range(nv)]
    preds = [{j: NeighbourPredictor(Phi, Psi, x[j], 0, predict=comms.predictor or not comms.enabled)
              for j in nbrs[i]} for i in range(nv)]
    bufs = [ReceiverBuffer() for _ in range(nv)]
    plans = [{j: {} for j in nbrs[i]} for i in range(nv)]          # i's planned u_j per step
    prev = [None] * nv
    prev_k = [0] * nv
    u_prev = np.zeros((nv, 2))
    pos_log, u_log, fails, collisions = np.zeros((K, nv, 2)), np.zeros((K, nv, 2)), 0, 0
    t_ref = T * np.arange(1, N + 1)
    step_us = []
    for k in range(K):
        t = k * T
        est = np.zeros((nv, 4))
        for v in range(nv):
            if k:
                kfs[v].predict(u_prev[v])
            est[v] = kfs[v].update(x[v, :2] + s[k, v])
        if chan is not None:
            for i in range(nv):
                for j in nbrs[i]:
                    chan.send(ids[i], ids[j], t, est[i].copy(), STATE_PACKET_BYTES,
                              float(np.linalg.norm(x[i, :2] - x[j, :2])), stamp_s=t)
            for i in range(nv):
                for pk in chan.receive(ids[i], t):
                    bufs[i].push(pk.src, pk.stamp_s, pk.payload)
        u_now = np.zeros((nv, 2))
        for i in range(nv):
            local = [est[i]]
            for j in nbrs[i]:
                got = bufs[i].latest(ids[j], t)
                if got is not None:
                    preds[i][j].reset(got[1], int(round(got[0] / T)))
                pj = plans[i][j]
                local.append(preds[i][j].state_at(k, lambda kk, pj=pj: pj.get(kk, (0.0, 0.0))))
            members = [i] + nbrs[i]
            yref = sc.references(t + t_ref)[:, members]
            dref = np.stack([sc.offset(t + t_ref, j, i) for j in nbrs[i]], 1)
            if sc.obstacles:
                hp, mask = None, None
                head = est[i, 2:] if np.any(est[i, 2:]) else (1.0, 0.0)
                for ob in sc.obstacles:
                    hp = square_halfplane(est[i, :2], head, ob)
                    if hp is not None:
                        mask = steps_beside(yref[:, 0], head, ob)
                        break
                mpcs[i].set_halfplane(hp if mask is not None and mask.any() else None, mask)
            c0 = time.perf_counter_ns()
            U, status = mpcs[i].solve(np.concatenate(local), yref, dref)
            step_us.append((time.perf_counter_ns() - c0) / 1e3)
            if U is None:
                fails += 1
                age = k - prev_k[i]
                U_use = prev[i][age] if prev[i] is not None and age < N else np.zeros((len(members), 2))
            else:
                prev[i], prev_k[i] = U, k
                U_use = U[0]
            u_now[i] = np.clip(U_use[0], -sc.u_max, sc.u_max)
            for jl, j in enumerate(nbrs[i], start=1):
                plans[i][j][k] = U_use[jl].copy()
        for v in range(nv):
            x[v] = Phi @ x[v] + Psi @ u_now[v] + w[k, v]
        u_prev = u_now
        pos_log[k], u_log[k] = x[:, :2], u_now
        for ob in sc.obstacles:
            collisions += sum(inside_square(x[v, :2], ob) for v in range(nv))
    times = T * np.arange(1, K + 1)
    ref = sc.references(times)
    edges = sc.edge_index
    offs = np.stack([sc.offset(times, a, b) for a, b in edges], 1)
    out = {"TM": tracking_metric(pos_log, ref, T), "FM": formation_metric(pos_log, edges, offs, T),
           "CM": control_effort(u_log, T),
           "C": run_cost(pos_log, ref, u_log, edges, offs, T, sc.q * np.eye(2), sc.r * np.eye(2), sc.l * np.eye(2)),
           "qp_failures": fails, "obstacle_collisions": int(collisions),
           "channel": chan.stats.as_dict() if chan is not None else None}
    if record:
        out.update(positions=pos_log, controls=u_log, references=ref, offsets=offs)
    if timings:
        out["step_us"] = step_us
    return out


def run_cell(args) -> dict:
    """One table cell: ``runs`` seeded runs of (situation, mean, var), averaged (a pool task)."""
    sc, situation, mean, var, seed, runs, formulation = args
    cc = situation_comms(situation)
    rs = [run_formation(sc, cc, mean, var, seed, r, formulation) for r in range(runs)]
    cell = {"situation": situation, "noise_mean": mean, "noise_var": var}
    for key in ("TM", "FM", "CM", "C"):
        cell[key] = float(np.mean([r[key] for r in rs]))
    cell["runs"] = runs
    cell["qp_failures"] = int(sum(r["qp_failures"] for r in rs))
    return cell


def table_cells(table: str, sc: FormationScenario | None = None, runs: int = 10, seed: int = 0,
                workers: int = 1, formulation: str = "condensed") -> list[dict]:
    """Every cell of ``table`` ("table-4.2" or "table-4.3"), in (situation, noise level) order.
    ``workers`` > 1: a multiprocessing pool (fork) of that many processes; results do not depend
    on it."""
    sc = sc or FormationScenario()
    tasks = [(sc, s, m, v, seed, runs, formulation) for s in TABLES[table] for m, v in NOISE_LEVELS]
    if workers <= 1:
        return [run_cell(t) for t in tasks]
    import multiprocessing
    with multiprocessing.get_context("fork").Pool(workers) as pool:
        return pool.map(run_cell, tasks, chunksize=1)


def _cell(cells, situation, mean, var):
    for c in cells:
        if c["situation"] == situation and c["noise_mean"] == mean and c["noise_var"] == var:
            return c
    return None


def trends(cells: list[dict], rel_tol: float = 1e-3) -> dict:
    """The trends of Tables 4.2/4.3 that the cells show (each: {"holds": bool, "detail": ...});
    only those whose situations are present. Noisy levels: every level but (0, 0)."""
    out: dict = {}
    sits = {c["situation"] for c in cells}
    noisy = [lv for lv in NOISE_LEVELS if lv != (0.0, 0.0)]
    if {"comms_on", "comms_off"} <= sits:
        for key in ("TM", "FM"):
            bad = [list(lv) for lv in noisy if not _cell(cells, "comms_on", *lv)[key] < _cell(cells, "comms_off", *lv)[key]]
            out[f"comms_on_beats_off_{key}"] = {"holds": not bad, "failing_levels": bad}
    for s in sorted(sits):
        for key in ("TM", "FM", "CM", "C"):
            ref = _cell(cells, s, 0.0, 0.25)[key]
            bad = [list(lv) for lv in ((0.1, 0.02), (0.2, 0.05)) if not _cell(cells, s, *lv)[key] > ref]
            out[f"mean_hurts_more_than_variance_{s}_{key}"] = {"holds": not bad, "failing_levels": bad}
    if {"delay_predictor", "delay_no_predictor"} <= sits:
        for key in ("TM", "FM", "CM", "C"):
            lv0 = [lv for lv in NOISE_LEVELS if lv[0] == 0.0]
            bad = [list(lv) for lv in lv0 if not _cell(cells, "delay_predictor", *lv)[key]
                   < _cell(cells, "delay_no_predictor", *lv)[key]]
            out[f"predictor_beats_no_predictor_{key}"] = {"holds": not bad, "failing_levels": bad}
    three = [s for s in ("comms_off", "comms_on", "delay_predictor") if s in sits]
    if len(three) >= 2:
        det = [_cell(cells, s, 0.0, 0.0) for s in three]
        ok = all(abs(d[k] - det[0][k]) <= rel_tol * max(abs(det[0][k]), 1e-12) for d in det for k in ("TM", "FM", "CM", "C"))
        out["deterministic_cell_equal"] = {"holds": ok, "situations": three, "rel_tol": rel_tol}
    return out
