"""The simulation engine: one clock, a shared current field, a list of agents (each a plant, a
controller and a mission of waypoints) and a message channel (for formations later,
ROADMAP 4; today's missions fly one agent).

Every tick the engine (1) lets each active agent that needs one take a decision (sample its
state with sensor noise, give the controller its target, the obstacles and the current
estimate), (2) advances each active agent's plant by one sample of the shared step h, (3)
advances the current field by h and delivers the channel's messages. One agent's sample step
is ``sim_dt_s`` adjusted so that a whole number of samples fills each control segment
(h = segment / round(segment / sim_dt_s)); several agents must share h (checked).

Waypoints (``[[mission.waypoints]]``, or the single ``mission.target``): the target switches
when the vehicle is within the waypoint's tolerances, checked at every plant sample; a
waypoint reached in the middle of a decision ends that decision: the controller is asked for
a new one at that sample. A waypoint's heading defaults to the direction of its leg (from the
previous waypoint, or the start, to it).

Carrot: if the controller has ``position_range_m`` and the waypoint is farther than that from
the vehicle, the controller is given a carrot target on the leg instead: at distance
R = ``controller.carrot_m`` (default: the range; the runtime's is 0.7 of it) from the vehicle, ahead of its projection onto the leg (the point of the
leg at arc length s + sqrt(R² − e²), s the projection, e the cross-track distance, clamped to
the waypoint); heading the leg's direction. Farther than R off the leg (e ≥ R) the carrot is
the point at distance R towards the projection. Reaching is always checked against the
waypoint itself.
"""

from __future__ import annotations

import math
import time

import numpy as np

from asmpc.sim.currents import CurrentField, make_field
from asmpc.sim.plant import Plant
from asmpc.sim.results import MissionResult, StepRecord


def resolve_waypoints(scenario) -> list:
    """[(x, y, heading, tolerance_m, heading_tolerance_rad)] of a scenario: its
    ``waypoints`` (headings None -> the leg's direction), or its single ``target``."""
    wps = getattr(scenario, "waypoints", ()) or ()
    if not wps:
        t = scenario.target
        return [(float(t[0]), float(t[1]), float(t[2]), float(scenario.position_tolerance_m),
                 float(scenario.heading_tolerance_rad))]
    out, px, py = [], float(scenario.start[0]), float(scenario.start[1])
    for w in wps:
        head = w.heading_rad if w.heading_rad is not None else math.atan2(w.y - py, w.x - px)
        out.append((float(w.x), float(w.y), float(head), float(w.tolerance_m), float(w.heading_tolerance_rad)))
        px, py = w.x, w.y
    return out


def carrot_point(px, py, ax, ay, bx, by, R):
    """The carrot for a vehicle at (px, py) on the leg (ax, ay) -> (bx, by), range R (see the
    module docstring); None when the waypoint is within R."""
    if math.hypot(bx - px, by - py) <= R:
        return None
    dx, dy = bx - ax, by - ay
    L = math.hypot(dx, dy)
    if L < 1e-12:
        return None
    ex, ey = dx / L, dy / L
    s = (px - ax) * ex + (py - ay) * ey
    e = abs(-(px - ax) * ey + (py - ay) * ex)
    sc = min(max(s, 0.0), L)
    qx, qy = ax + sc * ex, ay + sc * ey              # projection onto the leg (clamped)
    lat = math.hypot(qx - px, qy - py)
    if lat >= R:
        k = R / lat
        return px + k * (qx - px), py + k * (qy - py), math.atan2(dy, dx)
    ahead = math.sqrt(max(R * R - e * e, 0.0))
    sa = min(max(s, 0.0) + ahead, L)
    return ax + sa * ex, ay + sa * ey, math.atan2(dy, dx)


def clear_carrot(c, a, w, obstacles, margin: float, origin=None, reach_m=math.inf) -> tuple:
    """The carrot ``c`` (x, y, ψ) moved on along its leg ``a`` -> ``w`` until it is outside every
    circle of ``obstacles`` (x, y, r) grown by ``margin`` [m] (a carrot inside an obstacle pulls
    the vehicle into it), at most to the waypoint ``w``, and, when that would put it farther than
    ``reach_m`` from ``origin`` (the vehicle: the value grid's range), moved back instead, to just
    before the first circle it is in; unchanged without obstacles."""
    if not obstacles:
        return c
    out = _slide_carrot(c, a, w, obstacles, margin, forward=True)
    if origin is None or math.hypot(out[0] - origin[0], out[1] - origin[1]) <= reach_m:
        return out
    return _slide_carrot(c, a, w, obstacles, margin, forward=False)


def _slide_carrot(c, a, w, obstacles, margin, forward: bool):
    """``c`` moved along the leg ``a`` -> ``w`` out of every circle grown by ``margin``: past each
    circle it is in (``forward``, at most to ``w``), or to just before it (otherwise; ``c``
    unchanged when no clear point is left before it). Each pass leaves one circle; 64 bound a
    crowded leg."""
    ax, ay = float(a[0]), float(a[1])
    dx, dy = float(w[0]) - ax, float(w[1]) - ay
    L = math.hypot(dx, dy)
    if L <= 0:
        return c
    ex, ey = dx / L, dy / L
    s = (c[0] - ax) * ex + (c[1] - ay) * ey
    x, y = c[0], c[1]
    for _ in range(64):
        hit = None
        for ox, oy, r in obstacles:
            R = r + margin
            if (x - ox) ** 2 + (y - oy) ** 2 < R * R:
                hit = (ox, oy, R)
                break
        if hit is None:
            return (x, y, c[2])
        ox, oy, R = hit
        # where the leg's line leaves (enters) the circle
        p = (ox - ax) * ex + (oy - ay) * ey
        half = math.sqrt(max(R * R - ((ox - ax) * ey - (oy - ay) * ex) ** 2, 0.0))
        if forward:
            s = max(s, p + half + 1e-6)
            if s >= L:
                return (float(w[0]), float(w[1]), c[2])
        else:
            s = min(s, p - half - 1e-6)
            if s <= 0:
                return c
        x, y = ax + s * ex, ay + s * ey
    return (x, y, c[2])


def segment_distance(px, py, ax, ay, bx, by) -> float:
    """Distance from (px, py) to the segment (ax, ay)-(bx, by)."""
    dx, dy = bx - ax, by - ay
    L2 = dx * dx + dy * dy
    s = 0.0 if L2 <= 0 else min(max(((px - ax) * dx + (py - ay) * dy) / L2, 0.0), 1.0)
    return math.hypot(px - ax - s * dx, py - ay - s * dy)


def nominal_speed(scenario, model) -> float | None:
    """The scenario's ``mission.nominal_speed_mps``, else the model's kinematic reduction's
    ``max_speed_mps``, else the model's ``max_speed_mps`` parameter; None if none."""
    v = getattr(scenario, "nominal_speed_mps", None)
    if v:
        return float(v)
    kr = getattr(model, "kinematic_reduction", None)
    if kr is not None:
        try:
            v = getattr(kr(), "max_speed_mps", None)
            if v:
                return float(v)
        except Exception:       # a model whose reduction cannot be formed: fall through
            pass
    p = getattr(model, "parameters", None)
    p = (p() if callable(p) else p) or {}
    v = p.get("max_speed_mps")
    return float(v) if v else None


def first_target(scenario, range_m=None, model=None, carrot_m=None) -> tuple:
    """The first target the controller is given at the start (waypoint or carrot pose)."""
    wps = resolve_waypoints(scenario)
    sym = getattr(model, "symmetry", None)
    ix, iy = (tuple(sym.pose_axes)[:2] if sym is not None and len(getattr(sym, "pose_axes", ())) >= 3 else (0, 1))
    x, y = float(scenario.start[ix]), float(scenario.start[iy])
    w = wps[0]
    if range_m and math.hypot(w[0] - x, w[1] - y) > range_m:
        c = carrot_point(x, y, x, y, w[0], w[1], float(carrot_m or range_m))
        if c is not None:
            return c
    return (w[0], w[1], w[2])


class Channel:
    """A broadcast channel on the engine's clock: a message sent during a tick is delivered
    to every other agent's ``inbox`` at the end of that tick (no loss, no delay beyond it)."""

    def __init__(self):
        self._pending: list = []

    def send(self, sender: str, t: float, payload) -> None:
        self._pending.append((sender, t, payload))

    def deliver(self, agents) -> None:
        msgs, self._pending = self._pending, []
        for a in agents:
            a.inbox.extend(m for m in msgs if m[0] != a.name)


class Agent:
    """One vehicle: a plant, a controller and its mission (waypoints, obstacles, noise,
    current estimate)."""

    def __init__(self, name, controller, plant: Plant, scenario, *, pose_axes=(0, 1, 2), nominal_speed_mps=None,
                 controllers=None):
        self.name, self.controller, self.plant, self.sc = name, controller, plant, scenario
        # the table sets' controllers (asmpc/sim/hybrid.py): the hybrid run flies the one its
        # supervisor place binds; ``default_controller`` flies everywhere else
        self.default_controller = controller
        self.controllers = dict(controllers or {})
        self.ix, self.iy, self.ipsi = pose_axes[:3]
        self.inbox: list = []
        self.waypoints = resolve_waypoints(scenario)
        sx, sy = float(scenario.start[self.ix]), float(scenario.start[self.iy])
        self.leg_starts = [(sx, sy)] + [(w[0], w[1]) for w in self.waypoints[:-1]]
        self.nominal_speed_mps = nominal_speed_mps
        self.obstacles = [(o.x, o.y, o.radius) for o in scenario.obstacles]
        # [sensor]: the controller sees circles fitted to the range sensor's contours only
        self.sensor_cfg = getattr(scenario, "sensor", None)
        # [sensor] with hybrid (the default): the automata of thesis Ch. 6 run too (asmpc/sim/hybrid.py)
        self.use_hybrid = self.sensor_cfg is not None and bool(self.sensor_cfg.get("hybrid", True))
        self.hybrid = None
        self.polylines: list = []
        self.sensed: list = []
        self.sweeps = 0
        n = len(scenario.start)
        self.n = n
        noise = scenario.noise
        self.rng = np.random.default_rng(noise.seed if noise else 0)
        self.p_std = np.asarray(noise.process_std, float) if noise else np.zeros(n)
        self.s_std = np.asarray(noise.sensor_std, float) if noise else np.zeros(n)
        cur = getattr(scenario, "current", None)
        self.current_kind = cur.kind if cur is not None else "none"
        self.estimate = cur.estimate if (cur is not None and cur.kind != "none") else "none"
        self.estimate_std = float(cur.estimate_std_mps) if cur is not None else 0.0
        self.est_rng = np.random.default_rng([int(cur.seed) if cur is not None else 0, 1])
        self.range_m = getattr(controller, "position_range_m", None)
        # a carrot goes a little nearer than the range (room for cross-track error and drift)
        self.carrot_m = getattr(controller, "carrot_m", self.range_m)
        self.current_capped = 0          # decisions whose current estimate was capped (see _current_estimate)
        # RAS-MPC corrections left inside the current Δ, the plan's end state, time to its end
        self.ras_left, self.ras_plan, self.ras_k, self.ras_remaining, self.corrections = 0, None, -1, 0.0, 0
        self.state_names = tuple(plant.model.state_names)
        self.control_names = tuple(plant.model.control_names)
        # the depth channel (asmpc/sim/depth_loop.py): a DepthLoop when the tables have one and the
        # scenario has [depth]; it flies the vertical plane and couples it to this plant
        self.depth = None

    # -- lifecycle ---------------------------------------------------------------------------
    def begin(self, field: CurrentField, wall0: float, max_wall_s) -> None:
        sc, p = self.sc, self.plant
        start = getattr(sc.plant, "actuator_start", None) if getattr(sc, "plant", None) is not None else None
        p.reset(sc.start, start)
        self.field, self.wall0, self.max_wall_s = field, wall0, max_wall_s
        self.t, self.k, self.steps, self.relaxed = 0.0, 0, 0, 0
        self.queue: list = []            # [(command, samples left, h)]
        self.done, self.stop_reason = False, ""
        self.leg_t0, self.leg_times = 0.0, [None] * len(self.waypoints)
        self.records, self.step_us, self.statuses = [], [], {}
        self.collisions, self.inside, self.clearance = 0, False, math.inf
        self.saturated = self.clamped = self.violations = self.samples = self.carrot_steps = 0
        self.sat_by = np.zeros(p.m, int)
        self.xte: list = []
        self.pred_legs: list = []
        self.gammas: list = []
        self.hybrid = None
        self._use_controller(self.default_controller)
        if self.use_hybrid:
            from asmpc.sim.hybrid import HybridRun
            self.hybrid = HybridRun(self.sensor_cfg, delta_s=float(self.controller.tables.delta_s),
                                    margin_m=float(getattr(self.controller, "obstacle_margin_m", 0.5)),
                                    time_limit_s=float(sc.time_limit_s),
                                    cost_per_m=float(getattr(self.controller, "cost_per_m", 1.0) or 1.0),
                                    area=getattr(sc, "area", None),
                                    place_tables=getattr(getattr(self.controller, "tables", None), "place_tables",
                                                         None) if self.controllers else None,
                                    controllers=self.controllers, default_controller=self.default_controller)
        elif self.sensor_cfg is not None:
            from asmpc.sim.hybrid import HYBRID_KEYS
            from asmpc.sim.range_sensor import ContourMap, RangeSensor, RangeSensorConfig
            cfg = {k: v for k, v in self.sensor_cfg.items() if k not in HYBRID_KEYS}
            self.sensor = RangeSensor(RangeSensorConfig(**cfg))
            self.contours = ContourMap()
            self.sensed, self.sweeps = [], 0
        self.ras_left, self.ras_plan, self.ras_k, self.ras_remaining, self.corrections = 0, None, -1, 0.0, 0
        for c in [self.default_controller, *self.controllers.values()]:
            reset = getattr(c, "reset", None)
            if reset is not None:        # a controller reused across missions forgets the last one
                reset()
        self._compiled()
        x = p.x
        c0 = field.at(float(x[self.ix]), float(x[self.iy]))
        self.rows = {"t": [0.0], **{nm: [x[i]] for i, nm in enumerate(self.state_names)},
                     **{nm: [math.nan] for nm in self.control_names},
                     **{f"{nm}_cmd": [math.nan] for nm in self.control_names},
                     "current_x": [c0[0]], "current_y": [c0[1]], "waypoint": [0], "step": [0]}
        if self.depth is not None:
            self.depth.begin()
        self._leg_start_value()
        self._check_waypoints()

    def _compiled(self):
        w = self.waypoints[min(self.k, len(self.waypoints) - 1)]
        fn = getattr(self.controller, "compiled_obstacles_world", None)
        compiled = list(fn((w[0], w[1], w[2]))) if fn is not None else []
        self.all_obstacles = self.obstacles + compiled

    def _leg_start_value(self):
        if self.k < len(self.waypoints):
            w = self.waypoints[self.k]
            self.pred_legs.append(float(self.default_controller.value(self.plant.x, (w[0], w[1], w[2]))))

    def _errors(self, k):
        w = self.waypoints[k]
        x = self.plant.x
        return (math.hypot(x[self.ix] - w[0], x[self.iy] - w[1]),
                abs((float(x[self.ipsi]) - w[2] + math.pi) % (2.0 * math.pi) - math.pi))

    def _check_waypoints(self) -> bool:
        """Advance past every waypoint reached now; True if one was."""
        hit = False
        while self.k < len(self.waypoints):
            pe, he = self._errors(self.k)
            w = self.waypoints[self.k]
            if not (pe <= w[3] and he <= w[4]):
                break
            self.leg_times[self.k] = self.t - self.leg_t0
            self.leg_t0 = self.t
            self.k += 1
            hit = True
            if self.k < len(self.waypoints):
                self._compiled()
                self._leg_start_value()
        if self.k >= len(self.waypoints):
            self.done = True
        if hit:
            if self.queue:               # the hold was cut: its prediction will not be met
                fn = getattr(self.controller, "discard_prediction", None)
                if fn is not None:
                    fn()
            self.queue = []              # a new decision at this sample
            if self.depth is not None:
                self.depth.new_leg()     # the depth channel too (its target changed)
        return hit

    def _use_controller(self, ctl) -> None:
        """Fly ``ctl`` from now on (a table set's controller, or the default one)."""
        if ctl is self.controller and hasattr(self, "_ctl_ready"):
            return
        self._ctl_ready = True
        self.controller = ctl
        self.range_m = getattr(ctl, "position_range_m", None)
        self.carrot_m = getattr(ctl, "carrot_m", self.range_m)
        self.ras_left = 0                # a RAS plan belongs to the controller that made it

    @property
    def active(self) -> bool:
        return not self.done and self.t < self.sc.time_limit_s - 1e-9

    @property
    def needs_decision(self) -> bool:
        return not self.queue

    # -- decisions ------------------------------------------------------------------------------
    def _target(self, x, w=None, leg_start=None, obstacles=None, count=True):
        w = self.waypoints[self.k] if w is None else w
        if self.range_m is not None and self.range_m > 0 and \
                math.hypot(w[0] - float(x[self.ix]), w[1] - float(x[self.iy])) > self.range_m:
            ax, ay = self.leg_starts[self.k] if leg_start is None else leg_start
            c = carrot_point(float(x[self.ix]), float(x[self.iy]), ax, ay, w[0], w[1], float(self.carrot_m))
            if c is not None:
                self.carrot_steps += int(count)
                return clear_carrot(c, (ax, ay), w, obstacles, float(getattr(self.controller, "obstacle_margin_m", 0.0)),
                                    (float(x[self.ix]), float(x[self.iy])), 0.98 * float(self.range_m))
        return (w[0], w[1], w[2])

    def _current_estimate(self, x):
        """The estimate given to the controller, its speed capped at the controller's
        ``MAX_CURRENT_MPS`` (a faster estimate would be refused as invalid_current; the plant
        still flows in the true current). Capped estimates are counted in ``current_capped``."""
        if self.estimate == "none":
            return None
        px, py = float(x[self.ix]), float(x[self.iy])
        if self.estimate == "mean":
            cx, cy = map(float, self.field.mean_at(px, py))
        else:
            cx, cy = self.field.at(px, py)
            if self.estimate_std > 0:
                e = self.estimate_std * self.est_rng.standard_normal(2)
                cx, cy = cx + e[0], cy + e[1]
        cap = getattr(self.controller, "MAX_CURRENT_MPS", math.inf)
        sp = math.hypot(cx, cy)
        if sp > cap:
            k = cap / sp * (1.0 - 1e-12)
            cx, cy = cx * k, cy * k
            self.current_capped += 1
        return float(cx), float(cy)

    def _sense(self, x) -> list:
        """[sensor]: a sweep when one is due (from the true pose, against the true circles),
        the contours updated, and the circles fitted to them (asmpc/online/contour_circles.py):
        what the controller is told about obstacles."""
        from asmpc.online.contour_circles import contour_circle
        if self.sensor.due(self.t):
            pose = (float(x[self.ix]), float(x[self.iy]), float(x[self.ipsi]))
            returns = self.sensor.sweep(pose, np.asarray(self.obstacles, float).reshape(-1, 3), self.t)
            self.sweeps += 1
            cs = self.contours.update(returns, pose, self.t)
            pad = float(self.sensor_cfg.get("circle_pad_m", 0.0)) + 3.0 * float(self.sensor_cfg.get("noise_std_m", 0.0))
            circles = [contour_circle(c.points, pose, pad_m=pad) for c in cs]
            self.sensed = [c for c in circles if c is not None]
        return self.sensed

    def _hybrid_decide(self, x, sample):
        """The hybrid architecture's decision inputs (asmpc/sim/hybrid.py): sweep, automata,
        the target (the mission's, or the crossover point in Collision Avoidance) and the
        fitted circles."""
        pose = (float(x[self.ix]), float(x[self.iy]), float(x[self.ipsi]))
        m = self.hybrid.manager
        self.hybrid.sense(self.t, pose, self.obstacles)      # a sweep due now comes first
        known = list(m.circles) + [(float(px), float(py), 0.0) for p in m.polylines for px, py in p]
        # the mission's own target now (the waypoint, or the carrot on its leg, clear of what is
        # known): what the crossover point replaces, and what its line-of-sight test aims at
        goal = tuple(self._target(sample, obstacles=known))

        def value_at(px, py, psi):
            s = np.array(sample, float)
            s[self.ix], s[self.iy], s[self.ipsi] = px, py, psi
            # V of the tables the place flies (the automata ticked before the crossover choice)
            return self.hybrid.controller(self.default_controller).value(s, goal)

        def values_at(q):
            """V of many (x, y, ψ) rows, the rest of the state as sampled (one interpolation pass)."""
            S = np.tile(np.asarray(sample, float), (len(q), 1))
            S[:, self.ix], S[:, self.iy], S[:, self.ipsi] = q[:, 0], q[:, 1], q[:, 2]
            ctl = self.hybrid.controller(self.default_controller)
            return ctl.values(S, goal) if hasattr(ctl, "values") else [ctl.value(r, goal) for r in S]
        aim, circles, self.polylines = self.hybrid.decide(self.t, pose, goal, self.obstacles, value_at, values_at)
        self._use_controller(self.hybrid.controller(self.default_controller))
        self.sensed = circles
        if aim is goal or tuple(aim) == goal:
            return goal, circles
        known = circles + [(float(px), float(py), 0.0) for p in self.polylines for px, py in p]
        # the crossover point: a waypoint of its own (a carrot on the way to it when far)
        return self._target(sample, (aim[0], aim[1], aim[2]), (float(sample[self.ix]), float(sample[self.iy])),
                            obstacles=known, count=False), circles

    def decide(self) -> None:
        if self.max_wall_s is not None and time.monotonic() - self.wall0 > self.max_wall_s:
            self.stop_reason = f"wall-clock limit of {self.max_wall_s:g} s reached at simulated t = {self.t:.2f} s"
            self.done = True
            return
        x = self.plant.x
        sample = x + self.s_std * self.rng.standard_normal(self.n)
        # the carrot from what the vehicle measures, like the controller (outside the obstacles known)
        target = None if self.hybrid is not None else \
            self._target(sample, obstacles=self.all_obstacles if self.sensor_cfg is None else None)
        est = self._current_estimate(x)
        if self.hybrid is not None:
            target, obstacles = self._hybrid_decide(x, sample)
            if self.hybrid.finished:               # Mission Aborted: the run stops here
                self.stop_reason = f"hybrid automaton: {self.hybrid.final_mode} at t = {self.t:.2f} s"
                self.done = True
                return
        else:
            obstacles = self.obstacles if self.sensor_cfg is None else self._sense(x)
        ras = getattr(self.controller, "mode", "as") == "ras"
        corrected = False
        if ras and self.ras_left > 0 and self.ras_k == self.k and self.ras_plan is not None:
            # RAS-MPC: a feasibility-only correction towards the plan's end state (SPEC §7 step 5)
            d = self.controller.correct(sample, self.ras_plan, self.ras_remaining, current=est)
            self.ras_left -= 1
            self.ras_remaining -= d.hold_s
            self.corrections += 1
            corrected = True
        else:
            kw = {} if est is None else {"current": est}
            if self.hybrid is not None and self.polylines:
                kw["contours"] = self.polylines      # contours that are no circle: masked as chains
            if self.hybrid is not None:              # the escape maneuvers keep d_s, not the margin
                kw["safety_distance_m"] = self.hybrid.safety_distance_m
            if self.hybrid is not None and self.hybrid.pre_step_us:
                # the automata (and a sweep's adoption) came first: the step gets what is left
                kw["budget_us"] = max(0.0, self.controller.budget_us - self.hybrid.pre_step_us[-1])
            d = self.controller.step(sample, target, obstacles, **kw)
        g = getattr(self.controller, "gamma_in_use_m", None) if ras else None
        if g is not None:
            self.gammas.append(float(g))
        if ras and not corrected:
            # z* only when corrections will steer to it (the "redecide" loop never reads it)
            plan = getattr(self.controller, "last_plan", None) \
                if getattr(self.controller, "corrections_per_step", 1) > 0 else None
            self.ras_plan, self.ras_k = plan, self.k
            self.ras_left = getattr(self.controller, "corrections_per_step", self.controller.n_gamma - 1) \
                if plan is not None else 0
            self.ras_remaining = self.controller.tables.delta_s - d.hold_s
        if self.hybrid is not None:
            self.hybrid.decided(d.status.value, self.t, d.controls,
                                kept_m=getattr(d, "clearance_kept_m", None) if getattr(d, "margin_relaxed", False)
                                else None)
        self.steps += 1
        self.step_us.append(d.elapsed_us)
        self.statuses[d.status.value] = self.statuses.get(d.status.value, 0) + 1
        self.records.append(StepRecord(self.t, sample, d.index, d.value, d.predicted_state, d.status.value,
                                       d.elapsed_us, tuple(target), est, self.k))
        self.relaxed += int(getattr(d, "margin_relaxed", False))
        if self.hybrid is not None and self.hybrid.finished:    # aborted on this decision: nothing is flown
            self.stop_reason = f"hybrid automaton: {self.hybrid.final_mode} at t = {self.t:.2f} s"
            self.done = True
            return
        hold = d.hold_s if hasattr(d, "hold_s") else len(d.controls) * d.segment_s
        dt = self.sc.sim_dt_s
        q = []
        for j, u in enumerate(d.controls):
            seg = min(d.segment_s, hold - j * d.segment_s)    # the last segment may be cut (entry, replan)
            if not seg > 1e-12:
                break
            n_sub = max(1, int(round(seg / dt)))
            q.append([np.asarray(u, float), n_sub, seg / n_sub])
        if not q:        # a decision that holds nothing: keep the last command for one sample
            last = self.plant.actuators if self.plant.actuators is not None else \
                np.asarray(d.controls[0] if len(d.controls) else self.plant.lower, float)
            q.append([np.asarray(last, float), 1, dt])
        self.queue = q

    # -- plant samples ------------------------------------------------------------------------
    def next_h(self) -> float:
        return self.queue[0][2]

    def advance(self) -> None:
        """One plant sample under the head of the queue (the field's current state)."""
        seg = self.queue[0]
        u, h = seg[0], seg[2]
        p = self.plant
        k = self.k
        noise = self.p_std * math.sqrt(h) * self.rng.standard_normal(self.n)
        if self.depth is not None:          # the planes coupled: the plant's own surge speed at the start
            x0 = p.x.copy()
            surge = float(x0[self.depth.surge_axis])
            cth = self.depth.cos_pitch()
        info = p.step(u, h, self.field, noise)
        if self.depth is not None:
            # the water-relative horizontal displacement is the body's forward motion times cos θ
            c = self.field.at(float(x0[self.ix]), float(x0[self.iy]))
            for ax, cc in ((self.ix, c[0]), (self.iy, c[1])):
                p.x[ax] = x0[ax] + cc * h + cth * (p.x[ax] - x0[ax] - cc * h)
            self.depth.advance(h, k, surge)
        self.t += h
        seg[1] -= 1
        if seg[1] <= 0:
            self.queue.pop(0)
        self.samples += 1
        self.saturated += int(info.saturated)
        self.clamped += int(bool(info.clamped.any()))
        self.violations += int(info.violation)
        self.sat_by += (info.at_limit | info.clamped)
        x = p.x
        px, py = float(x[self.ix]), float(x[self.iy])
        ax, ay = self.leg_starts[k]
        w = self.waypoints[k]
        self.xte.append(segment_distance(px, py, ax, ay, w[0], w[1]))
        rows = self.rows
        rows["t"].append(self.t)
        for i, nm in enumerate(self.state_names):
            rows[nm].append(x[i])
        a = p.actuators
        for i, nm in enumerate(self.control_names):
            rows[nm].append(a[i])
            rows[f"{nm}_cmd"].append(u[i])
        rows["step"].append(self.steps)
        inside = False
        for ox, oy, r in self.all_obstacles:
            dd = math.hypot(px - ox, py - oy)
            self.clearance = min(self.clearance, dd - r)
            inside = inside or dd < r
        self.collisions += int(inside and not self.inside)
        if self.sensor_cfg is not None and self.hybrid is None:
            self._sense(x)                         # [sensor] without automata: one sweep every T_rd too
        if self.hybrid is not None:
            self.hybrid.sense(self.t, (px, py, float(x[self.ipsi])), self.obstacles)
            if self.hybrid.finished:               # aborted on what the sensor showed: stop here
                self.stop_reason = f"hybrid automaton: {self.hybrid.final_mode} at t = {self.t:.2f} s"
                self.done = True
        if inside and not self.inside and self.hybrid is not None:
            self.hybrid.collided(self.t)           # Failed Mission: the run stops
            if self.hybrid.finished:
                self.stop_reason = f"hybrid automaton: {self.hybrid.final_mode} at t = {self.t:.2f} s"
                self.done = True
        self.inside = inside
        self._check_waypoints()
        rows["waypoint"].append(min(self.k, len(self.waypoints) - 1))

    def after_tick(self) -> None:
        """The current at the new position and time (the log's current columns)."""
        x = self.plant.x
        c = self.field.at(float(x[self.ix]), float(x[self.iy]))
        self.rows["current_x"].append(c[0])
        self.rows["current_y"].append(c[1])

    # -- result ---------------------------------------------------------------------------------
    def result(self) -> MissionResult:
        if self.hybrid is not None and not getattr(self, "_hybrid_done", False):
            self._hybrid_done = True
            if not self.hybrid.finished:
                self.hybrid.finish(self.t, self.k >= len(self.waypoints), self.collisions > 0)
            else:
                self.hybrid.system.end(self.hybrid.ctx, self.t)
            self.hybrid.close()                  # the sweep process, if any
        k = min(self.k, len(self.waypoints) - 1)
        pe, he = self._errors(k)
        us = np.asarray(self.step_us, float)
        budget = getattr(self.default_controller, "budget_us", math.nan)
        legs = [math.hypot(w[0] - a[0], w[1] - a[1]) for w, a in zip(self.waypoints, self.leg_starts)]
        pred = float(np.sum(self.pred_legs)) if self.pred_legs and len(self.pred_legs) == len(self.waypoints) \
            else (self.pred_legs[0] if len(self.waypoints) == 1 and self.pred_legs else math.nan)
        p = self.plant
        return MissionResult(
            reached=self.k >= len(self.waypoints), final_position_error_m=pe, final_heading_error_rad=he,
            steps=self.steps, sim_time_s=self.t, realized_cost=float(p.cost), predicted_cost=pred,
            collisions=self.collisions, min_clearance_m=self.clearance, step_us=us, budget_us=budget,
            overruns=int(np.sum(us > budget)), statuses=self.statuses,
            log={c: np.asarray(v, float) for c, v in
                 {**self.rows, **({} if self.depth is None else self.depth.rows)}.items()}, records=self.records,
            stop_reason=self.stop_reason, margin_relaxed_steps=self.relaxed,
            n_waypoints=len(self.waypoints), waypoints_reached=min(self.k, len(self.waypoints)),
            waypoints=[tuple(w) for w in self.waypoints], leg_starts=list(self.leg_starts),
            leg_times_s=list(self.leg_times), leg_lengths_m=legs, nominal_speed_mps=self.nominal_speed_mps,
            cross_track_m=np.asarray(self.xte, float), carrot_steps=self.carrot_steps,
            current_capped_steps=self.current_capped,
            samples=self.samples, saturated_samples=self.saturated, clamped_samples=self.clamped,
            saturated_by_control={nm: int(c) for nm, c in zip(self.control_names, self.sat_by)},
            limit_violations=self.violations, control_lower=p.lower.tolist(), control_upper=p.upper.tolist(),
            lag_s=list(p.lag_s), current_kind=self.current_kind, current_estimate=self.estimate,
            mode=str(getattr(self.default_controller, "mode", "as")), gamma_m=np.asarray(self.gammas, float),
            corrections=self.corrections, observed_current=self._observed(),
            sensor=None if self.sensor_cfg is None else {
                "sweeps": self.hybrid.manager.sweeps if self.hybrid is not None else self.sweeps,
                "sensed_circles": list(self.sensed)},
            hybrid=None if self.hybrid is None else self.hybrid.summary(),
            plant_parameter_scale=dict(getattr(p, "parameter_scale", {}) or {}),
            depth=None if self.depth is None else self.depth.summary(self.rows["t"]),
            depth_log=None if self.depth is None else {c: np.asarray(v, float) for c, v in self.depth.rows.items()})

    def _observed(self):
        obs = getattr(self.default_controller, "observer", None)
        return None if obs is None else tuple(obs.current())


class Engine:
    """One clock for ``agents`` over a shared current ``field`` and a :class:`Channel`."""

    def __init__(self, agents, field: CurrentField | None = None, channel: Channel | None = None,
                 max_wall_s: float | None = None):
        self.agents = list(agents)
        names = [a.name for a in self.agents]
        if len(set(names)) != len(names):
            raise ValueError(f"agent names must be distinct: {names}")
        self.field = field if field is not None else CurrentField()
        self.channel = channel if channel is not None else Channel()
        self.max_wall_s = max_wall_s
        self.t = 0.0

    def run(self) -> list:
        wall0 = time.monotonic()
        for a in self.agents:
            a.begin(self.field, wall0, self.max_wall_s)
        while True:
            for a in self.agents:
                if a.active and a.needs_decision:
                    a.decide()
            act = [a for a in self.agents if a.active]
            if not act:
                break
            hs = [a.next_h() for a in act]
            h = hs[0]
            if any(abs(x - h) > 1e-12 * max(1.0, h) for x in hs[1:]):
                raise NotImplementedError(f"agents with different plant sample steps {sorted(set(hs))}: one "
                                          "clock needs control segments that are whole multiples of one sim_dt_s")
            for a in act:
                a.advance()
            self.field.advance(h)
            self.t += h
            for a in act:
                a.after_tick()
            self.channel.deliver(self.agents)
        return [a.result() for a in self.agents]


def make_agent(controller, model, running_cost, scenario, name="vehicle", controllers=None) -> Agent:
    """The agent of a :class:`asmpc.config.ScenarioConfig`: ``model`` is the vehicle's model (the
    tables' own); the plant flies it with the scenario's ``[plant]`` model error (``parameter_scale``,
    ``model_error``: :func:`asmpc.sim.plant.plant_model`), limits and lags. The nominal speed of
    ``leg_time_ratio`` stays the nominal model's, so ratios compare across model errors.

    ``controllers``: {table set: Controller} for the sets the tables' places bind
    (``Tables.place_tables``; flown by the hybrid architecture, ``[sensor]``); when None and
    the scenario runs the automata, they are built here from the tables' sets like
    ``controller`` (:func:`asmpc.sim.hybrid.like`). Raises ValueError for a binding whose set
    the tables lack."""
    plant = Plant.from_config(model, running_cost, getattr(scenario, "plant", None))
    tb = getattr(controller, "tables", None)
    sensor = getattr(scenario, "sensor", None)
    if controllers is None and getattr(tb, "place_tables", None) and sensor is not None and \
            bool(sensor.get("hybrid", True)):
        from asmpc.sim.hybrid import like, mode_controllers
        controllers = mode_controllers(tb, lambda t: type(controller)(t, **like(controller)))
    share_observer(controller, controllers)
    sym = getattr(model, "symmetry", None)
    axes = tuple(sym.pose_axes) if sym is not None and len(getattr(sym, "pose_axes", ())) >= 3 else (0, 1, 2)
    agent = Agent(name, controller, plant, scenario, pose_axes=axes,
                  nominal_speed_mps=nominal_speed(scenario, model), controllers=controllers)
    dm = getattr(scenario, "depth", None)
    chans = getattr(getattr(controller, "tables", None), "channels", None) or {}
    if dm is not None:
        if "depth" not in chans:
            raise ValueError("the scenario has [depth] but the tables hold no depth channel (build them from a "
                             "vehicle config with a [depth] section, e.g. examples/lauv_depth.toml)")
        from asmpc.online.depth import DepthController
        from asmpc.sim.depth_loop import DepthLoop
        vel = tuple(getattr(sym, "velocity_axes", ()) or ())
        depths = [w.depth_m for w in (getattr(scenario, "waypoints", ()) or ())] or [None]
        noise = getattr(scenario, "noise", None)
        agent.depth = DepthLoop(DepthController(controller.tables), dm, depths,
                                surge_axis=vel[0] if vel else 3, seed=noise.seed if noise else 0)
    return agent


def share_observer(controller, controllers) -> None:
    """The table sets' controllers learn the current with the default one's drift observer (RAS):
    one estimate whichever set decides, compared with whichever set's last prediction."""
    obs = getattr(controller, "observer", None)
    for c in (controllers or {}).values():
        if obs is not None and getattr(c, "observer", None) is not None:
            c.observer = obs


def run_mission(controller, model, running_cost, scenario, *, max_wall_s: float | None = None,
                controllers=None) -> MissionResult:
    """Fly ``scenario`` (ScenarioConfig) with ``controller`` on the plant of ``model``; never
    raises on controller trouble (fallback decisions are applied and counted in ``statuses``).
    ``max_wall_s``: wall-clock guard, checked before each decision; past it the mission stops
    with ``reached`` False and ``stop_reason`` saying why."""
    agent = make_agent(controller, model, running_cost, scenario, controllers=controllers)
    return Engine([agent], make_field(getattr(scenario, "current", None)), max_wall_s=max_wall_s).run()[0]
