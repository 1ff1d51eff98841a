"""PNG plot of a mission: trajectory, the attainable cloud at each step, chosen points,
target and obstacles (like the thesis's Fig. 5.8)."""

from __future__ import annotations

import math



def plot_mission(path, result, tables, scenario, title: str = "") -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 6), dpi=120)
    pts = tables.cloud_points
    for k, rec in enumerate(result.records):
        s = rec.sampled_state
        c, sn = math.cos(s[2]), math.sin(s[2])
        wx = s[0] + c * pts[:, 0] - sn * pts[:, 1]
        wy = s[1] + sn * pts[:, 0] + c * pts[:, 1]
        ax.scatter(wx, wy, s=1, color="0.75", label="attainable cloud" if k == 0 else None, zorder=1)
        if rec.index >= 0:
            ax.scatter([rec.predicted_state[0]], [rec.predicted_state[1]], s=30, color="tab:green",
                       edgecolor="k", label="chosen point" if k == 0 else None, zorder=3)
    log = result.log
    ax.plot(log["x"], log["y"], color="tab:blue", lw=1.5, label="trajectory", zorder=2)
    for o in scenario.obstacles:
        ax.add_patch(plt.Circle((o.x, o.y), o.radius, color="tab:red", alpha=0.35))
    ct, st = math.cos(scenario.target[2]), math.sin(scenario.target[2])
    for cx, cy, r in tables.compiled_obstacles:     # compiled into V, in the target frame
        ax.add_patch(plt.Circle((scenario.target[0] + ct * cx - st * cy, scenario.target[1] + st * cx + ct * cy), r,
                                color="tab:purple", alpha=0.35))
    tx, ty, th = scenario.target
    ax.add_patch(plt.Circle((tx, ty), scenario.position_tolerance_m, fill=False, color="tab:orange"))
    ax.annotate("", xy=(tx + 0.8 * math.cos(th), ty + 0.8 * math.sin(th)), xytext=(tx, ty),
                arrowprops=dict(arrowstyle="->", color="tab:orange"))
    sx, sy, sth = scenario.start
    ax.annotate("", xy=(sx + 0.8 * math.cos(sth), sy + 0.8 * math.sin(sth)), xytext=(sx, sy),
                arrowprops=dict(arrowstyle="->", color="k"))
    ax.scatter([tx], [ty], marker="*", s=150, color="tab:orange", label="target", zorder=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    status = "reached" if result.reached else "NOT reached"
    ax.set_title(title or f"{scenario.name}: {status} in {result.sim_time_s:.1f} s, "
                 f"cost {result.realized_cost:.2f} (V predicted {result.predicted_cost:.2f})")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
