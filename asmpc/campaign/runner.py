"""Fly the runs of a campaign: in this process, a local process pool, or a dask.distributed
cluster (``--executor dask://HOST:PORT``; the optional ``campaign`` extra).

Every run is a pure function of (vehicle config, tables, campaign file, seed, index): a
worker loads those once (cached per process) and returns a plain dict, so the executors give
the same per-run results for the same seeds (only the measured step times differ).
"""

from __future__ import annotations

import math
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

_CACHE: dict = {}


def _setup(config_path, tables_path, campaign_path, controller_kwargs):
    key = (str(config_path), str(tables_path), str(campaign_path), tuple(sorted(controller_kwargs.items())))
    if key not in _CACHE:
        from asmpc.campaign.spec import load_campaign
        from asmpc.config import load_vehicle_config
        from asmpc.online import Controller, load_tables
        cfg = load_vehicle_config(config_path)
        ctl = Controller(load_tables(tables_path), **controller_kwargs)
        from asmpc.sim.hybrid import mode_controllers
        # the controllers of the table sets the tables' places bind, built once per worker
        sets = mode_controllers(ctl.tables, lambda t: Controller(t, **controller_kwargs))
        camp = load_campaign(campaign_path, len(cfg.model.state_names))
        _CACHE.clear()
        _CACHE[key] = (cfg, ctl, camp, sets)
    return _CACHE[key]


def dubins_time_s(model, start, target) -> float | None:
    """Time [s] of the Dubins path at full speed (ρ = max speed / max turn rate) for models with
    those parameters (the unicycle); None otherwise."""
    p = getattr(model, "parameters", None)
    p = (p() if callable(p) else p) or {}
    v, w = p.get("max_speed_mps"), p.get("max_turn_rate_radps")
    if not v or not w:
        return None
    from asmpc.campaign.dubins import dubins_length
    return dubins_length(start, target, v / w) / v


def fly_run(config_path, tables_path, campaign_path, seed: int, index: int, controller_kwargs=None,
            max_wall_s: float | None = None) -> dict:
    """Generate and fly run ``index``; returns its result as a plain dict (controller trouble
    is statused, never raised). ``max_wall_s``: the per-run wall-clock guard."""
    from asmpc.campaign.generate import make_run
    from asmpc.sim import run_mission
    cfg, ctl, camp, sets = _setup(config_path, tables_path, campaign_path, controller_kwargs or {})
    info: dict = {}
    sc, kind = make_run(camp, seed, index, ctl.obstacle_margin_m, info)
    res = run_mission(ctl, cfg.model, cfg.cost, sc, max_wall_s=max_wall_s, controllers=sets)
    one_leg = len(getattr(sc, "waypoints", ()) or ()) <= 1
    out = result_dict(index, kind, sc, res, dubins_time_s(cfg.model, sc.start, sc.target) if one_leg else None)
    out.setdefault("mode", getattr(ctl, "mode", "as"))
    out.update(passability_fields(sc, ctl.obstacle_margin_m))
    out.update(info)
    return out


def keep_distance_m(sc, margin: float) -> float:
    """The distance [m] a vehicle flying ``sc`` keeps from obstacles: the larger of the
    sensor's ``safety_distance_m`` (the margin when not given, as asmpc.sim.hybrid does) and
    the controller's obstacle ``margin``, plus, with a sensor, the growth of the sensed circles
    (``circle_pad_m`` + 3 ``noise_std_m``, asmpc/sim/hybrid.py): the vehicle keeps its margin from
    the obstacle as the sensor can know it, so a gap narrower than that is no passage for it."""
    sensor = getattr(sc, "sensor", None) or {}
    ds = sensor.get("safety_distance_m")
    pad = (float(sensor.get("circle_pad_m", 0.2)) + 3.0 * float(sensor.get("noise_std_m", 0.0))) if sensor else 0.0
    return max(float(margin if ds is None else ds), float(margin)) + pad


def passability_fields(sc, margin: float) -> dict:
    """Whether run ``sc``'s field has a passage (asmpc.campaign.passability): ``passable``
    (every leg, start → waypoints → target, connected at the keep distance ``keep_m`` inside
    the run's operating area, or the field's bounding box without one), ``passage_clearance_m``
    (the widest passage's clearance [m] over the legs' narrowest, to keep/20, capped at 3 ×
    keep; None without obstacles) and ``passability`` (why, from the first leg that fails:
    "connected", "no passage", "start blocked", "target blocked", ...)."""
    from asmpc.campaign.passability import check, passage_clearance
    keep = keep_distance_m(sc, margin)
    obs = [(o.x, o.y, o.radius) for o in sc.obstacles]
    out = {"keep_m": keep, "passable": True, "passage_clearance_m": None, "passability": "connected"}
    if not obs:
        return out
    area = getattr(sc, "area", None)
    wps = getattr(sc, "waypoints", ()) or ()
    legs, a = [], (float(sc.start[0]), float(sc.start[1]))
    for w in wps or ((sc.target[0], sc.target[1], sc.position_tolerance_m),):
        b = (float(w.x), float(w.y), float(w.tolerance_m)) if hasattr(w, "x") else tuple(map(float, w))
        legs.append((a, b[:2], b[2]))
        a = b[:2]
    res = keep / 10.0 if keep > 0 else None
    clear = math.inf
    for p, q, tol in legs:
        c = check(p, q, obs, keep, area, resolution_m=res, target_tolerance_m=tol)
        if out["passable"] and not c.passable:
            out["passable"], out["passability"] = False, c.reason
        clear = min(clear, passage_clearance(p, q, obs, area, tol_m=max(keep, 0.05) / 20.0, upper_m=3.0 * keep if
                                             keep > 0 else None, resolution_m=res, target_tolerance_m=tol))
    out["passage_clearance_m"] = float(clear) if math.isfinite(clear) else None
    return out


class RunError(RuntimeError):
    """Run ``index`` of a campaign could not be flown (its generation or its worker failed)."""

    def __init__(self, index: int, exc: BaseException):
        self.index = index
        super().__init__(f"run {index}: {exc}" if type(exc).__name__ in ("CampaignError", "ConfigError",
                                                                         "ArtifactError")
                         else f"run {index}: {type(exc).__name__}: {exc}")


def result_dict(index, kind, sc, res, dubins_s) -> dict:
    """The per-run record of a campaign (JSON-able; ``step_us`` kept for the percentiles)."""
    pred = res.predicted_cost
    ok_pred = pred is not None and math.isfinite(pred) and pred > 0 and res.steps > 0
    if res.steps == 0:
        dubins_s = None            # reached where it started: no ratio to speak of
    return {
        "index": int(index), "kind": kind, "reached": bool(res.reached), "collisions": int(res.collisions),
        "min_clearance_m": float(res.min_clearance_m) if math.isfinite(res.min_clearance_m) else None,
        "sim_time_s": float(res.sim_time_s), "predicted_cost": float(pred) if ok_pred else None,
        "realized_cost": float(res.realized_cost), "dubins_time_s": dubins_s,
        "time_ratio": (res.sim_time_s / dubins_s) if dubins_s else None,
        "time_over_value": (res.sim_time_s / pred) if ok_pred else None,
        "cost_ratio": (res.realized_cost / pred) if ok_pred else None,
        "steps": int(res.steps), "overruns": int(res.overruns), "statuses": dict(res.statuses),
        "margin_relaxed_steps": int(getattr(res, "margin_relaxed_steps", 0)),
        "obstacles": [[o.x, o.y, o.radius] for o in sc.obstacles],
        "start": list(sc.start), "target": list(sc.target),
        "noise": None if sc.noise is None else {"process_std": list(sc.noise.process_std),
                                                "sensor_std": list(sc.noise.sensor_std), "seed": sc.noise.seed},
        "final_position_error_m": float(res.final_position_error_m),
        "final_heading_error_rad": float(res.final_heading_error_rad),
        "step_us": [float(x) for x in res.step_us],
        "stop_reason": getattr(res, "stop_reason", "") or None,
        "waypoints_reached": int(getattr(res, "waypoints_reached", int(res.reached))),
        "n_waypoints": int(getattr(res, "n_waypoints", 1)),
        "leg_time_ratio": [None if r is None else float(r) for r in getattr(res, "leg_time_ratio", [])],
        "cross_track_p95_m": _p95(getattr(res, "cross_track_m", ())),
        "saturated_samples": int(getattr(res, "saturated_samples", 0)),
        "samples": int(getattr(res, "samples", 0)),
        "limit_violations": int(getattr(res, "limit_violations", 0)),
        "plant_parameter_scale": getattr(res, "plant_parameter_scale", None) or None,   # model-error runs
        "ras_corrections": int(getattr(res, "corrections", 0)),
        **_gamma_fields(res),
        **_hybrid_fields(res),
        **_depth_fields(res),
    }


def _depth_fields(res) -> dict:
    """The depth channel's outcome (``MissionResult.depth``; docs/depth.md): samples beyond its
    limits (a run that breaks them fails, as asmpc-run exits 1) and whether each leg's depth held."""
    d = getattr(res, "depth", None)
    if not d:
        return {"depth_limit_samples": 0, "depth_held": None}
    return {"depth_limit_samples": int(d["outside_depth_band_samples"]) + int(d["pitch_limit_exceeded_samples"]),
            "depth_held": bool(d["held"])}


def _hybrid_fields(res) -> dict:
    """The hybrid architecture's outcome (``MissionResult.hybrid``; None in every field without
    ``[sensor]`` automata): ``final_mode``, ``safety_distance_m``, the manager's ``sweep_us``
    and the automata's ``hybrid_us`` {p50, p99, p999, max} of the run, ``crossover_steps``,
    ``supervisor_places`` (the supervisor's places in order) and ``transitions`` (how many)."""
    h = getattr(res, "hybrid", None)
    if not isinstance(h, dict):
        return {"final_mode": None, "safety_distance_m": None, "sweep_us": None, "hybrid_us": None,
                "crossover_steps": None, "supervisor_places": None, "transitions": None}
    return {"final_mode": h.get("final_mode"), "safety_distance_m": float(h["safety_distance_m"]),
            "sweep_us": dict(h.get("sweep_us") or {}) or None, "hybrid_us": dict(h.get("hybrid_us") or {}) or None,
            "crossover_steps": int(h.get("crossover_steps", 0)),
            "supervisor_places": list((h.get("places") or {}).get("supervisor", [])),
            "transitions": len(h.get("transitions") or ())}


def _gamma_fields(res) -> dict:
    """RAS-MPC's γ as the run reports it: ``gamma_m`` (its {p50, p95, max}, from
    ``MissionResult.to_json_dict()``; None in AS), ``gamma_m_values`` (γ [m] of each RAS
    decision, ``MissionResult.gamma_m``; None when there is none), and the run's ``mode``."""
    js = res.to_json_dict() if hasattr(res, "to_json_dict") else {}
    raw = getattr(res, "gamma_m", None)
    vals = []
    if raw is not None and not isinstance(raw, (dict, str)) and np.ndim(raw) == 1:
        vals = [float(v) for v in np.asarray(raw, float) if math.isfinite(v)]
    g = js.get("gamma_m")
    out = {"gamma_m": dict(g) if isinstance(g, dict) else None, "gamma_m_values": vals or None}
    if "mode" in js:
        out["mode"] = str(js["mode"])
    return out


def _p95(a):
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(np.percentile(a, 95)) if len(a) else None


class Progress:
    """A progress line on stderr: redrawn in place on a TTY, plain lines (every 10%) otherwise."""

    def __init__(self, total: int, label: str, enabled: bool = True, stream=None):
        self.total, self.label, self.done, self.failed = total, label, 0, 0
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.monotonic()
        self._next = 0.1

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += int(failed)
        if not self.enabled:
            return
        msg = (f"{self.label}: {self.done}/{self.total} runs, {self.failed} failed, "
               f"{time.monotonic() - self.t0:.0f} s")
        if self.tty:
            self.stream.write("\r" + msg + ("\n" if self.done == self.total else ""))
            self.stream.flush()
        elif self.done / self.total >= self._next or self.done == self.total:
            self.stream.write(msg + "\n")
            self.stream.flush()
            while self._next <= self.done / self.total:
                self._next += 0.1


def _failed(r) -> bool:
    return not r["reached"] or r["collisions"] > 0 or r.get("depth_limit_samples", 0) > 0


def run_campaign(config_path, tables_path, campaign_path, seed: int, runs: int, workers: int | None = None,
                 executor: str | None = None, progress: bool = True, controller_kwargs=None,
                 max_wall_s: float | None = None) -> list:
    """Fly runs 0..runs-1 and return their records, in index order. ``executor``: None (a local
    process pool of ``workers`` processes; 1 = in this process) or "dask://HOST:PORT" (the
    workers must be able to import asmpc and read the three files at the same paths)."""
    kw = dict(controller_kwargs or {})
    bar = Progress(runs, f"campaign seed {seed}", progress)
    # absolute paths: workers (a dask cluster above all) need not share this process's cwd
    args = (os.path.abspath(config_path), os.path.abspath(tables_path), os.path.abspath(campaign_path), int(seed))
    out = [None] * runs
    if executor:
        from dask.distributed import Client, as_completed
        address = executor[len("dask://"):] if executor.startswith("dask://") else executor
        with Client(address, timeout="30s") as client:
            if not client.scheduler_info().get("workers"):
                if progress:
                    bar.stream.write(f"waiting up to 60 s for a worker at {address}\n")
                try:
                    client.wait_for_workers(1, timeout=60)
                except Exception as exc:      # dask raises its own TimeoutError
                    raise RunError(0, RuntimeError(f"the scheduler at {address} has no workers ({exc})")) from None
            futs = client.map(fly_run, *[[a] * runs for a in args], range(runs), [kw] * runs,
                              [max_wall_s] * runs, pure=False)
            for fut in as_completed(futs):
                try:
                    r = fut.result()
                except Exception as exc:
                    raise RunError(futs.index(fut), exc) from None
                out[r["index"]] = r
                bar.update(_failed(r))
        return out
    workers = min(workers or os.cpu_count() or 1, runs)
    if workers == 1:
        for i in range(runs):
            try:
                out[i] = fly_run(*args, i, kw, max_wall_s)
            except Exception as exc:
                raise RunError(i, exc) from None
            bar.update(_failed(out[i]))
        return out
    # fork is cheap, but a forked copy of a process running JAX's threads can deadlock: spawn
    # then (a script that imports JAX and calls this needs the `if __name__ == "__main__":` guard)
    method = "spawn" if "jax" in sys.modules else "fork"
    with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context(method)) as pool:
        futs = {pool.submit(fly_run, *args, i, kw, max_wall_s): i for i in range(runs)}
        from concurrent.futures import as_completed as done
        for fut in done(futs):
            try:
                r = fut.result()
            except Exception as exc:
                for f in futs:
                    f.cancel()
                raise RunError(futs[fut], exc) from None
            out[r["index"]] = r
            bar.update(_failed(r))
    return out


def _pct(values, qs):
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], float)
    if not len(a):
        return {f"p{q:g}".replace(".", ""): None for q in qs} | {"max": None, "n": 0}
    d = {("p" + f"{q:g}".replace(".", "")): float(np.percentile(a, q)) for q in qs}
    d["max"] = float(a.max())
    d["n"] = int(len(a))
    return d


def _gamma_summary(rs) -> dict | None:
    """{p50, p95, max, n, over} of the γ used per decision, or None when no run reports one. Pooled
    over every decision where the runs carry per-decision values (over = "decisions"); otherwise
    from the runs' own summaries (over = "runs": p50 = median of their p50, p95 = the 95th
    percentile of their p95, max = the largest max)."""
    vals = [v for r in rs for v in (r.get("gamma_m_values") or ())]
    if vals:
        d = _pct(vals, (50, 95))
        return {"p50": d["p50"], "p95": d["p95"], "max": d["max"], "n": d["n"], "over": "decisions"}
    per = [r["gamma_m"] for r in rs if isinstance(r.get("gamma_m"), dict)]
    if not per:
        return None
    p50, p95, mx = (_pct([g.get(k) for g in per], (q,)) for k, q in (("p50", 50), ("p95", 95), ("max", 100)))
    if not p50["n"] and not mx["n"]:
        return None
    return {"p50": p50["p50"], "p95": p95["p95"], "max": mx["max"], "n": len(per), "over": "runs"}


def _runs_pct(rs, key) -> dict | None:
    """{p50, p99, max, n, over = "runs"} of the runs' own time summaries ``key`` (p50: median of
    their p50; p99: the 99th percentile of their p99; max: the largest max), or None."""
    per = [r[key] for r in rs if isinstance(r.get(key), dict) and r[key].get("p50") is not None]
    if not per:
        return None
    return {"p50": _pct([d["p50"] for d in per], (50,))["p50"], "p99": _pct([d["p99"] for d in per], (99,))["p99"],
            "max": max(d["max"] for d in per), "n": len(per), "over": "runs"}


def _hybrid_block(rs) -> dict:
    """The hybrid outcome of runs that report a ``final_mode`` ({} when none does):
    ``final_modes`` {mode: runs}, ``passable_runs``, ``success_rate_passable`` (reached with 0
    collisions among the passable ones; None without any), ``failed_passable`` (their indices
    that did not), ``impassable_runs``, ``aborted_impassable`` (impassable runs that ended
    mission_aborted), ``below_safety_distance`` (indices of runs whose minimum clearance fell
    below their safety distance d_s), ``sweep_us`` and ``hybrid_us`` over the runs
    (:func:`_runs_pct`)."""
    if not any(r.get("final_mode") for r in rs):
        return {}
    modes: dict = {}
    for r in rs:
        m = r.get("final_mode") or "none"
        modes[m] = modes.get(m, 0) + 1
    ok = [r for r in rs if r.get("passable", True)]
    bad = [r for r in rs if not r.get("passable", True)]
    return {
        "final_modes": modes,
        "passable_runs": len(ok),
        "success_rate_passable": (sum(not _failed(r) for r in ok) / len(ok)) if ok else None,
        "failed_passable": [r["index"] for r in ok if _failed(r)],
        "impassable_runs": len(bad),
        "aborted_impassable": sum(r.get("final_mode") == "mission_aborted" for r in bad),
        "below_safety_distance": [r["index"] for r in rs if r.get("min_clearance_m") is not None
                                  and r.get("safety_distance_m") is not None
                                  and r["min_clearance_m"] < r["safety_distance_m"]],
        "sweep_us": _runs_pct(rs, "sweep_us"),
        "hybrid_us": _runs_pct(rs, "hybrid_us"),
    }


def summarize(records: list, budget_us: float | None = None, seed: int | None = None) -> dict:
    """Campaign statistics (the JSON of ``asmpc-run --monte-carlo``): success rate,
    collisions, clearance, time and cost ratios, step times, statuses, failed run indices,
    with the hybrid architecture (runs with a ``final_mode``) the final modes and the success
    rate over passable fields (:func:`_hybrid_block`), and the same per kind."""
    def block(rs):
        statuses: dict = {}
        for r in rs:
            for k, v in r["statuses"].items():
                statuses[k] = statuses.get(k, 0) + v
        us = [u for r in rs for u in r["step_us"]]
        clear = [r["min_clearance_m"] for r in rs if r["min_clearance_m"] is not None]
        ca = np.asarray(clear, float)
        return {
            "runs": len(rs),
            "reached": sum(r["reached"] for r in rs),
            "success_rate": (sum(not _failed(r) for r in rs) / len(rs)) if rs else None,
            "runs_breaking_depth_limits": sum(r.get("depth_limit_samples", 0) > 0 for r in rs),
            "collisions": sum(r["collisions"] for r in rs),
            "runs_with_collision": sum(r["collisions"] > 0 for r in rs),
            "min_clearance_m": {"min": float(ca.min()) if len(ca) else None,
                                "p5": float(np.percentile(ca, 5)) if len(ca) else None, "n": int(len(ca))},
            "time_ratio": {"reference": "dubins (full speed, rho = v/omega)",
                           **_pct([r["time_ratio"] for r in rs if r["reached"]], (50, 90))},
            "time_over_value": {"reference": "predicted V(x0)",
                                **_pct([r["time_over_value"] for r in rs if r["reached"]], (50, 90))},
            "cost_ratio": _pct([r["cost_ratio"] for r in rs if r["reached"]], (50, 90)),
            "sim_time_s": _pct([r["sim_time_s"] for r in rs if r["reached"]], (50, 90)),
            "step_us": _pct(us, (50, 99, 99.9)),
            "overruns": sum(r["overruns"] for r in rs),
            "obstacles_not_placed": sum(r.get("obstacles_requested", 0) - r.get("obstacles_placed", 0) for r in rs),
            "stopped_by_wall_clock": [r["index"] for r in rs if (r.get("stop_reason") or "").startswith("wall-clock")],
            "margin_relaxed_steps": sum(r["margin_relaxed_steps"] for r in rs),
            "leg_time_ratio": {"reference": "leg length / nominal speed",
                               **_pct([x for r in rs for x in r.get("leg_time_ratio", [])], (50, 90))},
            "cross_track_p95_m": _pct([r.get("cross_track_p95_m") for r in rs], (50, 95)),
            "saturated_samples": sum(r.get("saturated_samples", 0) for r in rs),
            "limit_violations": sum(r.get("limit_violations", 0) for r in rs),
            "final_position_error_m": _pct([r.get("final_position_error_m") for r in rs], (50, 95)),
            "realized_cost": _pct([r.get("realized_cost") for r in rs if r["reached"]], (50,)),
            "gamma_m": _gamma_summary(rs),
            "statuses": statuses,
            "failed": [r["index"] for r in rs if _failed(r)],
            **_hybrid_block(rs),
        }
    out = {"seed": seed, "budget_us": budget_us, **block(records)}
    kinds = sorted({r["kind"] for r in records}, key=[r["kind"] for r in records].index)
    if len(kinds) > 1:
        out["by_kind"] = {k: {key: v for key, v in block([r for r in records if r["kind"] == k]).items()}
                          for k in kinds}
    return out
