"""The fixed-rate onboard loop: state samples in at the vehicle's rate, a decision every replan period,
the decision's controls held between decisions, a safe fallback when anything is wrong.

Time base. The loop is driven by :meth:`FixedRateLoop.tick` with the time ``now`` [s] of the caller's
clock (``time.monotonic()`` on board; simulated time in a replay or a bench): one tick per control
period 1 / ``rate_hz``. Samples carry the time they were taken on the same clock (``feed``). Nothing
in the loop reads a clock except the step timing (``time.perf_counter``), so a replay is exact.

Each tick, in order:

1. **State.** The newest sample from the :class:`StateMailbox`. None yet, or older than
   ``max_state_age_s`` (now − t_sample), or from the future by more than one period: the tick
   commands the fallback with status ``stale_state``; not n finite numbers (a NaN from a failed
   navigation filter): the fallback with ``invalid_state``. Either way the held decisions are
   dropped (the vehicle's state is unknown) and the next good sample gets a step at once.
2. **Decide** when due: no decision held, or the held one was taken ``replan_s`` ago (the
   Controller's replan period, Δ unless the tables say ``runtime.replan_s``), or it was not a
   clean decision (status other than OK: the loop retries at the next tick, not a replan period
   later). The horizontal :meth:`Controller.step` and, when a :class:`DepthController` is given and
   the sample holds a depth state, the depth channel's step (on its own ``replan_s``).
   **Carrot:** a target farther from the vehicle than the value grid covers
   (``controller.position_range_m``; LAUV ±60 m, unicycle ±12 m) would be ``out_of_table``; the
   step is given instead the point ``controller.carrot_m`` (0.7 of the range) from the vehicle
   along the straight line to the target, with that line's heading, recomputed at every step, so
   the vehicle is pulled along the line until the target itself is in range (then the target
   and its own heading are used). :attr:`Command.aim` says which was used. Unlike
   asmpc.sim's carrot (on the leg between waypoints, slid clear of obstacles), this one knows no
   leg and is not moved out of obstacles: a carrot inside an obstacle gives that status'
   escape path, so give far waypoints with a clear line, or intermediate waypoints.
3. **Deadline.** A step whose wall time exceeds ``deadline_s`` came too late to be applied: the tick
   commands the fallback (status ``deadline_missed``) and the loop decides again at the next tick.
4. **Command.** The held decision at τ = now − t0 (t0: the time of the sample it was decided from,
   where its plan starts): the control of the segment containing τ (zero-order hold: the plan
   assumed piecewise-constant controls, so they are not blended), and a reference state
   interpolated between the state at t0 and the decision's predicted state at t0 + hold_s
   (positions and velocities linearly, the heading along the shorter arc) for autopilots that
   take set-points (IMC: :mod:`asmpc.onboard.dune`). A decision held past its hold_s + one period
   (its successor never came) gives the fallback (``expired``).

**The safe fallback** (documented behaviour): the artifact's fallback control
(``Tables.fallback_controls[0]``: the LAUV's mid propeller, rudder centred; the unicycle's minimum
speed straight ahead) and, for the depth channel, its ``fallback_control`` (stern planes centred);
as set-points: the heading and the depth of the last valid sample (straight and level), the
fallback's speed. A decision whose status is itself a runtime fallback (``invalid_state``,
``out_of_table``, ...) carries the same control; ALL_BLOCKED / INSIDE_OBSTACLE decisions fly the
runtime's escape path (see :class:`~asmpc.online.decision.Decision`) and are applied, but the loop
still decides again at the next tick. Every tick's status is in :attr:`Command.status`.

**Threads** (the choice, and why): samples arrive from a sensor thread (a UDP socket, a driver's
callback) and the control thread ticks on its own clock. The handoff is :class:`StateMailbox`, one
slot under a lock, newest sample wins: the sensor side never waits for a step (it holds the lock
for one tuple assignment), the control side always sees the newest sample and its time, and a burst
of samples cannot queue up behind a slow tick. "Newest" is by the sample's time: a sample older
than the one held (a late datagram) is dropped, and ``put`` never raises (what is not numbers is
stored as ``()``, an invalid state). A held sample from more than one period in the future (the
caller's clock restarted) gives one ``stale_state`` tick and is let go. The loop object itself is used by the control thread
only (not thread-safe: targets and obstacles are set between ticks or from that thread). A
replay or bench can use both ends from one thread (``feed`` then ``tick``).

**Timing.** Every tick that steps records its wall time (both channels) in a ring buffer allocated
and written once at construction (RSS does not grow with the run): :meth:`timing` gives the
percentiles and the deadline misses.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

import numpy as np

from asmpc.online.decision import Decision, Status

#: Command.status values the loop adds to the runtime's Status values
STALE = "stale_state"
DEADLINE = "deadline_missed"
EXPIRED = "expired"


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _floats_or_empty(values) -> tuple:
    try:
        return tuple(float(v) for v in values)
    except (TypeError, ValueError, OverflowError):
        return ()


class StateMailbox:
    """Thread-safe single-slot handoff of the newest state sample (newest wins).

    ``put`` from the sensor thread, ``latest`` from the control thread. A sample is
    (seq, t, state, depth_state): ``seq`` counts puts (a reader sees whether a sample is new),
    ``t`` [s] the time it was taken on the loop's clock, ``state`` the controller's state, a tuple
    of floats, ``depth_state`` (z, θ, w, q) or None."""

    def __init__(self):
        self._lock = threading.Lock()
        self._slot = None
        self._seq = 0
        self.dropped = 0

    def put(self, t: float, state, depth_state=None) -> bool:
        """Store a sample; never raises. A state (or depth state) that is not a sequence of numbers
        is stored as ``()`` (the loop's tick then says ``invalid_state``), a time that is not a
        number as NaN (``stale_state``). A sample taken *before* the one held (by ``t``: a late,
        out-of-order datagram) is dropped, counted in :attr:`dropped`, and False returned: the
        newest sample is the newest by time, not by arrival."""
        s = _floats_or_empty(state)
        d = None if depth_state is None else _floats_or_empty(depth_state)
        try:
            t = float(t)
        except (TypeError, ValueError, OverflowError):
            t = math.nan
        with self._lock:
            old = self._slot
            if old is not None and t < old[1]:
                self.dropped += 1
                return False
            self._seq += 1
            self._slot = (self._seq, t, s, d)
            return True

    def latest(self):
        with self._lock:
            return self._slot

    def clear(self) -> None:
        with self._lock:
            self._slot = None


@dataclass(frozen=True)
class Command:
    """What the vehicle gets for one control period (one :meth:`FixedRateLoop.tick`).

    ``controls``: the horizontal control in force (m,), the model's units (``control_names``);
    ``depth_control``: the depth channel's (stern planes [rad]) or None. ``reference``: the state
    the plan expects now (the controller's frame, see the module docstring), or for a fallback the
    last valid sample held straight (NaN where unknown); ``depth_reference``: (z, θ, w, q) likewise
    or None. ``status``: the decision's status value or ``stale_state`` / ``deadline_missed`` /
    ``expired``; ``depth_status`` the depth channel's. ``fallback``: the safe fallback is commanded
    in the horizontal plane (``depth_fallback`` in depth). ``stepped``: this tick ran a step.
    ``new_decision``: this tick started a new horizontal decision (the IMC adapter sends a
    DesiredPath then). ``age_s``: age of the sample used. ``aim``: the target (x, y, heading) the
    held decision was stepped towards: the target itself, or its carrot when the target was
    farther than the value grid covers (None on a fallback tick)."""
    t: float
    controls: tuple
    reference: tuple
    status: str
    fallback: bool
    depth_control: tuple | None = None
    depth_reference: tuple | None = None
    depth_status: str | None = None
    depth_fallback: bool = False
    stepped: bool = False
    new_decision: bool = False
    age_s: float = math.nan
    decision: Decision | None = None
    depth_decision: Decision | None = None
    aim: tuple | None = None


class _Held:
    """A decision being flown: started at t0 from state s0 (tuple)."""
    __slots__ = ("d", "t0", "s0", "clean", "hold_s", "due", "aim")

    def __init__(self, d: Decision, t0: float, s0: tuple, replan_s: float):
        self.d, self.t0, self.s0 = d, t0, s0
        self.clean = d.status == Status.OK
        self.hold_s = d.hold_s
        self.aim = None
        self.due = t0 + min(replan_s, self.hold_s) if self.hold_s > 0 else t0


class FixedRateLoop:
    """See the module docstring. ``controller``: an :class:`~asmpc.online.Controller`;
    ``depth``: a :class:`~asmpc.online.DepthController` or None. ``rate_hz``: ticks per second;
    ``replan_s`` / ``depth_replan_s``: override the controllers' replan periods [s];
    ``max_state_age_s``: a sample older than this is stale (default 3 periods);
    ``deadline_s``: a step (both channels) slower than this [s, wall] is not applied (default
    half a period); ``heading_axis``: the state index of the heading (default: the controller's
    pose heading axis); ``history``: ticks of timing kept (ring buffer)."""

    def __init__(self, controller, depth=None, *, rate_hz: float = 10.0, replan_s: float | None = None,
                 depth_replan_s: float | None = None, max_state_age_s: float | None = None,
                 deadline_s: float | None = None, history: int = 36000, warm_up: bool = True):
        for name, v in (("rate_hz", rate_hz), ("replan_s", replan_s), ("depth_replan_s", depth_replan_s),
                        ("max_state_age_s", max_state_age_s), ("deadline_s", deadline_s)):
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        if not (isinstance(history, int) and history > 0):
            raise ValueError(f"history must be a positive int, got {history!r}")
        self.ctl, self.depth = controller, depth
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz
        self.replan_s = float(controller.replan_s if replan_s is None else replan_s)
        self.depth_replan_s = None if depth is None else float(depth.replan_s if depth_replan_s is None
                                                               else depth_replan_s)
        self.max_state_age_s = float(3.0 * self.period_s if max_state_age_s is None else max_state_age_s)
        self.deadline_s = float(0.5 * self.period_s if deadline_s is None else deadline_s)
        tb = controller.tables
        self.state_names = tuple(tb.state_names)
        self.control_names = tuple(tb.control_names)
        self.n = len(self.state_names)
        pose = tb.symmetry["pose_axes"]
        self.x_axis, self.y_axis, self.heading_axis = int(pose[0]), int(pose[1]), int(pose[2])
        rng = getattr(controller, "position_range_m", None)
        self.position_range_m = float(rng) if isinstance(rng, (int, float)) and rng > 0 else math.inf
        car = getattr(controller, "carrot_m", None)
        self.carrot_m = (float(car) if isinstance(car, (int, float)) and 0 < car <= self.position_range_m
                         else 0.7 * self.position_range_m)
        self.carrot_steps = 0
        self.fallback_controls = tuple(float(v) for v in np.asarray(tb.fallback_controls, float)[0])
        self.depth_fallback_controls = None if depth is None else \
            tuple(float(v) for v in np.ravel(depth.channel.fallback_control))
        self.mailbox = StateMailbox()
        self.target = None                 # (x, y, heading) in the controller's frame
        self.target_depth = None           # m, positive down
        self.obstacles = ()
        self.current = None
        self._h = None                     # _Held horizontal
        self._hd = None                    # _Held depth
        self._last_valid = None            # (t, state, depth_state) of the last sample that was not stale
        self._seen_seq = 0
        # timing ring buffer: t, step wall [us] horizontal, depth, total, missed(0/1), fallback(0/1)
        self._hist = np.full((history, 6), np.nan)      # written once: its pages are resident now
        self._hist_i = 0
        self.ticks = 0
        self.steps = 0
        self.missed = 0
        self.stale_ticks = 0
        self.fallback_ticks = 0
        self.status_counts: dict[str, int] = {}
        if warm_up:
            self._warm_up()

    # ------------------------------------------------------------------ inputs
    def feed(self, t: float, state, depth_state=None) -> None:
        """A state sample taken at ``t`` [s, the loop's clock] (any thread)."""
        self.mailbox.put(t, state, depth_state)

    def set_target(self, target, depth_m: float | None = None) -> None:
        """The target pose (x, y, heading) in the controller's frame, and the target depth [m]."""
        self.target = tuple(float(v) for v in target)
        self.target_depth = None if depth_m is None else float(depth_m)
        self._h = self._hd = None              # a new target: decide at the next tick

    def set_obstacles(self, obstacles=(), current=None) -> None:
        self.obstacles = obstacles
        self.current = current

    def _warm_up(self):
        """One throw-away step per channel: the first numpy calls of a process are slow (measured
        25 ms for the depth channel's first step), and that must not be the first real deadline."""
        try:
            z = [0.0] * self.n
            if "u" in self.state_names:
                z[self.state_names.index("u")] = 1.0
            self.ctl.step(z, (10.0, 10.0, 0.0))
            if hasattr(self.ctl, "warm_up"):        # the step's cut times measured, not guessed
                self.ctl.warm_up()
            if self.depth is not None:
                self.depth.step((5.0, 0.0, 0.0, 0.0), 6.0)
            if hasattr(self.ctl, "reset"):
                self.ctl.reset()
        except Exception:
            pass

    # ------------------------------------------------------------------ the tick
    def tick(self, now: float) -> Command:
        """One control period at ``now`` [s]. Never raises (an unexpected exception gives the
        fallback with status ``internal_error``)."""
        try:
            return self._tick(float(now))
        except Exception as exc:
            self._h = self._hd = None
            try:
                now = float(now)
            except Exception:
                now = math.nan
            return self._fallback_command(now, Status.INTERNAL_ERROR.value, f"{type(exc).__name__}: {exc}")

    def _count(self, status: str):
        self.status_counts[status] = self.status_counts.get(status, 0) + 1

    def _fallback_command(self, now, status, message="", depth_status=None, age=math.nan, stepped=False):
        self.fallback_ticks += 1
        lv = self._last_valid
        ref = tuple([math.nan] * self.n) if lv is None else self._straight(lv[1])
        dref = None
        if self.depth is not None:
            dref = None if lv is None or lv[2] is None else (lv[2][0], 0.0, 0.0, 0.0)
        self._count(status)
        return Command(now, self.fallback_controls, ref, status, True,
                       self.depth_fallback_controls, dref, depth_status or (None if self.depth is None else status),
                       self.depth is not None, stepped, False, age)

    def _straight(self, s):
        """The last valid state with the velocities zeroed but the surge: "hold this heading"."""
        out = list(s)
        for i, name in enumerate(self.state_names):
            if name in ("v", "r", "w", "q", "p"):
                out[i] = 0.0
        return tuple(out)

    def _tick(self, now):
        self.ticks += 1
        slot = self.mailbox.latest()
        age = math.nan if slot is None else now - slot[1]
        if slot is None or not math.isfinite(age) or age > self.max_state_age_s or age < -self.period_s:
            self.stale_ticks += 1
            self._h = self._hd = None
            if slot is not None and (age < -self.period_s or not math.isfinite(slot[1])):
                # a sample from the future (or of no time): the caller's clock restarted or the
                # sample's time is wrong; let the next sample in whatever its time (the mailbox
                # drops samples older than the one it holds)
                self.mailbox.clear()
            return self._fallback_command(now, STALE, age=age)
        seq, t_s, state, dstate = slot
        if len(state) != self.n or not all(math.isfinite(v) for v in state) or \
                (dstate is not None and not all(math.isfinite(v) for v in dstate)):
            self._h = self._hd = None          # the newest sample is not a state: nothing held is trusted
            return self._fallback_command(now, Status.INVALID_STATE.value, age=age)
        self._last_valid = (t_s, state, dstate)
        self._seen_seq = seq

        h_due = self.target is not None and (self._h is None or not self._h.clean or now >= self._h.due - 1e-9)
        d_due = (self.depth is not None and dstate is not None and self.target_depth is not None and
                 (self._hd is None or not self._hd.clean or now >= self._hd.due - 1e-9))
        if self.target is None:
            return self._fallback_command(now, "no_target", age=age)
        stepped = new_decision = False
        wall_h = wall_d = math.nan
        if h_due or d_due:
            stepped = True
            aim = self._aim(state) if h_due else None
            t0 = time.perf_counter()
            dh = self.ctl.step(state, aim, self.obstacles, self.current) if h_due else None
            t1 = time.perf_counter()
            dd = self.depth.step(dstate, self.target_depth) if d_due else None
            t2 = time.perf_counter()
            wall_h = (t1 - t0) * 1e6 if h_due else 0.0
            wall_d = (t2 - t1) * 1e6 if d_due else 0.0
            total = (t2 - t0)
            missed = total > self.deadline_s
            self.steps += 1
            self._record(now, wall_h, wall_d, total * 1e6, missed)
            if missed:
                self.missed += 1
                self._h = self._hd = None
                self._hist[(self._hist_i - 1) % len(self._hist), 5] = 1.0
                return self._fallback_command(now, DEADLINE, f"step took {total * 1e3:.2f} ms", age=age,
                                              stepped=True)
            if dh is not None:
                self._h = _Held(dh, t_s, state, self.replan_s)
                self._h.aim = aim
                new_decision = True
            if dd is not None:
                self._hd = _Held(dd, t_s, dstate, self.depth_replan_s)
        h = self._h
        if h is None:
            return self._fallback_command(now, STALE, age=age)
        tau = now - h.t0
        if tau > h.hold_s + self.period_s:
            self._h = None
            return self._fallback_command(now, EXPIRED, age=age)
        d = h.d
        ctl_now = self._held_control(d, tau, self.fallback_controls)
        fb = d.is_fallback
        ref = self._straight(h.s0) if fb else self._interp(h.s0, d.predicted_state, tau, h.hold_s,
                                                           self.heading_axis)
        status = d.status.value
        dctl = dref = dstat = None
        dfb = False
        if self.depth is not None:
            hd = self._hd
            if hd is None or now - hd.t0 > hd.hold_s + self.period_s:
                dctl, dfb = self.depth_fallback_controls, True
                dref = None if dstate is None else (dstate[0], 0.0, 0.0, 0.0)
                dstat = (EXPIRED if hd is not None else ("no_target" if self.target_depth is None else STALE))
                self._hd = None
            else:
                dctl = self._held_control(hd.d, now - hd.t0, self.depth_fallback_controls)
                dfb = hd.d.is_fallback
                dref = (hd.s0[0], 0.0, 0.0, 0.0) if dfb else \
                    self._interp(hd.s0, hd.d.predicted_state, now - hd.t0, hd.hold_s, None)
                dstat = hd.d.status.value
        if fb:
            self.fallback_ticks += 1
        self._count(status)
        return Command(now, ctl_now, ref, status, fb, dctl, dref, dstat, dfb, stepped, new_decision, age,
                       d, None if self._hd is None else self._hd.d, h.aim)

    def _aim(self, state):
        """The target the step is given: the target itself, or, when it is farther from the vehicle
        than ``position_range_m`` (the value grid's reach), the carrot: the point ``carrot_m`` from
        the vehicle along the line to the target, heading that line's direction."""
        tg = self.target
        try:
            px, py = float(state[self.x_axis]), float(state[self.y_axis])
            dx, dy = float(tg[0]) - px, float(tg[1]) - py
            dist = math.hypot(dx, dy)
        except (TypeError, ValueError, IndexError, OverflowError):
            return tg                          # not a target: the runtime says invalid_target
        if not (math.isfinite(dist) and dist > self.position_range_m):
            return tg
        self.carrot_steps += 1
        k = self.carrot_m / dist
        return (px + k * dx, py + k * dy, math.atan2(dy, dx)) + tuple(tg[3:])

    @staticmethod
    def _held_control(d: Decision, tau: float, fallback):
        c = d.controls
        if len(c) == 0 or not (d.segment_s > 0):
            return fallback
        j = int(tau // d.segment_s) if tau > 0 else 0
        j = min(max(j, 0), len(c) - 1)
        return tuple(float(v) for v in c[j])

    @staticmethod
    def _interp(s0, pred, tau, hold_s, heading_axis):
        p = np.asarray(pred, float)
        if p.shape != (len(s0),) or not np.all(np.isfinite(p)) or not hold_s > 0:
            return tuple(s0)
        a = min(max(tau / hold_s, 0.0), 1.0)
        out = [s + a * (float(q) - s) for s, q in zip(s0, p)]
        if heading_axis is not None:
            h0 = s0[heading_axis]
            out[heading_axis] = _wrap(h0 + a * _wrap(float(p[heading_axis]) - h0))
        return tuple(out)

    # ------------------------------------------------------------------ timing
    def _record(self, now, wall_h, wall_d, total_us, missed):
        self._hist[self._hist_i % len(self._hist)] = (now, wall_h, wall_d, total_us, float(missed), 0.0)
        self._hist_i += 1

    def timing(self, budget_us: float | None = None) -> dict:
        """Step wall-time statistics over the ticks kept [us]: p50 / p99 / p99.9 / max of the whole
        step (both channels) and of each channel; ``missed``: steps over this loop's deadline;
        ``over_budget``: steps over ``budget_us`` (when given)."""
        k = min(self._hist_i, len(self._hist))
        rows = self._hist[:k] if self._hist_i <= len(self._hist) else self._hist
        out = {"steps": int(k), "ticks": self.ticks, "deadline_us": self.deadline_s * 1e6, "missed": self.missed,
               "stale_ticks": self.stale_ticks, "fallback_ticks": self.fallback_ticks,
               "statuses": dict(self.status_counts)}
        for name, col in (("step", 3), ("horizontal", 1), ("depth", 2)):
            v = rows[:, col]
            v = v[np.isfinite(v) & (v > 0)]
            if len(v):
                out[name + "_us"] = {"p50": float(np.percentile(v, 50)), "p99": float(np.percentile(v, 99)),
                                     "p99.9": float(np.percentile(v, 99.9)), "max": float(v.max()), "n": int(len(v))}
        if budget_us is not None:
            out["budget_us"] = float(budget_us)
            out["over_budget"] = int(np.sum(rows[:, 3] > budget_us))
        return out


def set_realtime(priority: int) -> None:
    """Run the calling process under SCHED_FIFO at ``priority`` (1-99; Linux, root or
    CAP_SYS_NICE): the control loop then preempts ordinary load instead of waiting out its
    time slices (measured in docs/onboard.md: the 2 ms deadline holds at p99.9 under a busy CPU
    only so). Raises OSError (or ValueError for a bad priority / a platform without it)."""
    import os
    if not hasattr(os, "sched_setscheduler"):
        raise ValueError("real-time scheduling (SCHED_FIFO) is not available on this platform")
    if not isinstance(priority, int) or not 1 <= priority <= 99:
        raise ValueError(f"priority {priority!r}: expected an integer in 1..99")
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
