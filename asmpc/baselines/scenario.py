"""The formation scenario of the Ch. 4 experiments: vehicles, their slots, the formation graph,
the reference and the MPC weights; and its validation (bad input is a :class:`ScenarioError`).

Where the thesis is silent (docs/formations.md): τ = 1 s, lateral distance d = 1 m, reference
centre c(t) = (v t, A sin(2πt/P)) with v = 1 m/s, A = 1.5 m, P = 9 s. Vehicle v's reference is
c(t) + R(ψ(t)) s_v with ψ the centre's heading and s_v = (along, lateral) [m] its slot; the
formation target of edge (i, j) is d_ij(t) = R(ψ(t))(s_j − s_i) (the vector from i to j).
"""

from __future__ import annotations

import json
import dataclasses
import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np


class ScenarioError(ValueError):
    """A formation scenario that cannot be flown (the message says which field and why)."""


@dataclass(frozen=True)
class Vehicle:
    id: str
    slot: tuple[float, float]          # (along, lateral) [m] in the reference's frame


@dataclass(frozen=True)
class Obstacle:
    """An axis-aligned square (centre x, y [m], half side [m]) detected within ``detect_m`` [m]."""
    x: float
    y: float
    half_side_m: float
    detect_m: float = 3.0
    margin_m: float = 0.3


@dataclass(frozen=True)
class FormationScenario:
    vehicles: tuple[Vehicle, ...] = (Vehicle("auv1", (0.0, 0.5)), Vehicle("auv2", (0.0, -0.5)))
    edges: tuple[tuple[str, str], ...] = (("auv1", "auv2"),)
    tau_s: float = 1.0
    T_s: float = 0.1
    horizon: int = 5
    duration_s: float = 9.0
    speed_mps: float = 1.0
    amplitude_m: float = 1.5
    period_s: float = 9.0
    q: float = 10.0
    l: float = 100.0
    r: float = 0.1
    u_max: float = 10.0
    sensor_var: float = 0.16
    min_slot_separation_m: float = 0.5
    obstacles: tuple[Obstacle, ...] = field(default_factory=tuple)

    def __post_init__(self):
        validate(self)

    # ------------------------------------------------------------------ graph
    @property
    def ids(self) -> list[str]:
        return [v.id for v in self.vehicles]

    @property
    def edge_index(self) -> list[tuple[int, int]]:
        ix = {v: k for k, v in enumerate(self.ids)}
        return [(ix[a], ix[b]) for a, b in self.edges]

    def neighbours(self, i: int) -> list[int]:
        """G(i): the vehicles sharing a formation edge with vehicle i, in id order."""
        out = set()
        for a, b in self.edge_index:
            if a == i:
                out.add(b)
            elif b == i:
                out.add(a)
        return sorted(out)

    @property
    def steps(self) -> int:
        return int(round(self.duration_s / self.T_s))

    def with_(self, **kw) -> "FormationScenario":
        return replace(self, **kw)

    # ------------------------------------------------------------- reference
    def centre(self, t):
        """(position (…, 2) [m], heading (…) [rad]) of the reference centre at times t [s]."""
        t = np.asarray(t, float)
        w = 2 * math.pi / self.period_s
        pos = np.stack([self.speed_mps * t, self.amplitude_m * np.sin(w * t)], -1)
        psi = np.arctan2(self.amplitude_m * w * np.cos(w * t), self.speed_mps * np.ones_like(t))
        return pos, psi

    def references(self, t):
        """(…, n_vehicles, 2) [m]: every vehicle's reference position at times t."""
        c, psi = self.centre(t)
        S = np.array([v.slot for v in self.vehicles], float)
        cs, sn = np.cos(psi)[..., None], np.sin(psi)[..., None]
        x = c[..., None, 0] + cs * S[:, 0] - sn * S[:, 1]
        y = c[..., None, 1] + sn * S[:, 0] + cs * S[:, 1]
        return np.stack([x, y], -1)

    def offset(self, t, i: int, j: int):
        """d_ij(t) (…, 2) [m]: the target vector from vehicle i to vehicle j."""
        _, psi = self.centre(t)
        s = np.subtract(self.vehicles[j].slot, self.vehicles[i].slot)
        cs, sn = np.cos(psi), np.sin(psi)
        return np.stack([cs * s[0] - sn * s[1], sn * s[0] + cs * s[1]], -1)


def validate(sc: FormationScenario) -> None:
    """Refuse duplicate vehicle ids, overlapping slots, unknown or self edges, a formation graph
    that is not connected, and non-physical numbers."""
    ids = [v.id for v in sc.vehicles]
    if len(ids) < 2:
        raise ScenarioError("vehicles: a formation needs at least two vehicles")
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise ScenarioError(f"vehicles: duplicate vehicle id(s) {', '.join(map(repr, dup))}")
    for v in sc.vehicles:
        if not isinstance(v.id, str) or not v.id:
            raise ScenarioError(f"vehicles: id must be a non-empty string, got {v.id!r}")
        if len(v.slot) != 2 or not all(math.isfinite(float(s)) for s in v.slot):
            raise ScenarioError(f"vehicles: slot of {v.id!r} must be two finite numbers [m], got {v.slot!r}")
    for a in range(len(ids)):
        for b in range(a + 1, len(ids)):
            d = math.dist(sc.vehicles[a].slot, sc.vehicles[b].slot)
            if d < sc.min_slot_separation_m:
                raise ScenarioError(f"vehicles: slots of {ids[a]!r} and {ids[b]!r} overlap ({d:.3g} m apart, "
                                    f"min_slot_separation_m = {sc.min_slot_separation_m:g})")
    seen = set()
    for e in sc.edges:
        if len(e) != 2:
            raise ScenarioError(f"edges: an edge is a pair of vehicle ids, got {e!r}")
        a, b = e
        for x in (a, b):
            if x not in ids:
                raise ScenarioError(f"edges: unknown vehicle id {x!r} in edge {list(e)!r}")
        if a == b:
            raise ScenarioError(f"edges: self edge {list(e)!r}")
        key = frozenset(e)
        if key in seen:
            raise ScenarioError(f"edges: duplicate edge {list(e)!r}")
        seen.add(key)
    adj = {i: set() for i in ids}
    for a, b in sc.edges:
        adj[a].add(b)
        adj[b].add(a)
    reach, todo = {ids[0]}, [ids[0]]
    while todo:
        for n in adj[todo.pop()]:
            if n not in reach:
                reach.add(n)
                todo.append(n)
    if len(reach) != len(ids):
        cut = sorted(set(ids) - reach)
        raise ScenarioError(f"edges: the formation graph is not connected ({', '.join(map(repr, cut))} "
                            f"unreachable from {ids[0]!r})")
    positive = {"tau_s": sc.tau_s, "T_s": sc.T_s, "duration_s": sc.duration_s, "period_s": sc.period_s,
                "u_max": sc.u_max, "r": sc.r}
    for k, v in positive.items():
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ScenarioError(f"{k}: must be a positive number, got {v!r}")
    for k in ("q", "l", "sensor_var", "speed_mps", "amplitude_m", "min_slot_separation_m"):
        v = getattr(sc, k)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ScenarioError(f"{k}: must be a finite number ≥ 0, got {v!r}")
    if not (isinstance(sc.horizon, int) and 1 <= sc.horizon <= 200):
        raise ScenarioError(f"horizon: must be an integer in 1..200, got {sc.horizon!r}")
    if sc.steps < 1:
        raise ScenarioError("duration_s: shorter than one sample")


_FIELDS = {"tau_s", "T_s", "horizon", "duration_s", "speed_mps", "amplitude_m", "period_s", "q", "l", "r",
           "u_max", "sensor_var", "min_slot_separation_m"}


def scenario_from_dict(d: dict) -> FormationScenario:
    """Build (and validate) a scenario from a plain dict (the TOML/JSON file's content):
    ``vehicles = [{id, slot = [along, lateral]}]``, ``edges = [[id, id]]``, the scalar fields of
    :class:`FormationScenario`, ``obstacles = [{x, y, half_side_m, detect_m?, margin_m?}]``."""
    if not isinstance(d, dict):
        raise ScenarioError("the scenario must be a table/object")
    unknown = sorted(set(d) - _FIELDS - {"vehicles", "edges", "obstacles"})
    if unknown:
        raise ScenarioError(f"{unknown[0]}: unknown field (known: vehicles, edges, obstacles, "
                            f"{', '.join(sorted(_FIELDS))})")
    kw = {}
    shapes = {"vehicles": "a list of tables {id = \"...\", slot = [along, lateral]} (m)",
              "edges": "a list of [id, id] pairs",
              "obstacles": "a list of tables {x, y, half_side_m[, detect_m, margin_m]} of numbers (m)"}
    for key, want in shapes.items():
        if key in d and not isinstance(d[key], (list, tuple)):
            raise ScenarioError(f"{key}: must be {want}, got {type(d[key]).__name__} {d[key]!r:.60}")
    for i, v in enumerate(d.get("vehicles", ())):
        if not isinstance(v, dict) or set(v) != {"id", "slot"} or not isinstance(v["slot"], (list, tuple)) \
                or len(v["slot"]) != 2 or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                  for x in v["slot"]):
            raise ScenarioError(f"vehicles[{i}]: must be {{id = \"...\", slot = [along, lateral]}} with two numbers "
                                f"(m), got {v!r:.80}")
    for i, e in enumerate(d.get("edges", ())):
        if not isinstance(e, (list, tuple)) or len(e) != 2:
            raise ScenarioError(f"edges[{i}]: must be a pair [id, id], got {e!r:.80}")
    for i, o in enumerate(d.get("obstacles", ())):
        if not isinstance(o, dict):
            raise ScenarioError(f"obstacles[{i}]: must be a table {{x, y, half_side_m, ...}}, got {o!r:.80}")
        known = {f.name for f in dataclasses.fields(Obstacle)}
        for k, v in o.items():
            if k not in known:
                raise ScenarioError(f"obstacles[{i}].{k}: unknown key (known: {', '.join(sorted(known))})")
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ScenarioError(f"obstacles[{i}].{k}: must be a number (m), got {v!r:.60}")
    try:
        if "vehicles" in d:
            kw["vehicles"] = tuple(Vehicle(str(v["id"]), (float(v["slot"][0]), float(v["slot"][1])))
                                   for v in d["vehicles"])
        if "edges" in d:
            kw["edges"] = tuple(tuple(str(x) for x in e) for e in d["edges"])
        if "obstacles" in d:
            kw["obstacles"] = tuple(Obstacle(**{k: float(v) for k, v in o.items()}) for o in d["obstacles"])
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ScenarioError(f"vehicles/edges/obstacles: malformed entry ({type(exc).__name__}: {exc})") from None
    for k in _FIELDS & set(d):
        v = d[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ScenarioError(f"{k}: must be a number, got {v!r}")
        kw[k] = int(v) if k == "horizon" and float(v).is_integer() else v
    return FormationScenario(**kw)


def load_scenario(path) -> FormationScenario:
    """Read a scenario from a .toml or .json file (ScenarioError on any problem)."""
    p = Path(path)
    try:
        text = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"cannot read {p}: {exc.strerror or exc}") from None
    try:
        d = json.loads(text) if p.suffix.lower() == ".json" else tomllib.loads(text.decode())
    except (ValueError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{p}: not valid {'JSON' if p.suffix.lower() == '.json' else 'TOML'} ({exc})") from None
    return scenario_from_dict(d)
