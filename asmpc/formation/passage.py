"""A 3-vehicle formation through a narrow passage: triangle -> line -> triangle (thesis §6.5,
Figs. 6.9c and 6.10b; issue 13, ``asmpc-experiment formation-passage``).

The scenario (:class:`PassageScenario`): a straight track from (0, 0) along +x; its reference
(the leader's slot) moves at ``speed_mps``. Across the track at ``gap_along_m`` stand two walls
of ``wall_circles`` circles each (radius ``wall_radius_m``), leaving a gap of ``gap_width_m``
(edge to edge) centred on the track: narrower than the triangle needs (its 2.4 m span plus, on
each side, the vehicle radius and the controller's obstacle margin), wide enough for one vehicle
with the margin. The walls are known to every vehicle (a mapped passage; the obstacles are the
controller's on-line circles).

Each vehicle (:func:`run_passage`), every sample T:

1. measures its position (sensor noise ``sensor_std_m``, heading exact) and Kalman-filters
   position and drift (the Ch. 4 disturbance, :mod:`asmpc.formation.drift`);
2. sends its estimate, control, drift and plan end (:mod:`asmpc.formation.neighbour`) to the two
   others over the acoustic channel (``comms="acoustic"``: a ``delay_s`` modem latency, loss
   ``loss_prob``, the 0.5 s window) or hands it over at once (``comms="perfect"``);
3. runs its copy of the formation-pattern automaton (Fig. 6.9c,
   :mod:`asmpc.online.automata.formation_pattern`) on the shared plan and the neighbours as it
   believes them: its place gives its slots (:func:`asmpc.formation.patterns.blend`);
4. every ``replan_s`` decides: ``Controller.step(estimate, target, obstacles, formation=...)``,
   target = its slot on the reference at t + Δ + ``lead_s`` (a carrot), attractors at the cloud's
   end positions (own slot at t + Δ, weight ``track_weight``; each neighbour's predicted
   position at t + Δ less the slot offset, weight ``formation_weight``; in ``to_line``, ``line``
   and ``to_triangle`` the place's own weights ``line_track_weight`` / ``line_formation_weight``:
   in single file through a gap fixed in the world the absolute slot matters, and a neighbour's
   lateral error must not be copied), obstacles = the walls plus **the neighbours as moving
   keep-out circles**, by priority along the pattern (the one behind yields):

   - a neighbour not behind i in the pattern (its slot less than ``AHEAD_M`` behind i's):
     circles at its predicted positions at t + Δ/2 and t + Δ; if it is ahead of i, also where it
     would be at t + Δ/2 and t + Δ at its minimum speed on its present heading (it may slow);
   - a neighbour behind i in the pattern: one circle at its position now (i does not cut across
     it; its predicted positions, ahead of it, would squeeze i between the one ahead and it);

   each of radius ``keep_out_m`` − the controller's margin (a path is masked when it comes within
   radius + margin of a circle), shrunk so that i's own position stays outside radius + margin
   (+ 0.1 m), dropped when nothing is left (else every path would be masked). The walls are hard,
   the keep-outs soft: when the step reports that no path kept the margin (``margin_relaxed`` /
   ``all_blocked``), it is repeated with the keep-outs at half size, then without them, and the
   first that keeps the margin is flown (``keep_out_softened`` counts those decisions).

Collision: two vehicles' centres closer than ``2 vehicle_radius_m``; a vehicle's body within an
obstacle (clearance = distance to the circle's edge − vehicle radius < 0). Both counted per
approach (a new collision each time a pair, or a vehicle and a circle, come into contact).
``reached``: every automaton at End (end of track) and every vehicle within ``reach_tol_m`` of
its triangle slot there.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from asmpc.comms import AcousticChannel, ReceiverBuffer
from asmpc.comms.modem import ModemPreset
from asmpc.formation.drift import drift_filter, drift_gains
from asmpc.formation.neighbour import STATE_BYTES, make_payload, predict_position
from asmpc.formation.patterns import LINE, STAGGER, TRIANGLE, blend, pattern_width
from asmpc.formation.plans import fly, plan_from
from asmpc.online.automata import formation_pattern as fp

SIM_BUDGET_US = 1e5     # as the other formation runs: a loaded machine never cuts a step
#: a neighbour's keep-out circle leaves the vehicle this far outside its radius + margin [m]
KEEP_OUT_SLACK_M = 0.1
#: a slot more than this far ahead along the track [m] is 'ahead' (the vehicle behind yields to it)
AHEAD_M = 0.5


class PassageError(ValueError):
    """A passage scenario or configuration that cannot be flown (bad input)."""


@dataclass(frozen=True)
class PassageScenario:
    speed_mps: float = 0.5              # the reference's speed along the track
    track_length_m: float = 28.0        # the end of track (EOT)
    gap_along_m: float = 12.0           # the walls' centres along the track
    gap_width_m: float = 2.0            # free width between the walls (edge to edge)
    wall_radius_m: float = 1.0
    wall_circles: int = 3               # circles per wall (overlapping by 10 %)
    vehicle_radius_m: float = 0.2       # collision: centres closer than twice this
    T_s: float = 0.1
    tau_s: float = 1.0                  # the drift's time constant (the Ch. 4 τ)
    noise_var: float = 0.002            # velocity disturbance variance per sample [(m/s)²]; 0: none
    sensor_std_m: float = 0.05          # position measurement noise [m]; 0 with noise_var 0
    switch_s: float = 10.0              # a change of pattern takes this long
    clear_m: float = 1.0                # past the exit by this much: overcome
    reach_tol_m: float = 1.0
    time_limit_s: float = 90.0
    triangle: tuple = tuple(map(tuple, TRIANGLE))
    line: tuple = tuple(map(tuple, LINE))

    def __post_init__(self):
        pos = ("speed_mps", "track_length_m", "gap_along_m", "gap_width_m", "wall_radius_m", "vehicle_radius_m",
               "T_s", "tau_s", "switch_s", "clear_m", "reach_tol_m", "time_limit_s")
        for k in pos:
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise PassageError(f"{k}: must be a positive finite number, got {v!r}")
        for k in ("noise_var", "sensor_std_m"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise PassageError(f"{k}: must be a finite number >= 0, got {v!r}")
        if isinstance(self.wall_circles, bool) or not isinstance(self.wall_circles, int) or self.wall_circles < 1:
            raise PassageError(f"wall_circles: must be an integer >= 1, got {self.wall_circles!r}")
        if self.gap_along_m + self.wall_radius_m >= self.track_length_m:
            raise PassageError("gap_along_m: the passage must end before the end of the track")
        for k in ("triangle", "line"):
            a = np.asarray(getattr(self, k), float)
            if a.shape != (3, 2) or not np.all(np.isfinite(a)) or np.any(a[0] != 0):
                raise PassageError(f"{k}: must be 3 slots (along, lateral) [m], the leader's (0, 0) first")

    @property
    def obstacles(self) -> list[tuple[float, float, float]]:
        """The walls' circles (x, y, r) [m]."""
        R, out = self.wall_radius_m, []
        for side in (1.0, -1.0):
            for k in range(self.wall_circles):
                out.append((self.gap_along_m, side * (self.gap_width_m / 2 + R + 1.8 * R * k), R))
        return out

    @property
    def gap_entry_m(self) -> float:
        return self.gap_along_m - self.wall_radius_m

    @property
    def gap_exit_m(self) -> float:
        return self.gap_along_m + self.wall_radius_m

    def patterns(self) -> dict:
        return {"triangle": np.asarray(self.triangle, float), "line": np.asarray(self.line, float)}

    def front(self, t) -> np.ndarray:
        """The reference (the leader's slot) at time(s) t: (…, 2) [m]."""
        t = np.asarray(t, float)
        return np.stack([self.speed_mps * t, np.zeros_like(t)], -1)


@dataclass(frozen=True)
class PassageConfig:
    """The loop's knobs (module doc). ``comms``: "acoustic" or "perfect"."""
    replan_s: float = 0.5
    lead_s: float = 8.0
    track_weight: float = 20.0
    formation_weight: float = 20.0
    line_track_weight: float = 40.0     # the same two weights in to_line, line and to_triangle
    line_formation_weight: float = 5.0
    keep_out_m: float = 1.2
    comms: str = "acoustic"
    delay_s: float = 0.1
    loss_prob: float = 0.0
    switch_margin_m: float = 1.0        # switch_distance = speed · switch_s + the triangle's length + this
    yield_to_ahead: bool = True         # keep out of a vehicle ahead's minimum-speed positions too
    soft_keep_out: bool = True          # shrink the keep-outs before the walls' margin is relaxed

    def __post_init__(self):
        for k in ("replan_s", "lead_s", "keep_out_m"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise PassageError(f"{k}: must be a positive finite number, got {v!r}")
        for k in ("track_weight", "formation_weight", "line_track_weight", "line_formation_weight", "delay_s",
                  "switch_margin_m"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise PassageError(f"{k}: must be a finite number >= 0, got {v!r}")
        if not 0.0 <= self.loss_prob <= 1.0:
            raise PassageError(f"loss_prob: must be in [0, 1], got {self.loss_prob!r}")
        if self.comms not in ("acoustic", "perfect"):
            raise PassageError(f"comms: must be 'acoustic' or 'perfect', got {self.comms!r}")


def pattern_context(sc: PassageScenario, margin_m: float, cfg: PassageConfig) -> fp.PatternContext:
    """The automaton's context with the scenario's constants filled in."""
    pats = sc.patterns()
    tri = pats["triangle"]
    length = float(tri[:, 0].max() - tri[:, 0].min())
    return fp.PatternContext(
        track_length_m=sc.track_length_m, gap_entry_along_m=sc.gap_entry_m, gap_exit_along_m=sc.gap_exit_m,
        gap_width_m=sc.gap_width_m, triangle_width_m=pattern_width(tri, sc.vehicle_radius_m, margin_m),
        line_width_m=pattern_width(pats["line"], sc.vehicle_radius_m, margin_m),
        switch_distance_m=sc.speed_mps * sc.switch_s + length + cfg.switch_margin_m,
        clear_m=sc.clear_m, switch_s=sc.switch_s)


def _limits(tables):
    p = dict(tables.model_parameters)
    return float(p.get("min_speed_mps", 0.0)), float(p["max_speed_mps"])


def check_passage(sc: PassageScenario, tables, cfg: PassageConfig) -> dict:
    """Refuse (PassageError) what cannot be flown: not unicycle tables, a reference speed outside
    the unicycle's range with room to switch (the falling-back follower's slot speed), a gap the
    line does not fit (nothing to show) or the triangle does (no switch); a replan period longer
    than Δ. Returns the context constants."""
    if tables.model_name != "unicycle":
        raise PassageError(f"tables: the formation passage flies unicycles (got model {tables.model_name!r})")
    if cfg.replan_s > tables.delta_s + 1e-9:
        raise PassageError(f"replan_s: {cfg.replan_s:g} s is longer than the tables' horizon Δ = {tables.delta_s:g} s")
    vmin, vmax = _limits(tables)
    pats = sc.patterns()
    d_along = (pats["line"][:, 0] - pats["triangle"][:, 0]) / ((1.0 - STAGGER) * sc.switch_s)
    slow, fast = sc.speed_mps + d_along.min(), sc.speed_mps + d_along.max()
    if slow < vmin or fast > 0.9 * vmax:
        raise PassageError(f"speed_mps: switching in {sc.switch_s:g} s needs slot speeds {slow:.3g}..{fast:.3g} m/s, "
                           f"outside the unicycle's {vmin:g}..{0.9 * vmax:g} m/s (change speed_mps or switch_s)")
    ctx = pattern_context(sc, float(tables.obstacle_margin_m), cfg)
    if not ctx.line_width_m <= sc.gap_width_m:
        raise PassageError(f"gap_width_m: {sc.gap_width_m:g} m is narrower than the line needs "
                           f"({ctx.line_width_m:.3g} m: vehicle and margin on each side)")
    if not sc.gap_width_m < ctx.triangle_width_m:
        raise PassageError(f"gap_width_m: {sc.gap_width_m:g} m fits the triangle ({ctx.triangle_width_m:.3g} m): "
                           "no switch to show")
    if sc.gap_entry_m - ctx.switch_distance_m < 0:
        raise PassageError(f"gap_along_m: the passage is too close to the start to switch before it "
                           f"(needs {ctx.switch_distance_m + sc.wall_radius_m:.3g} m)")
    return {"triangle_width_m": ctx.triangle_width_m, "line_width_m": ctx.line_width_m,
            "switch_distance_m": ctx.switch_distance_m}


def _channel(cfg: PassageConfig, rng):
    modem = ModemPreset("delay", math.inf, 1 << 30, max(0.0, cfg.delay_s))
    return AcousticChannel(rng, modem, sound_speed_mps=1500.0, loss_prob=cfg.loss_prob, window_s=0.5)


def run_passage(sc: PassageScenario, tables, seed: int = 0, run: int = 0, cfg: PassageConfig | None = None,
                controllers=None, record: bool = False) -> dict:
    """One run (module doc). Noise from Generator([seed, run]), the channel from
    Generator([seed, run, 1]). Returns {reached, transitions (vehicle 0's log), logs_agree,
    places, min_vehicle_distance_m, min_obstacle_clearance_m, vehicle_collisions,
    obstacle_collisions, collisions, time_s, decisions, statuses, fallbacks, step_us_p50,
    final_slot_error_m, channel[, positions, times]}."""
    from asmpc.models import make_model
    from asmpc.online import Controller
    from asmpc.sim.plant import Plant

    cfg = cfg or PassageConfig()
    check_passage(sc, tables, cfg)
    nv, T, D = 3, sc.T_s, float(tables.delta_s)
    K = int(math.ceil(sc.time_limit_s / T))
    replan_k = max(1, int(math.ceil(cfg.replan_s / T - 1e-9)))
    a, g = drift_gains(sc.tau_s, T)
    nD = max(1, int(round(D / T)))
    drift_mean = g / T * float(np.mean(a ** np.arange(nD)))
    noisy = sc.noise_var > 0
    sstd = sc.sensor_std_m if noisy else 0.0
    rng = np.random.default_rng([int(seed), int(run)])
    w = math.sqrt(sc.noise_var) * rng.standard_normal((K, nv, 2))
    s = sstd * rng.standard_normal((K, nv, 2))
    chan = _channel(cfg, np.random.default_rng([int(seed), int(run), 1])) if cfg.comms == "acoustic" else None
    ids = ("leader", "left", "right")
    model = make_model(tables.model_name, tables.model_parameters)
    if controllers is None:
        controllers = [Controller(tables, budget_us=SIM_BUDGET_US) for _ in range(nv)]
    for c in controllers:
        c.reset()
    margin = float(controllers[0].obstacle_margin_m)
    pats = sc.patterns()
    obstacles = sc.obstacles
    obs_arr = np.asarray(obstacles, float)
    r_keep = max(0.0, cfg.keep_out_m - margin)
    vmin, vmax = _limits(tables)
    plants = [Plant(model, None) for _ in range(nv)]
    p0 = sc.front(0.0) + pats["triangle"]
    for v in range(nv):
        plants[v].reset(np.array([p0[v, 0], p0[v, 1], 0.0]))
    u_prev = np.tile([0.0, float(np.clip(sc.speed_mps, vmin, vmax))], (nv, 1))
    drift = np.zeros((nv, 2))
    kfs = [drift_filter(p0[v], a, g, sc.noise_var, max(sstd, 1e-6) ** 2) for v in range(nv)]
    bufs = [ReceiverBuffer() for _ in range(nv)]
    held = [{j: (0.0, make_payload(p0[j, 0], p0[j, 1], 0.0, *u_prev[j], (0.0, 0.0))) for j in range(nv) if j != i}
            for i in range(nv)]
    runners = [fp.FORMATION_PATTERN.runner() for _ in range(nv)]
    ctxs = [pattern_context(sc, margin, cfg) for _ in range(nv)]
    for i in range(nv):
        runners[i].fire("start_survey", ctxs[i], 0.0)
    plans = [None] * nv
    next_k = [0] * nv
    pos_log, t_log = [], []
    step_us, statuses, decisions, fallbacks, softened, tries = [], {}, 0, 0, 0, {}
    min_d, min_clr = math.inf, math.inf
    min_at = clr_at = None
    veh_coll = obs_coll = 0
    close = np.zeros((nv, nv), bool)
    touching = np.zeros((nv, len(obstacles)), bool)
    disp_prev = np.zeros((nv, 2))
    t_end = math.nan
    k = 0
    for k in range(K):
        t = k * T
        est = np.zeros((nv, 2))
        for v in range(nv):
            if k:
                kfs[v].predict(disp_prev[v])
            est[v] = kfs[v].update(plants[v].x[:2] + s[k, v])[:2] if noisy else plants[v].x[:2]
        pays = []
        for i in range(nv):
            pl = plans[i]
            end, end_t = (pl[4], pl[0] + pl[3]) if pl is not None else (None, math.nan)
            pays.append(make_payload(est[i, 0], est[i, 1], plants[i].x[2], *u_prev[i],
                                     kfs[i].x[2:] if noisy else (0.0, 0.0), end, end_t))
        if chan is not None:
            for i in range(nv):
                for j in range(nv):
                    if j != i:
                        chan.send(ids[i], ids[j], t, pays[i], STATE_BYTES,
                                  float(np.linalg.norm(plants[i].x[:2] - plants[j].x[:2])), stamp_s=t)
            for i in range(nv):
                for pk in chan.receive(ids[i], t):
                    bufs[i].push(pk.src, pk.stamp_s, pk.payload)
        front_now = sc.front(t)
        # what each vehicle believes of the others, now and at t + Δ/2, t + Δ
        belief = {}
        for i in range(nv):
            for j in range(nv):
                if j == i:
                    continue
                if chan is not None:
                    got = bufs[i].latest(ids[j], t)
                    if got is not None:
                        held[i][j] = got
                    stamp, pay = held[i][j]
                else:
                    stamp, pay = t, pays[j]
                belief[i, j] = [predict_position(pay, stamp, tt, T, a, g) for tt in (t, t + D / 2, t + D)]
        # the automata (every sample, on each vehicle's own beliefs)
        for i in range(nv):
            c = ctxs[i]
            c.t_s, c.front_along_m = t, float(front_now[0])
            c.vehicles_along_m = tuple([float(est[i, 0])] + [float(belief[i, j][0][0]) for j in range(nv) if j != i])
            runners[i].evaluate(c, t)
        if all(r.place == fp.END for r in runners):
            t_end = t
            break
        for i in range(nv):
            pl = plans[i]
            expired = pl is None or t >= pl[0] + pl[3] - 1e-9
            if not (expired or k >= next_k[i]):
                continue
            r = runners[i]
            place, since = r.place, r.state.since_s
            tD, tL = t + D, t + D + cfg.lead_s
            slotsD = blend(place, tD, since, sc.switch_s, pats)
            slotsL = blend(place, tL, since, sc.switch_s, pats)
            refD = sc.front(tD) + slotsD[i]
            refL = sc.front(tL) + slotsL[i]
            # each place its own cost (SPEC §8): in file the absolute slot on the track weighs more
            # (the gap is fixed in the world; a neighbour's lateral error must not be copied)
            tw, fw = (cfg.track_weight, cfg.formation_weight) if place in (fp.BEGIN, fp.TRIANGLE, fp.END) else \
                (cfg.line_track_weight, cfg.line_formation_weight)
            acc = tw * refD
            wsum = tw
            keeps = []
            for j in range(nv):
                if j == i:
                    continue
                pn, pm, pe = belief[i, j]
                acc = acc + fw * (pe - (slotsD[j] - slotsD[i]))
                wsum += fw
                if slotsD[j][0] < slotsD[i][0] - AHEAD_M:
                    # j is behind i in the pattern: j yields. i keeps out of j's position now only
                    # (no cutting across it); j's predicted positions ahead of it would squeeze i
                    # between the one ahead and the one behind
                    keeps.append(pn)
                    continue
                keep = [pm, pe]
                in_gap = sc.gap_entry_m - cfg.keep_out_m <= est[i, 0] <= sc.gap_exit_m + cfg.keep_out_m
                if cfg.yield_to_ahead and slotsD[j][0] > slotsD[i][0] + AHEAD_M and not in_gap:
                    # j is ahead of i in the pattern: i also keeps out of where j would be if it
                    # slowed to its minimum speed on its present heading (the one behind yields)
                    hj = float(held[i][j][1][2]) if chan is not None else float(plants[j].x[2])
                    u = np.array([math.cos(hj), math.sin(hj)])
                    keep += [pn + vmin * D / 2 * u, pn + vmin * D * u]
                keeps += keep
            attract = [(float(acc[0] / wsum), float(acc[1] / wsum), float(wsum))] if wsum > 0 else None
            state = (float(est[i, 0]), float(est[i, 1]), float(plants[i].x[2]))
            target = (float(refL[0]), float(refL[1]), 0.0)
            kw = {}
            if noisy:
                cur = drift_mean * kfs[i].x[2:]
                n = float(np.hypot(*cur))
                if n > 4.9:
                    cur = cur * (4.9 / n)
                kw["current"] = (float(cur[0]), float(cur[1]))
            c0 = time.perf_counter_ns()
            d = None
            # the walls are hard, the keep-outs soft: when no path keeps the margin from both, the
            # keep-outs shrink (half, then none) before the walls' margin is given up
            for scale in ((1.0, 0.5, 0.0) if cfg.soft_keep_out else (1.0,)):
                obs_i = list(obstacles)
                for q in keeps:
                    # a keep-out circle must leave the vehicle's own start outside radius + margin,
                    # else every path is masked: shrink it to fit, drop it when nothing is left
                    r_q = min(scale * r_keep, math.hypot(q[0] - est[i, 0], q[1] - est[i, 1]) - margin - KEEP_OUT_SLACK_M)
                    if r_q >= 0 and scale > 0:
                        obs_i.append((float(q[0]), float(q[1]), float(r_q)))
                d_s = controllers[i].step(state, target, obs_i, formation=attract, **kw)
                tries[d_s.status.value] = tries.get(d_s.status.value, 0) + 1
                d = d or d_s
                if d_s.status.value not in ("margin_relaxed", "all_blocked"):
                    d = d_s                 # kept the margin (or not a matter of geometry): take it
                    if scale < 1.0:
                        softened += 1
                    break
            step_us.append((time.perf_counter_ns() - c0) / 1e3)
            decisions += 1
            st = d.status.value
            statuses[st] = statuses.get(st, 0) + 1
            fallbacks += int(d.is_fallback)
            plans[i] = plan_from(d, t, u_prev[i], D)
            next_k[i] = k + replan_k
        u_now = np.zeros((nv, 2))
        for v in range(nv):
            p = plants[v]
            x0 = p.x.copy()
            u_now[v] = fly(p, plans[v], t, T)
            disp_prev[v] = p.x[:2] - x0[:2]
            p.x = p.x + np.array([g * drift[v, 0], g * drift[v, 1], 0.0])
            drift[v] = a * drift[v] + w[k, v]
        u_prev = u_now
        P = np.array([pl.x[:2] for pl in plants])
        pos_log.append(P.copy())
        t_log.append(t + T)
        clr = np.linalg.norm(P[:, None, :] - obs_arr[None, :, :2], axis=-1) - obs_arr[None, :, 2] - sc.vehicle_radius_m
        if float(clr.min()) < min_clr:
            vi, oi = np.unravel_index(int(np.argmin(clr)), clr.shape)
            min_clr, clr_at = float(clr.min()), (round(t + T, 3), ids[vi], int(oi), runners[0].place)
        now_touch = clr < 0
        obs_coll += int(np.sum(now_touch & ~touching))
        touching = now_touch
        for i in range(nv):
            for j in range(i + 1, nv):
                dist = float(np.linalg.norm(P[i] - P[j]))
                if dist < min_d:
                    min_d, min_at = dist, (round(t + T, 3), ids[i], ids[j], runners[0].place)
                now = dist < 2 * sc.vehicle_radius_m
                veh_coll += int(now and not close[i, j])
                close[i, j] = now
    P = np.array([pl.x[:2] for pl in plants])
    t_stop = t_end if math.isfinite(t_end) else k * T
    final_slots = sc.front(t_stop) + blend(runners[0].place, t_stop, runners[0].state.since_s, sc.switch_s, pats)
    slot_err = np.linalg.norm(P - final_slots, axis=1)
    at_end = all(r.place == fp.END for r in runners)
    logs = [[(e.source, e.target, e.event) for e in r.log] for r in runners]
    su = np.asarray(step_us, float)
    out = {
        "reached": bool(at_end and np.all(slot_err <= sc.reach_tol_m)),
        "at_end_of_track": bool(at_end), "time_s": float(t_stop),
        "transitions": [{"t_s": round(e.t_s, 3), "from": e.source, "to": e.target, "event": e.event}
                        for e in runners[0].log],
        "places": runners[0].places_visited(),
        "logs_agree": all(lg == logs[0] for lg in logs),
        "switch_times_s": [[round(e.t_s, 3) for e in r.log] for r in runners],
        "min_vehicle_distance_m": float(min_d), "min_obstacle_clearance_m": float(min_clr),
        "min_vehicle_distance_at": None if min_at is None else dict(zip(("t_s", "a", "b", "place"), min_at)),
        "min_obstacle_clearance_at": None if clr_at is None else dict(zip(("t_s", "vehicle", "circle", "place"), clr_at)),
        "vehicle_collisions": int(veh_coll), "obstacle_collisions": int(obs_coll),
        "collisions": int(veh_coll + obs_coll),
        "final_slot_error_m": [float(x) for x in slot_err],
        "decisions": decisions, "fallbacks": fallbacks, "statuses": statuses, "keep_out_softened": softened,
        "step_statuses_all_tries": tries,
        "step_us_p50": float(np.percentile(su, 50)) if su.size else math.nan,
        "step_us_p99": float(np.percentile(su, 99)) if su.size else math.nan,
        "channel": chan.stats.as_dict() if chan is not None else None,
        "faults": sum(len(r.faults) for r in runners),
    }
    if record:
        out.update(positions=np.array(pos_log), times=np.array(t_log))
    return out


def _pcts(xs) -> dict:
    a = np.asarray(xs, float)
    return {"min": float(a.min()), "p50": float(np.percentile(a, 50)), "max": float(a.max())}


def passage_experiment(sc: PassageScenario, tables, seed: int = 0, runs: int = 1,
                       cfg: PassageConfig | None = None) -> dict:
    """``runs`` seeded runs (run r: Generator([seed, r])) and their summary."""
    from asmpc.online import Controller
    cfg = cfg or PassageConfig()
    info = check_passage(sc, tables, cfg)
    ctls = [Controller(tables, budget_us=SIM_BUDGET_US) for _ in range(3)]
    rs = [run_passage(sc, tables, seed, r, cfg, controllers=ctls) for r in range(runs)]
    seq = [fp.BEGIN, fp.TRIANGLE, fp.TO_LINE, fp.LINE, fp.TO_TRIANGLE, fp.TRIANGLE, fp.END]
    summary = {
        "runs": runs, "reached": int(sum(r["reached"] for r in rs)),
        "collisions": int(sum(r["collisions"] for r in rs)),
        "vehicle_collisions": int(sum(r["vehicle_collisions"] for r in rs)),
        "obstacle_collisions": int(sum(r["obstacle_collisions"] for r in rs)),
        "runs_with_collision": int(sum(r["collisions"] > 0 for r in rs)),
        "pattern_sequence_ok": int(sum(r["places"] == seq for r in rs)),
        "logs_agree": int(sum(r["logs_agree"] for r in rs)),
        "min_vehicle_distance_m": _pcts([r["min_vehicle_distance_m"] for r in rs]),
        "min_obstacle_clearance_m": _pcts([r["min_obstacle_clearance_m"] for r in rs]),
        "time_s": _pcts([r["time_s"] for r in rs]),
        "final_slot_error_max_m": _pcts([max(r["final_slot_error_m"]) for r in rs]),
        "fallbacks": int(sum(r["fallbacks"] for r in rs)),
        "step_us_p50": float(np.median([r["step_us_p50"] for r in rs])),
    }
    return {"scenario": {**asdict(sc), "obstacles": sc.obstacles, "gap_entry_m": sc.gap_entry_m,
                         "gap_exit_m": sc.gap_exit_m, **info},
            "config": asdict(cfg), "seed": seed, "runs": rs, "summary": summary}
