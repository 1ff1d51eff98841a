"""Artifact schema v2 (issue 9): named tables, clouds sliced by initial velocity, value tables
over pose or full state, v1 files refused, lazy reading."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import ClassVar

import h5py
import numpy as np
import pytest

import asmpc.models as models
from asmpc.artifacts_schema import ArtifactError, read_artifact, seal_file, write_artifact
from asmpc.artifacts_schema import io as aio
from asmpc.artifacts_schema.seal import HEADER_BYTES
from asmpc.config import ConfigError, load_vehicle_config
from asmpc.models.base import ParameterRange, Symmetry, current_of, half_spacing
from asmpc.models.unicycle import MAX_RANGE_M, Unicycle
from asmpc.numerics import rk4_step
from asmpc.numerics.se2 import wrap_angle
from asmpc.online import load_tables
from tests.conftest import EXAMPLES, ROOT


# --- a test-local vehicle with a velocity axis: a unicycle whose speed lags its command ------

@dataclass(frozen=True)
class LaggedUnicycle:
    """State (x, y, theta, w): w' = (speed command - w) / tau; controls (turn_rate, speed_cmd)."""
    tau_s: float = 0.5
    min_speed_mps: float = 0.2
    max_speed_mps: float = 1.0
    max_turn_rate_radps: float = 1.0

    name: ClassVar[str] = "lagged_unicycle"
    state_names: ClassVar[tuple] = ("x", "y", "theta", "w")
    state_units: ClassVar[tuple] = ("m", "m", "rad", "m/s")
    control_names: ClassVar[tuple] = ("turn_rate", "speed_cmd")
    control_units: ClassVar[tuple] = ("rad/s", "m/s")
    invariance: ClassVar[str] = "se2"
    symmetry: ClassVar[Symmetry] = Symmetry("se2", (0, 1, 2), (3,))
    disturbance_names: ClassVar[tuple] = ("current_x", "current_y")
    heading_axes: ClassVar[tuple] = (2,)
    translation_axes: ClassVar[tuple] = (0, 1)
    parameter_ranges: ClassVar[dict] = {
        "tau_s": ParameterRange(0.0, 100.0, "s", low_open=True),
        "min_speed_mps": ParameterRange(0.0, 50.0, "m/s"),
        "max_speed_mps": ParameterRange(0.0, 50.0, "m/s", low_open=True),
        "max_turn_rate_radps": ParameterRange(0.0, 10.0, "rad/s", low_open=True),
    }

    def f(self, x, u, d=None, xp=np):
        th, w = x[..., 2], x[..., 3]
        cx, cy = current_of(d, xp, th)
        return xp.stack([w * xp.cos(th) + cx, w * xp.sin(th) + cy, u[..., 0] + 0.0 * th,
                         (u[..., 1] - w) / self.tau_s], axis=-1)

    def control_bounds(self):
        return (np.array([-self.max_turn_rate_radps, self.min_speed_mps]),
                np.array([self.max_turn_rate_radps, self.max_speed_mps]))

    def control_epsilon(self, levels_per_axis) -> float:
        lo, hi = self.control_bounds()
        h = half_spacing(lo, hi, levels_per_axis)
        return float(math.hypot(h[0], h[1] / self.tau_s))

    def velocity_limits(self):
        return ((0.0, 1.1 * self.max_speed_mps),)

    def state_limits(self):
        return ((-MAX_RANGE_M, MAX_RANGE_M), (-MAX_RANGE_M, MAX_RANGE_M), (-2 * math.pi, 2 * math.pi)) + \
            self.velocity_limits()

    def rate_bounds(self, lower, upper):
        v = max(abs(lower[3]), abs(upper[3]), self.max_speed_mps) if len(lower) > 3 else self.max_speed_mps
        return np.array([v, v, self.max_turn_rate_radps, 2 * self.max_speed_mps / self.tau_s])

    def lipschitz_x(self) -> float:
        return float(self.max_speed_mps + 1.0 / self.tau_s)

    def kinematic_reduction(self) -> Unicycle:
        return Unicycle(self.min_speed_mps, self.max_speed_mps, self.max_turn_rate_radps)

    def parameters(self) -> dict:
        return asdict(self)


LAGGED = """
[model]
name = "lagged_unicycle"
[controls]
levels = [3, 2]
[horizon]
delta_s = 2.0
segments = 2
integration_step_s = 0.1
[cost]
time = 1.0
[target]
kind = "pose"
position_tolerance_m = 0.5
heading_tolerance_rad = 0.4
[value]
lower = [-6.0, -6.0, -3.141592653589793]
upper = [6.0, 6.0, 3.141592653589793]
points = [21, 21, 12]
dt_s = 0.4
substeps = 2
max_iterations = 300
tolerance = 1e-5
[cloud]
merge_resolution = [0.1, 0.1, 0.1, 0.02]
reference_levels = [5, 3]
[cloud.slices]
lower = [0.2]
upper = [1.0]
points = [3]
"""


@pytest.fixture
def lagged(monkeypatch):
    monkeypatch.setitem(models.MODELS, LaggedUnicycle.name, LaggedUnicycle)
    return LaggedUnicycle


def _reintegrate(model, cost, x0, seq, segment_s, substeps):
    n = len(x0)
    x, c, states = np.array(x0, float), 0.0, [np.array(x0, float)]
    h = segment_s / substeps
    for u in seq:
        for _ in range(substeps):
            z = rk4_step(lambda z, u, xp: np.concatenate([model.f(z[:n], u, None, np), [cost(z[:n], u, np)]]),
                         np.concatenate([x, [0.0]]), u, h, np)
            x, c = z[:n], c + z[n]
            states.append(x)
    return np.array(states), c


@pytest.fixture(scope="module")
def _lagged_build_once(tmp_path_factory):
    """LAGGED built once for the module's three tests that only read it (each asks for
    lagged_build, which keeps the model registered while it runs)."""
    from asmpc.offline import build_tables
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(models.MODELS, LaggedUnicycle.name, LaggedUnicycle)
        cfg = load_vehicle_config("lagged.toml", text=LAGGED)
        out = tmp_path_factory.mktemp("lagged") / "lagged.h5"
        return cfg, build_tables(cfg, out), out


@pytest.fixture
def lagged_build(lagged, _lagged_build_once):
    return _lagged_build_once


def test_sliced_cloud_point_i_is_the_same_sequence_from_every_slice(lagged_build):
    cfg, res, out = lagged_build
    t = load_tables(out)
    c = t.cloud
    assert c.n_slices == 3 and c.slice_axes == (3,) and c.slice_points == (3,) and c.selection == "interpolate"
    assert t.manifest["clouds"]["main"] == {"slices": 3, "slice_axes": [3], "time_s": 2.0}
    np.testing.assert_allclose(c.slice_values()[0], [0.2, 0.6, 1.0])
    P, N, n = c.points.shape
    assert c.controls.shape == (N, 2, 2) and c.cost.shape == (P, N) and c.paths.shape[:2] == (P, N)
    h = cfg.horizon
    rng = np.random.default_rng(0)
    for p in range(P):
        x0 = np.array([0.0, 0.0, 0.0, c.slice_values()[0][p]])
        np.testing.assert_array_equal(c.paths[p, :, 0], np.tile(x0, (N, 1)))       # start included, pose at 0
        for i in rng.choice(N, 6, replace=False):
            path, cost = _reintegrate(cfg.model, cfg.cost, x0, c.controls[i], h.segment_s, h.substeps_per_segment)
            np.testing.assert_allclose(c.paths[p, i], path, atol=1e-12)           # heading unwrapped in paths
            np.testing.assert_allclose(c.points[p, i, [0, 1, 3]], path[-1, [0, 1, 3]], atol=1e-12)
            assert abs(wrap_angle(c.points[p, i, 2] - path[-1, 2])) < 1e-12
            assert -np.pi <= c.points[p, i, 2] < np.pi                             # heading wrapped in points
            np.testing.assert_allclose(c.cost[p, i], cost, atol=1e-12)
    # the schema-1 view is slice 0
    np.testing.assert_array_equal(t.cloud_points, c.points[0])
    np.testing.assert_array_equal(t.cloud_paths, c.paths[0])
    np.testing.assert_array_equal(t.cloud_cost, c.cost[0])
    # the fallback point: the fallback sequence from the middle slice's start (velocity 0.6)
    fb, _ = _reintegrate(cfg.model, cfg.cost, [0, 0, 0, 0.6], t.fallback_controls, h.segment_s, h.substeps_per_segment)
    np.testing.assert_allclose(t.fallback_point, fb[-1], atol=1e-12)
    a = t.attrs["/clouds/main"]
    assert a["hausdorff_slice"] == 1 and 0 < a["hausdorff_estimate"] <= a["hausdorff_bound"]


def test_union_merge_is_an_epsilon_net_of_every_slice(lagged_build):
    from asmpc.offline.cloud import control_sequences, integrate_sequences
    cfg, res, out = lagged_build
    c = load_tables(out).cloud
    h = cfg.horizon
    x0 = np.zeros((3, 4))
    x0[:, 3] = c.slice_values()[0]
    paths, _ = integrate_sequences(cfg.model, cfg.cost, control_sequences(cfg.control_set(), h.segments),
                                   h.segment_s, h.substeps_per_segment, initial_states=x0)
    res_ = np.asarray(cfg.cloud.merge_resolution)

    def cells(pts):
        q = pts.copy()
        q[..., 2] = wrap_angle(q[..., 2])
        return {tuple(r) for r in np.floor(q / res_).astype(int)}
    for p in range(3):
        assert cells(paths[p, :, -1]) == cells(c.points[p])          # every cell of slice p keeps a point


def test_pose_value_runs_the_kinematic_reduction_with_the_time_cost(lagged_build):
    cfg, res, out = lagged_build
    t = load_tables(out)
    v = t.value
    assert cfg.value.state == "pose" and v.state_axes == (0, 1, 2) and v.grid.shape == (21, 21, 12)
    assert v.dp_model["name"] == "unicycle" and json.loads(v.running_cost_json) == {
        "time": 1.0, "state": [0.0, 0.0, 0.0], "control": [0.0, 0.0]}
    assert t.manifest["values"]["main"] == {"state_axes": [0, 1, 2], "shape": [21, 21, 12]}
    assert t.symmetry == {"kind": "se2", "pose_axes": (0, 1, 2), "velocity_axes": (3,)}
    # the same DP as the unicycle config with the reduction's parameters and Ω_ε = value.controls
    from asmpc.offline import solve_value
    from asmpc.offline.value import problem_from_config
    p = problem_from_config(cfg)
    assert isinstance(p.model, Unicycle) and len(p.controls) == 15 and p.grid.ndim == 3
    np.testing.assert_allclose(solve_value(p).V, t.V, atol=0)


def test_full_value_runs_the_vehicle_over_every_state_axis(lagged, tmp_path):
    from asmpc.offline import build_tables
    text = LAGGED.replace("[value]\n", "[value]\nstate = \"full\"\n") \
        .replace("[controls]", "[model.parameters]\ntau_s = 4.0\n[controls]") \
        .replace("lower = [-6.0, -6.0, -3.141592653589793]", "lower = [-6.0, -6.0, -3.141592653589793, 0.0]") \
        .replace("upper = [6.0, 6.0, 3.141592653589793]", "upper = [6.0, 6.0, 3.141592653589793, 1.1]") \
        .replace("points = [21, 21, 12]", "points = [13, 13, 8, 3]")
    cfg = load_vehicle_config("full.toml", text=text)
    assert cfg.value.state == "full" and cfg.dp_model is cfg.model and cfg.value_state_axes == (0, 1, 2, 3)
    build_tables(cfg, tmp_path / "full.h5")
    t = load_tables(tmp_path / "full.h5")
    assert t.value.state_axes == (0, 1, 2, 3) and t.V.shape == (13, 13, 8, 3)
    assert t.value.dp_model["name"] == "lagged_unicycle" and t.attrs["/values/main"]["method"] == "shift"


@pytest.mark.parametrize("edit, key", [
    (lambda s: s.replace("[cloud.slices]\nlower = [0.2]\nupper = [1.0]\npoints = [3]\n", ""), "cloud.slices"),
    (lambda s: s.replace("lower = [0.2]", "lower = [0.2, 0.0]"), "cloud.slices.lower"),
    (lambda s: s.replace("points = [3]", "points = [1]"), "cloud.slices.upper"),
    (lambda s: s.replace("upper = [1.0]", "upper = [9.0]"), "cloud.slices.upper"),
    (lambda s: s.replace("points = [3]", "points = [3]\nselection = \"average\""), "cloud.slices.selection"),
    (lambda s: s.replace("points = [3]", "points = [3]\nspacing = 1"), "cloud.slices.spacing"),
    (lambda s: s.replace("[value]\n", "[value]\nstate = \"full\"\ncontrols = [5, 3]\n"), "value.controls"),
    (lambda s: s.replace("[value]\n", "[value]\ncontrols = [5]\n"), "value.controls"),
    (lambda s: s.replace("[value]\n", "[value]\nstate = \"velocity\"\n"), "value.state"),
    (lambda s: s.replace("merge_resolution = [0.1, 0.1, 0.1, 0.02]", "merge_resolution = [0.1, 0.1, 0.1]"),
     "cloud.merge_resolution"),
    (lambda s: s.replace("time = 1.0", "time = 0.0\ncontrol = [1.0, 0.0]"), "cost.time"),
])
def test_vehicle_config_slices_and_value_state_are_validated(lagged, edit, key):
    with pytest.raises(ConfigError) as e:
        load_vehicle_config("bad.toml", text=edit(LAGGED))
    assert e.value.key == key and e.value.source == "bad.toml", e.value


def test_unicycle_refuses_slices_and_a_pose_value(default_config_text):
    with pytest.raises(ConfigError) as e:
        load_vehicle_config("u.toml", text=default_config_text + "\n[cloud.slices]\nlower = [0.2]\n")
    assert e.value.key == "cloud.slices"
    with pytest.raises(ConfigError) as e:
        load_vehicle_config("u.toml", text=default_config_text.replace("[value]", "[value]\nstate = \"pose\""))
    assert e.value.key == "value.state" and "no velocity axes" in str(e.value)
    cfg = load_vehicle_config("u.toml", text=default_config_text)
    assert cfg.value.state == "full" and cfg.cloud.n_slices == 1 and cfg.dp_model is cfg.model


def test_canonical_hash_covers_the_new_keys(lagged):
    base = load_vehicle_config("a.toml", text=LAGGED).canonical_sha256
    for edit in (lambda s: s.replace("points = [3]", "points = [4]"),
                 lambda s: s.replace("points = [3]", "points = [3]\nselection = \"nearest\""),
                 lambda s: s.replace("points = [3]", "points = [3]\nmerge = \"middle\""),
                 lambda s: s.replace("[value]\n", "[value]\ncontrols = [7, 3]\n")):
        assert load_vehicle_config("b.toml", text=edit(LAGGED)).canonical_sha256 != base
    same = LAGGED.replace("[value]\n", "[value]\nstate = \"pose\"\ncontrols = [5, 3]\n")
    assert load_vehicle_config("c.toml", text=same).canonical_sha256 == base       # the defaults spelt out


def test_middle_merge_keeps_the_same_indices_as_the_middle_slice_net(lagged, tmp_path):
    from asmpc.offline.build import build_cloud_for
    from asmpc.offline.cloud import merge_epsilon_net
    cfg = load_vehicle_config("m.toml", text=LAGGED.replace("points = [3]", "points = [3]\nmerge = \"middle\""))
    sliced = build_cloud_for(cfg)
    union = build_cloud_for(load_vehicle_config("u.toml", text=LAGGED))
    assert sliced.middle == 1 and sliced.points.shape[0] == 3
    keep = merge_epsilon_net(sliced.paths[1, :, -1], sliced.cost[1], cfg.cloud.merge_resolution, (2,))
    assert len(keep) == sliced.points.shape[1] <= union.points.shape[1]


@pytest.mark.skipif(not hasattr(models, "Lauv") or not (EXAMPLES / "lauv_pose.toml").exists(),
                    reason="asmpc.models.lauv or examples/lauv_pose.toml not there yet")
def test_tiny_lauv_build(tmp_path):
    from asmpc.offline import build_tables
    from tests.conftest import edit_toml
    text = (EXAMPLES / "lauv_pose.toml").read_text()
    text = edit_toml(text, levels="[2, 3]", segments="1", reference_levels="[3, 5]")
    text = text.replace("points = [81, 81, 36]", "points = [21, 21, 12]").replace("points = [5, 7]", "points = [2, 3]")
    cfg = load_vehicle_config("lauv.toml", text=text)
    build_tables(cfg, tmp_path / "lauv.h5")
    t = load_tables(tmp_path / "lauv.h5", lazy=True)
    c = t.cloud
    assert c.n_slices == 6 and c.slice_axes == (3, 4) and t.value.state_axes == (0, 1, 2)
    starts = c.paths[:, 0, 0]                                         # (P, n): pose at 0, (u0, r0) on the grid
    np.testing.assert_array_equal(starts[:, :3], 0.0)
    np.testing.assert_allclose(starts[:, 3:], c.slice_states())


# --- v1 files ------------------------------------------------------------------------------------

def _write_v1(src, dst):
    """The small build rewritten in the schema-1 layout (/value/V, /cloud/..., schema_version 1)."""
    art = read_artifact(src)
    d, a = art.datasets, art.attrs
    with h5py.File(dst, "w", userblock_size=HEADER_BYTES) as f:
        for k, v in a["/"].items():
            if k != "manifest_json":
                f.attrs[k] = aio._attr_value(v)
        f.attrs["schema_version"] = 1
        for g_old, g_new in (("/model", "/model"), ("/value", "/values/main"), ("/cloud", "/clouds/main"),
                             ("/runtime", "/runtime"), ("/controls", "/controls"), ("/build", "/build")):
            g = f.require_group(g_old)
            for k, v in a[g_new].items():
                g.attrs[k] = aio._attr_value(v)
        for old, new in (("/value/V", "/values/main/V"), ("/cloud/points", "/clouds/main/points"),
                         ("/cloud/controls", "/clouds/main/controls"), ("/cloud/cost", "/clouds/main/cost"),
                         ("/cloud/paths", "/clouds/main/paths"), ("/controls/levels", "/controls/levels"),
                         ("/runtime/fallback_controls", "/runtime/fallback_controls"),
                         ("/runtime/fallback_point", "/runtime/fallback_point")):
            arr = np.asarray(d[new])
            arr = arr[0] if new.startswith("/clouds/") and new != "/clouds/main/controls" else arr
            f[old] = arr
            f[old].attrs["sha256"] = aio._attr_value(aio.dataset_digest(arr))
        f.attrs["structure_sha256"] = aio._attr_value(aio._file_structure_digest(f))
        f.attrs["attributes_sha256"] = aio._attr_value(aio._attributes_digest(f))
    seal_file(dst)


@pytest.mark.parametrize("lazy", [False, True])
def test_a_v1_file_is_refused_with_a_rebuild_message(small_build, tmp_path, lazy):
    p = tmp_path / "v1.h5"
    _write_v1(small_build.path, p)
    with h5py.File(p) as f:
        assert f.attrs["schema_version"] == 1 and "/cloud/points" in f and "/clouds" not in f
    with pytest.raises(ArtifactError) as e:
        load_tables(p, lazy=lazy)
    assert e.value.check == "schema_version" and str(p) in str(e.value)
    assert "schema_version is 1: rebuild it with asmpc-build (this runtime reads schema 2)" in str(e.value)


def test_asmpc_inspect_refuses_a_v1_file(small_build, tmp_path):
    p = tmp_path / "v1.h5"
    _write_v1(small_build.path, p)
    r = subprocess.run([sys.executable, "-m", "asmpc.inspect_cli", str(p)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "rebuild it with asmpc-build" in r.stderr, r.stderr


# --- many tables, lazy reading --------------------------------------------------------------------

def _with_aux_tables(src, dst):
    """The small build plus a second cloud and value table "aux" (copies of "main")."""
    art = read_artifact(src)
    d = {k: np.asarray(v) for k, v in art.datasets.items()}
    a = {g: dict(v) for g, v in art.attrs.items()}
    for k in ("points", "controls", "cost", "paths"):
        d[f"/clouds/aux/{k}"] = d[f"/clouds/main/{k}"]
    d["/values/aux/V"] = d["/values/main/V"] + 1.0
    a["/clouds/aux"], a["/values/aux"] = dict(a["/clouds/main"]), dict(a["/values/main"])
    man = json.loads(a["/"]["manifest_json"])
    man["clouds"]["aux"], man["values"]["aux"] = man["clouds"]["main"], man["values"]["main"]
    a["/"]["manifest_json"] = json.dumps(man)
    for k in ("format", "schema_version", "structure_sha256", "attributes_sha256"):
        a["/"].pop(k)
    write_artifact(dst, d, a)
    return dst


def _flip_in(path, dpath, reseal=True):
    with h5py.File(path) as f:
        off = f[dpath].id.get_offset() + f[dpath].id.get_storage_size() // 2
    with open(path, "r+b") as fh:
        fh.seek(off)
        b = fh.read(1)
        fh.seek(off)
        fh.write(bytes([b[0] ^ 0x04]))
    if reseal:
        seal_file(path)


@pytest.fixture
def multi(small_build, tmp_path):
    return _with_aux_tables(small_build.path, tmp_path / "multi.h5")


def test_many_tables_load_eager_and_lazy_alike(multi):
    eager, lazy = load_tables(multi), load_tables(multi, lazy=True)
    assert set(eager.clouds) == set(lazy.clouds) == {"main", "aux"} and lazy.lazy and not eager.lazy
    assert lazy.clouds.built == ("main",) and lazy.values.built == ("main",)      # only the default pair so far
    for name in ("main", "aux"):
        for k in ("points", "controls", "cost", "paths"):
            np.testing.assert_array_equal(getattr(eager.clouds[name], k), getattr(lazy.clouds[name], k))
        np.testing.assert_array_equal(eager.values[name].V, lazy.values[name].V)
    np.testing.assert_array_equal(lazy.values["aux"].V, lazy.V + 1.0)
    assert not lazy.cloud.points.flags.writeable and not lazy.V.flags.writeable
    assert eager.sha256 == lazy.sha256 == aio.file_sha256(multi)


def test_lazy_load_refuses_a_corrupt_table_only_when_it_is_used(multi):
    _flip_in(multi, "/clouds/aux/paths")                 # re-sealed: only the dataset's own digest can tell
    with pytest.raises(ArtifactError) as e:
        load_tables(multi)                               # eager: every table is verified at load
    assert e.value.check == "digest" and "/clouds/aux/paths" in str(e.value)
    art = read_artifact(multi, lazy=True)                # lazy: the load itself succeeds ...
    assert art.lazy and art.datasets.verified == ()
    t = load_tables(multi, lazy=True)
    np.testing.assert_array_equal(t.cloud_points, load_tables(multi, lazy=True).cloud.points[0])
    assert t.values["aux"].V.shape == t.V.shape          # ... other tables load ...
    with pytest.raises(ArtifactError) as e:
        t.clouds["aux"]                                  # ... and the corrupt one is refused at its first access
    assert e.value.check == "digest" and "/clouds/aux/paths" in str(e.value) and str(multi) in str(e.value)
    with pytest.raises(ArtifactError):
        dict(t.clouds.items())


def test_lazy_load_catches_a_file_changed_on_disk_at_first_access(multi):
    t = load_tables(multi, lazy=True)
    _flip_in(multi, "/clouds/aux/cost", reseal=False)    # after the load, in place (the map sees it)
    with pytest.raises(ArtifactError) as e:
        t.clouds["aux"]
    assert e.value.check == "digest" and "/clouds/aux/cost" in str(e.value)


def test_lazy_metadata_changed_between_the_seal_and_the_parse_is_refused(multi, monkeypatch):
    """libhdf5 reads only blocks that match the digests of the streaming pass."""
    real = aio._stream_seal

    def then_edit(path, fd, size, trusted):
        out = real(path, fd, size, trusted)
        with open(path, "r+b") as fh:                    # the HDF5 superblock/root group, after the check
            fh.seek(HEADER_BYTES + 60)
            b = fh.read(1)
            fh.seek(HEADER_BYTES + 60)
            fh.write(bytes([b[0] ^ 0x01]))
        return out
    monkeypatch.setattr(aio, "_stream_seal", then_edit)
    with pytest.raises(ArtifactError) as e:
        read_artifact(multi, lazy=True)
    assert e.value.check == "file_digest" and "changed on disk" in str(e.value)


@pytest.mark.parametrize("lazy", [False, True])
def test_seal_checks_hold_in_both_modes(small_build, tmp_path, lazy):
    p = tmp_path / "t.h5"
    shutil.copy(small_build.path, p)
    _flip_in(p, "/values/main/V", reseal=False)
    with pytest.raises(ArtifactError) as e:
        load_tables(p, lazy=lazy)
    assert e.value.check == "file_digest"
    shutil.copy(small_build.path, p)
    p.write_bytes(p.read_bytes()[:-10])
    with pytest.raises(ArtifactError) as e:
        load_tables(p, lazy=lazy)
    assert e.value.check == "file_digest" and "truncated" in str(e.value)
    shutil.copy(small_build.path, p)
    with pytest.raises(ArtifactError) as e:
        load_tables(p, lazy=lazy, max_bytes=p.stat().st_size - 1)
    assert e.value.check == "size"


def test_lazy_load_reads_only_the_tables_it_uses(multi, monkeypatch):
    """The lazy loader hashes the file once in chunks and never digests an unused dataset."""
    seen = []
    real = aio.dataset_digest
    monkeypatch.setattr(aio, "dataset_digest", lambda arr: (seen.append(arr.nbytes), real(arr))[1])
    t = load_tables(multi, lazy=True)
    with h5py.File(multi) as f:
        aux = f["/clouds/aux/paths"].id.get_storage_size()
    assert aux not in seen or seen.count(aux) == 1        # main/paths has the same size: digested once
    n = len(seen)
    t.clouds["aux"]
    assert len(seen) == n + 4                              # its 4 datasets, on first access


def test_tables_with_value_replaces_the_default_value(small_tables):
    t = small_tables.with_value(small_tables.V + 1.0)
    np.testing.assert_array_equal(t.V, small_tables.V + 1.0)
    assert t.cloud is small_tables.cloud and small_tables.V.flags.writeable is False


def test_lazy_load_checks_the_signature_before_streaming(multi, tmp_path):
    from asmpc.artifacts_schema import generate_key_pair
    a, a_pub = generate_key_pair(tmp_path / "a")
    b, b_pub = generate_key_pair(tmp_path / "b")
    seal_file(multi, signing_key=a)
    t = load_tables(multi, trusted_keys=[a_pub], lazy=True)
    assert t.signed_by == load_tables(multi, trusted_keys=[a_pub]).signed_by is not None
    with pytest.raises(ArtifactError) as e:
        load_tables(multi, trusted_keys=[b_pub], lazy=True)
    assert e.value.check == "untrusted_key"
    seal_file(multi)
    with pytest.raises(ArtifactError) as e:
        load_tables(multi, trusted_keys=[a_pub], lazy=True)
    assert e.value.check == "unsigned"
