"""PNG plot of a mission: one figure with
- left: the trajectory, the attainable cloud at each step, chosen points, the waypoints with
  their tolerance circles and heading arrows, the straight legs, obstacles, and current
  arrows at a few points along the path (scaled: the legend names the scale);
- right, over time: the body-velocity states (u, v, r, … when the model has them) and, per
  control, the command and the actual actuator position against the actuator limits.

For a hybrid run (``result.hybrid``, thesis Ch. 6: a scenario's ``[sensor]`` with the automata) the
trajectory is coloured by the supervisor mode in force, and the left plot adds the operating
area, sensor-cone snapshots (a few sweeps, and those at each mode change), the contours at the
end, the shapes the controller masked (circles dashed, chains along their contour) and the
chosen crossover points with their time; a strip under the time plots shows the supervisor
modes over time and the final mode. Without ``result.hybrid`` the figure is unchanged.
"""

from __future__ import annotations

import math

import numpy as np

_POSE_NAMES = ("x", "y", "theta", "psi", "z")

#: the supervisor's places (asmpc/online/automata/supervisor.py) and their colours
MODE_COLOURS = {"normal_mpc": "tab:blue", "explore": "goldenrod", "collision_avoidance": "tab:purple",
                "abort_mission": "k"}
_EXTRA_COLOURS = ("tab:brown", "tab:pink", "tab:olive", "tab:gray")
_MODE_SHORT = {"normal_mpc": "normal", "explore": "explore", "collision_avoidance": "avoid", "abort_mission": "abort"}
#: sensor-cone snapshots drawn evenly over the run (the sweeps at mode changes come on top)
MAX_WEDGES = 6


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


def _mode_colour(mode, seen: dict) -> str:
    if mode in MODE_COLOURS:
        return MODE_COLOURS[mode]
    if mode not in seen:
        seen[mode] = _EXTRA_COLOURS[len(seen) % len(_EXTRA_COLOURS)]
    return seen[mode]


def _timeline(h) -> tuple:
    """(times, modes) of the supervisor's mode changes, in time order."""
    tl = sorted(((float(e["t_s"]), str(e["mode"])) for e in (h.get("mode_timeline") or [])), key=lambda e: e[0])
    return [e[0] for e in tl], [e[1] for e in tl]


def _hybrid_trajectory(ax, h, t, xs, ys, colours) -> None:
    """The trajectory in segments, each in the colour of the supervisor mode in force."""
    times, modes = _timeline(h)
    t = np.asarray(t, float)
    if not times or not len(t):
        ax.plot(xs, ys, color="tab:blue", lw=1.5, label="trajectory", zorder=2)
        return
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    idx = np.clip(np.searchsorted(np.asarray(times), t, side="right") - 1, 0, len(modes) - 1)
    cuts = [0] + [int(i) for i in np.flatnonzero(np.diff(idx)) + 1] + [len(t)]
    labelled = set()
    for a, b in zip(cuts[:-1], cuts[1:]):
        mode = modes[idx[a]]
        c = _mode_colour(mode, colours)
        hi = min(b + 1, len(t))                 # joined to the next segment's first sample
        ax.plot(xs[a:hi], ys[a:hi], color=c, lw=1.8, zorder=2,
                label=None if mode in labelled else f"trajectory: {mode}")
        labelled.add(mode)
        if a > 0:                                  # where the mode was entered
            ax.scatter([xs[a]], [ys[a]], s=28, marker="o", color=c, edgecolor="k", linewidths=0.5, zorder=5)


def _wedge_sweeps(sweeps, times, modes) -> tuple:
    """The sweeps to draw: (even, changes), ``even`` at most MAX_WEDGES indices evenly over the
    run, ``changes`` {index: mode entered} for the sweep at or just before each supervisor mode
    change after the start (the returns the change was made on)."""
    n = len(sweeps)
    if not n:
        return [], {}
    st = np.asarray([float(s["t_s"]) for s in sweeps])
    changes: dict = {}
    for tc, m in list(zip(times, modes))[1:]:
        i = int(np.searchsorted(st, tc + 1e-9, side="right") - 1)
        if i >= 0:
            changes.setdefault(i, m)
    even = [int(i) for i in np.unique(np.linspace(0, n - 1, min(n, MAX_WEDGES)).round().astype(int))]
    # an even one that would sit next to a mode-change one adds nothing
    even = [i for i in even if all(abs(i - j) > 1 for j in changes)]
    return even, changes


def _hybrid_layers(ax, plt, h, scenario, times, modes, colours) -> None:
    """Area, sensor cones, contours, masked shapes and crossover points on the trajectory axes."""
    from matplotlib.colors import to_rgba
    from matplotlib.patches import Rectangle, Wedge
    area = getattr(scenario, "area", None)
    if area is not None:
        x0, x1, y0, y1 = map(float, area)
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ls="--", lw=1.0, ec="0.35",
                               label="operating area", zorder=1))
    contours = [np.asarray(c, float).reshape(-1, 2) for c in (h.get("contours") or [])]
    for j, c in enumerate(contours):
        if len(c):
            ax.plot(c[:, 0], c[:, 1], ls="none", marker=".", ms=2.5, color="tab:brown", zorder=4,
                    label="contours (end)" if j == 0 else None)
    lab_c = lab_ch = True
    for sh in h.get("shapes") or []:
        cx, cy, cr = map(float, sh.get("circle") or (math.nan,) * 3)
        if sh.get("kind") == "chain":
            pts = sh.get("points")
            if pts is not None:
                chains = [np.asarray(pts, float).reshape(-1, 2)]
            else:                                  # the contours the chain's enclosing circle holds
                chains = [c for c in contours if len(c) and
                          np.all(np.hypot(c[:, 0] - cx, c[:, 1] - cy) <= cr + 1e-6)]
            for c in chains:
                ax.plot(c[:, 0], c[:, 1], color="tab:brown", lw=1.6, zorder=4,
                        label="masked chain" if lab_ch else None)
                lab_ch = False
        elif math.isfinite(cr):
            ax.add_patch(plt.Circle((cx, cy), cr, fill=False, ls="--", lw=1.0, ec="tab:brown", zorder=4,
                                    label="masked circle" if lab_c else None))
            lab_c = False
    cross = list(h.get("crossovers") or [])
    if cross:
        ax.scatter([float(c["x"]) for c in cross], [float(c["y"]) for c in cross], marker="X", s=70,
                   color=MODE_COLOURS["collision_avoidance"], edgecolor="k", linewidths=0.5, zorder=6,
                   label="crossover point chosen")
        for c in cross:
            ax.annotate(f"t={float(c['t_s']):.1f} s" + (f" ({c['kind']})" if c.get("kind") else ""),
                        (float(c["x"]), float(c["y"])), textcoords="offset points", xytext=(6, -11), fontsize=7,
                        color=MODE_COLOURS["collision_avoidance"], zorder=6,
                        bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.75))
    ax.autoscale_view()
    xlim, ylim = ax.get_xlim(), ax.get_ylim()      # the wedges reach far: keep the view on the rest
    sensor = h.get("sensor") or {}
    sweeps = list(h.get("sweeps") or [])
    if sweeps and sensor.get("max_range_m") and sensor.get("aperture_deg") is not None:
        r, ap = float(sensor["max_range_m"]), float(sensor["aperture_deg"])
        even, changes = _wedge_sweeps(sweeps, times, modes)
        named = min(changes) if changes else min(even)   # the legend's swatch: an edged one when there is one
        for i in sorted(set(even) | set(changes)):
            s = sweeps[i]
            hd = math.degrees(float(s["psi"]))
            at_change = i in changes
            c = _mode_colour(changes[i], colours) if at_change else "tab:cyan"
            ax.add_patch(Wedge((float(s["x"]), float(s["y"])), r, hd - ap, hd + ap,
                               fc=to_rgba(c, 0.07 if at_change else 0.035),
                               ec=to_rgba(c, 0.55) if at_change else "none", lw=0.8, zorder=0,
                               label=f"sensor cone ±{ap:g}°, {r:g} m ({len(sweeps)} sweeps"
                                     + ("; edged: at a mode change)" if changes else ")") if i == named else None))
    ax.set_xlim(xlim)
    ax.set_ylim(ylim)


def _mode_strip(a, h, t_end, colours) -> None:
    """Coloured spans of the supervisor modes over [0, t_end] and the final mode at the end."""
    times, modes = _timeline(h)
    t_end = max(float(t_end), times[-1] if times else 0.0)
    for i, (t0, m) in enumerate(zip(times, modes)):
        t1 = times[i + 1] if i + 1 < len(times) else t_end
        c = _mode_colour(m, colours)
        name = m.replace("_", " ")
        small = dict(fontsize=6.5, color=c, fontweight="bold", va="center", clip_on=False,
                     bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.7))
        if t1 <= t0:                               # entered at the very end (an abort): a bar, named left of it
            a.axvline(t0, color=c, lw=3)
            a.text(t0, 0.22, name + " ", ha="right", **small)
            continue
        a.axvspan(t0, t1, color=c, alpha=0.35, lw=0)
        frac = (t1 - t0) / max(t_end, 1e-9)        # of the strip's width (about 0.013 a character at 7 pt)
        fits = [n for n in (name, _MODE_SHORT.get(m, name)) if frac > 0.0135 * len(n) + 0.006]
        if fits:
            a.text(0.5 * (t0 + t1), 0.62, fits[0], ha="center", va="center", fontsize=7, color="k", clip_on=True)
        else:                                      # too short to hold its name: on the lower line
            a.text(t0, 0.22, _MODE_SHORT.get(m, name), ha="left", **small)
    fm = h.get("final_mode")
    a.text(1.0, 1.04, f"final mode: {fm}" if fm else "final mode: n/a", transform=a.transAxes, ha="right",
           va="bottom", fontsize=8, fontweight="bold")
    instant = bool(times) and times[-1] >= t_end   # a bar at the very end: keep it in view
    a.set_xlim(0.0, (1.01 if instant else 1.0) * t_end if t_end > 0 else 1.0)
    a.set_ylim(0, 1)
    a.set_yticks([])
    a.set_ylabel("mode", fontsize=8)


def plot_mission(path, result, tables, scenario, title: str = "") -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vel = _velocity_names(result, tables)
    ctrls = _controls(result)
    dep = getattr(result, "depth", None)          # the depth channel: depth and pitch rows, stern limits
    if dep:
        vel = [v for v in vel if v not in ("z", "theta", "w", "q", "depth_target")]
    rows = max(1, len(vel) + len(ctrls) + (2 if dep else 0))
    h = getattr(result, "hybrid", None)
    colours: dict = {}
    if h is None:
        fig = plt.figure(figsize=(14, max(6.0, 1.9 * rows)), dpi=110)
        gs = fig.add_gridspec(rows, 2, width_ratios=[1.35, 1.0])
    else:                                          # a thin strip of the supervisor modes under the time plots
        fig = plt.figure(figsize=(14, max(7.0, 1.9 * rows + 1.0)), dpi=110)
        gs = fig.add_gridspec(rows + 1, 2, width_ratios=[1.35, 1.0], height_ratios=[1.0] * rows + [0.28])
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
    if h is None:
        ax.plot(xs, ys, color="tab:blue", lw=1.5, label="trajectory", zorder=2)
    else:
        _hybrid_trajectory(ax, h, log["t"], xs, ys, colours)
    for i, o in enumerate(scenario.obstacles):
        ax.add_patch(plt.Circle((o.x, o.y), o.radius, color="tab:red", alpha=0.35,
                                label="obstacles (true, unmapped)" if h is not None and i == 0 else None))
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
    if h is not None:
        times, modes = _timeline(h)
        _hybrid_layers(ax, plt, h, scenario, times, modes, colours)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    status = "reached" if result.reached else "NOT reached"
    extra = f", waypoints {result.waypoints_reached}/{result.n_waypoints}" if getattr(result, "n_waypoints", 1) > 1 else ""
    ax.set_title(title or f"{scenario.name}: {status} in {result.sim_time_s:.1f} s{extra}, "
                 f"cost {result.realized_cost:.2f} (V predicted " + (f"{result.predicted_cost:.2f}" if math.isfinite(result.predicted_cost) else "n/a: a target beyond the table") + ")"
                 + ("" if h is None else f"\nhybrid: final mode {h.get('final_mode') or 'n/a'}"
                    + ("" if h.get("safety_distance_m") is None else f", d_s = {float(h['safety_distance_m']):g} m")
                    + f", {len(h.get('transitions') or [])} transitions"), fontsize=9)
    if h is None:
        ax.legend(loc="best", fontsize=7)
    else:                                          # many entries: under the axes, clear of the data
        from matplotlib.transforms import offset_copy
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=3, fontsize=7, frameon=False,
                  bbox_transform=offset_copy(ax.transAxes, fig=fig, y=-30, units="points"))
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
    if dep:
        a = fig.add_subplot(gs[row, 1], sharex=first)
        first = first or a
        a.plot(t, log["z"], color="tab:blue", lw=1.1, label="depth")
        zt = np.asarray(log["depth_target"], float)
        a.step(t, zt, where="post", color="tab:orange", lw=0.9, label="target")
        b = float(dep["hold_band_m"])
        a.fill_between(t, zt - b, zt + b, step="post", color="tab:orange", alpha=0.15, label=f"±{b:g} m")
        lo_b, hi_b = dep.get("depth_band_m", [None, None])
        zlo, zhi = float(np.nanmin(log["z"])), float(np.nanmax(log["z"]))
        for v in (lo_b, hi_b):           # the absolute band, where it is within reach of the plot
            if v is not None and zlo - 5.0 <= v <= zhi + 5.0:
                a.axhline(v, color="tab:red", ls="--", lw=0.8)
        a.invert_yaxis()
        a.set_ylabel("z [m, down]", fontsize=8)
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=7)
        row += 1
        a = fig.add_subplot(gs[row, 1], sharex=first)
        a.plot(t, log["theta"], color="tab:blue", lw=1)
        for v in (-dep["pitch_max_rad"], dep["pitch_max_rad"]):
            a.axhline(v, color="tab:red", ls="--", lw=0.8)
        a.set_ylim(-1.15 * dep["pitch_max_rad"], 1.15 * dep["pitch_max_rad"])
        a.set_ylabel("theta [rad]", fontsize=8)
        a.grid(alpha=0.3)
        row += 1
    lo = list(getattr(result, "control_lower", []) or [])
    hi = list(getattr(result, "control_upper", []) or [])
    if dep:
        lo, hi = lo + [-dep["stern_max_rad"]], hi + [dep["stern_max_rad"]]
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
    if h is not None:
        a = fig.add_subplot(gs[rows, 1], sharex=first)
        _mode_strip(a, h, max([float(result.sim_time_s)] + [float(v) for v in t[-1:]]), colours)
        a.set_xlabel("t [s]")
    elif first is not None:
        fig.axes[-1].set_xlabel("t [s]")
    sat = getattr(result, "saturated_samples", None)
    if sat is not None and first is not None:
        first.set_title(f"saturated {sat}/{result.samples} samples, limit violations {result.limit_violations}",
                        fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
