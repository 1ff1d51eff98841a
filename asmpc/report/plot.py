"""PNG plot of a mission: one figure with
- left: the trajectory, the attainable cloud at each step, chosen points, the waypoints with
  their tolerance circles and heading arrows, the straight legs, obstacles, and current
  arrows at a few points along the path (scaled: the legend names the scale);
- right, over time: the body-velocity states (u, v, r, … when the model has them) and, per
  control, the command and the actual actuator position against the actuator limits.
"""

from __future__ import annotations

import math

import numpy as np

_POSE_NAMES = ("x", "y", "theta", "psi", "z")


def _velocity_names(result, tables=None) -> list:
    log = result.log
    names = []
    sym = getattr(tables, "symmetry", None) if tables is not None else None
    vel_axes = tuple(sym.get("velocity_axes", ())) if isinstance(sym, dict) else ()
    state_names = list(getattr(tables, "state_names", ()) or [])
    if vel_axes and state_names:
        names = [state_names[i] for i in vel_axes if state_names[i] in log]
    if not names:
        skip = set(_POSE_NAMES) | {"t", "step", "waypoint", "current_x", "current_y"}
        controls = {c[:-4] for c in log if c.endswith("_cmd")}
        names = [c for c in log if c not in skip and c not in controls and not c.endswith("_cmd")]
    return names


def _controls(result) -> list:
    return [c[:-4] for c in result.log if c.endswith("_cmd") and c[:-4] in result.log]


def plot_mission(path, result, tables, scenario, title: str = "") -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vel = _velocity_names(result, tables)
    ctrls = _controls(result)
    rows = max(1, len(vel) + len(ctrls))
    fig = plt.figure(figsize=(14, max(6.0, 1.9 * rows)), dpi=110)
    gs = fig.add_gridspec(rows, 2, width_ratios=[1.35, 1.0])
    ax = fig.add_subplot(gs[:, 0])
    log = result.log
    sn = list(getattr(tables, "state_names", ()) or ["x", "y", "theta"])
    ipsi = 2
    pts = getattr(tables, "cloud_points", None)
    every = max(1, len(result.records) // 40)          # the cloud at 40 decisions at most
    for k, rec in enumerate(result.records):
        s = rec.sampled_state
        if pts is not None and k % every == 0:
            c, si = math.cos(s[ipsi]), math.sin(s[ipsi])
            wx = s[0] + c * pts[:, 0] - si * pts[:, 1]
            wy = s[1] + si * pts[:, 0] + c * pts[:, 1]
            ax.scatter(wx, wy, s=1, color="0.8", label="attainable cloud" if k == 0 else None, zorder=1)
        if rec.index >= 0:
            ax.scatter([rec.predicted_state[0]], [rec.predicted_state[1]], s=18, color="tab:green",
                       edgecolor="k", linewidths=0.4, label="chosen point" if k == 0 else None, zorder=3)
    xs, ys = log[sn[0]] if sn[0] in log else log["x"], log[sn[1]] if sn[1] in log else log["y"]
    ax.plot(xs, ys, color="tab:blue", lw=1.5, label="trajectory", zorder=2)
    for o in scenario.obstacles:
        ax.add_patch(plt.Circle((o.x, o.y), o.radius, color="tab:red", alpha=0.35))
    ct, st = math.cos(scenario.target[2]), math.sin(scenario.target[2])
    for cx, cy, r in getattr(tables, "compiled_obstacles", ()) or ():     # compiled into V, target frame
        ax.add_patch(plt.Circle((scenario.target[0] + ct * cx - st * cy, scenario.target[1] + st * cx + ct * cy), r,
                                color="tab:purple", alpha=0.35))
    wps = list(getattr(result, "waypoints", []) or [])
    starts = list(getattr(result, "leg_starts", []) or [])
    if not wps:
        wps = [(scenario.target[0], scenario.target[1], scenario.target[2], scenario.position_tolerance_m,
                scenario.heading_tolerance_rad)]
        starts = [(scenario.start[0], scenario.start[1])]
    span = max(float(np.ptp(xs)) if len(xs) else 1.0, float(np.ptp(ys)) if len(ys) else 1.0, 1.0)
    arrow = 0.05 * span
    for i, (w, a) in enumerate(zip(wps, starts)):
        ax.plot([a[0], w[0]], [a[1], w[1]], ls="--", lw=0.8, color="0.4", label="legs" if i == 0 else None, zorder=1)
        ax.add_patch(plt.Circle((w[0], w[1]), w[3], fill=False, color="tab:orange"))
        if w[4] < math.pi:
            ax.annotate("", xy=(w[0] + arrow * math.cos(w[2]), w[1] + arrow * math.sin(w[2])), xytext=(w[0], w[1]),
                        arrowprops=dict(arrowstyle="->", color="tab:orange"))
        ax.annotate(str(i + 1), (w[0], w[1]), textcoords="offset points", xytext=(5, 5), fontsize=8,
                    color="tab:orange")
    ax.scatter([w[0] for w in wps], [w[1] for w in wps], marker="*", s=120, color="tab:orange",
               label="waypoints" if len(wps) > 1 else "target", zorder=4)
    sx, sy, sth = scenario.start[0], scenario.start[1], scenario.start[2]
    ax.annotate("", xy=(sx + arrow * math.cos(sth), sy + arrow * math.sin(sth)), xytext=(sx, sy),
                arrowprops=dict(arrowstyle="->", color="k"))
    if "current_x" in log and len(log["t"]) > 1:
        cx, cy = np.asarray(log["current_x"]), np.asarray(log["current_y"])
        mag = np.hypot(cx, cy)
        if np.nanmax(mag) > 0:
            idx = np.linspace(0, len(log["t"]) - 1, 12).astype(int)
            scale = 0.08 * span / float(np.nanmax(mag))         # metres of arrow per m/s
            ax.quiver(xs[idx], ys[idx], cx[idx] * scale, cy[idx] * scale, angles="xy", scale_units="xy", scale=1,
                      color="tab:cyan", width=0.004, zorder=5,
                      label=f"current (max {np.nanmax(mag):.2f} m/s = {0.08 * span:.1f} m)")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    status = "reached" if result.reached else "NOT reached"
    extra = f", waypoints {result.waypoints_reached}/{result.n_waypoints}" if getattr(result, "n_waypoints", 1) > 1 else ""
    ax.set_title(title or f"{scenario.name}: {status} in {result.sim_time_s:.1f} s{extra}, "
                 f"cost {result.realized_cost:.2f} (V predicted " + (f"{result.predicted_cost:.2f}" if math.isfinite(result.predicted_cost) else "n/a: a target beyond the table") + ")", fontsize=9)
    ax.legend(loc="best", fontsize=7)
    ax.grid(alpha=0.3)

    t = log["t"]
    row = 0
    first = None
    for name in vel:
        a = fig.add_subplot(gs[row, 1], sharex=first)
        first = first or a
        a.plot(t, log[name], color="tab:blue", lw=1)
        a.set_ylabel(name, fontsize=8)
        a.grid(alpha=0.3)
        row += 1
    lo = list(getattr(result, "control_lower", []) or [])
    hi = list(getattr(result, "control_upper", []) or [])
    names = [c for c in _controls(result)]
    for j, name in enumerate(names):
        a = fig.add_subplot(gs[row, 1], sharex=first)
        first = first or a
        a.step(t, log[f"{name}_cmd"], where="pre", color="tab:orange", lw=0.9, label="command")
        a.plot(t, log[name], color="tab:blue", lw=1.1, label="actuator")
        if j < len(lo):
            a.axhline(lo[j], color="tab:red", ls="--", lw=0.8, label="limits")
            a.axhline(hi[j], color="tab:red", ls="--", lw=0.8)
        a.set_ylabel(name, fontsize=8)
        a.grid(alpha=0.3)
        if j == 0:
            a.legend(loc="best", fontsize=7)
        row += 1
    if first is not None:
        fig.axes[-1].set_xlabel("t [s]")
    sat = getattr(result, "saturated_samples", None)
    if sat is not None and first is not None:
        first.set_title(f"saturated {sat}/{result.samples} samples, limit violations {result.limit_violations}",
                        fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
