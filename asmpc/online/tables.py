"""Tables: the verified contents of an artifact, in the layout the runtime steps on."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from asmpc.artifacts_schema.io import ArtifactError, read_artifact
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

    @property
    def segment_s(self) -> float:
        return self.delta_s / self.segments


def _compiled_obstacles(value_attrs) -> tuple:
    raw = json.loads(value_attrs.get("constraints_json", "null") or "null")
    return tuple(tuple(float(v) for v in o) for o in (raw or {}).get("obstacles", []))


def load_tables(path) -> Tables:
    """Load and verify an artifact; raises :class:`ArtifactError` naming the file and check."""
    art = read_artifact(path)
    d, a = art.datasets, art.attrs
    try:
        grid = GridSpec.from_attrs(a["/value"])
        V = np.asarray(d["/value/V"], dtype=np.float64)
        pts = np.asarray(d["/cloud/points"], dtype=np.float64)
        ctl = np.asarray(d["/cloud/controls"], dtype=np.float64)
        cost = np.asarray(d["/cloud/cost"], dtype=np.float64)
        paths = np.asarray(d["/cloud/paths"], dtype=np.float64)
        model = a["/model"]
        state_names = tuple(json.loads(model["state_names"]))
        control_names = tuple(json.loads(model["control_names"]))
    except (KeyError, ValueError, TypeError) as e:
        raise ArtifactError(path, "layout", f"unreadable table metadata: {e}") from None
    n, m = len(state_names), len(control_names)
    checks = [
        (V.shape == grid.shape, f"/value/V has shape {V.shape}, grid says {grid.shape}"),
        (pts.ndim == 2 and pts.shape[1] == n, f"/cloud/points has shape {pts.shape}, expected (N, {n})"),
        (ctl.ndim == 3 and ctl.shape[0] == pts.shape[0] and ctl.shape[2] == m,
         f"/cloud/controls has shape {ctl.shape}, expected ({pts.shape[0]}, K, {m})"),
        (cost.shape == (pts.shape[0],), f"/cloud/cost has shape {cost.shape}"),
        (paths.ndim == 3 and paths.shape[0] == pts.shape[0] and paths.shape[1] >= 2 and paths.shape[2] == n,
         f"/cloud/paths has shape {paths.shape}, expected ({pts.shape[0]}, S >= 2, {n})"),
        (pts.shape[0] > 0, "the cloud is empty"),
        (np.all(np.isfinite(V)) and np.all(np.isfinite(pts)) and np.all(np.isfinite(cost)),
         "non-finite values in /value/V or the cloud"),
        (grid.ndim == n, f"value grid has {grid.ndim} axes for {n} states"),
    ]
    for ok, why in checks:
        if not ok:
            raise ArtifactError(path, "layout", why)
    inv = model["invariance"]
    if inv not in SUPPORTED_INVARIANCE:
        raise ArtifactError(path, "invariance",
                            f"invariance {inv!r}: this runtime steps on {SUPPORTED_INVARIANCE} clouds only")
    cl, rt, val = a["/cloud"], a["/runtime"], a["/value"]
    for arr in (V, pts, ctl, cost, paths):
        arr.setflags(write=False)      # decisions hand out views: nobody may edit the tables
    return Tables(path=str(path), sha256=art.sha256, model_name=model["name"],
                  model_parameters=json.loads(model["parameters_json"]), state_names=state_names,
                  control_names=control_names, invariance=inv, grid=grid, V=V, value_kind=val["kind"],
                  v_max=float(val["v_max"]), target=json.loads(val["target_json"]),
                  delta_s=float(cl["delta_s"]), segments=int(cl["segments"]), cloud_points=pts,
                  cloud_controls=ctl, cloud_cost=cost, cloud_paths=paths,
                  fallback_controls=np.asarray(d["/runtime/fallback_controls"], float),
                  fallback_point=np.asarray(d["/runtime/fallback_point"], float),
                  budget_us=float(rt["budget_us"]), chunk_size=int(rt["chunk_size"]), attrs=a,
                  V_T=d.get("/value/V_T"), times_s=np.asarray(val["times_s"]) if "times_s" in val else None,
                  time_to_reach=d.get("/backward/time_to_reach"),
                  compiled_obstacles=_compiled_obstacles(val),
                  obstacle_margin_m=float(rt.get("obstacle_margin_m", 0.0)),
                  backward=({"target": json.loads(a["/backward"]["target_json"]),
                             "horizon_s": float(a["/backward"]["horizon_s"])} if "/backward" in a else None))
