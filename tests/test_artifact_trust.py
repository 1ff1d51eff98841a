"""Trust at every boundary (issue 8): the artifact is verified before it is parsed.

The tamper matrix edits copies of the small build in every way listed in the issue and
loads each copy in a separate worker process, each load under a watchdog timeout, so a
hang or a crash inside libhdf5 shows as a failure of its own instead of taking the suite
down. Three layers are shown separately:

- raw edits: the whole-file SHA-256 in the seal refuses them with hashlib, before HDF5;
- the same edits re-sealed (the digest has no secret: anyone can recompute it): the
  post-seal checks (superblock, structure, layout, per-dataset and attribute digests)
  still refuse every one;
- an attacker who recomputes every digest: the structural checks (links, virtual,
  external, filters, storage, declared shapes, size) and the semantic checks (finite,
  bounds, segments, fallback) refuse what would make the runtime read outside the file,
  block, allocate without bound, or step on nonsense. Only a signature stops a well-formed
  edit; the signing tests show that.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from asmpc.artifacts_schema import ArtifactError, generate_key_pair, read_artifact, seal_file
from asmpc.artifacts_schema import io as aio
from asmpc.artifacts_schema.seal import HEADER_BYTES
from asmpc.online import load_tables
from tests.conftest import ROOT

SEAL_CHECKS = {"seal", "file_digest"}
LOAD_TIMEOUT_S = 20.0

_WORKER = r"""
import faulthandler, json, sys
from asmpc.online import ArtifactError, load_tables
timeout = float(sys.argv[1])
for name, path, trusted in json.loads(sys.stdin.read()):
    faulthandler.dump_traceback_later(timeout, exit=True)     # a hung load kills this worker
    try:
        load_tables(path, trusted_keys=trusted)
        out = "accepted"
    except ArtifactError as e:
        out = "ArtifactError:" + e.check
    except BaseException as e:
        out = "other:" + type(e).__name__
    faulthandler.cancel_dump_traceback_later()
    print(json.dumps([name, out]), flush=True)
"""


def load_each(cases, timeout=LOAD_TIMEOUT_S) -> dict:
    """{name: outcome} for [(name, path, trusted_keys or None)], each load under ``timeout``.

    Outcomes: ``ArtifactError:CHECK``, ``accepted``, ``other:TYPE``, ``timeout``, ``crash:RC``.
    A worker that dies is restarted after the case that killed it.
    """
    todo = [[n, str(p), t] for n, p, t in cases]
    results = {}
    while todo:
        r = subprocess.run([sys.executable, "-c", _WORKER, str(timeout)], input=json.dumps(todo),
                           capture_output=True, text=True, cwd=ROOT, timeout=60 + timeout * len(todo))
        done = [json.loads(line) for line in r.stdout.splitlines() if line.startswith("[")]
        results.update(dict(done))
        todo = todo[len(done):]
        if todo:
            results[todo[0][0]] = "timeout" if "Timeout (" in r.stderr else f"crash:{r.returncode}"
            todo = todo[1:]
    return results


def _copy(src, dst) -> Path:
    shutil.copy(src, dst)
    return Path(dst)


def _attacker_reseal(path, digests=None):
    """What anyone can do without a key: recompute every digest, then the seal.

    ``digests``: {dataset path: sha256} to set instead of reading the data (for datasets
    whose data lies outside the file or cannot be read)."""
    digests = digests or {}
    with h5py.File(path, "r+") as f:
        def visit(name, obj):
            p = "/" + name
            if not isinstance(obj, h5py.Dataset):
                return
            if p in digests:
                obj.attrs["sha256"] = fixed(digests[p])
            elif obj.dtype.kind in "fiub" and obj.id.get_create_plist().get_layout() != h5py.h5d.VIRTUAL \
                    and obj.id.get_create_plist().get_external_count() == 0 and obj.id.get_storage_size() > 0:
                obj.attrs["sha256"] = fixed(aio.dataset_digest(obj[()]))
        f.visititems(visit)
        cfg = f.attrs.get("config_toml")
        if isinstance(cfg, bytes):
            import hashlib
            f.attrs["config_sha256"] = fixed(hashlib.sha256(cfg).hexdigest())
        f.attrs["structure_sha256"] = fixed(aio._file_structure_digest(f))
        f.attrs["attributes_sha256"] = fixed(aio._attributes_digest(f))
    seal_file(path)


def fixed(v):
    """A string as the writer stores it (fixed-length UTF-8); anything else unchanged."""
    return aio._attr_value(v)


def _all_attributes(path):
    out = []
    with h5py.File(path, "r") as f:
        out += [("/", k) for k in f.attrs]
        f.visititems(lambda n, o: out.extend(("/" + n, k) for k in o.attrs))
    return out


def _all_datasets(path):
    out = []
    with h5py.File(path, "r") as f:
        f.visititems(lambda n, o: out.append("/" + n) if isinstance(o, h5py.Dataset) else None)
    return out


def _mutated(v):
    """A different value of (about) the same type."""
    if isinstance(v, bytes):
        v = v.decode()
    if isinstance(v, str):
        return fixed(v + " ")
    if isinstance(v, (bool, np.bool_)):
        return not bool(v)
    if isinstance(v, np.ndarray):
        w = v.copy()
        if w.size == 0:
            return np.zeros(1)
        if w.dtype.kind == "b":
            w.flat[0] = not w.flat[0]
        elif w.dtype.kind in "SOU":
            w = np.asarray([str(x) + "x" for x in w.ravel()], dtype=h5py.string_dtype()).reshape(w.shape)
        else:
            w.flat[0] = w.flat[0] + 1
        return w
    return v + 1


def _edit_matrix(src: Path, out: Path) -> dict:
    """{name: path} of copies of ``src`` edited through h5py or byte by byte (not re-sealed)."""
    cases = {}

    def case(name):
        p = out / f"{len(cases):04d}.h5"
        _copy(src, p)
        cases[name] = p
        return p

    for d in _all_datasets(src):
        p = case(f"data-bytes {d}")
        with h5py.File(p, "r") as f:
            off, nbytes = f[d].id.get_offset(), f[d].id.get_storage_size()
        raw = bytearray(p.read_bytes())
        raw[off + nbytes // 2] ^= 0x10
        p.write_bytes(bytes(raw))
        p = case(f"data-h5py {d}")
        with h5py.File(p, "r+") as f:
            a = f[d][()]
            a.flat[0] = a.flat[0] + 1
            f[d][...] = a
        p = case(f"delete {d}")
        with h5py.File(p, "r+") as f:
            del f[d]
    for obj, k in _all_attributes(src):
        p = case(f"attr-mutate {obj}@{k}")
        with h5py.File(p, "r+") as f:
            f[obj].attrs[k] = _mutated(f[obj].attrs[k])
        p = case(f"attr-delete {obj}@{k}")
        with h5py.File(p, "r+") as f:
            del f[obj].attrs[k]
    p = case("add dataset /clouds/main/extra")
    with h5py.File(p, "r+") as f:
        x = np.arange(5.0)
        f["/clouds/main/extra"] = x
        f["/clouds/main/extra"].attrs["sha256"] = fixed(aio.dataset_digest(x))
        f["/clouds/main/extra"].attrs["units"] = fixed("")
    p = case("add dataset /values/extra/V")
    with h5py.File(p, "r+") as f:
        x = np.arange(5.0)
        f["/values/extra/V"] = x
        f["/values/extra/V"].attrs["sha256"] = fixed(aio.dataset_digest(x))
    p = case("add attribute /@extra")
    with h5py.File(p, "r+") as f:
        f.attrs["extra"] = 1
    p = case("add empty group /extra")
    with h5py.File(p, "r+") as f:
        f.create_group("extra")
    for n in (1, 4096):
        p = case(f"append {n} bytes")
        p.write_bytes(p.read_bytes() + bytes(n))
    size = src.stat().st_size
    for n in (0, 100, HEADER_BYTES - 1, HEADER_BYTES, HEADER_BYTES + 100, size // 2, size - 1):
        p = case(f"truncate to {n}")
        p.write_bytes(p.read_bytes()[:n])
    for off, what in ((0, "magic"), (8, "seal_version"), (10, "header_bytes"), (12, "digest_algorithm"),
                      (14, "signature_algorithm"), (16, "payload_bytes"), (24, "payload_sha256"),
                      (56, "key_id"), (100, "signature"), (160, "header_sha256"), (300, "reserved"),
                      (HEADER_BYTES, "signature"), (HEADER_BYTES + 40, "end-of-file address")):
        p = case(f"{'seal' if off < HEADER_BYTES else 'hdf5'} byte {off} ({what})")
        raw = bytearray(p.read_bytes())
        raw[off] ^= 0x01
        p.write_bytes(bytes(raw))
    return cases


@pytest.fixture(scope="module")
def matrix(small_build, tmp_path_factory):
    """Raw and re-sealed edits of every dataset and attribute, loaded in workers."""
    src = Path(small_build.path)
    raw_dir, sealed_dir = tmp_path_factory.mktemp("raw"), tmp_path_factory.mktemp("resealed")
    raw = _edit_matrix(src, raw_dir)
    sealed = {}
    for name, p in raw.items():
        q = _copy(p, sealed_dir / p.name)
        if q.stat().st_size >= HEADER_BYTES and not name.startswith("seal byte"):
            seal_file(q)                   # the attacker's re-seal of the user block only
            sealed[name] = q
    cases = [("raw " + n, p, None) for n, p in raw.items()] + [("resealed " + n, p, None) for n, p in sealed.items()]
    return raw, sealed, load_each(cases)


def test_matrix_covers_every_dataset_and_attribute(small_build, matrix):
    raw, _, _ = matrix
    datasets, attributes = _all_datasets(small_build.path), _all_attributes(small_build.path)
    assert len(datasets) >= 8 and len(attributes) >= 60
    for d in datasets:
        assert {f"data-bytes {d}", f"data-h5py {d}", f"delete {d}"} <= set(raw)
    for obj, k in attributes:
        assert {f"attr-mutate {obj}@{k}", f"attr-delete {obj}@{k}"} <= set(raw)


def test_every_raw_edit_is_refused_by_the_seal_before_hdf5(matrix):
    raw, _, res = matrix
    outcomes = {n: res["raw " + n] for n in raw}
    bad = {n: o for n, o in outcomes.items() if o.split(":")[-1] not in SEAL_CHECKS}
    assert not bad, bad
    assert len(outcomes) > 150


def test_every_resealed_edit_is_refused_by_a_check_after_the_seal(matrix):
    """Re-sealing is free, so these reach libhdf5: the inner checks must refuse each one."""
    _, sealed, res = matrix
    outcomes = {n: res["resealed " + n] for n in sealed}
    bad = {n: o for n, o in outcomes.items()
           if not o.startswith("ArtifactError:") or o.split(":", 1)[1] in SEAL_CHECKS}
    assert not bad, bad
    for n, o in outcomes.items():
        if n.startswith(("data-bytes", "data-h5py")):
            assert o == "ArtifactError:digest", (n, o)
        if n.startswith("add ") or n.startswith("delete "):
            assert o in ("ArtifactError:digest", "ArtifactError:layout"), (n, o)
    for n in ("append 1 bytes", "append 4096 bytes", "hdf5 byte 512 (signature)", "hdf5 byte 552 (end-of-file address)",
              f"truncate to {HEADER_BYTES}", f"truncate to {HEADER_BYTES + 100}"):
        assert outcomes[n] == "ArtifactError:superblock", (n, outcomes[n])


def test_a_corrupt_file_never_reaches_libhdf5(small_build, tmp_path, monkeypatch):
    p = _copy(small_build.path, tmp_path / "t.h5")
    raw = bytearray(p.read_bytes())
    raw[HEADER_BYTES + 200] ^= 0xFF            # inside HDF5 metadata
    p.write_bytes(bytes(raw))

    def no_hdf5(*a, **k):
        raise AssertionError("libhdf5 was asked to parse an unverified file")
    monkeypatch.setattr(aio.h5py, "File", no_hdf5)
    with pytest.raises(ArtifactError) as e:
        read_artifact(p)
    assert e.value.check == "file_digest" and str(p) in str(e.value)


# --- an attacker who recomputes every digest: structural checks ---------------------------

def _replace(f, dpath, make):
    """Replace dataset ``dpath`` (keeping its attributes) by ``make(f, name)``."""
    attrs = dict(f[dpath].attrs)
    del f[dpath]
    make(f, dpath)
    if dpath in f and not isinstance(f.get(dpath, getlink=True), (h5py.SoftLink, h5py.ExternalLink)):
        for k, v in attrs.items():
            f[dpath].attrs[k] = v


@pytest.fixture(scope="module")
def structural(small_build, tmp_path_factory):
    src = Path(small_build.path)
    d = tmp_path_factory.mktemp("structural")
    fifo = d / "fifo"
    os.mkfifo(fifo)
    with h5py.File(src) as f:
        cost = f["/clouds/main/cost"][()]
    N = cost.size
    want = aio.dataset_digest(cost)
    other = d / "other.h5"
    with h5py.File(other, "w") as g:
        g["/cost"] = cost
    rawfile = d / "cost.bin"
    rawfile.write_bytes(cost.astype("<f8").tobytes())
    cases, digests = {}, {}

    def vds(src_file):
        def make(f, name):
            lay = h5py.VirtualLayout(shape=cost.shape, dtype="f8")
            lay[...] = h5py.VirtualSource(str(src_file), "/cost", shape=cost.shape)
            f.create_virtual_dataset(name, lay, fillvalue=0)
        return make

    def external(target):
        return lambda f, name: f.create_dataset(name, shape=cost.shape, dtype="<f8",
                                                external=[(str(target), 0, 8 * N)])

    edits = {
        "virtual": vds(other), "virtual-fifo": vds(fifo),
        "external": external(rawfile), "external-fifo": external(fifo),
        "links-external": lambda f, name: f.__setitem__(name, h5py.ExternalLink(str(other), "/cost")),
        "links-external-fifo": lambda f, name: f.__setitem__(name, h5py.ExternalLink(str(fifo), "/cost")),
        "links-soft": lambda f, name: (f.__setitem__("/clouds/main/cost_data", cost),
                                       f.__setitem__(name, h5py.SoftLink("/clouds/main/cost_data"))),
        "links-hard-alias": lambda f, name: (f.__setitem__(name, cost),
                                             f.__setitem__("/clouds/main/alias", f[name])),
        "size-huge-declared": lambda f, name: f.create_dataset(name, shape=(200_000_000,), dtype="f8"),
        "size-huge-2d": lambda f, name: f.create_dataset(name, shape=(2 ** 20, 2 ** 20), dtype="f8"),
        "storage-declared-beyond-stored": lambda f, name: f.create_dataset(name, shape=(1, N + 10), dtype="f8"),
        "filters-gzip": lambda f, name: f.create_dataset(name, data=cost, chunks=cost.shape, compression="gzip"),
        "filters-shuffle": lambda f, name: f.create_dataset(name, data=cost, chunks=cost.shape, shuffle=True),
        "storage-chunked": lambda f, name: f.create_dataset(name, data=cost, chunks=(1, max(1, N // 2))),
        "dtype-compound": lambda f, name: f.create_dataset(name, data=np.zeros(cost.shape,
                                                                                 dtype=[("a", "f8"), ("b", "i4")])),
        "dtype-string": lambda f, name: f.create_dataset(name, data=np.array([["x"] * N],
                                                                               dtype=h5py.string_dtype())),
        "shape-beyond-layout": lambda f, name: f.create_dataset(name, data=np.append(cost, 1.0)[None]),
    }
    for i, (name, make) in enumerate(edits.items()):
        p = _copy(src, d / f"s{i:02d}.h5")
        with h5py.File(p, "r+") as f:
            _replace(f, "/clouds/main/cost", make)
        _attacker_reseal(p, {"/clouds/main/cost": want} if name.split("-")[0] in ("virtual", "external") else {})
        cases[name] = p
    p = _copy(src, d / "named-type.h5")
    with h5py.File(p, "r+") as f:
        f["/clouds/main/t"] = np.dtype("f8")
    _attacker_reseal(p)
    cases["structure-named-datatype"] = p
    p = _copy(src, d / "vlen.h5")
    with h5py.File(p, "r+") as f:
        f["/model"].attrs["name"] = "unicycle"        # h5py writes a str as a variable-length string
    _attacker_reseal(p)
    cases["dtype-variable-length-string"] = p
    p = _copy(src, d / "deep.h5")
    with h5py.File(p, "r+") as f:
        f.create_group("/a/b/c/d/e/f/g/h/i/j")
    _attacker_reseal(p)
    cases["structure-nested-too-deep"] = p
    p = _copy(src, d / "many.h5")
    with h5py.File(p, "r+") as f:
        for i in range(aio.MAX_OBJECTS + 50):
            f.create_group(f"/g{i}")
    _attacker_reseal(p)
    cases["structure-too-many-objects"] = p
    fifo_art = d / "artifact-fifo.h5"
    os.mkfifo(fifo_art)
    cases["regular-fifo"] = fifo_art
    (d / "link-to-fifo.h5").symlink_to(fifo_art)
    cases["regular-symlink-to-fifo"] = d / "link-to-fifo.h5"
    (d / "adir.h5").mkdir()
    cases["regular-directory"] = d / "adir.h5"
    return cases, load_each([(n, p, None) for n, p in cases.items()])


def test_structural_attacks_are_refused_by_name_without_reading_outside(structural):
    cases, res = structural
    assert len(cases) >= 20
    for name, outcome in res.items():
        check = name.split("-")[0]
        assert outcome == f"ArtifactError:{check}", (name, outcome)


def test_attacker_reseal_alone_is_accepted(small_build, tmp_path):
    """The control: the attacker's re-seal of an unedited copy loads, so the refusals above
    come from the edits, not from the re-seal helper."""
    p = _copy(small_build.path, tmp_path / "t.h5")
    _attacker_reseal(p)
    assert load_tables(p).segments == load_tables(small_build.path).segments


def test_size_cap_and_declared_bytes(small_build, tmp_path):
    p = _copy(small_build.path, tmp_path / "t.h5")
    with pytest.raises(ArtifactError) as e:
        load_tables(p, max_bytes=p.stat().st_size - 1)
    assert e.value.check == "size"
    load_tables(p, max_bytes=p.stat().st_size)


# --- an attacker who recomputes every digest: semantic checks -------------------------------

def _set(dpath, fn):
    def edit(f):
        a = f[dpath][()]
        b = fn(a.copy())
        del f[dpath]
        f[dpath] = b
    return edit


def _attr(group, name, value):
    def edit(f):
        f[group].attrs[name] = fixed(value)
    return edit


def _manifest(fn):
    def edit(f):
        m = json.loads(f.attrs["manifest_json"])
        fn(m)
        f.attrs["manifest_json"] = fixed(json.dumps(m))
    return edit


def _both(*edits):
    """Edits applied together (an attribute and the manifest entry that mirrors it)."""
    def edit(f):
        for e in edits:
            e(f)
    return edit


def _extra_value(f):
    """A value table that the manifest does not name (nobody would check it)."""
    f.copy(f["/values/main"], "/values/extra")


@pytest.fixture(scope="module")
def semantic(small_build, small_tables, tmp_path_factory):
    src = Path(small_build.path)
    d = tmp_path_factory.mktemp("semantic")
    hi = np.array([small_tables.model_parameters["max_turn_rate_radps"], small_tables.model_parameters["max_speed_mps"]])

    def nan_at(a):
        a.flat[a.size // 2] = np.nan
        return a

    def inf_at(a):
        a.flat[0] = np.inf
        return a

    def over(axis):
        def fn(a):
            a[(0,) * (a.ndim - 1) + (axis,)] = hi[axis] * 1.01 + 1e-6
            return a
        return fn

    edits = {
        "finite V nan": ("finite", _set("/values/main/V", nan_at)),
        "finite V inf": ("finite", _set("/values/main/V", inf_at)),
        "finite levels": ("finite", _set("/controls/levels", nan_at)),
        "finite points": ("finite", _set("/clouds/main/points", nan_at)),
        "finite controls": ("finite", _set("/clouds/main/controls", nan_at)),
        "finite cost": ("finite", _set("/clouds/main/cost", inf_at)),
        "finite paths": ("finite", _set("/clouds/main/paths", nan_at)),
        "bounds controls speed": ("bounds", _set("/clouds/main/controls", over(1))),
        "bounds controls turn": ("bounds", _set("/clouds/main/controls", over(0))),
        "bounds controls below": ("bounds", _set("/clouds/main/controls",
                                                 lambda a: (a.__setitem__((0, 0, 1), -1.0), a)[1])),
        "bounds levels": ("bounds", _set("/controls/levels", over(1))),
        "fallback controls nan": ("fallback", _set("/runtime/fallback_controls", nan_at)),
        "fallback controls bounds": ("fallback", _set("/runtime/fallback_controls", over(1))),
        "fallback controls shape": ("fallback", _set("/runtime/fallback_controls", lambda a: a[:-1])),
        "fallback point nan": ("fallback", _set("/runtime/fallback_point", nan_at)),
        "fallback point shape": ("fallback", _set("/runtime/fallback_point", lambda a: np.append(a, 0.0))),
        "fallback point 2d": ("fallback", _set("/runtime/fallback_point", lambda a: a[None])),
        "segments 0": ("segments", _attr("/clouds/main", "segments", 0)),
        "segments -1": ("segments", _attr("/clouds/main", "segments", -1)),
        "segments 3 (controls have 2)": ("segments", _attr("/clouds/main", "segments", 3)),
        "segments float": ("segments", _attr("/clouds/main", "segments", 2.0)),
        "segments string": ("segments", _attr("/clouds/main", "segments", "2")),
        "shape grid": ("shape", _attr("/values/main", "shape", np.array([31, 31, 15]))),
        "shape grid axes": ("shape", _attr("/values/main", "state_axes", json.dumps([0, 1]))),
        "shape cost": ("shape", _set("/clouds/main/cost", lambda a: a[:, :-1])),
        "shape cost slices": ("shape", _set("/clouds/main/cost", lambda a: np.concatenate([a, a]))),
        "shape paths": ("shape", _set("/clouds/main/paths", lambda a: a[..., :2])),
        "shape points slices": ("shape", _set("/clouds/main/points", lambda a: np.concatenate([a, a]))),
        "slices points": ("slices", _attr("/clouds/main", "slice_points", json.dumps([2]))),
        "slices not json": ("slices", _attr("/clouds/main", "slice_points", "[")),
        "slices bounds": ("slices", _attr("/clouds/main", "slice_lower", json.dumps([0.0]))),
        "slices axes": ("slices", _attr("/clouds/main", "slice_axes", json.dumps([2]))),
        "manifest not json": ("manifest", _attr("/", "manifest_json", "{")),
        "manifest default": ("manifest", _attr("/", "manifest_json", json.dumps(
            {"clouds": {"main": {}}, "values": {"main": {}}, "default": {"cloud": "x", "value": "main"}}))),
        "manifest name": ("manifest", _attr("/", "manifest_json", json.dumps(
            {"clouds": {"../main": {}}, "values": {"main": {}}, "default": {"cloud": "../main", "value": "main"}}))),
        "manifest slices": ("manifest", _manifest(lambda m: m["clouds"]["main"].__setitem__("slices", 2))),
        "manifest shape": ("manifest", _manifest(lambda m: m["values"]["main"].__setitem__("shape", [1, 2, 3]))),
        "manifest extra table": ("manifest", _extra_value),
        "manifest runtime cloud": ("manifest", _attr("/runtime", "cloud", "other")),
        "model unknown": ("model", _attr("/model", "name", "submarine")),
        "model parameters": ("model", _attr("/model", "parameters_json", json.dumps({"max_speed_mps": -1.0}))),
        "model parameter names": ("model", _attr("/model", "parameters_json", json.dumps({"warp": 9}))),
        "model states": ("model", _attr("/model", "state_names", json.dumps(["x", "y", "psi"]))),
        "model symmetry": ("model", _attr("/model", "symmetry_json", json.dumps(
            {"kind": "se2", "pose_axes": [1, 0, 2], "velocity_axes": []}))),
        "model disturbance": ("model", _attr("/model", "disturbance_names", json.dumps(["current_x"]))),
        "layout state_names": ("layout", _attr("/model", "state_names", "not json")),
        "invariance": ("invariance", _attr("/model", "invariance", "translation")),
        "attributes budget": ("attributes", _attr("/runtime", "budget_us", -5.0)),
        "attributes budget nan": ("attributes", _attr("/runtime", "budget_us", np.nan)),
        "attributes chunk": ("attributes", _attr("/runtime", "chunk_size", 0)),
        "attributes delta": ("attributes", _attr("/clouds/main", "delta_s", 0.0)),
        "attributes time": ("attributes", _both(_attr("/clouds/main", "time_s", -1.0),
                                                _manifest(lambda m: m["clouds"]["main"].__setitem__("time_s", -1.0)))),
        "attributes selection": ("attributes", _attr("/clouds/main", "selection", "average")),
        "attributes margin": ("attributes", _attr("/runtime", "obstacle_margin_m", -1.0)),
        "attributes v_max": ("attributes", _attr("/values/main", "v_max", np.inf)),
        "attributes target": ("attributes", _attr("/values/main", "target_json", "{")),
        "attributes kind": ("attributes", _attr("/values/main", "kind", "other")),
        "attributes dp_model": ("attributes", _attr("/values/main", "dp_model_json", json.dumps([1]))),
        "grid lower": ("grid", _attr("/values/main", "lower", np.array([-np.inf, -8.0, -np.pi]))),
        "grid upper<lower": ("grid", _attr("/values/main", "upper", np.array([-100.0, 8.0, np.pi]))),
        "grid state_axes": ("grid", _both(_attr("/values/main", "state_axes", json.dumps([0, 2, 1])),
                                          _manifest(lambda m: m["values"]["main"].__setitem__("state_axes", [0, 2, 1])))),
        "format": ("format", _attr("/", "format", "other")),
        "schema_version": ("schema_version", _attr("/", "schema_version", 1)),
        "schema_version 3": ("schema_version", _attr("/", "schema_version", 3)),
    }
    cases, expect = {}, {}
    for i, (name, (check, edit)) in enumerate(edits.items()):
        p = _copy(src, d / f"m{i:02d}.h5")
        with h5py.File(p, "r+") as f:
            edit(f)
        _attacker_reseal(p)
        cases[name], expect[name] = p, check
    return expect, load_each([(n, p, None) for n, p in cases.items()])


def test_semantic_checks_refuse_well_sealed_nonsense(semantic):
    expect, res = semantic
    bad = {n: (res[n], f"ArtifactError:{c}") for n, c in expect.items() if res[n] != f"ArtifactError:{c}"}
    assert not bad, bad


# --- signing -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def keys(tmp_path_factory):
    d = tmp_path_factory.mktemp("keys")
    a, a_pub = generate_key_pair(d / "a")
    b, b_pub = generate_key_pair(d / "b")
    return {"a": a, "a.pub": a_pub, "b": b, "b.pub": b_pub}


def test_signed_round_trip(small_build, keys, tmp_path):
    p = _copy(small_build.path, tmp_path / "signed.h5")
    seal_file(p, signing_key=keys["a"])
    t = load_tables(p, trusted_keys=[keys["a.pub"]])
    from asmpc.artifacts_schema.seal import key_id, load_public_key
    assert t.signed_by == key_id(load_public_key(keys["a.pub"])).hex()
    np.testing.assert_array_equal(t.V, load_tables(small_build.path).V)
    assert load_tables(p, trusted_keys=[keys["b.pub"], keys["a.pub"]]).signed_by == t.signed_by
    raw32 = load_public_key(keys["a.pub"]).public_bytes_raw()
    assert load_tables(p, trusted_keys=[raw32]).signed_by == t.signed_by        # raw 32-byte keys too
    assert load_tables(p).signed_by is None                 # no trusted keys: the signature is not checked


@pytest.mark.parametrize("how, check", [
    ("unsigned", "unsigned"),
    ("other key", "untrusted_key"),
    ("no trusted key", "untrusted_key"),
    ("edited, resealed without a key", "unsigned"),
    ("edited, signature kept", "signature"),
    ("payload edited", "file_digest"),
    ("garbage key file", "key"),
])
def test_trusted_keys_refuse(small_build, keys, tmp_path, how, check):
    p = _copy(small_build.path, tmp_path / "t.h5")
    trusted = [keys["a.pub"]]
    if how == "other key":
        seal_file(p, signing_key=keys["b"])
    elif how == "no trusted key":
        seal_file(p, signing_key=keys["a"])
        trusted = []
    elif how.startswith("edited"):
        seal_file(p, signing_key=keys["a"])
        signed_header = p.read_bytes()[:HEADER_BYTES]
        with h5py.File(p, "r+") as f:
            f["/runtime"].attrs["budget_us"] = 1e9
        _attacker_reseal(p)
        assert load_tables(p).budget_us == 1e9          # the edit itself is well-formed
        if how == "edited, signature kept":       # new digest, old key id and signature, header digest fixed
            import hashlib
            head = bytearray(p.read_bytes()[:HEADER_BYTES])
            head[14:16] = signed_header[14:16]
            head[56:152] = signed_header[56:152]
            head[152:184] = hashlib.sha256(bytes(head[:152])).digest()
            with open(p, "r+b") as fh:
                fh.write(bytes(head))
    elif how == "payload edited":
        seal_file(p, signing_key=keys["a"])
        raw = bytearray(p.read_bytes())
        raw[-100] ^= 1
        p.write_bytes(bytes(raw))
    elif how == "garbage key file":
        g = tmp_path / "garbage.pub"
        g.write_text("not a key")
        trusted = [g]
    with pytest.raises(ArtifactError) as e:
        load_tables(p, trusted_keys=trusted)
    assert e.value.check == check, e.value
    assert str(p) in str(e.value)


def test_cryptography_is_imported_only_with_trusted_keys(small_build, keys, tmp_path):
    p = _copy(small_build.path, tmp_path / "signed.h5")
    seal_file(p, signing_key=keys["a"])
    code = ("import sys; from asmpc.online import load_tables; load_tables({p!r}{kw}); "
            "print('cryptography' in sys.modules)")
    outs = [subprocess.run([sys.executable, "-c", code.format(p=str(p), kw=kw)], capture_output=True, text=True,
                           check=True, cwd=ROOT).stdout.strip()
            for kw in ("", f", trusted_keys=[{str(keys['a.pub'])!r}]")]
    assert outs == ["False", "True"]


def test_cli_signed_build_inspect_and_run(small_config_text, keys, tmp_path):
    """asmpc-build --sign, then asmpc-inspect / asmpc-run --trusted-key: right key 0, other key 2."""
    cfg = tmp_path / "small.toml"
    cfg.write_text(small_config_text)
    out = tmp_path / "signed.h5"
    py = [sys.executable, "-m", "asmpc.cli"]
    r = subprocess.run(py + ["build", str(cfg), "-o", str(out), "--quiet", "--sign", str(keys["a"])],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    ok = subprocess.run([sys.executable, "-m", "asmpc.inspect_cli", str(out), "--trusted-key", str(keys["a.pub"])]
                        if (ROOT / "asmpc" / "inspect_cli.py").exists() else
                        py + ["inspect", str(out), "--trusted-key", str(keys["a.pub"])],
                        capture_output=True, text=True, cwd=ROOT)
    assert ok.returncode == 0, ok.stderr
    scenario = str(ROOT / "examples" / "thesis_5_6_2.toml")
    for key in ("b.pub",):
        r = subprocess.run(py + ["run", str(cfg), "--scenario", scenario, "--tables", str(out),
                                 "--trusted-key", str(keys[key])], capture_output=True, text=True, cwd=ROOT)
        assert r.returncode == 2 and "untrusted_key" in r.stderr and str(out) in r.stderr, r.stderr
    unsigned = tmp_path / "unsigned.h5"
    _copy(out, unsigned)
    seal_file(unsigned)
    r = subprocess.run(py + ["run", str(cfg), "--scenario", scenario, "--tables", str(unsigned),
                             "--trusted-key", str(keys["a.pub"]), "--trusted-key", str(keys["b.pub"])],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "unsigned" in r.stderr, r.stderr
    r = subprocess.run(py + ["build", str(cfg), "-o", str(tmp_path / "x.h5"), "--quiet", "--sign",
                             str(keys["a.pub"])], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "private key" in r.stderr, r.stderr


# --- builds --------------------------------------------------------------------------------------

def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _tiny(path, **kw):
    return aio.write_artifact(path, {"/x": np.arange(3.0)}, {"/": {"note": "tiny"}}, **kw)


def test_stale_temporaries_of_dead_builds_are_removed(tmp_path):
    out = tmp_path / "out.h5"
    dead = tmp_path / f".out.h5.tmp-{_dead_pid()}"
    alive = tmp_path / f".out.h5.tmp-{os.getppid()}"
    other = tmp_path / f".other.h5.tmp-{_dead_pid()}"
    for p in (dead, alive, other):
        p.write_bytes(b"partial")
    _tiny(out)
    assert not dead.exists() and alive.exists() and other.exists() and out.exists()


def test_build_checks_the_output_before_any_work(small_config, tmp_path, monkeypatch):
    import asmpc.offline.build as build

    def no_work(*a, **k):
        raise AssertionError("the build started before the output was checked")
    monkeypatch.setattr(build, "build_cloud_for", no_work)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OSError):
        build.build_tables(small_config, blocker / "out.h5")     # parent is a file
    (tmp_path / "dir.h5").mkdir()
    with pytest.raises(OSError):
        build.build_tables(small_config, tmp_path / "dir.h5")     # output is a folder
    stale = tmp_path / f".ok.h5.tmp-{_dead_pid()}"
    stale.write_bytes(b"partial")
    with pytest.raises(AssertionError, match="before the output"):
        build.build_tables(small_config, tmp_path / "ok.h5")      # writable: the work starts
    assert not stale.exists()


def test_a_refused_output_leaves_the_previous_file(tmp_path):
    out = tmp_path / "out.h5"
    out.write_bytes(b"previous build")

    def refuse(tmp):
        assert Path(tmp).exists() and Path(tmp) != out
        raise ArtifactError(tmp, "finite", "the build wrote NaN")
    with pytest.raises(ArtifactError) as e:
        _tiny(out, verify=refuse)
    assert e.value.check == "finite" and str(out) in str(e.value) and "left as it was" in str(e.value)
    assert out.read_bytes() == b"previous build"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.h5"]


def test_asmpc_build_exits_2_on_a_post_build_refusal(small_config_text, tmp_path, monkeypatch):
    from click.testing import CliRunner
    from asmpc import cli
    import asmpc.online.tables as tables
    cfg = tmp_path / "small.toml"
    cfg.write_text(small_config_text)
    out = tmp_path / "out.h5"
    out.write_bytes(b"previous build")

    def refuse(path, trusted_keys=None, **kw):
        raise ArtifactError(path, "bounds", "a control outside the model's bounds")
    monkeypatch.setattr(tables, "load_tables", refuse)
    r = CliRunner().invoke(cli.build_main, [str(cfg), "-o", str(out), "--quiet"])
    assert r.exit_code == 2, r.output
    assert out.read_bytes() == b"previous build"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.h5", "small.toml"]


def test_keygen_command(tmp_path):
    key = tmp_path / "fleet"
    cmd = [sys.executable, "-m", "asmpc.artifacts_schema.seal", "keygen", str(key)]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0 and "key id" in r.stdout, r.stderr
    assert key.stat().st_mode & 0o777 == 0o600 and b"PRIVATE KEY" in key.read_bytes()
    assert b"PUBLIC KEY" in (tmp_path / "fleet.pub").read_bytes()
    again = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert again.returncode == 2 and "not overwriting" in again.stderr


def test_refusals_allocate_less_than_twice_the_file(structural, matrix):
    """Python/numpy allocations (tracemalloc) before a refusal stay under 2x the file size,
    for huge declared shapes and for a re-sealed file whose last dataset is corrupt."""
    import tracemalloc
    cases, _ = structural
    _, sealed, _ = matrix
    paths = [cases[n] for n in ("size-huge-declared", "size-huge-2d", "storage-declared-beyond-stored")]
    paths += [sealed["data-bytes /values/main/V"], sealed["data-bytes /runtime/fallback_point"]]
    for p in paths:
        tracemalloc.start()
        try:
            with pytest.raises(ArtifactError):
                load_tables(p)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert peak < 2 * p.stat().st_size, (p, peak, p.stat().st_size)
