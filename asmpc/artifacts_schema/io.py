"""Atomic, digest-checked reading and writing of asmpc artifacts (HDF5 via h5py)."""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from asmpc.artifacts_schema.layout import ATTRIBUTES, DATASETS, FORMAT, OPTIONAL_DATASETS, SCHEMA_VERSION


class ArtifactError(Exception):
    """An artifact was refused. ``check`` names the failed check, ``path`` the file."""

    def __init__(self, path, check: str, detail: str):
        self.path, self.check, self.detail = str(path), check, detail
        super().__init__(f"{path}: refused ({check}): {detail}")


def dataset_digest(arr: np.ndarray) -> str:
    """SHA-256 over dtype, shape and C-order bytes of an array."""
    a = np.ascontiguousarray(arr)
    h = hashlib.sha256()
    h.update(a.dtype.str.encode())
    h.update(repr(tuple(a.shape)).encode())
    h.update(a.tobytes())
    return h.hexdigest()


def _plain(v):
    """Attribute value -> JSON-able plain Python (for the attribute digest)."""
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.ndarray):
        return [_plain(x) for x in v.tolist()] if v.dtype.kind not in "SO" else [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, float) and not np.isfinite(v):
        return repr(v)
    return v


def _attributes_digest(f: h5py.File) -> str:
    items = {}

    def visit(name, obj):
        for k, v in obj.attrs.items():
            if name == "/" and k == "attributes_sha256":
                continue
            items[f"{name}@{k}"] = _plain(v)
    visit("/", f)
    f.visititems(lambda n, o: visit("/" + n, o))
    return hashlib.sha256(json.dumps(items, sort_keys=True, default=str).encode()).hexdigest()


def write_artifact(path, datasets: dict, attrs: dict) -> str:
    """Write ``datasets`` {path: array} and ``attrs`` {group: {name: value}} atomically.

    The file is written to a temporary name in the same folder, flushed, fsynced and then
    renamed over ``path``, so an interrupted build never leaves a half-written artifact.
    Returns the SHA-256 of the finished file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with h5py.File(tmp, "w") as f:
            for group, a in attrs.items():
                g = f.require_group(group) if group != "/" else f
                for k, v in a.items():
                    g.attrs[k] = v
            for dpath, arr in datasets.items():
                arr = np.asarray(arr)
                ds = f.create_dataset(dpath, data=arr)   # contiguous, uncompressed
                ds.attrs["sha256"] = dataset_digest(arr)
                ds.attrs["units"] = {**DATASETS, **OPTIONAL_DATASETS}.get(dpath, ("", "", "", ""))[2]
            f.attrs["format"] = FORMAT
            f.attrs["schema_version"] = SCHEMA_VERSION
            f.attrs["attributes_sha256"] = _attributes_digest(f)
            f.flush()
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return file_sha256(path)


def file_sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass(frozen=True)
class Artifact:
    """A verified artifact held in memory: datasets and attributes by path."""
    path: str
    sha256: str
    datasets: dict = field(repr=False)
    attrs: dict = field(repr=False)

    def attr(self, group: str, name: str):
        return self.attrs[group][name]

    def json_attr(self, group: str, name: str):
        return json.loads(self.attrs[group][name])


def read_artifact(path) -> Artifact:
    """Open, verify and load an artifact; raises :class:`ArtifactError` naming the check.

    Checks, in order: the file exists and is HDF5 (not truncated); format and
    schema_version; every required group attribute and dataset is present; every dataset
    matches its SHA-256; the attribute digest; config_sha256 against config_toml.
    """
    path = Path(path)
    if not path.is_file():
        raise ArtifactError(path, "exists", "no such file")
    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError) as e:
        raise ArtifactError(path, "readable", f"not a readable HDF5 file (truncated or corrupt?): {e}") from None
    try:
        with f:
            fmt = _plain(f.attrs.get("format", ""))
            if fmt != FORMAT:
                raise ArtifactError(path, "format", f"format attribute is {fmt!r}, expected {FORMAT!r}")
            ver = _plain(f.attrs.get("schema_version", None))
            if not isinstance(ver, int) or ver != SCHEMA_VERSION:
                raise ArtifactError(path, "schema_version",
                                    f"schema_version is {ver!r}; this runtime reads version {SCHEMA_VERSION} only")
            attrs = {}
            for group, names in ATTRIBUTES.items():
                if group != "/" and group not in f:
                    raise ArtifactError(path, "layout", f"group {group} is missing")
                g = f if group == "/" else f[group]
                for k in names:
                    if k not in g.attrs:
                        raise ArtifactError(path, "layout", f"attribute {group}@{k} is missing")
            all_groups = ["/"] + ["/" + n for n, o in _walk(f) if isinstance(o, h5py.Group)]
            for group in all_groups:
                g = f if group == "/" else f[group]
                attrs[group] = {k: _plain(v) for k, v in g.attrs.items()}
            datasets = {}
            for dpath in DATASETS:
                if dpath not in f:
                    raise ArtifactError(path, "layout", f"dataset {dpath} is missing")
            for name, obj in _walk(f):
                if not isinstance(obj, h5py.Dataset):
                    continue
                dpath = "/" + name
                try:
                    arr = obj[()]
                except (OSError, ValueError) as e:
                    raise ArtifactError(path, "readable", f"dataset {dpath} cannot be read: {e}") from None
                want = _plain(obj.attrs.get("sha256", ""))
                if dataset_digest(arr) != want:
                    raise ArtifactError(path, "digest", f"dataset {dpath} does not match its SHA-256 (corrupted or tampered)")
                datasets[dpath] = arr
            if _attributes_digest(f) != _plain(f.attrs["attributes_sha256"]):
                raise ArtifactError(path, "digest", "attributes do not match attributes_sha256 (tampered)")
            cfg = attrs["/"]["config_toml"]
            if hashlib.sha256(cfg.encode()).hexdigest() != attrs["/"]["config_sha256"]:
                raise ArtifactError(path, "digest", "config_toml does not match config_sha256")
    except ArtifactError:
        raise
    except (OSError, KeyError, ValueError, RuntimeError) as e:
        raise ArtifactError(path, "readable", f"{type(e).__name__}: {e}") from None
    return Artifact(str(path), file_sha256(path), datasets, attrs)


def _walk(f):
    out = []
    f.visititems(lambda n, o: out.append((n, o)))
    return out
