"""Conventional MPC vs AS-MPC on one formation scenario (issue 13 item 6, ``formation-compare``).

Both fly the same scenario (reference, slots, graph), the same comms situation and channel
faults, and the same noise draws (run r of both draws from Generator([seed, r]), the channel
from Generator([seed, r, 1])): the conventional MPC is :func:`asmpc.baselines.experiment.run_formation`
(OSQP every T), AS-MPC is :func:`asmpc.formation.run_asmpc_formation` (a Controller.step every
replan period). Step time: the conventional MPC's ``FormationMpc.solve`` (q update + OSQP solve)
per vehicle per step, AS-MPC's ``Controller.step`` per decision, both wall time in this process;
per second of mission: steps per second × the p50 step.

The default scenario is the Table 4.2 one slowed to the unicycle's speeds
(:func:`compare_scenario`): centre speed 0.5 m/s (not 1), period and duration 18 s (not 9),
amplitude 1.5 m, lateral distance 1 m.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from asmpc.baselines.experiment import CommsConfig, run_formation, situation_comms
from asmpc.baselines.scenario import FormationScenario
from asmpc.formation.asmpc_formation import SIM_BUDGET_US, AsmpcFormationConfig, check_reference_feasible, run_asmpc_formation

FM_FACTOR = 2.0          # must show: AS-MPC's FM within 2× of the conventional MPC's
SPEEDUP = 10.0           # ... at ≥ 10× lower per-step compute (p50)


def lauv_scenario(**kw) -> FormationScenario:
    """Two LAUVs side by side at the LAUV's scale: centre speed 1.3 m/s (the LAUV holds 0.92–1.83
    m/s), a sinusoid of amplitude 10 m and period 120 s (slot turn rates ≤ 0.021 rad/s), slots
    (0, ±5) m (10 m apart), 120 s; the Ch. 4 noise, sensor and clock otherwise. ``kw`` overrides."""
    from asmpc.baselines.scenario import Vehicle
    base = dict(vehicles=(Vehicle("auv1", (0.0, 5.0)), Vehicle("auv2", (0.0, -5.0))), speed_mps=1.3,
                amplitude_m=10.0, period_s=120.0, duration_s=120.0)
    base.update(kw)
    return FormationScenario(**base)


#: the AS-MPC formation knobs for the LAUV (docs/formations.md, "LAUV formations"): the unicycle's
#: weights (5, 20 s/m²) and 4 s lead make the LAUV loop (its yaw lags ~45 s; a greedy pull on
#: the end point after Δ = 3 s turns it too hard), so V leads more: a target 8 s further on and
#: weights 2, 2; decided every 0.5 s; two LAUVs closer than 2 m collide. Chosen on seed 0,
#: runs 0–1 among weights {(5, 20), (5, 5), (2, 8), (2, 2), (1, 1)}, lead {4, 8, 12} s, replan
#: {0.5, 1} s, and checked on seed 1.
LAUV_FORMATION = AsmpcFormationConfig(replan_s=0.5, lead_s=8.0, track_weight=2.0, formation_weight=2.0,
                                      collision_m=2.0)


def compare_scenario(**kw) -> FormationScenario:
    """The 2-vehicle side-by-side scenario of Table 4.2, slowed down to fit a unicycle's
    0.2–1.0 m/s (module doc); ``kw`` overrides fields."""
    base = dict(speed_mps=0.5, period_s=18.0, duration_s=18.0)
    base.update(kw)
    return FormationScenario(**base)


def _dist(xs) -> dict:
    a = np.asarray(xs, float)
    return {"mean": float(a.mean()), "median": float(np.median(a)), "min": float(a.min()), "max": float(a.max()),
            "std": float(a.std())}


def _summary(runs: list[dict], step_us: list[float], steps_per_s: float) -> dict:
    out = {k: float(np.mean([r[k] for r in runs])) for k in ("TM", "FM", "CM")}
    su = np.asarray(step_us, float)
    out["step_us_p50"] = float(np.percentile(su, 50))
    out["step_us_p99"] = float(np.percentile(su, 99))
    out["steps"] = int(su.size)
    out["steps_per_mission_s"] = float(steps_per_s)
    out["compute_us_per_mission_s_p50"] = float(steps_per_s * out["step_us_p50"])
    out["per_run"] = {k: [float(r[k]) for r in runs] for k in ("TM", "FM", "CM")}
    out["FM_distribution"] = _dist(out["per_run"]["FM"])
    out["TM_distribution"] = _dist(out["per_run"]["TM"])
    return out


def formation_compare(sc: FormationScenario, tables, comms: CommsConfig | str = "comms_on",
                      noise_mean: float = 0.0, noise_var: float = 0.02, seed: int = 0, runs: int = 10,
                      cfg: AsmpcFormationConfig | None = None, formulation: str = "condensed") -> dict:
    """Both controllers on ``runs`` seeded runs; {"conventional": {...}, "asmpc": {...},
    "comparison": {...}} (module doc; docs/formations.md for the fields)."""
    cfg = cfg or AsmpcFormationConfig()
    situation = comms if isinstance(comms, str) else None
    cc = situation_comms(comms) if isinstance(comms, str) else comms
    feas = check_reference_feasible(sc, tables)
    nv = len(sc.vehicles)
    conv_runs, conv_us = [], []
    for r in range(runs):
        res = run_formation(sc, cc, noise_mean, noise_var, seed, r, formulation, timings=True)
        conv_us += res.pop("step_us")
        conv_runs.append(res)
    from asmpc.online import Controller
    ctls = [Controller(tables, budget_us=SIM_BUDGET_US) for _ in range(nv)]
    as_runs, as_us = [], []
    for r in range(runs):
        res = run_asmpc_formation(sc, cc, noise_mean, noise_var, seed, r, tables=tables, cfg=cfg, controllers=ctls)
        as_us += res.pop("step_us")
        as_runs.append(res)
    conv = _summary(conv_runs, conv_us, nv / sc.T_s)
    conv["CM_units"] = "u of the τ-model: a velocity set-point [m/s], so CM is in m/s·√s"
    conv["qp_failures"] = int(sum(r["qp_failures"] for r in conv_runs))
    conv["steps_note"] = f"one OSQP solve per vehicle every T = {sc.T_s:g} s"
    asm = _summary(as_runs, as_us, sum(r["decisions"] for r in as_runs) / (runs * sc.duration_s))
    for k in [k for k in as_runs[0] if k.startswith("CM_")]:
        asm[k] = float(np.mean([r[k] for r in as_runs]))
    names = tuple(getattr(tables, "control_names", ("turn_rate", "speed")))
    asm["CM_units"] = (f"CM: the {tables.model_name}'s controls ({', '.join(names)}) in the baseline's formula "
                       "(mixed units, not comparable 1:1); CM_velocity: the world velocity flown [m/s·√s] "
                       "(unicycle: commanded; AUV: its surge)")
    asm["collision_m"] = cfg.collision_m
    asm["replan_s"] = as_runs[0]["replan_s"]
    asm["steps_note"] = f"one Controller.step per vehicle every {asm['replan_s']:g} s"
    asm["fallbacks"] = int(sum(r["fallbacks"] for r in as_runs))
    st: dict = {}
    for r in as_runs:
        for k, v in r["statuses"].items():
            st[k] = st.get(k, 0) + v
    asm["statuses"] = st
    asm["min_separation_m"] = float(min(r["min_separation_m"] for r in as_runs))
    asm["vehicle_collisions"] = int(sum(r["vehicle_collisions"] for r in as_runs))
    asm["obstacle_collisions"] = int(sum(r["obstacle_collisions"] for r in as_runs))
    asm["weights"] = {"track_weight": cfg.track_weight, "formation_weight": cfg.formation_weight,
                      "lead_s": cfg.lead_s}
    ratios = [a["FM"] / max(c["FM"], 1e-12) for a, c in zip(as_runs, conv_runs)]
    fm_ratio = asm["FM"] / max(conv["FM"], 1e-12)
    step_speedup = conv["step_us_p50"] / asm["step_us_p50"]
    mission_speedup = conv["compute_us_per_mission_s_p50"] / asm["compute_us_per_mission_s_p50"]
    comparison = {
        "FM_ratio_of_means": float(fm_ratio), "FM_ratio_per_run": [float(x) for x in ratios],
        "FM_ratio_distribution": _dist(ratios), "runs_FM_within_2x": int(sum(x <= FM_FACTOR for x in ratios)),
        "step_p50_speedup": float(step_speedup), "mission_s_compute_speedup": float(mission_speedup),
        "must_show": {"FM_within_2x": bool(fm_ratio <= FM_FACTOR),
                      "step_p50_10x_lower": bool(step_speedup >= SPEEDUP),
                      "holds": bool(fm_ratio <= FM_FACTOR and step_speedup >= SPEEDUP)},
    }
    meta = {"situation": situation, "comms": dataclasses.asdict(cc), "noise_mean": noise_mean,
            "noise_var": noise_var, "seed": seed, "runs": runs,
            "scenario": {"speed_mps": sc.speed_mps, "amplitude_m": sc.amplitude_m, "period_s": sc.period_s,
                         "duration_s": sc.duration_s, "T_s": sc.T_s,
                         "vehicles": [{"id": v.id, "slot": list(v.slot)} for v in sc.vehicles],
                         "edges": [list(e) for e in sc.edges], **feas}}
    return {**meta, "conventional": conv, "asmpc": asm, "comparison": comparison}
