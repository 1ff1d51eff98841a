"""AS-MPC formation control (thesis §6.5, issue 13 item 5): the closed loop.

N unicycles on one clock of period T = the scenario's ``T_s`` (0.1 s, as the conventional MPC's
loop), each with its own :class:`asmpc.online.Controller` on the shared tables and its own
:class:`asmpc.sim.plant.Plant`. Every sample k (t = kT):

1. each vehicle measures its position (sensor noise N(0, sensor_var), none in the deterministic
   cell; heading exact) and Kalman-filters position and drift (:mod:`asmpc.formation.drift`);
2. sends its estimate (:mod:`asmpc.formation.neighbour`, stamped t) to each neighbour over the
   :class:`asmpc.comms.AcousticChannel` of the situation, and receives what has arrived into its
   :class:`asmpc.comms.ReceiverBuffer` (the same channel model, window and seeds as the baseline);
3. a vehicle whose replan period has elapsed (or whose plan has run out) decides:
   ``Controller.step(estimate, target, obstacles, formation=[attractor])`` with
   - target: its slot pose on the reference at t + Δ + ``lead_s`` (the reference's heading there),
     a carrot beyond the cloud's reach, so that V (time to go) sets the direction and no path
     "enters" the target set (an entry is scored without the formation term);
   - attractors at the cloud's end positions (after Δ): its own slot at t + Δ, weight
     ``track_weight``, and for each neighbour j its slot next to j's predicted position,
     p̂_j(t + Δ) − d_ij(t + Δ), weight ``formation_weight``. Σ_k w_k |p − a_k|² equals
     W |p − ā|² + const (W = Σ w_k, ā the weighted mean), so one combined attractor is passed:
     the same choice, one pass over the cloud;
   - p̂_j: j's newest received sample run forward to t + Δ by j's model with j's control held and
     its drift decaying (:func:`asmpc.formation.neighbour.predict_position`); held as is without
     the predictor; with comms off, j is believed on its reference (the nominal trajectory: the
     noise-free neighbour of the baseline's comms-off runs); before any packet arrives, j's
     known initial state;
4. each plant flies its plan's piecewise-constant controls over [t, t + T] (split at segment
   ends), then the drift moves it (the baseline's disturbance, same draws).

Metrics (TM, FM at the K samples t = T..KT, as the baseline) from :mod:`asmpc.baselines.metrics`.
CM is the baseline's formula on the unicycle's controls u = (turn rate [rad/s], speed [m/s]):
mixed units, not comparable 1:1 with the baseline's u (a velocity set-point [m/s] of the τ-model);
``CM_velocity`` is the same norm of the commanded world-frame velocity v(cos ψ, sin ψ) [m/s], the
nearest thing to the baseline's u. Step time: the wall time of each ``Controller.step`` call.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from asmpc.baselines.experiment import STATE_PACKET_BYTES, CommsConfig, _channel
from asmpc.baselines.metrics import control_effort, formation_metric, run_cost, tracking_metric
from asmpc.baselines.obstacles import inside_square
from asmpc.baselines.scenario import FormationScenario, ScenarioError
from asmpc.comms import ReceiverBuffer
from asmpc.formation.drift import drift_filter, drift_gains
from asmpc.formation.neighbour import STATE_BYTES, make_payload, predict_position
from asmpc.formation.plans import fly, plan_from

assert STATE_BYTES > STATE_PACKET_BYTES       # the unicycle's packet is the larger one

#: the controllers' step budget in these simulations [µs]: large, so that a loaded machine never cuts
#: a step short (the decisions, hence the runs, do not depend on load; step times are still measured)
SIM_BUDGET_US = 1e5


@dataclass(frozen=True)
class AsmpcFormationConfig:
    """The AS-MPC formation's own knobs (docs/formations.md, "AS-MPC formations").

    ``replan_s``: decide every this many seconds (rounded up to the clock T; ≤ Δ).
    ``lead_s``: the V target is the slot at t + Δ + lead_s.
    ``track_weight``, ``formation_weight``: attractor weights [cost units (s of V) / m²] of the own
    slot and of each neighbour-relative slot at t + Δ (V is ~seconds to go, so 5 s/m²: 0.45 m off
    costs as much as a second; ratio 4, chosen on seeds 0–2 of (0, 0.02), docs/formations.md).
    ``collision_m``: two vehicles closer than this [m] count as a collision.
    ``prediction``: "intent" or "model" (:func:`asmpc.formation.neighbour.predict_position`).
    ``avoid_radius_m``: > 0: each neighbour's believed position now is an on-line obstacle circle
    of this radius for the controller (0: none).
    ``drift_as_current``: give the controller the filtered drift as its current estimate (the
    mean drift velocity over Δ, g/T · d̂ · mean(aⁿ)), so its end points move with it.
    """
    replan_s: float = 0.5
    lead_s: float = 4.0
    track_weight: float = 5.0
    formation_weight: float = 20.0
    collision_m: float = 0.3
    prediction: str = "intent"
    avoid_radius_m: float = 0.0
    drift_as_current: bool = True

    def __post_init__(self):
        for k in ("replan_s", "lead_s", "collision_m"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{k}: must be a positive number of seconds/metres, got {v!r}")
        if self.prediction not in ("intent", "model"):
            raise ValueError(f"prediction: must be 'intent' or 'model', got {self.prediction!r}")
        for k in ("track_weight", "formation_weight", "avoid_radius_m"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{k}: must be a finite number ≥ 0, got {v!r}")


def _limits(tables):
    """(min speed, max speed [m/s], max turn rate [rad/s]) a formation slot may ask of the
    vehicle: the unicycle's own limits; for a dynamic model (the LAUV) those of its kinematic
    reduction (steady states it can hold: asmpc.models.lauv ``kinematic_reduction``)."""
    p = dict(tables.model_parameters)
    if tables.model_name == "unicycle":
        return float(p.get("min_speed_mps", 0.0)), float(p["max_speed_mps"]), float(p["max_turn_rate_radps"])
    from asmpc.models import make_model
    k = make_model(tables.model_name, tables.model_parameters).kinematic_reduction()
    return float(k.min_speed_mps), float(k.max_speed_mps), float(k.max_turn_rate_radps)


def _axes(tables):
    """(surge axis, yaw-rate axis) of the state, or (None, None) for the unicycle (pose only)."""
    names = tuple(tables.state_names)
    if tables.model_name == "unicycle":
        return None, None
    return names.index("u"), names.index("r")


def check_reference_feasible(sc: FormationScenario, tables, slack: float = 0.9) -> dict:
    """Refuse (ScenarioError) a reference whose slots a unicycle of ``tables`` cannot follow:
    a slot speed above ``slack`` × the maximum speed (room to correct errors), below the minimum
    speed, or a slot turn rate above ``slack`` × the maximum. Returns the extremes found."""
    names = tuple(getattr(tables, "state_names", ()))
    if tables.model_name != "unicycle" and not (names[:3] == ("x", "y", "psi") and "u" in names and "r" in names):
        raise ScenarioError(f"tables: AS-MPC formations fly the unicycle and planar AUVs with a pose (x, y, psi) "
                            f"and body velocities (u, r); model {tables.model_name!r} has state {names}")
    try:
        vmin, vmax, wmax = _limits(tables)
    except Exception as e:
        raise ScenarioError(f"tables: model {tables.model_name!r} gives no speed and turn-rate limits for a "
                            f"formation ({type(e).__name__}: {e})") from None
    kind = "unicycle's" if tables.model_name == "unicycle" else f"{tables.model_name}'s steady-state"
    t = np.linspace(0.0, sc.duration_s + tables.delta_s, 2001)
    r = sc.references(t)                                  # (n, nv, 2)
    v = np.gradient(r, t, axis=0)
    speed = np.linalg.norm(v, axis=-1)
    head = np.unwrap(np.arctan2(v[..., 1], v[..., 0]), axis=0)
    turn = np.abs(np.gradient(head, t, axis=0))
    out = {"slot_speed_max_mps": float(speed.max()), "slot_speed_min_mps": float(speed.min()),
           "slot_turn_rate_max_radps": float(turn.max())}
    for i, vid in enumerate(sc.ids):
        if speed[:, i].max() > slack * vmax:
            raise ScenarioError(f"reference: the slot of {vid!r} needs {speed[:, i].max():.3g} m/s, above "
                                f"{slack:g} × the {kind} {vmax:g} m/s maximum (lower speed_mps or amplitude_m, "
                                f"or lengthen period_s)")
        if speed[:, i].min() < vmin:
            raise ScenarioError(f"reference: the slot of {vid!r} slows to {speed[:, i].min():.3g} m/s, below the "
                                f"{kind} {vmin:g} m/s minimum (it cannot stop)")
        if turn[:, i].max() > slack * wmax:
            raise ScenarioError(f"reference: the slot of {vid!r} turns at {turn[:, i].max():.3g} rad/s, above "
                                f"{slack:g} × the {kind} {wmax:g} rad/s maximum")
    return out


def run_asmpc_formation(sc: FormationScenario, comms: CommsConfig, noise_mean: float, noise_var: float,
                        seed: int, run: int = 0, *, tables, cfg: AsmpcFormationConfig | None = None,
                        controllers=None, record: bool = False, start_offsets=None) -> dict:
    """One closed-loop AS-MPC formation run (module doc); returns {TM, FM, CM, CM_<control> per
    control (unicycle: CM_turn_rate, CM_speed; LAUV: CM_propeller, CM_rudder), CM_velocity, C, step_us [...], decisions, statuses, min_separation_m,
    vehicle_collisions, obstacle_collisions, channel[, trajectories]}. Noise and channel draws are
    the baseline's (Generator([seed, run]) and Generator([seed, run, 1])). ``controllers``: one
    Controller per vehicle to reuse (reset here), else built on ``tables``. ``start_offsets``:
    (n_vehicles, 2) [m] added to the start positions (default: on the reference), known to all."""
    from asmpc.models import make_model
    from asmpc.online import Controller
    from asmpc.sim.plant import Plant

    cfg = cfg or AsmpcFormationConfig()
    nv, T, K = len(sc.vehicles), sc.T_s, sc.steps
    D = float(tables.delta_s)
    if cfg.replan_s > D + 1e-9:
        raise ValueError(f"replan_s: {cfg.replan_s:g} s is longer than the tables' horizon Δ = {D:g} s")
    replan_k = max(1, int(math.ceil(cfg.replan_s / T - 1e-9)))
    a, g = drift_gains(sc.tau_s, T)
    nD = max(1, int(round(D / T)))
    drift_mean = g / T * float(np.mean(a ** np.arange(nD)))     # d̂ -> mean drift velocity over Δ
    det = noise_mean == 0 and noise_var == 0
    sensor_var = 0.0 if det else sc.sensor_var
    rng = np.random.default_rng([int(seed), int(run)])
    w = np.zeros((K, nv, 4))
    w[:, :, 2:] = noise_mean + math.sqrt(noise_var) * rng.standard_normal((K, nv, 2))
    s = math.sqrt(sensor_var) * rng.standard_normal((K, nv, 2))
    chan = _channel(sc, comms, np.random.default_rng([int(seed), int(run), 1])) if comms.enabled else None
    ids = sc.ids
    nbrs = [sc.neighbours(i) for i in range(nv)]
    model = make_model(tables.model_name, tables.model_parameters)
    if controllers is None:
        controllers = [Controller(tables, budget_us=SIM_BUDGET_US) for _ in range(nv)]
    for c in controllers:
        if hasattr(c, "reset"):
            c.reset()
    plants = [Plant(model, None) for _ in range(nv)]
    iu, ir = _axes(tables)                    # the LAUV's surge and yaw-rate axes (None: unicycle)
    n_state = len(tables.state_names)
    ref0 = sc.references(0.0)
    if start_offsets is not None:
        ref0 = ref0 + np.asarray(start_offsets, float).reshape(nv, 2)
    _, psi0 = sc.centre(0.0)
    vmin, vmax, _ = _limits(tables)
    # the start: on the reference, its heading, at the slot's speed (the baseline starts at rest on it)
    rdot = (sc.references(1e-3) - sc.references(-1e-3)) / 2e-3
    u_prev = np.zeros((nv, 2))                # the controls applied (unicycle: turn rate, speed)
    for v in range(nv):
        hv = math.atan2(rdot[v, 1], rdot[v, 0]) if np.linalg.norm(rdot[v]) > 1e-9 else float(psi0)
        sp = float(np.clip(np.linalg.norm(rdot[v]), vmin, vmax))
        if iu is None:
            plants[v].reset(np.array([ref0[v, 0], ref0[v, 1], hv]))
            u_prev[v] = (0.0, sp)
        else:                                 # a dynamic model: at the slot's speed, not turning
            x0 = np.zeros(n_state)
            x0[:3], x0[iu] = (ref0[v, 0], ref0[v, 1], hv), sp
            plants[v].reset(x0)
            u_prev[v] = np.asarray(tables.fallback_controls[0], float)[:2]

    def rate_speed(v):
        """What the packet says vehicle v is doing: (turn rate [rad/s], speed [m/s])."""
        if iu is None:
            return float(u_prev[v, 0]), float(u_prev[v, 1])
        return float(plants[v].x[ir]), float(plants[v].x[iu])
    drift = np.zeros((nv, 2))
    kfs = [drift_filter(ref0[v], a, g, noise_var, sensor_var) for v in range(nv)]
    bufs = [ReceiverBuffer() for _ in range(nv)]
    # i's newest sample of j: (stamp, payload); the known initial state to begin with
    held = [{j: (0.0, make_payload(ref0[j, 0], ref0[j, 1], plants[j].x[2], *rate_speed(j), (0.0, 0.0)))
             for j in nbrs[i]} for i in range(nv)]
    plans = [None] * nv                       # (t0, controls (K', 2), segment_s, hold_s, end (2,) or None)
    next_k = [0] * nv
    obstacles = [(o.x, o.y, o.half_side_m * math.sqrt(2.0)) for o in sc.obstacles]
    pos_log, u_log, vel_log = np.zeros((K, nv, 2)), np.zeros((K, nv, 2)), np.zeros((K, nv, 2))
    step_us, statuses, decisions, fallbacks = [], {}, 0, 0
    min_sep, veh_coll, obs_coll = math.inf, 0, 0
    close = np.zeros((nv, nv), bool)
    disp_prev = np.zeros((nv, 2))
    for k in range(K):
        t = k * T
        est = np.zeros((nv, 2))
        for v in range(nv):
            if k:
                kfs[v].predict(disp_prev[v])
            est[v] = kfs[v].update(plants[v].x[:2] + s[k, v])[:2]
        if chan is not None:
            for i in range(nv):
                pl = plans[i]
                end, end_t = (pl[4], pl[0] + pl[3]) if pl is not None else (None, math.nan)
                pay = make_payload(est[i, 0], est[i, 1], plants[i].x[2], *rate_speed(i), kfs[i].x[2:], end, end_t)
                for j in nbrs[i]:
                    chan.send(ids[i], ids[j], t, pay, STATE_BYTES,
                              float(np.linalg.norm(plants[i].x[:2] - plants[j].x[:2])), stamp_s=t)
            for i in range(nv):
                for pk in chan.receive(ids[i], t):
                    bufs[i].push(pk.src, pk.stamp_s, pk.payload)
        tD = t + D
        refD = sc.references(tD)
        refL = sc.references(tD + cfg.lead_s)
        _, psiL = sc.centre(tD + cfg.lead_s)
        for i in range(nv):
            pl = plans[i]
            expired = pl is None or t >= pl[0] + pl[3] - 1e-9
            if not (expired or k >= next_k[i]):
                continue
            wsum = cfg.track_weight
            acc = cfg.track_weight * refD[i]
            obs_i = list(obstacles)
            for j in nbrs[i]:
                if chan is not None:
                    got = bufs[i].latest(ids[j], t)
                    if got is not None:
                        held[i][j] = got
                    stamp, pay = held[i][j]
                    pj = predict_position(pay, stamp, tD, T, a, g, predict=comms.predictor, mode=cfg.prediction)
                    pnow = predict_position(pay, stamp, t, T, a, g, predict=comms.predictor, mode=cfg.prediction)
                else:
                    pj, pnow = refD[j], sc.references(t)[j]
                if cfg.avoid_radius_m > 0:
                    obs_i.append((float(pnow[0]), float(pnow[1]), cfg.avoid_radius_m))
                acc = acc + cfg.formation_weight * (pj - sc.offset(tD, i, j))
                wsum += cfg.formation_weight
            attract = [(float(acc[0] / wsum), float(acc[1] / wsum), float(wsum))] if wsum > 0 else None
            # the position estimated, heading (and the LAUV's body velocities) measured exactly
            state = (float(est[i, 0]), float(est[i, 1])) + tuple(float(x) for x in plants[i].x[2:])
            target = (float(refL[i, 0]), float(refL[i, 1]), float(psiL))
            kw = {}
            if cfg.drift_as_current and not det:
                cur = drift_mean * kfs[i].x[2:]
                n = float(np.hypot(*cur))
                if n > 4.9:
                    cur = cur * (4.9 / n)
                kw["current"] = (float(cur[0]), float(cur[1]))
            c0 = time.perf_counter_ns()
            d = controllers[i].step(state, target, obs_i, formation=attract, **kw)
            step_us.append((time.perf_counter_ns() - c0) / 1e3)
            decisions += 1
            st = d.status.value
            statuses[st] = statuses.get(st, 0) + 1
            fallbacks += int(d.is_fallback)
            plans[i] = plan_from(d, t, u_prev[i], D)   # nothing to fly: the last control for Δ
            next_k[i] = k + replan_k
        u_now = np.zeros((nv, 2))
        for v in range(nv):
            p = plants[v]
            x0 = p.x.copy()
            u_now[v] = fly(p, plans[v], t, T)
            speed = u_now[v, 1] if iu is None else x0[iu]     # commanded (unicycle) / surge (AUV)
            vel_log[k, v] = speed * np.array([math.cos(x0[2]), math.sin(x0[2])])
            disp_prev[v] = p.x[:2] - x0[:2]
            p.x = p.x.copy()
            p.x[:2] += (g * drift[v, 0], g * drift[v, 1])
            drift[v] = a * drift[v] + w[k, v, 2:]
        u_prev = u_now
        for v in range(nv):
            pos_log[k, v] = plants[v].x[:2]
            for ob in sc.obstacles:
                obs_coll += int(inside_square(plants[v].x[:2], ob))
        u_log[k] = u_now
        for i in range(nv):
            for j in range(i + 1, nv):
                dist = float(np.linalg.norm(pos_log[k, i] - pos_log[k, j]))
                min_sep = min(min_sep, dist)
                now = dist < cfg.collision_m
                veh_coll += int(now and not close[i, j])
                close[i, j] = now
    times = T * np.arange(1, K + 1)
    ref = sc.references(times)
    edges = sc.edge_index
    offs = np.stack([sc.offset(times, i, j) for i, j in edges], 1)
    out = {"TM": tracking_metric(pos_log, ref, T), "FM": formation_metric(pos_log, edges, offs, T),
           "CM": control_effort(u_log, T), "CM_velocity": control_effort(vel_log, T),
           # per control, by the tables' control names (unicycle: CM_turn_rate, CM_speed as before)
           **{f"CM_{name}": control_effort(u_log[..., k:k + 1], T)
              for k, name in enumerate(tuple(getattr(tables, "control_names", ("turn_rate", "speed")))[:2])},
           "C": run_cost(pos_log, ref, vel_log, edges, offs, T, sc.q * np.eye(2), sc.r * np.eye(2),
                         sc.l * np.eye(2)),
           "step_us": step_us, "decisions": decisions, "fallbacks": fallbacks, "statuses": statuses,
           "replan_s": replan_k * T, "min_separation_m": float(min_sep), "vehicle_collisions": int(veh_coll),
           "obstacle_collisions": int(obs_coll), "channel": chan.stats.as_dict() if chan is not None else None}
    if record:
        out.update(positions=pos_log, controls=u_log, references=ref, offsets=offs)
    return out
