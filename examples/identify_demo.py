"""The identification round trip (issue 12, item 4; ``make identify-demo``; docs/identification.md).

From logs to a flying vehicle, with the repo's LAUV as the "real" vehicle:

1. **Logs.** Two synthetic logs of the LAUV plant (examples/lauv.toml's model: surge
   u' = α_u u|u| + β_u n|n|, yaw r' = α_r r + β_r u|u| δ_r, Table C.3's values), each driven by
   an excitation plan of ``asmpc-identify plan`` (:mod:`asmpc.ident.plan`, written as CSV):
   surge, the propeller toggling between its bounds 1.75 and 3.5 V every T_f = 2 τ_u = 20 s
   (τ_u = 10 s, the thesis's; the model's is 9.98 s at the mid propeller) with the rudder at 0;
   yaw, the rudder toggling between ±0.05 rad every T_f = 2 τ_r = 90.9 s (τ_r = 1/|α_r|) at a
   constant mid propeller (2.625 V). Each plan's default length: 20 T_f (400 s, 1818 s).
   :func:`asmpc.ident.synthetic.lauv_log` integrates them (RK4, 100 Hz), samples at 10 Hz and
   adds white sensor noise (:data:`asmpc.ident.synthetic.SENSOR_NOISE`): 1 cm/s on u, 0.07°/s
   on r, 0.5° on ψ and on the logged rudder, 0.5 m on x and y, 1 % of its range on the logged
   propeller. The logs' inputs are checked to be the plans' schedules, sample for sample.
2. **Identification** with ``asmpc-identify --method ls``: ``--mode surge`` and ``--mode yaw
   --yaw-form lauv``, the first half identifying, the second validating (J).
3. **Config**: build/identify_demo/lauv_identified.toml is examples/lauv.toml with the four
   identified coefficients taken out of ``[model.parameters]`` (it overrides the files) and
   ``model.parameters_file = ["surge.toml", "yaw.toml"]``.
4. **Tables**: ``asmpc-build`` of it (reused when its canonical config hash matches; --rebuild),
   and build/lauv.h5 of examples/lauv.toml (built when missing or built from another config).
5. **Flight** of examples/lauv_transit_current.toml (5 waypoints, 234 m, a 0.2 m/s
   Gauss–Markov current) with both tables on the TRUE plant: ``asmpc-run`` flies the vehicle
   config's model, so both fly ``asmpc-run examples/lauv.toml``, the identified tables with
   ``--tables build/identify_demo/lauv_identified.h5 --allow-config-mismatch`` (the controller
   plans with the identified model's clouds and value function, the plant is the true LAUV).
6. **Targets** (issue 12): every identified parameter within 5 % of the truth; the identified
   build reaches every waypoint, with realized time within 10 % of the true-parameter build's.
   Exit 0 if all are met, 1 if one is missed (printed), 2 if a step itself fails.

Usage: ``python examples/identify_demo.py [--out DIR] [--scenario MISSION.toml] [--seed K]
[--rebuild]``; a summary JSON is written to DIR/summary.json.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TRUE_CONFIG = ROOT / "examples" / "lauv.toml"
TRUE_TABLES = ROOT / "build" / "lauv.h5"
SCENARIO = ROOT / "examples" / "lauv_transit_current.toml"
OUT = ROOT / "build" / "identify_demo"
PARAMS = ("alpha_u", "beta_u", "alpha_r", "beta_r")
TAU_U_S = 10.0                      # the thesis's τ_u (§C.3)
RUDDER_RANGE = (-0.05, 0.05)        # rad: a steady turn of ~0.5 rad/s at 1.4 m/s, inside the tables' |r| <= 0.6
PARAM_TOL, TIME_TOL = 0.05, 0.10    # the targets


class StepError(RuntimeError):
    """A step of the round trip failed (a tool exited with an error): exit 2."""


def _tool(*args, check_codes=(0,)):
    """Run ``python -m asmpc ARGS`` (the installed tools, whatever the PATH); returns the process."""
    cmd = [sys.executable, "-m", "asmpc", *map(str, args)]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if p.returncode not in check_codes:
        raise StepError(f"{' '.join(cmd[2:])} exited {p.returncode}: {p.stderr.strip() or p.stdout.strip()}")
    return p


def true_model(config=TRUE_CONFIG):
    from asmpc.config import load_vehicle_config
    return load_vehicle_config(config).model


def make_plans(model):
    """The surge and yaw excitation plans (asmpc-identify plan) for ``model``'s actuators."""
    from asmpc.ident.plan import excitation_plan
    lo, hi = model.control_bounds()
    surge = excitation_plan("surge", TAU_U_S, float(lo[0]), float(hi[0]))
    yaw = excitation_plan("yaw", round(1.0 / abs(model.alpha_r), 2), *RUDDER_RANGE)
    return surge, yaw


def synthesise(out: Path, model, seed: int = 1) -> dict:
    """Step 1: the plans (CSV) and the two logs (CSV) under ``out``; returns their paths and the plans."""
    from asmpc.ident import synthetic
    out.mkdir(parents=True, exist_ok=True)
    truth = {k: getattr(model, k) for k in PARAMS}
    ps, py = make_plans(model)
    n_mid = 0.5 * (ps.lo + ps.hi)
    surge = synthetic.lauv_log(ps.duration_s, params=truth, n_range=(ps.lo, ps.hi), rudder_range=(0.0, 0.0),
                               tf_u_s=(ps.toggle_s, ps.toggle_s), seed=seed)
    yaw = synthetic.lauv_log(py.duration_s, params=truth, n_range=(n_mid, n_mid), rudder_range=(py.lo, py.hi),
                             tf_r_s=(py.toggle_s, py.toggle_s), seed=seed + 1000)
    # the logs apply exactly the planned schedules (the noise-free inputs, sample for sample)
    for plan, log, col in ((ps, surge, "n"), (py, yaw, "delta_r")):
        if not np.array_equal(synthetic.hold(plan.schedule, log.t), log.truth[col]):
            raise StepError(f"the synthetic {plan.mode} log does not follow its plan's {col} schedule")
    return {"truth": truth, "plans": {"surge": ps, "yaw": py}, "n_mid": n_mid,
            "plan_csv": {"surge": ps.write_csv(out / "plan_surge.csv"), "yaw": py.write_csv(out / "plan_yaw.csv")},
            "logs": {"surge": surge.write_csv(out / "log_surge.csv"), "yaw": yaw.write_csv(out / "log_yaw.csv")}}


def identify_logs(out: Path, logs: dict) -> dict:
    """Step 2: asmpc-identify (least squares) on both logs -> out/surge.toml, out/yaw.toml; returns
    {mode: the tool's JSON result}."""
    res = {}
    for mode, extra in (("surge", []), ("yaw", ["--yaw-form", "lauv"])):
        p = _tool("identify", logs[mode], "--mode", mode, *extra, "--method", "ls", "-o", out / f"{mode}.toml",
                  "--json")
        res[mode] = json.loads(p.stdout)
    return res


def write_config(out: Path, files=("surge.toml", "yaw.toml"), base=TRUE_CONFIG) -> Path:
    """Step 3: ``base`` with its identified coefficients moved to ``model.parameters_file`` (the files
    relative to the written config, so in ``out``); returns the config's path."""
    text = Path(base).read_text()
    text, n = re.subn(rf"^({'|'.join(PARAMS)})\s*=.*\n", "", text, flags=re.M)
    if n != len(PARAMS):
        raise StepError(f"{base}: expected one line for each of {', '.join(PARAMS)} in [model.parameters]")
    listed = ", ".join(json.dumps(f) for f in files)
    text, n = re.subn(r'^(name = "lauv".*\n)', rf"\1parameters_file = [{listed}]   # identified by asmpc-identify\n",
                      text, count=1, flags=re.M)
    if n != 1:
        raise StepError(f'{base}: expected name = "lauv" in [model]')
    head = (f"# Written by examples/identify_demo.py: {Path(base).name} with alpha_u, beta_u, alpha_r, beta_r\n"
            f"# identified from synthetic logs (model.parameters_file; docs/identification.md, \"Round trip\").\n")
    path = out / "lauv_identified.toml"
    path.write_text(head + text)
    return path


def _stored_hash(tables):
    try:
        from asmpc.online import load_tables
        return load_tables(tables).attrs["/"].get("config_canonical_sha256")
    except Exception:                  # missing or unreadable: (re)build
        return None


def ensure_tables(config: Path, tables: Path, rebuild: bool = False) -> str:
    """Step 4: build ``config`` into ``tables`` unless they were built from the same (canonical) config."""
    from asmpc.config import load_vehicle_config
    want = load_vehicle_config(config).canonical_sha256
    if not rebuild and tables.exists() and _stored_hash(tables) == want:
        return "reused"
    tables.parent.mkdir(parents=True, exist_ok=True)
    print(f"building {tables} from {config} (asmpc-build; a minute or more) ...", flush=True)
    _tool("build", config, "-o", tables, "--quiet")
    return "built"


def fly(tables: Path, scenario: Path, mismatch: bool) -> dict:
    """Step 5: asmpc-run examples/lauv.toml (the true plant) with ``tables``; the JSON result."""
    args = ["run", TRUE_CONFIG, "--scenario", scenario, "--tables", tables, "--json"]
    if mismatch:
        args.append("--allow-config-mismatch")
    p = _tool(*args, check_codes=(0, 1))
    d = json.loads(p.stdout)
    d["exit_code"] = p.returncode
    d["stderr"] = [ln for ln in p.stderr.splitlines() if ln.strip()]
    return d


def _rel(a, b) -> float:
    return a / b - 1.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=OUT, help="output folder (default build/identify_demo)")
    ap.add_argument("--scenario", type=Path, default=SCENARIO, help="transit mission (default "
                                                                     "examples/lauv_transit_current.toml)")
    ap.add_argument("--true-tables", type=Path, default=TRUE_TABLES, help="true-parameter tables (build/lauv.h5)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the synthetic logs (noise)")
    ap.add_argument("--rebuild", action="store_true", help="rebuild the identified tables even if up to date")
    a = ap.parse_args(argv)
    out = a.out
    try:
        model = true_model()
        syn = synthesise(out, model, a.seed)
        ident = identify_logs(out, syn["logs"])
        config = write_config(out)
        from asmpc.config import load_vehicle_config
        got = load_vehicle_config(config).model
        identified = {**ident["surge"]["parameters"], **ident["yaw"]["parameters"]}
        for k in PARAMS:
            if getattr(got, k) != identified[k]:
                raise StepError(f"{config}: model.{k} = {getattr(got, k)!r}, not the identified {identified[k]!r}")
        built = {"true": ensure_tables(TRUE_CONFIG, a.true_tables),
                 "identified": ensure_tables(config, out / "lauv_identified.h5", a.rebuild)}
        runs = {"true": fly(a.true_tables, a.scenario, False),
                "identified": fly(out / "lauv_identified.h5", a.scenario, True)}
    except StepError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    truth, ps, py = syn["truth"], syn["plans"]["surge"], syn["plans"]["yaw"]
    rel = {k: _rel(identified[k], truth[k]) for k in PARAMS}
    rt, ri = runs["true"], runs["identified"]
    ratio = ri["sim_time_s"] / rt["sim_time_s"] if rt["sim_time_s"] else float("nan")

    def rel_path(p):
        try:
            return str(Path(p).resolve().relative_to(ROOT))
        except ValueError:
            return str(p)

    print("Identification round trip (issue 12): synthetic LAUV logs -> asmpc-identify -> vehicle config -> "
          "asmpc-build -> asmpc-run on the true plant")
    print(f"plans: surge propeller {ps.lo:g}/{ps.hi:g} V every T_f = {ps.toggle_s:g} s ({ps.toggle_factor:g} tau, "
          f"tau_u = {ps.tau_s:g} s), {ps.duration_s:g} s, rudder 0; yaw rudder {py.lo:g}/{py.hi:g} rad every "
          f"T_f = {py.toggle_s:g} s ({py.toggle_factor:g} tau, tau_r = {py.tau_s:g} s), {py.duration_s:g} s, "
          f"propeller {syn['n_mid']:g} V")
    print("logs: RK4 at 100 Hz, sampled at 10 Hz; white sensor noise u 1 cm/s, r 0.07 deg/s, psi 0.5 deg, x/y 0.5 m, "
          f"rudder 0.5 deg, propeller 1 % of its range; seed {a.seed}")
    print(f"{'parameter':<10} {'true':>11} {'identified':>13} {'rel. error':>11}")
    for k in PARAMS:
        print(f"{k:<10} {truth[k]:>11.6g} {identified[k]:>13.6g} {100 * rel[k]:>+10.3f}%")
    print(f"J (validation half, free run): surge u {ident['surge']['J']:.4f}, yaw r {ident['yaw']['J']:.4f}")
    print(f"config: {rel_path(config)} (model.parameters_file = surge.toml, yaw.toml); tables: true "
          f"{rel_path(a.true_tables)} ({built['true']}), identified {rel_path(out / 'lauv_identified.h5')} "
          f"({built['identified']})")
    print(f"mission: {rel_path(a.scenario)}; plant: the model of examples/lauv.toml (true parameters) for both")
    print(f"{'build':<11} {'waypoints':>9} {'realized time':>14} {'collisions':>10} {'exit':>5}")
    for name, r in runs.items():
        print(f"{name:<11} {r['waypoints_reached']:>4}/{r['n_waypoints']:<4} {r['sim_time_s']:>12.2f} s "
              f"{r['collisions']:>10} {r['exit_code']:>5}")
    same = rt["leg_times_s"] == ri["leg_times_s"] and rt["final_position_error_m"] == ri["final_position_error_m"]
    print(f"realized time identified / true: {ratio:.4f} ({100 * (ratio - 1):+.2f} %)" +
          ("; the same flight to the sample (equal leg times and final error: the identified tables chose the "
           "same control sequences)" if same else ""))
    missed = [f"{k} off by {100 * rel[k]:+.2f} % (target within {100 * PARAM_TOL:g} %)"
              for k in PARAMS if not abs(rel[k]) <= PARAM_TOL]
    for name, r in runs.items():
        if not (r["reached"] and r["waypoints_reached"] == r["n_waypoints"] and not r["collisions"]):
            missed.append(f"the {name} build reached {r['waypoints_reached']}/{r['n_waypoints']} waypoints with "
                          f"{r['collisions']} collision(s)")
    if not abs(ratio - 1) <= TIME_TOL:
        missed.append(f"realized time ratio {ratio:.4f} (target within {100 * TIME_TOL:g} % of the true build)")
    summary = {"truth": truth, "identified": identified, "relative_error": rel,
               "J": {"surge": ident["surge"]["J"], "yaw": ident["yaw"]["J"]},
               "plans": {"surge": ps.as_dict(), "yaw": py.as_dict()}, "seed": a.seed, "scenario": rel_path(a.scenario),
               "config": rel_path(config), "tables": {"true": rel_path(a.true_tables),
                                                      "identified": rel_path(out / "lauv_identified.h5")},
               "runs": {n: {k: r.get(k) for k in ("reached", "waypoints_reached", "n_waypoints", "sim_time_s",
                                                  "collisions", "realized_cost", "leg_times_s", "exit_code")}
                        for n, r in runs.items()},
               "time_ratio": ratio, "same_flight": same, "targets_met": not missed, "missed": missed}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if missed:
        print("TARGETS MISSED: " + "; ".join(missed))
        return 1
    print(f"targets met: parameters within {100 * PARAM_TOL:g} %, every waypoint reached, realized time within "
          f"{100 * TIME_TOL:g} % of the true-parameter build")
    return 0


if __name__ == "__main__":
    sys.exit(main())
