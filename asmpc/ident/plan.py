"""Excitation plans for identification (thesis App. C §C.3-C.4; ``asmpc-identify plan``).

Two things a field campaign needs before it can log anything worth identifying:

- **the input schedule** (§C.3, (C.25)): a square wave on the mode's actuator between the ends
  LO, HI of its range, starting at HI and toggling every T_f = ``toggle_factor`` x τ, τ the
  mode's first-order time constant. The thesis asks for T_f = 1.5-2 τ (the time to reach the
  new level plus as much again to settle) and uses T_f = 20 s for τ_u = 10 s: the default
  factor is that 2.0. T_f is rounded to :data:`STEP_S` (0.1 s, the 10 Hz log grid) so that
  every switch lands on a sample. :func:`excitation_plan` builds it with the same
  :func:`asmpc.ident.synthetic.square_wave` the synthetic logs use, so a synthetic log driven
  with ``tf_s = (T_f, T_f)`` applies exactly the planned schedule.
- **the GoTo waypoint pattern** (§C.4) as a mission TOML ``asmpc-run`` reads
  (:func:`mission_toml`): for surge a straight line with waypoints 10, 10, 8, 8, 7, 7, 6, 6, 5,
  5 m apart ("every two waypoints the distance decreases"; the vehicle changes speed at every
  waypoint); for yaw 90° turns at every waypoint with legs 15, 10, 7, 5, 4, 3 m, each four times
  ("every four waypoints the distance decreases"). The thesis does not say which way the
  squares turn; ``turn = "alternate"`` (the default) turns one group of four left and the next
  right, so both rudder signs are exercised and the pattern stays a figure of eight of shrinking
  squares about the start (within ±15 m). The thesis gives no pitch or heave pattern and the
  mission format has no depth: those modes have the schedule only.

Actuators: surge the propeller (log column ``n``), yaw the rudder (``delta_r``), pitch and heave
the stern planes (``delta_s``). :func:`check_range` checks LO, HI against a vehicle model's
actuator bounds. Every refusal is a :class:`PlanError` naming the option (the CLI exits 2 on it).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass

import numpy as np

from asmpc.ident.output import atomic_write_text
from asmpc.ident.synthetic import square_wave

#: the grid the toggle period is rounded to [s] (the 10 Hz log rate: switches land on samples)
STEP_S = 0.1
#: the thesis's T_f = 1.5-2 τ (§C.3); the default factor is the thesis's worked surge example (20 s for τ_u = 10 s)
TOGGLE_FACTOR_RANGE = (1.5, 2.0)
DEFAULT_TOGGLE_FACTOR = 2.0
#: default record length, in toggle periods: 10 holds in each half of a --split 0.5 identification
DEFAULT_HOLDS = 20
#: the shortest record: two full periods (one in each half)
MIN_HOLDS = 4
#: fins (rudder, stern planes) are in rad: a value beyond this is most likely in degrees
MAX_FIN_RAD = math.pi / 2

#: per mode: (log column, actuator, the model's control name(s) it maps to)
ACTUATORS = {
    "surge": ("n", "propeller", ("propeller",)),
    "yaw": ("delta_r", "rudder", ("rudder",)),
    "pitch": ("delta_s", "stern planes", ("stern", "stern_planes", "stern_plane", "elevator", "delta_s")),
    "heave": ("delta_s", "stern planes", ("stern", "stern_planes", "stern_plane", "elevator", "delta_s")),
}
#: §C.4 leg lengths [m]: surge each twice on a straight line, yaw each four times with 90° turns
SURGE_LEGS_M = (10.0, 8.0, 7.0, 6.0, 5.0)
YAW_LEGS_M = (15.0, 10.0, 7.0, 5.0, 4.0, 3.0)
TURNS = ("alternate", "left", "right")


class PlanError(ValueError):
    """A refused plan input: ``option`` (e.g. ``--tau-s``), the value and the reason."""

    def __init__(self, option: str, value, reason: str):
        self.option, self.value, self.reason = option, value, reason
        super().__init__(f"{option} {value}: {reason}")


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and x == x and abs(x) != math.inf


@dataclass(frozen=True)
class Plan:
    """A square-wave schedule: the actuator holds ``levels[i]`` from ``times[i]`` to the next
    switch (zero-order hold) and the record ends at ``duration_s``."""

    mode: str
    column: str            # the log column of the input (n, delta_r, delta_s)
    actuator: str          # propeller, rudder, stern planes
    tau_s: float
    toggle_factor: float
    toggle_s: float        # T_f, rounded to STEP_S
    lo: float
    hi: float
    duration_s: float
    times: np.ndarray      # switch times [s], from 0
    levels: np.ndarray

    @property
    def schedule(self):
        """(switch times, levels): what :func:`asmpc.ident.synthetic.hold` evaluates."""
        return self.times, self.levels

    @property
    def holds(self) -> int:
        return len(self.times)

    def csv_text(self) -> str:
        """CSV with a header ``t,<column>``: one row per switch, then a last row at the end of the
        record repeating the last level (each value holds until the next row's time)."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["t", self.column])
        for t, v in zip(self.times.tolist(), self.levels.tolist()):
            w.writerow([f"{t:.10g}", f"{v:.10g}"])
        w.writerow([f"{self.duration_s:.10g}", f"{float(self.levels[-1]):.10g}"])
        return buf.getvalue()

    def write_csv(self, path):
        """Write :meth:`csv_text` to ``path`` atomically (a temporary file, then a rename)."""
        return atomic_write_text(path, self.csv_text())

    def as_dict(self) -> dict:
        return {"mode": self.mode, "input": self.column, "actuator": self.actuator, "tau_s": self.tau_s,
                "toggle_factor": self.toggle_factor, "toggle_s": self.toggle_s, "range": [self.lo, self.hi],
                "duration_s": self.duration_s, "holds": self.holds, "start_level": float(self.levels[0])}


def _check_mode(mode):
    if mode not in ACTUATORS:
        raise PlanError("--mode", mode, f"expected one of {', '.join(ACTUATORS)}")


#: the longest plan written [s], and the most holds in it
MAX_DURATION_S = 7 * 24 * 3600.0
MAX_HOLDS = 1_000_000


def excitation_plan(mode: str, tau_s: float, lo: float, hi: float, *, duration_s: float | None = None,
                    toggle_factor: float = DEFAULT_TOGGLE_FACTOR) -> Plan:
    """The square wave (C.25) of ``mode``'s actuator between ``lo`` and ``hi``, starting at ``hi``
    and toggling every T_f = ``toggle_factor`` x ``tau_s`` (rounded to :data:`STEP_S`), over
    ``duration_s`` (default :data:`DEFAULT_HOLDS` x T_f). Raises :class:`PlanError`."""
    _check_mode(mode)
    column, actuator, _ = ACTUATORS[mode]
    if not (_finite(tau_s) and tau_s > 0):
        raise PlanError("--tau-s", tau_s, "expected the mode's time constant τ, a positive, finite number of seconds")
    if tau_s > MAX_DURATION_S:
        raise PlanError("--tau-s", tau_s, f"at most {MAX_DURATION_S:g} s")
    if not (_finite(toggle_factor) and toggle_factor > 0):
        raise PlanError("--toggle-factor", toggle_factor, "expected a positive, finite factor (T_f = factor x τ; "
                                                          "the thesis's 1.5-2)")
    if not (_finite(lo) and _finite(hi)):
        raise PlanError("--range", f"{lo} {hi}", "expected two finite numbers LO HI")
    if not lo < hi:
        raise PlanError("--range", f"{lo:g} {hi:g}", "expected LO < HI (the square wave toggles between them)")
    if column != "n" and max(abs(lo), abs(hi)) > MAX_FIN_RAD:
        raise PlanError("--range", f"{lo:g} {hi:g}",
                        f"expected the {actuator} angle in rad, within ±{MAX_FIN_RAD:.4g} (degrees given?)")
    toggle = round(toggle_factor * tau_s / STEP_S) * STEP_S
    if toggle < STEP_S / 2:
        raise PlanError("--tau-s", tau_s, f"T_f = {toggle_factor:g} x τ = {toggle_factor * tau_s:.3g} s is below "
                                          f"the {STEP_S:g} s the schedule is written on (a 10 Hz log)")
    toggle = round(toggle, 6)
    if duration_s is None:
        duration_s = DEFAULT_HOLDS * toggle
    elif not (_finite(duration_s) and duration_s > 0):
        raise PlanError("--duration-s", duration_s, "expected a positive, finite number of seconds")
    elif duration_s > MAX_DURATION_S:
        raise PlanError("--duration-s", duration_s, f"at most {MAX_DURATION_S:g} s (a week of excitation)")
    if duration_s / toggle > MAX_HOLDS:
        raise PlanError("--duration-s", duration_s, f"at most {MAX_HOLDS} holds of T_f = {toggle:g} s")
    elif duration_s < MIN_HOLDS * toggle - 1e-9:
        raise PlanError("--duration-s", duration_s,
                        f"expected at least {MIN_HOLDS} toggle periods ({MIN_HOLDS} x T_f = {MIN_HOLDS * toggle:g} s): "
                        "two full periods, one for each half of the identification (--split 0.5)")
    times, levels = square_wave(float(duration_s), float(lo), float(hi), (toggle, toggle), step_s=STEP_S,
                                start_high=True)
    keep = times < duration_s - 1e-9
    return Plan(mode, column, actuator, float(tau_s), float(toggle_factor), float(toggle), float(lo), float(hi),
                float(duration_s), times[keep], levels[keep])


def control_index(model, mode: str, source: str | None = None) -> int:
    """The index of ``mode``'s actuator among ``model.control_names``; :class:`PlanError` naming
    ``--config`` (``source``, the config's path) when the model has none."""
    _check_mode(mode)
    _, actuator, names = ACTUATORS[mode]
    for i, c in enumerate(model.control_names):
        if c in names:
            return i
    raise PlanError("--config", source or f"(model {model.name!r})",
                    f"model {model.name!r} has no {actuator} control for --mode {mode} (its controls: "
                    f"{', '.join(model.control_names)})")


def check_range(mode: str, lo: float, hi: float, model, source: str | None = None) -> None:
    """LO, HI within the model's bounds on ``mode``'s actuator (:class:`PlanError` naming ``--range``;
    ``source``: the vehicle config's path, named in the message)."""
    i = control_index(model, mode, source)
    lower, upper = model.control_bounds()
    a, b = float(lower[i]), float(upper[i])
    tol = 1e-9 * max(1.0, abs(a), abs(b))
    if lo < a - tol or hi > b + tol:
        unit = getattr(model, "control_units", ("",) * len(model.control_names))[i]
        raise PlanError("--range", f"{lo:g} {hi:g}",
                        f"outside the {ACTUATORS[mode][1]} limits [{a:g}, {b:g}] {unit} of model {model.name!r}"
                        + (f" in {source}" if source else ""))


def pattern_legs(mode: str, repeats: int = 1, turn: str = "alternate"):
    """The §C.4 pattern as (leg lengths [m], turn at the end of each leg in rad: 0 straight,
    +π/2 left, −π/2 right), ``repeats`` times over."""
    if mode not in ("surge", "yaw"):
        raise PlanError("--mission", f"(--mode {mode})",
                        "thesis §C.4 gives GoTo patterns for surge and yaw only, and a mission file here has no "
                        "depth: write the schedule (-o) and fly it on the vehicle's own depth plan")
    if not (isinstance(repeats, int) and 1 <= repeats <= 100):
        raise PlanError("--repeats", repeats, "expected an integer in 1..100")
    if turn not in TURNS:
        raise PlanError("--turn", turn, f"expected one of {', '.join(TURNS)}")
    legs, turns = [], []
    if mode == "surge":
        for _ in range(repeats):
            for d in SURGE_LEGS_M:
                legs += [d, d]
        turns = [0.0] * len(legs)
    else:
        dirs = []                           # each group of four legs: +1 left, -1 right
        for g in range(repeats * len(YAW_LEGS_M)):
            dirs.append(1.0 if turn == "left" or (turn == "alternate" and g % 2 == 0) else -1.0)
            legs += [YAW_LEGS_M[g % len(YAW_LEGS_M)]] * 4
        # a 90° turn at every waypoint: inside a group its own way, at a group's last waypoint the next group's
        turns = [dirs[min(k // 4 + (k % 4 == 3), len(dirs) - 1)] * math.pi / 2 for k in range(len(legs))]
    return legs, turns


def pattern_waypoints(mode: str, repeats: int = 1, turn: str = "alternate", heading_rad: float = 0.0):
    """The §C.4 waypoints [(x, y), ...] from the origin, the first leg along ``heading_rad``."""
    legs, turns = pattern_legs(mode, repeats, turn)
    x = y = 0.0
    psi = float(heading_rad)
    out = []
    for d, tr in zip(legs, turns):
        x, y = x + d * math.cos(psi), y + d * math.sin(psi)
        out.append((round(x, 9) + 0.0, round(y, 9) + 0.0))
        psi += tr
    return out


def _one_line(text) -> str:
    return " ".join(str(text).splitlines())


def _start_speed(model, plan: Plan | None):
    """The surge speed a mission starts at: the steady speed at the middle propeller command."""
    if model is None or "u" not in model.state_names or not hasattr(model, "steady_speed"):
        return None
    try:
        i = control_index(model, "surge")
    except PlanError:
        return None
    lo, hi = model.control_bounds()
    n = 0.5 * (float(lo[i]) + float(hi[i]))
    if plan is not None and plan.mode == "surge":
        n = 0.5 * (plan.lo + plan.hi)
    return float(model.steady_speed(n))


def mission_toml(plan: Plan, *, model=None, repeats: int = 1, turn: str = "alternate", tolerance_m: float | None = None,
                 schedule_path: str | None = None, config_path: str | None = None,
                 mission_path: str | None = None, target_tolerance_m: float = 2.5) -> str:
    """The §C.4 GoTo pattern of ``plan.mode`` as a mission TOML (``[mission]`` with
    ``[[mission.waypoints]]``) for ``asmpc-run``. ``model`` (the vehicle config's) sets the start
    state's length and surge speed (default: the LAUV of examples/lauv.toml, states x, y, ψ, u, r).
    ``tolerance_m`` is every waypoint's; default: the tables' target tolerance ``target_tolerance_m``
    (the vehicle config's target.position_tolerance_m; the controller stops steering inside it), at
    most half the shortest leg (the waypoints' discs then do not overlap)."""
    if model is None:
        from asmpc.models import Lauv
        model = Lauv()
    wps = pattern_waypoints(plan.mode, repeats, turn)
    legs, _ = pattern_legs(plan.mode, repeats, turn)
    if tolerance_m is None:
        tolerance_m = round(min(float(target_tolerance_m), min(legs) / 2), 6)
    elif not (_finite(tolerance_m) and 0 < tolerance_m <= min(legs) / 2):
        raise PlanError("--tolerance-m", tolerance_m, f"expected a positive number up to half the shortest leg "
                                                      f"({min(legs) / 2:g} m)")
    start = [0.0] * len(model.state_names)
    u0 = _start_speed(model, plan)
    if u0 is not None:
        start[list(model.state_names).index("u")] = round(u0, 4)
    length = sum(legs)
    limit = math.ceil(length / 0.5 + 120.0)
    what = {"surge": "a straight line; change speed at every waypoint (legs 10, 8, 7, 6, 5 m, each twice)",
            "yaw": "90° turns at every waypoint (legs 15, 10, 7, 5, 4, 3 m, each four times; groups of four turn "
                   + {"alternate": "left, then right, alternately", "left": "left", "right": "right"}[turn] + ")"}
    lines = [f"# asmpc-identify plan --mode {plan.mode}: the GoTo waypoint pattern of thesis App. C §C.4,",
             f"# {what[plan.mode]}; {len(wps)} waypoints, {length:g} m"
             + (f", the pattern {repeats} times" if repeats > 1 else "") + ".",
             f"# Input schedule: the {plan.actuator} ({plan.column}) toggles between {plan.lo:g} and {plan.hi:g} every "
             f"T_f = {plan.toggle_s:g} s ({plan.toggle_factor:g} τ, τ = {plan.tau_s:g} s)"
             + (f", {_one_line(schedule_path)}" if schedule_path else "") + ".",
             "# The vehicle's own GoTo maneuvers fly it with that schedule; asmpc-run flies the waypoints with the",
             "# AS-MPC controller, which chooses its own propeller and rudder (minimum time), not the schedule.",
             f"#   asmpc-run {_one_line(config_path or 'examples/lauv.toml')} --scenario "
             f"{_one_line(mission_path or 'MISSION.toml')} --tables TABLES.h5",
             f"# start: {', '.join(model.state_names)} (model {model.name!r})",
             "[mission]",
             f"name = \"identification plan: {plan.mode} (thesis §C.4)\"",
             f"start = [{', '.join(repr(float(v)) for v in start)}]",
             f"time_limit_s = {float(limit)!r}",
             "sim_dt_s = 0.05"]
    for k, (x, y) in enumerate(wps):
        lines += ["", "[[mission.waypoints]]"] + ([f"# leg {k + 1}: {legs[k]:g} m, then the speed changes"]
                                                 if plan.mode == "surge" else []) + \
                 [f"x = {float(x)!r}", f"y = {float(y)!r}", f"tolerance_m = {float(tolerance_m)!r}"]
    return "\n".join(lines) + "\n"
