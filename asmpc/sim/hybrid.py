"""The hybrid control architecture of thesis Ch. 6 on a simulated vehicle: the forward range
sensor, the obstacle manager and the three automata, once per decision (docs/hybrid.md).

A scenario's ``[sensor]`` table puts a :class:`HybridRun` on the agent (unless
``hybrid = false``: then the controller is only given the circles fitted to the contours,
without automata). Each decision:

1. (at every plant sample, not only at decisions) a sweep when one is due, from the true pose
   against the true circles (:class:`~asmpc.sim.range_sensor.RangeSensor`), handed to the
   :class:`~asmpc.online.obstacle_manager.ObstacleManager`, and a tick of the automata;
2. the :class:`~asmpc.online.automata.context.MissionContext` is filled from the manager, the
   previous decisions' statuses (``feasible`` is False after a decision in which
   every cloud path entered an obstacle or the vehicle was inside one) and the mission, and the
   :class:`~asmpc.online.automata.system.HybridSystem` ticks;
3. in Collision Avoidance mode the controller's target is the crossover point chosen by
   minimum V (until the line to the mission target is clear); in every mode the controller is
   given what the manager made of the contours (circles, and polylines masked as chains), never
   the true circles.

Table sets (docs/hybrid.md, "Places binding tables"): when the tables bind supervisor places to
table sets (``Tables.place_tables``, from ``[hybrid] tables`` of the vehicle config), the
supervisor's places carry the binding (``Place.tables``, :func:`~asmpc.online.automata.supervisor.bind_tables`)
and :meth:`HybridRun.controller` is, at each decision, the controller of the set the present place
binds (one per set, built once before the run: :func:`mode_controllers`), else the default one.
Each decision records the set it flew (``decisions_by_tables``; every transition its ``tables``).

When the main automaton reaches an outcome (Mission Aborted, Failed Mission) the run stops;
at the end of a run a last tick records Destination reached, or Failed Mission (collision, time
limit). Times: ``sweep_us`` is the manager's processing of each sweep [µs] (contours,
circles, candidates: on a vehicle, the sensor's thread once per T_rd; the simulated sensor
itself is excluded), ``hybrid_us`` the automata and the crossover choice per decision [µs];
both are reported next to the controller's step time (the step keeps its own budget).
"""

from __future__ import annotations

import math
import time

import numpy as np

from asmpc.online.automata import supervisor as sup
from asmpc.online.automata.context import MissionContext
from asmpc.online.automata.system import HybridSystem
from asmpc.online.obstacle_manager import ManagerConfig, ObstacleManager
from asmpc.onboard.sweeps import prepare_contours
from asmpc.sim.range_sensor import RangeSensor, RangeSensorConfig

#: statuses in which no cloud path kept out of the obstacles
BLOCKED_STATUSES = ("all_blocked", "inside_obstacle")
#: consecutive blocked decisions that make "no feasible reach-set trajectory"
BLOCKED_DECISIONS = 1
#: [sensor] keys that are not the sensor's own
HYBRID_KEYS = ("circle_pad_m", "safety_distance_m", "link_m", "hybrid", "contour_resolution_m", "sweeps")


class HybridRun:
    """Sensor, obstacle manager and automata of one agent (module docstring). ``sensor_cfg``
    the scenario's ``[sensor]`` dict, ``delta_s`` the controller's Δ [s], ``margin_m`` its
    obstacle margin [m], ``time_limit_s`` the mission's."""

    def __init__(self, sensor_cfg: dict, *, delta_s: float, margin_m: float, time_limit_s: float,
                 cost_per_m: float = 1.0, area=None, place_tables=None, controllers=None, default_controller=None):
        cfg = {k: v for k, v in sensor_cfg.items() if k not in HYBRID_KEYS}
        self.sensor = RangeSensor(RangeSensorConfig(**cfg))
        ds = sensor_cfg.get("safety_distance_m")
        self.safety_distance_m = float(margin_m if ds is None else ds)
        pad = float(sensor_cfg.get("circle_pad_m", 0.2)) + 3.0 * float(sensor_cfg.get("noise_std_m", 0.0))
        sc = self.sensor.config
        self.manager = ObstacleManager(ManagerConfig(
            T_rd_s=sc.sweep_period_s, delta_s=float(delta_s), safety_distance_m=self.safety_distance_m,
            margin_m=float(margin_m), pad_m=pad, aperture_rad=math.radians(sc.aperture_deg), rays=sc.rays,
            max_range_m=sc.max_range_m, area=None if area is None else tuple(map(float, area)),
            link_m=sensor_cfg.get("link_m"), resolution_m=float(sensor_cfg.get("contour_resolution_m") or 0.1),
            arc_residual_m=max(0.05, 2.0 * sc.noise_std_m)))
        #: supervisor place -> table set, and the controller of each set (built by the caller)
        self.place_tables = dict(place_tables or {})
        self.controllers = dict(controllers or {})
        # the controllers that step with the sensed contours: each sweep's new contours are
        # prepared on them when the sweep arrives, not in the next decision (Controller.prepare_contours)
        self._preparers = [c for c in [default_controller, *self.controllers.values()]
                           if c is not None and hasattr(c, "prepare_contours")]
        # V at a sweep's new crossover candidates is computed when the sweep arrives (from the
        # last decision's target) where that is exact: one controller whose V is over the pose
        # only (then the rest of the sampled state does not enter it), no place binding tables
        self._prime_values = (not self.place_tables and default_controller is not None
                              and bool(getattr(default_controller, "pose_only_value", False)))
        self._primer = None                # (tx, ty, costs) of the last decision
        missing = sorted(set(self.place_tables.values()) - set(self.controllers))
        if missing:
            raise ValueError(f"place(s) {sorted(p for p, n in self.place_tables.items() if n in missing)} bind table "
                             f"set(s) {missing} that have no controller (the tables hold "
                             f"{sorted(self.controllers) or 'no table sets'})")
        self.system = HybridSystem(supervisor_automaton=sup.bind_tables(self.place_tables))
        self.decision_tables: list = []    # per decision: (t_s, supervisor place, table set or "main")
        self._decision_controls: list = []  # per decision: the controls flown (tests, left out of --json)
        self.time_limit_s = float(time_limit_s)
        self.cost_per_m = float(cost_per_m)
        self.ctx = MissionContext(T_rd_s=sc.sweep_period_s, delta_s=float(delta_s), time_limit_s=self.time_limit_s)
        self.blocked = 0
        self._pos = self._goal = None      # the vehicle's last position and the mission target (x, y)
        self.timeline: list = []           # (t_s, supervisor place) at each change
        self.snapshots: list = []          # (t_s, x, y, psi) of each sweep
        self.hybrid_us: list = []          # automata + crossover per decision [µs]
        self.sweep_us: list = []           # the manager's processing of one sweep [µs]
        self.coincident_sweep_us: list = []  # per decision: the sweep processed at the same instant [µs] (0: none)
        self._last_sweep = None
        self.crossover_steps = 0
        # [sensor] sweeps = "process": the sweeps go to a child process (asmpc/onboard/sweeps.py)
        # and this manager only adopts their snapshots, as on board; the simulation waits for
        # each (so the mission is the same as inline), and counts only the adoption as control time
        self.sweeps_mode = str(sensor_cfg.get("sweeps", "inline") or "inline")
        self._proc = None
        if self.sweeps_mode == "process":
            from asmpc.onboard.sweeps import SweepProcess
            self._proc = SweepProcess(self.manager.config)
        self.adopt_us: list = []           # per sweep (process mode): receiving and adopting its snapshot [µs]
        self.arrival_us: list = []         # per sweep (process mode): adoption + preparation, between ticks [µs]
        self.pre_step_us: list = []        # per decision: control-side time before the step [µs]
        self.sweep_errors: list = []       # (t_s, message) of sweeps that failed in the child
        self.system.start(self.ctx, 0.0)
        self._mark(0.0)

    # -- per decision ---------------------------------------------------------------------------------
    def decide(self, t: float, pose, target, obstacles_true, value_at, values_at=None) -> tuple:
        """(target for the controller (x, y, ψ), circles and contour polylines it is told) at time ``t`` [s] for the
        vehicle's true ``pose`` (x, y, ψ) and the mission ``target``; ``value_at(x, y, ψ)`` is V
        from that pose to the mission target (NaN where unknown); ``values_at`` (optional) the
        same for an array of (x, y, ψ) rows at once."""
        self._goal = (float(target[0]), float(target[1]))
        tx, ty = self._goal
        costs = None if values_at is None else _costs_to(tx, ty, values_at)
        if self._prime_values and costs is not None:
            self._primer = (tx, ty, costs)
        self.sense(t, pose, obstacles_true)
        self._pos = (float(pose[0]), float(pose[1]))
        w0 = time.perf_counter()
        self._tick(t)
        out = tuple(target)
        if self.system.mode == sup.COLLISION_AVOIDANCE:
            def cost(p):
                return value_at(p[0], p[1], math.atan2(ty - p[1], tx - p[0]))

            c = self.manager.crossover_target(pose, target, cost, self.cost_per_m, t, costs=costs)
            if c is not None:
                out = (float(c[0]), float(c[1]), math.atan2(ty - c[1], tx - c[0]))
                self.crossover_steps += 1
        self.hybrid_us.append((time.perf_counter() - w0) * 1e6)
        ls = self._last_sweep
        self.coincident_sweep_us.append(ls[1] if ls is not None and abs(ls[0] - t) < 1e-9 else 0.0)
        # what the control side spent before the step: the automata and the crossover choice (a
        # sweep's result is adopted and prepared when it arrives, between ticks: arrival_us)
        self.pre_step_us.append(self.hybrid_us[-1])
        return out, list(self.manager.circles), list(self.manager.polylines)

    def sense(self, t: float, pose, obstacles_true) -> bool:
        """A sweep if one is due at ``t`` [s] from the true ``pose`` (x, y, ψ) against the true
        circles, handed to the manager, then a tick of the automata (their log keeps the
        sensor's time base). True if a sweep was made. The agent calls it at every plant sample."""
        if not self.sensor.due(t):
            return False
        self._pos = (float(pose[0]), float(pose[1]))
        returns = self.sensor.sweep(pose, np.asarray(obstacles_true, float).reshape(-1, 3), t)
        self.snapshots.append((float(t), float(pose[0]), float(pose[1]), float(pose[2])))
        if self._proc is None:
            w0 = time.perf_counter()
            self.manager.sweep(returns, pose, t)
            us = self._prepare()
            self.sweep_us.append((time.perf_counter() - w0) * 1e6)   # one thread: the preparation is the sweep's
        else:
            self._sweep_in_child(returns, pose, t)
            us = self._prepare()
            self.arrival_us.append(self.adopt_us[-1] + us)
        self._last_sweep = (float(t), self.sweep_us[-1])
        self._tick(t)
        return True

    def _prepare(self) -> float:
        """The sweep's contours prepared on every controller that steps with them, and V at its
        new crossover candidates where that is exact (``_prime_values``); its time [µs]."""
        w0 = time.perf_counter()
        prepare_contours(self.manager, self._preparers)
        if self._primer is not None and self.manager.candidates:
            self.manager.prime_values(*self._primer)
        return (time.perf_counter() - w0) * 1e6

    def _sweep_in_child(self, returns, pose, t) -> None:
        """Process mode: the child sweeps, this manager adopts the snapshot (timed); a sweep the
        child could not process leaves the manager as it was (recorded in ``sweep_errors``)."""
        from asmpc.onboard.sweeps import adopt
        proc = self._proc
        n_err = len(proc.errors)
        ok = proc.submit(returns, pose, t) and proc.wait(60.0)
        w0 = time.perf_counter()
        snap = proc.latest() if ok else None
        if snap is not None:
            adopt(self.manager, snap)          # its contours are prepared by sense(), timed apart
        us = (time.perf_counter() - w0) * 1e6
        self.adopt_us.append(us)
        self.sweep_us.append(proc.sweep_us[-1] if proc.sweep_us else math.nan)
        self.sweep_errors.extend(proc.errors[n_err:])
        if not ok:
            self.sweep_errors.append((float(t), "the sweep process is gone"))

    def close(self) -> None:
        """Stop the sweep process (process mode); idempotent."""
        if self._proc is not None:
            self._proc.close()
            self._proc = None

    def decided(self, status: str, t: float | None = None, controls=None, kept_m: float | None = None) -> None:
        """The decision's status: ``feasible`` for the next tick; with ``t`` the decision is
        recorded with the table set it flew (and its ``controls``). ``kept_m``: a decision whose
        margin was relaxed, the clearance it kept [m] (``Decision.clearance_kept_m``)."""
        # a path that keeps less than d_s is not in the free space (Collision Avoidance = reach set
        # ∩ free space, the obstacles grown by d_s): a margin relaxed so far that the clearance
        # kept from the sensed circles plus their pad (the sensor's error allowance, by which they
        # already exceed the returns) is below d_s is no feasible trajectory either
        below_ds = kept_m is not None and kept_m + self.manager.config.pad_m < self.safety_distance_m - 1e-9
        self.blocked = self.blocked + 1 if (status in BLOCKED_STATUSES or below_ds) else 0
        if t is not None:
            self.decision_tables.append((float(t), self.system.mode, self.tables_name))
            if controls is not None:
                self._decision_controls.append(np.array(controls, float))
            if self.blocked >= BLOCKED_DECISIONS and self.system.mode == sup.COLLISION_AVOIDANCE:
                # "no feasible reach-set trajectory" is this decision's own finding: the
                # supervisor aborts now, before its escape path is flown (it used to wait for
                # the next tick, and the LAUV's escape path could collide in between)
                self._tick(float(t))

    @property
    def tables_name(self) -> str:
        """The table set the present supervisor place flies ("main": the default tables)."""
        return self.system.tables or "main"

    def controller(self, default):
        """The controller of the table set the present place binds, else ``default``."""
        name = self.system.tables
        return default if name is None else self.controllers[name]

    def finish(self, t: float, reached: bool, collided: bool) -> None:
        """The last tick at the end of the run (destination reached, or failed)."""
        self.ctx.target_reached, self.ctx.collided = bool(reached), bool(collided)
        if not reached and not collided and not self.finished:
            self.ctx.t_s = max(float(t), self.time_limit_s + 1e-9)    # ran out of time: failed
        self._tick(t, fill=False)
        if self.finished:
            self.system.end(self.ctx, t)
        self.close()

    def collided(self, t: float) -> None:
        """A collision at ``t``: Failed Mission at once."""
        self.ctx.collided = True
        self._tick(t, fill=False)

    def _transitions(self) -> list:
        """The joint log, each edge with the table set in force after it (the supervisor's place's)."""
        out, tb = [], "main"
        for e in self.system.transitions:
            if e.automaton == "supervisor":
                tb = self.place_tables.get(e.target, "main")
            out.append({"t_s": e.t_s, "automaton": e.automaton, "from": e.source, "to": e.target, "event": e.event,
                        "tables": tb})
        return out

    def _by_tables(self) -> dict:
        out: dict = {}
        for _t, _m, tb in self.decision_tables:
            out[tb] = out.get(tb, 0) + 1
        return out

    # -- state ------------------------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        return self.system.finished

    @property
    def final_mode(self):
        return self.system.final_mode

    def _tick(self, t, fill=True):
        ctx = self.ctx
        if fill:
            ctx.t_s = float(t)
            for k, v in self.manager.context(t, self.system.obstacles.place, self._pos, self._goal).items():
                setattr(ctx, k, v)
            ctx.feasible = self.blocked < BLOCKED_DECISIONS
        self.system.tick(ctx, t)
        # the manager sees its automaton's new place at once (the read-contour clock starts now)
        self.manager.context(t, self.system.obstacles.place)
        self._mark(t)

    def _mark(self, t):
        m = self.system.mode
        if not self.timeline or self.timeline[-1][1] != m:
            self.timeline.append((float(t), m, self.tables_name))

    def summary(self) -> dict:
        """What the run reports (``MissionResult.hybrid``; --json ``hybrid``)."""
        us = np.asarray(self.hybrid_us, float)
        sc = self.sensor.config
        return {"final_mode": self.final_mode, "safety_distance_m": self.safety_distance_m,
                "sensor": {"aperture_deg": sc.aperture_deg, "max_range_m": sc.max_range_m,
                           "sweep_period_s": sc.sweep_period_s},
                "transitions": self._transitions(),
                "mode_timeline": [{"t_s": t, "mode": m, "tables": tb} for t, m, tb in self.timeline],
                "place_tables": dict(self.place_tables),
                "decisions_by_tables": self._by_tables(),
                "places": {w: self.system.places(w) for w in ("main", "supervisor", "obstacles")},
                "sweeps": [{"t_s": t, "x": x, "y": y, "psi": p} for t, x, y, p in self.snapshots],
                "crossovers": [{"t_s": t, "x": x, "y": y, "kind": k} for t, x, y, k in self.manager.choices],
                "crossover_steps": self.crossover_steps,
                # (process mode: the contour map is the child's; the contours of the shapes instead)
                "contours": ([c.points.tolist() for c in self.manager.map.contours(self.snapshots[-1][1:])]
                             if self._proc is None and self.sweeps_mode != "process" else
                             [sh.contour.points.tolist() for sh in self.manager.shapes]) if self.snapshots else [],
                "sweep_processing": self.sweeps_mode,          # [sensor] sweeps: "inline" or "process"
                "sweep_errors": [{"t_s": t, "error": str(e)[:300]} for t, e in self.sweep_errors],
                "adopt_us": _pcts(np.asarray(self.adopt_us, float)),
                "arrival_us": _pcts(np.asarray(self.arrival_us, float)),
                "pre_step_us": _pcts(np.asarray(self.pre_step_us, float)),
                "sensed_circles": [list(map(float, c)) for c in self.manager.circles],
                "sensed_chains": len(self.manager.polylines),
                "shapes": [{"kind": sh.kind, "circle": list(map(float, sh.circle)),
                            **({"points": sh.points.tolist()} if sh.kind == "chain" else {})}
                           for sh in self.manager.shapes],
                "faults": [str(f) for r in (self.system.main, self.system.supervisor, self.system.obstacles)
                           for f in r.faults],
                "hybrid_us": _pcts(us), "sweep_us": _pcts(np.asarray(self.sweep_us, float)),
                # raw per-decision / per-sweep times for the bench (left out of --json)
                "_decision_hybrid_us": list(self.hybrid_us), "_decision_sweep_us": list(self.coincident_sweep_us), "_pre_step_us": list(self.pre_step_us),
                "_adopt_us": list(self.adopt_us), "_arrival_us": list(self.arrival_us),
                "_sweep_us": list(self.sweep_us)}


def _costs_to(tx: float, ty: float, values_at):
    """V from each of a list of points (x, y) [m], heading at the target (tx, ty), in one
    ``values_at`` call: the crossover choice's batched cost (and the arrival work's)."""
    def costs(points):
        q = np.array([(p[0], p[1], math.atan2(ty - p[1], tx - p[0])) for p in points], float)
        return values_at(q)
    return costs


def mode_controllers(tables, make) -> dict:
    """{set name: make(tables.modes[name])} for every table set a place of ``tables`` binds:
    the controllers of the modes, built once before a run (``make`` builds one Controller from
    a Tables with the caller's settings). Raises ValueError naming a binding whose set the
    tables lack."""
    binding = dict(getattr(tables, "place_tables", None) or {})
    modes = getattr(tables, "modes", None) or {}
    out = {}
    for place, name in sorted(binding.items()):
        if name not in modes:
            raise ValueError(f"{getattr(tables, 'path', 'the tables')}: place {place!r} binds table set {name!r}, "
                             f"which the artifact does not hold (its sets: {sorted(modes) or 'none'})")
        if name not in out:
            out[name] = make(modes[name])
    return out


def like(controller) -> dict:
    """The keyword arguments that build a Controller flying like ``controller`` (its runtime
    mode and RAS settings; the budget and runtime settings stay each table set's own)."""
    if getattr(controller, "mode", "as") != "ras":
        return {}
    return {"mode": "ras", "n_gamma": controller.n_gamma, "corrections": controller.corrections,
            "gamma_m": "auto" if controller.gamma_auto else controller.gamma_m,
            "observe_current": controller.observe_current}


def _pcts(us) -> dict:
    """p50 / p99 / p99.9 / max of times [µs] (None when there are none)."""
    if not us.size:
        return {"p50": None, "p99": None, "p999": None, "max": None}
    return {"p50": float(np.percentile(us, 50)), "p99": float(np.percentile(us, 99)),
            "p999": float(np.percentile(us, 99.9)), "max": float(us.max())}
