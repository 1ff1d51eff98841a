"""Tables: the verified contents of an artifact, in the layout the runtime steps on."""

from __future__ import annotations

import json
import math
import os
from typing import Sequence
from dataclasses import dataclass, field

import numpy as np

from asmpc.artifacts_schema.io import ArtifactError, read_artifact
from asmpc.models import make_model
from asmpc.numerics.grid import GridSpec

SUPPORTED_INVARIANCE = ("se2",)


@dataclass(frozen=True)
class Tables:
    """Read-only lookup tables of one vehicle config (see docs/artifact_schema.md)."""
    path: str
    sha256: str
    model_name: str
    model_parameters: dict
    state_names: tuple
    control_names: tuple
    invariance: str
    grid: GridSpec
    V: np.ndarray = field(repr=False)                 # grid.shape, cost units
    value_kind: str = "first_exit"
    v_max: float = 1e3
    target: dict = field(default_factory=dict)
    delta_s: float = 0.0
    segments: int = 1
    cloud_points: np.ndarray = field(default=None, repr=False)    # (N, n) body frame
    cloud_controls: np.ndarray = field(default=None, repr=False)  # (N, K, m)
    cloud_cost: np.ndarray = field(default=None, repr=False)      # (N,)
    cloud_paths: np.ndarray = field(default=None, repr=False)     # (N, S, n)
    fallback_controls: np.ndarray = field(default=None, repr=False)
    fallback_point: np.ndarray = field(default=None, repr=False)
    budget_us: float = 2000.0
    chunk_size: int = 4096
    attrs: dict = field(default_factory=dict, repr=False)
    V_T: np.ndarray | None = field(default=None, repr=False)     # (J+1, *grid.shape) finite horizon
    times_s: np.ndarray | None = None                            # time to go of each V_T table [s]
    time_to_reach: np.ndarray | None = field(default=None, repr=False)   # backward set table [s]
    backward: dict | None = None                                 # its set, horizon
    compiled_obstacles: tuple = ()        # circles (x, y, r) in the target frame, compiled into V
    obstacle_margin_m: float = 0.0        # clearance kept from on-line obstacles [m]
    replan_s: float | None = None         # the controller decides every replan_s [s] (None: every Δ)
    signed_by: str | None = None          # key id (hex) of the trusted key that signed the file

    @property
    def segment_s(self) -> float:
        return self.delta_s / self.segments


def _compiled_obstacles(path, value_attrs) -> tuple:
    try:
        raw = json.loads(value_attrs.get("constraints_json", "null") or "null")
        obs = tuple(tuple(float(v) for v in o) for o in (raw or {}).get("obstacles", []))
    except (TypeError, ValueError, AttributeError) as e:
        raise ArtifactError(path, "attributes", f"/value@constraints_json is not a constraint set: {e}") from None
    for o in obs:
        if len(o) != 3 or not all(math.isfinite(v) for v in o) or o[2] < 0:
            raise ArtifactError(path, "attributes", f"compiled obstacle {o}: expected finite (x, y, r >= 0)")
    return obs


def _number(path, group, a, name, *, positive=False, nonneg=False, integer=False, default=None):
    v = a.get(name, default)
    ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
    if ok and integer:
        ok = isinstance(v, int)
    if ok and positive:
        ok = v > 0
    if ok and nonneg:
        ok = v >= 0
    if not ok:
        want = ("a positive " if positive else "a non-negative " if nonneg else "a finite ") + \
            ("integer" if integer else "number")
        raise ArtifactError(path, "segments" if name == "segments" else "attributes",
                            f"{group}@{name} is {v!r}; expected {want}")
    return v


def _json(path, group, a, name):
    try:
        return json.loads(a[name])
    except (TypeError, ValueError) as e:
        raise ArtifactError(path, "attributes", f"{group}@{name} is not JSON: {e}") from None


def _within(path, check, name, arr, lo, hi):
    """Every row of ``arr`` (..., m) inside [lo, hi] per control axis."""
    tol = 1e-9 * np.maximum(1.0, np.maximum(np.abs(lo), np.abs(hi)))
    bad = (arr < lo - tol) | (arr > hi + tol)
    if np.any(bad):
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ArtifactError(path, check, f"{name}{list(idx)} = {arr[idx]!r} is outside the model's control "
                                         f"bounds [{lo[idx[-1]]}, {hi[idx[-1]]}]")


def _finite(path, check, name, arr):
    if not np.all(np.isfinite(arr)):
        k = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise ArtifactError(path, check, f"{name} holds {k} non-finite value(s)")


def load_tables(path: str | os.PathLike, trusted_keys: Sequence | None = None, *,
                max_bytes: int | None = None) -> Tables:
    """Load and verify an artifact; raises :class:`ArtifactError` naming the file and check.

    ``trusted_keys``: Ed25519 public keys (PEM or raw files/bytes); when given, the artifact
    must be signed by one of them (needs the optional ``cryptography`` package, imported only
    then). After the file, seal, structure and digest checks of :func:`read_artifact`, the
    contents are checked for sense: finite tables, controls within the model's bounds,
    shapes consistent with the model, usable runtime parameters (docs/artifact_schema.md).
    """
    art = read_artifact(path, trusted_keys=trusted_keys, max_bytes=max_bytes)
    try:
        return _tables(path, art)
    except ArtifactError:
        raise
    except Exception as e:  # noqa: BLE001 -- a resealed file may hold anything: refuse, never a traceback
        raise ArtifactError(path, "layout", f"unusable table metadata: {type(e).__name__}: {e}") from None


def _tables(path, art) -> Tables:
    d, a = art.datasets, art.attrs
    model, cl, rt, val = a["/model"], a["/cloud"], a["/runtime"], a["/value"]
    try:
        grid = GridSpec.from_attrs(val)
    except (KeyError, ValueError, TypeError) as e:
        raise ArtifactError(path, "grid", f"/value grid attributes: {e}") from None
    if not (all(math.isfinite(v) for v in grid.lower + grid.upper) and
            all(isinstance(p, bool) for p in val["periodic"])):
        raise ArtifactError(path, "grid", "/value@lower/upper must be finite, /value@periodic booleans")
    state_names = tuple(_json(path, "/model", model, "state_names"))
    control_names = tuple(_json(path, "/model", model, "control_names"))
    n, m = len(state_names), len(control_names)
    inv = model["invariance"]
    if inv not in SUPPORTED_INVARIANCE:
        raise ArtifactError(path, "invariance",
                            f"invariance {inv!r}: this runtime steps on {SUPPORTED_INVARIANCE} clouds only")
    params = _json(path, "/model", model, "parameters_json")
    try:
        vehicle = make_model(model["name"], params)
        lo, hi = (np.asarray(b, dtype=np.float64) for b in vehicle.control_bounds())
    except Exception as e:  # noqa: BLE001 -- whatever the stored parameters make the model raise
        raise ArtifactError(path, "model", f"model {model['name']!r} with parameters {params!r}: {e}") from None
    if tuple(vehicle.state_names) != state_names or tuple(vehicle.control_names) != control_names:
        raise ArtifactError(path, "model", f"states {state_names} / controls {control_names} are not those of "
                                           f"model {vehicle.name!r}")
    if vehicle.invariance != inv:
        raise ArtifactError(path, "model", f"/model@invariance {inv!r} but model {vehicle.name!r} is "
                                           f"{vehicle.invariance!r}")
    if lo.shape != (m,) or hi.shape != (m,) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ArtifactError(path, "model", f"model {vehicle.name!r} gives unusable control bounds {lo}, {hi}")

    def f64(name):
        return np.asarray(d[name], dtype=np.float64)
    V, pts, ctl, cost, paths = (f64(k) for k in ("/value/V", "/cloud/points", "/cloud/controls", "/cloud/cost",
                                                 "/cloud/paths"))
    levels = f64("/controls/levels")
    fb_ctl, fb_pt = f64("/runtime/fallback_controls"), f64("/runtime/fallback_point")
    K = _number(path, "/cloud", cl, "segments", positive=True, integer=True)
    checks = [   # shapes were checked against the layout before the read; re-asserted where used
        (V.shape == grid.shape, f"/value/V has shape {V.shape}, grid says {grid.shape}"),
        (grid.ndim == n, f"value grid has {grid.ndim} axes for {n} states"),
        (pts.ndim == 2 and pts.shape[1] == n and pts.shape[0] > 0, f"/cloud/points has shape {pts.shape}"),
        (ctl.shape == (pts.shape[0], K, m), f"/cloud/controls has shape {ctl.shape}, expected ({pts.shape[0]}, {K}, {m})"),
        (cost.shape == (pts.shape[0],), f"/cloud/cost has shape {cost.shape}"),
        (paths.ndim == 3 and paths.shape[0] == pts.shape[0] and paths.shape[1] >= 2 and paths.shape[2] == n,
         f"/cloud/paths has shape {paths.shape}, expected ({pts.shape[0]}, S >= 2, {n})"),
    ]
    for ok, why in checks:
        if not ok:
            raise ArtifactError(path, "layout", why)
    if fb_ctl.shape != (K, m) or fb_pt.shape != (n,):
        raise ArtifactError(path, "fallback", f"fallback controls {fb_ctl.shape} / point {fb_pt.shape}; "
                                              f"expected ({K}, {m}) / ({n},)")
    for name, arr in (("/value/V", V), ("/controls/levels", levels), ("/cloud/points", pts),
                      ("/cloud/controls", ctl), ("/cloud/cost", cost), ("/cloud/paths", paths)):
        _finite(path, "finite", name, arr)
    _finite(path, "fallback", "/runtime/fallback_controls", fb_ctl)
    _finite(path, "fallback", "/runtime/fallback_point", fb_pt)
    _within(path, "bounds", "/controls/levels", levels, lo, hi)
    _within(path, "bounds", "/cloud/controls", ctl, lo, hi)
    _within(path, "fallback", "/runtime/fallback_controls", fb_ctl, lo, hi)
    V_T = d.get("/value/V_T")
    if V_T is not None:
        _finite(path, "finite", "/value/V_T", V_T)
    ttr = d.get("/backward/time_to_reach")
    if ttr is not None and (np.any(np.isnan(ttr)) or np.any(ttr < 0)):
        raise ArtifactError(path, "finite", "/backward/time_to_reach holds NaN or negative times")
    delta_s = _number(path, "/cloud", cl, "delta_s", positive=True)
    v_max = _number(path, "/value", val, "v_max", positive=True)
    budget_us = _number(path, "/runtime", rt, "budget_us", positive=True)
    chunk_size = _number(path, "/runtime", rt, "chunk_size", positive=True, integer=True)
    margin = _number(path, "/runtime", rt, "obstacle_margin_m", nonneg=True, default=0.0)
    replan = _number(path, "/runtime", rt, "replan_s", positive=True, default=delta_s)
    times_s = None
    if "times_s" in val:
        times_s = np.asarray(val["times_s"], dtype=np.float64)
        _finite(path, "attributes", "/value@times_s", times_s)
    target = _json(path, "/value", val, "target_json")
    backward = None
    if "/backward" in a:
        backward = {"target": _json(path, "/backward", a["/backward"], "target_json"),
                    "horizon_s": float(_number(path, "/backward", a["/backward"], "horizon_s"))}
    for arr in (V, pts, ctl, cost, paths, fb_ctl, fb_pt):
        arr.setflags(write=False)      # decisions hand out views: nobody may edit the tables
    return Tables(path=str(path), sha256=art.sha256, model_name=model["name"],
                  model_parameters=params, state_names=state_names,
                  control_names=control_names, invariance=inv, grid=grid, V=V, value_kind=val["kind"],
                  v_max=float(v_max), target=target,
                  delta_s=float(delta_s), segments=int(K), cloud_points=pts,
                  cloud_controls=ctl, cloud_cost=cost, cloud_paths=paths,
                  fallback_controls=fb_ctl, fallback_point=fb_pt,
                  budget_us=float(budget_us), chunk_size=int(chunk_size), attrs=a,
                  V_T=V_T, times_s=times_s, time_to_reach=ttr,
                  compiled_obstacles=_compiled_obstacles(path, val),
                  obstacle_margin_m=float(margin), replan_s=float(replan), backward=backward, signed_by=art.signed_by)
