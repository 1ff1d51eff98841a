"""Atomic, sealed and digest-checked reading and writing of asmpc artifacts (HDF5 via h5py).

Reading verifies in layers (docs/artifact_schema.md, "Checks, in order"):

1. the file itself, with ``os.stat`` and no HDF5: it exists, is a regular file (a FIFO never
   blocks the loader), is under the size cap; it is read once into memory;
2. the seal in the HDF5 user block, with hashlib only (``seal.py``): header, optional
   Ed25519 signature against trusted keys, SHA-256 of every byte after the header. A file
   that fails here never reaches libhdf5;
3. the HDF5 structure, before any dataset is read (after a bytes-level superblock check
   just before libhdf5 opens the file): hard links only, no virtual datasets, no external
   storage, no filters, contiguous or compact storage that holds exactly the declared
   bytes inside the file, plain numeric types, bounded attributes, fixed-length strings
   only (libhdf5's global-heap parser is never reached);
4. the schema: format, schema_version (2; a v1 file is refused with a rebuild message),
   the manifest of named tables, required groups/attributes/datasets, the structure digest
   (every group and dataset, their types and shapes), every shape against the symbols of
   the layout (n, m; per cloud P, N, K, S; per value table its grid);
5. the content: the attribute digest, the config digest, every dataset against its SHA-256.

Eager mode (the default): the bytes HDF5 parses are the bytes that were hashed (the
in-memory copy), so a file changed after the check cannot slip unverified metadata into the
parser. Dataset arrays are read-only views of those bytes (libhdf5 parses metadata only),
so a load holds about one file size in memory, whatever it refuses.

Lazy mode (``lazy=True``): the seal is checked by streaming the file, which is then mapped
read-only; libhdf5 gets only blocks that match digests taken in the streaming pass, and each
dataset is a zero-copy view of the map checked against its SHA-256 on its first access.
"""

from __future__ import annotations

import hashlib
import io as _io
import json
import math
import os
import mmap
import stat
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from asmpc.artifacts_schema import seal as _seal
from asmpc.artifacts_schema.layout import (FORMAT, SCHEMA_VERSION, LayoutProblem, check_shapes, check_tree,
                                           dataset_units, parse_manifest, required_attributes, required_datasets)

#: largest artifact read (bytes); ``ASMPC_MAX_ARTIFACT_BYTES`` overrides it
DEFAULT_MAX_BYTES = 4 << 30
MAX_OBJECTS = 2048         # groups + datasets in one file (the writer makes 8 per cloud, 3 per value table, ~10 more)
MAX_DEPTH = 8
MAX_ATTRIBUTES = 256       # per object
MAX_ATTRIBUTE_BYTES = 1 << 20
MAX_RANK = 8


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
    h.update(memoryview(a.reshape(-1)).cast("B") if a.size else b"")     # the C-order bytes, no copy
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


def _digest_items(items: dict) -> str:
    return hashlib.sha256(json.dumps(items, sort_keys=True, default=str).encode()).hexdigest()


def _structure_items(groups, datasets) -> list:
    """[path, kind, dtype, shape] of every group and dataset, sorted (for structure_sha256)."""
    items = [[g, "group", "", []] for g in groups]
    items += [[d, "dataset", dt, list(shape)] for d, (dt, shape) in datasets.items()]
    return sorted(items)


def _structure_digest(items) -> str:
    return hashlib.sha256(json.dumps(items, sort_keys=True).encode()).hexdigest()


def _file_structure_digest(f: h5py.File) -> str:
    groups, datasets = ["/"], {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            datasets["/" + name] = (obj.dtype.str, tuple(obj.shape))
        else:
            groups.append("/" + name)
    f.visititems(visit)
    return _structure_digest(_structure_items(groups, datasets))


def _attributes_digest(f: h5py.File) -> str:
    items = {}

    def visit(name, obj):
        for k, v in obj.attrs.items():
            if name == "/" and k == "attributes_sha256":
                continue
            items[f"{name}@{k}"] = _plain(v)
    visit("/", f)
    f.visititems(lambda n, o: visit("/" + n, o))
    return _digest_items(items)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True               # alive, another user's
    except OSError:
        return True
    return True


def remove_stale_temporaries(path) -> list[Path]:
    """Remove ``.NAME.tmp-PID`` files next to ``path`` left by builds whose PID is dead."""
    path = Path(path)
    removed = []
    prefix = f".{path.name}.tmp-"
    try:
        entries = list(path.parent.iterdir())
    except OSError:
        return removed
    for p in entries:
        if not p.name.startswith(prefix):
            continue
        pid = p.name[len(prefix):]
        if not pid.isdigit() or int(pid) == os.getpid() or _pid_alive(int(pid)):
            continue
        try:
            if p.is_file() and not p.is_symlink():
                p.unlink()
                removed.append(p)
        except OSError:
            pass
    return removed


def check_writable(path) -> None:
    """Raise OSError unless ``path`` can be written atomically (its folder takes a new file).

    A probe file is created and removed in the folder (permission bits alone say nothing
    for root or on read-only mounts). ``path`` itself may not be a folder or a non-regular file.
    """
    path = Path(path)
    if path.exists() and not path.is_file():
        raise IsADirectoryError(21, "is a directory or not a regular file", str(path)) if path.is_dir() else \
            OSError(22, "exists and is not a regular file", str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    probe = path.with_name(f".{path.name}.probe-{os.getpid()}")
    fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.close(fd)
    probe.unlink()


def _attr_value(v):
    """Strings are stored fixed-length (UTF-8 bytes), never variable-length: a variable-length
    string lives in HDF5's global heap, whose parser libhdf5 can be driven to hang or to
    allocate gigabytes by a single flipped length (measured by benchmarks/bench_tamper.py)."""
    if isinstance(v, str):
        b = v.encode("utf-8")
        return np.array(b, dtype=f"S{max(1, len(b))}")
    return v


def write_artifact(path, datasets: dict, attrs: dict, *, signing_key=None, verify=None) -> str:
    """Write ``datasets`` {path: array} and ``attrs`` {group: {name: value}} atomically, sealed.

    The file is written to a temporary name in the same folder (stale ones of dead builds
    are removed first) with a 512-byte user block, sealed (SHA-256 of the payload, signed
    with ``signing_key`` when given), fsynced, passed to ``verify(tmp_path)`` when given, and
    only then renamed over ``path``: an interrupted or refused build leaves the previous
    file in place. Returns the SHA-256 of the finished file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with h5py.File(tmp, "w", userblock_size=_seal.HEADER_BYTES) as f:
            for group, a in attrs.items():
                g = f.require_group(group) if group != "/" else f
                for k, v in a.items():
                    g.attrs[k] = _attr_value(v)
            for dpath, arr in datasets.items():
                arr = np.asarray(arr)
                ds = f.create_dataset(dpath, data=arr)   # contiguous, uncompressed
                ds.attrs["sha256"] = _attr_value(dataset_digest(arr))
                ds.attrs["units"] = _attr_value(dataset_units(dpath))
            f.attrs["format"] = _attr_value(FORMAT)
            f.attrs["schema_version"] = SCHEMA_VERSION
            f.attrs["structure_sha256"] = _attr_value(_file_structure_digest(f))
            f.attrs["attributes_sha256"] = _attr_value(_attributes_digest(f))
            f.flush()
        _seal.seal_file(tmp, signing_key)       # fsyncs
        if verify is not None:
            try:
                verify(tmp)
            except ArtifactError as e:
                raise ArtifactError(path, e.check, f"the build's own output was refused ({e.detail}); "
                                                   f"{path} is left as it was") from None
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    try:
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass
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
    signed_by: str | None = None        # key id (hex) when verified against trusted keys
    lazy: bool = False                  # datasets checked on first access (read_artifact(lazy=True))

    def attr(self, group: str, name: str):
        return self.attrs[group][name]

    def json_attr(self, group: str, name: str):
        return json.loads(self.attrs[group][name])


class _Memory(_io.RawIOBase):
    """A read-only file over verified bytes, for h5py's ``fileobj`` driver (no copy)."""

    def __init__(self, buf):
        self._m = memoryview(buf).toreadonly()
        self._p = 0

    def readable(self):
        return True

    def seekable(self):
        return True

    def seek(self, off, whence=0):
        base = {0: 0, 1: self._p, 2: len(self._m)}[whence]
        self._p = max(0, base + off)
        return self._p

    def tell(self):
        return self._p

    def readinto(self, b):
        n = max(0, min(len(b), len(self._m) - self._p))
        b[:n] = self._m[self._p:self._p + n]
        self._p += n
        return n


def _max_bytes(max_bytes):
    if max_bytes is not None:
        return int(max_bytes)
    try:
        return int(os.environ.get("ASMPC_MAX_ARTIFACT_BYTES", DEFAULT_MAX_BYTES))
    except ValueError:
        return DEFAULT_MAX_BYTES


def _kind(mode) -> str:
    for test, name in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device")):
        if test(mode):
            return name
    return "not a regular file"


def read_file_bytes(path, max_bytes=None) -> bytearray:
    """The whole file, read once, after ``os.stat`` says it is a regular file under the cap."""
    fd, size = _open_regular(path, _max_bytes(max_bytes))
    try:
        buf = bytearray(size)
        view, got = memoryview(buf), 0
        while got < size:
            n = os.readv(fd, [view[got:]])
            if n == 0:
                break
            got += n
        if got != size or os.read(fd, 1):
            raise ArtifactError(path, "size", "the file changed size while it was read")
        return buf
    except OSError as e:
        raise ArtifactError(path, "readable", f"cannot read: {e.strerror or e}") from None
    finally:
        os.close(fd)


_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def check_superblock(path, raw, size: int | None = None) -> None:
    """Bytes-level check, before libhdf5: the HDF5 superblock starts right after the seal
    header, with that header as its user block, and the file ends where HDF5 says it ends
    (nothing appended). ``raw``: the file's bytes (at least its first 560); ``size``: the
    file size (default ``len(raw)``)."""
    import struct
    size = len(raw) if size is None else size
    ub = _seal.HEADER_BYTES
    sb = bytes(raw[ub:ub + 48])
    if len(sb) < 48 or sb[:8] != _HDF5_SIGNATURE:
        raise ArtifactError(path, "superblock", f"no HDF5 superblock at offset {ub}")
    version = sb[8]
    if version in (0, 1):
        offsets = sb[13]
        base, _, eof = struct.unpack_from("<QQQ", sb, 24 if version == 0 else 28)
    elif version in (2, 3):
        offsets = sb[9]
        base, _, eof = struct.unpack_from("<QQQ", sb, 12)
    else:
        raise ArtifactError(path, "superblock", f"HDF5 superblock version {version} unknown")
    if offsets != 8:
        raise ArtifactError(path, "superblock", f"HDF5 offsets of {offsets} bytes; artifacts use 8")
    if base != ub:
        raise ArtifactError(path, "superblock", f"HDF5 base address {base}, expected {ub} (the seal header)")
    if eof != size:
        raise ArtifactError(path, "superblock", f"HDF5 says the file ends at byte {eof}; it has {size} "
                                                f"({'bytes appended' if eof < size else 'truncated'})")


def _check_dataset(path, name, dsid, file_bytes, cap) -> tuple:
    """Structural checks of one dataset before anything of it is read; returns its shape."""
    dcpl = dsid.get_create_plist()
    layout = dcpl.get_layout()
    if layout == h5py.h5d.VIRTUAL:
        raise ArtifactError(path, "virtual", f"dataset {name} is a virtual dataset (data mapped from other files)")
    if dcpl.get_external_count() > 0:
        raise ArtifactError(path, "external", f"dataset {name} keeps its data in external files")
    nf = dcpl.get_nfilters()
    if nf > 0:
        ids = [dcpl.get_filter(i)[0] for i in range(nf)]
        raise ArtifactError(path, "filters", f"dataset {name} uses filters {ids}; artifacts are written unfiltered")
    if layout not in (h5py.h5d.CONTIGUOUS, h5py.h5d.COMPACT):
        raise ArtifactError(path, "storage", f"dataset {name} has storage layout {layout}; "
                                             "artifacts use contiguous or compact storage")
    tid = dsid.get_type()
    cls, size = tid.get_class(), tid.get_size()
    if not ((cls == h5py.h5t.FLOAT and size in (4, 8)) or (cls == h5py.h5t.INTEGER and size in (1, 2, 4, 8))):
        raise ArtifactError(path, "dtype", f"dataset {name} has HDF5 type class {cls}, size {size}; "
                                           "expected float32/64 or an integer")
    space = dsid.get_space()
    kind = space.get_simple_extent_type()
    if kind == h5py.h5s.SCALAR:
        shape = ()
    elif kind == h5py.h5s.SIMPLE:
        shape = tuple(int(d) for d in space.shape)
    else:
        raise ArtifactError(path, "shape", f"dataset {name} has an empty (null) dataspace")
    if len(shape) > MAX_RANK:
        raise ArtifactError(path, "shape", f"dataset {name} has rank {len(shape)} > {MAX_RANK}")
    nbytes = math.prod(shape) * size
    if nbytes > cap or nbytes > file_bytes:
        raise ArtifactError(path, "size", f"dataset {name} declares shape {shape} ({nbytes} bytes) in a "
                                          f"{file_bytes}-byte file (cap {cap})")
    stored = dsid.get_storage_size()
    if stored != nbytes:
        raise ArtifactError(path, "storage", f"dataset {name} declares {nbytes} bytes and stores {stored}")
    if layout == h5py.h5d.CONTIGUOUS and nbytes > 0:
        off = dsid.get_offset()
        if off is None or off < _seal.HEADER_BYTES or off + nbytes > file_bytes:
            raise ArtifactError(path, "storage", f"dataset {name}: its data ({nbytes} bytes at {off}) lies "
                                                 f"outside the {file_bytes}-byte file")
    return shape


_ATTR_CLASSES = (h5py.h5t.STRING, h5py.h5t.FLOAT, h5py.h5t.INTEGER, h5py.h5t.ENUM)


def _read_attrs(path, name, obj) -> dict:
    out = {}
    names = list(obj.attrs.keys())
    if len(names) > MAX_ATTRIBUTES:
        raise ArtifactError(path, "size", f"{name} has {len(names)} attributes (max {MAX_ATTRIBUTES})")
    for k in names:
        aid = h5py.h5a.open(obj.id, k.encode())
        tid = aid.get_type()
        cls = tid.get_class()
        if cls not in _ATTR_CLASSES:
            raise ArtifactError(path, "dtype", f"attribute {name}@{k} has HDF5 type class {cls}")
        if cls == h5py.h5t.STRING and tid.is_variable_str():
            raise ArtifactError(path, "dtype", f"attribute {name}@{k} is a variable-length string; artifacts "
                                               "store fixed-length strings (the global heap is never parsed)")
        space = aid.get_space()
        n = 1 if space.get_simple_extent_type() == h5py.h5s.SCALAR else math.prod(space.shape or (0,))
        if n * aid.get_type().get_size() > MAX_ATTRIBUTE_BYTES or aid.get_storage_size() > MAX_ATTRIBUTE_BYTES:
            raise ArtifactError(path, "size", f"attribute {name}@{k} declares over {MAX_ATTRIBUTE_BYTES} bytes")
        out[k] = _plain(obj.attrs[k])
    return out


def _walk(path, f, file_bytes, cap):
    """Every group and dataset reachable by hard links, checked before any data is read.

    Returns ({group path: attrs}, {dataset path: (h5py.Dataset, shape, attrs)}).
    """
    groups = {"/": _read_attrs(path, "/", f)}
    datasets = {}
    seen = {h5py.h5o.get_info(f.id).addr}
    todo = [("/", f, 0)]
    count = 1
    while todo:
        gname, g, depth = todo.pop()
        for k in list(g.keys()):
            child = (gname.rstrip("/") + "/" + k)
            info = g.id.links.get_info(k.encode())
            if info.type != h5py.h5l.TYPE_HARD:
                what = {h5py.h5l.TYPE_SOFT: "a soft link", h5py.h5l.TYPE_EXTERNAL: "an external link"}.get(
                    info.type, f"a link of type {info.type}")
                raise ArtifactError(path, "links", f"{child} is {what}; artifacts hold hard links only")
            count += 1
            if count > MAX_OBJECTS:
                raise ArtifactError(path, "structure", f"more than {MAX_OBJECTS} objects")
            oinfo = h5py.h5o.get_info(g.id, k.encode())
            if oinfo.addr in seen:
                raise ArtifactError(path, "links", f"{child} links to an object already linked elsewhere")
            seen.add(oinfo.addr)
            if oinfo.type == h5py.h5o.TYPE_GROUP:
                if depth + 1 > MAX_DEPTH:
                    raise ArtifactError(path, "structure", f"{child}: groups nested deeper than {MAX_DEPTH}")
                sub = g[k]
                groups[child] = _read_attrs(path, child, sub)
                todo.append((child, sub, depth + 1))
            elif oinfo.type == h5py.h5o.TYPE_DATASET:
                dsid = h5py.h5d.open(g.id, k.encode())
                shape = _check_dataset(path, child, dsid, file_bytes, cap)
                ds = h5py.Dataset(dsid)
                datasets[child] = (ds, shape, _read_attrs(path, child, ds))
            else:
                raise ArtifactError(path, "structure", f"{child} is an HDF5 object of type {oinfo.type} "
                                                       "(artifacts hold groups and datasets only)")
    return groups, datasets


def read_artifact(path, *, trusted_keys=None, max_bytes=None, lazy: bool = False) -> Artifact:
    """Verify and load an artifact; raises :class:`ArtifactError` naming the check.

    ``trusted_keys``: Ed25519 public keys (PEM/raw files or bytes, or key objects); when
    given (even empty), only artifacts signed by one of them are accepted. ``max_bytes``
    caps the file size (default ``ASMPC_MAX_ARTIFACT_BYTES`` or 4 GiB).

    ``lazy=False`` (the default): the whole file is read once into memory, verified, and
    HDF5 parses those hashed bytes; every dataset is checked against its SHA-256 before
    this returns. ``lazy=True``: the seal is verified by streaming the file (bounded
    memory), the file is memory-mapped read-only, libhdf5 parses metadata only from blocks
    re-checked against digests taken in that same streaming pass, and the datasets are
    zero-copy views of the map, each checked against its SHA-256 on its *first access*
    (``Artifact.datasets`` is then a lazy mapping that raises :class:`ArtifactError`
    ``digest`` there). A file modified on disk while loaded is caught at a dataset's first
    access, not after (docs/artifact_schema.md, "Lazy reading").
    """
    path = Path(path)
    cap = _max_bytes(max_bytes)
    if lazy:
        return _read_lazy(path, cap, trusted_keys)
    raw = read_file_bytes(path, cap)
    try:
        s = _seal.verify_bytes(raw, trusted_keys)
    except _seal.SealError as e:
        raise ArtifactError(path, e.check, e.detail) from None
    check_superblock(path, raw)
    try:
        f = h5py.File(_Memory(raw), "r")
    except Exception as e:  # noqa: BLE001 -- whatever libhdf5 says, the file is unreadable
        raise ArtifactError(path, "readable", f"not a readable HDF5 file: {type(e).__name__}: {e}") from None
    try:
        with f:
            attrs, found = _read_verified(path, f, len(raw), cap)
            datasets = {}
            for dpath, (ds, shape, dattrs) in found.items():
                datasets[dpath] = _verified_array(path, dpath, _dataset_array(path, dpath, ds, shape, raw), dattrs)
    except ArtifactError:
        raise
    except MemoryError:
        raise ArtifactError(path, "size", "out of memory while reading") from None
    except Exception as e:  # noqa: BLE001 -- any other failure inside h5py is a refusal, never a traceback
        raise ArtifactError(path, "readable", f"{type(e).__name__}: {e}") from None
    sha = hashlib.sha256(raw).hexdigest()
    del raw
    return Artifact(str(path), sha, datasets, attrs, s.key_id.hex() if (trusted_keys is not None) else None)


def _dataset_array(path, dpath, ds, shape, buf):
    """A dataset's array: a view of ``buf`` (the verified bytes or the map) for contiguous
    storage (bounds checked in _check_dataset), read through libhdf5 when compact or empty."""
    off = ds.id.get_offset() if ds.id.get_create_plist().get_layout() == h5py.h5d.CONTIGUOUS else None
    try:
        if off is not None and math.prod(shape) > 0:
            return np.frombuffer(buf, dtype=ds.dtype, count=math.prod(shape), offset=off).reshape(shape)
        return ds[()]          # compact (small, inside the object header) or empty
    except (OSError, ValueError) as e:
        raise ArtifactError(path, "readable", f"dataset {dpath} cannot be read: {e}") from None


def _verified_array(path, dpath, arr, dattrs):
    if dataset_digest(arr) != dattrs.get("sha256", ""):
        raise ArtifactError(path, "digest", f"dataset {dpath} does not match its SHA-256 (corrupted or tampered)")
    if isinstance(arr, np.ndarray):
        if not arr.flags.aligned:
            arr = arr.copy()
        arr.setflags(write=False)
    return arr


def _read_verified(path, f, file_bytes, cap):
    """The schema and attribute checks (layers 3-5 less the dataset digests); returns
    ({group: attrs}, {dataset path: (h5py.Dataset, shape, attrs)})."""
    groups, dsets = _walk(path, f, file_bytes, cap)
    root = groups["/"]
    structure = _structure_items(list(groups), {k: (v[0].dtype.str, v[1]) for k, v in dsets.items()})
    fmt = root.get("format", "")
    if fmt != FORMAT:
        raise ArtifactError(path, "format", f"format attribute is {fmt!r}, expected {FORMAT!r}")
    ver = root.get("schema_version", None)
    if not isinstance(ver, int) or isinstance(ver, bool) or ver != SCHEMA_VERSION:
        newer = isinstance(ver, int) and not isinstance(ver, bool) and ver > SCHEMA_VERSION
        raise ArtifactError(path, "schema_version",
                            f"schema_version is {ver!r}: " +
                            ("written by a newer asmpc: upgrade asmpc to read it " if newer else
                             "rebuild it with asmpc-build ") + f"(this runtime reads schema {SCHEMA_VERSION})")
    if "manifest_json" not in root:
        raise ArtifactError(path, "layout", "attribute /@manifest_json is missing")
    try:
        manifest = parse_manifest(root["manifest_json"])
    except LayoutProblem as e:
        raise ArtifactError(path, e.check, e.detail) from None
    for group, names in required_attributes(manifest).items():
        if group not in groups:
            raise ArtifactError(path, "layout", f"group {group} is missing")
        for k in names:
            if k not in groups[group]:
                raise ArtifactError(path, "layout", f"attribute {group}@{k} is missing")
    for dpath in required_datasets(manifest):
        if dpath not in dsets:
            raise ArtifactError(path, "layout", f"dataset {dpath} is missing")
    if _structure_digest(structure) != root["structure_sha256"]:
        raise ArtifactError(path, "digest", "the groups and datasets in the file do not match structure_sha256 "
                                            "(objects added, removed, retyped or reshaped)")
    try:
        check_tree(manifest, groups, dsets)
        check_shapes(groups, {k: v[1] for k, v in dsets.items()}, manifest)
    except LayoutProblem as e:
        raise ArtifactError(path, e.check, e.detail) from None
    items = {}
    for name, a in list(groups.items()) + [(k, v[2]) for k, v in dsets.items()]:
        for k, v in a.items():
            if not (name == "/" and k == "attributes_sha256"):
                items[f"{name}@{k}"] = v
    if _digest_items(items) != root["attributes_sha256"]:
        raise ArtifactError(path, "digest", "attributes do not match attributes_sha256 (tampered)")
    cfg = root["config_toml"]
    if not isinstance(cfg, str) or hashlib.sha256(cfg.encode()).hexdigest() != root["config_sha256"]:
        raise ArtifactError(path, "digest", "config_toml does not match config_sha256")
    return groups, dsets


# --- lazy reading ------------------------------------------------------------------------

#: block size of the digests taken while streaming (lazy mode): libhdf5 sees only blocks
#: that match them
LAZY_BLOCK_BYTES = 4096


class _FileChanged(OSError):
    """A block read for libhdf5 no longer matches the bytes the seal verified."""


def _block_digest(b) -> bytes:
    return hashlib.blake2b(b, digest_size=16).digest()


def _open_regular(path, cap):
    """(fd, size) of a regular file under the cap, opened without blocking (eager and lazy reads)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ArtifactError(path, "exists", "no such file") from None
    except OSError as e:
        raise ArtifactError(path, "exists", f"cannot stat: {e.strerror or e}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ArtifactError(path, "regular", f"{_kind(st.st_mode)}, not a regular file")
    try:
        # O_NONBLOCK: should the path be swapped for a FIFO after the stat, open does not block
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except OSError as e:
        raise ArtifactError(path, "readable", f"cannot open: {e.strerror or e}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ArtifactError(path, "regular", f"{_kind(st.st_mode)}, not a regular file")
        if st.st_size > cap:
            raise ArtifactError(path, "size", f"{st.st_size} bytes, over the {cap}-byte cap (ASMPC_MAX_ARTIFACT_BYTES)")
    except OSError as e:
        os.close(fd)
        raise ArtifactError(path, "readable", f"cannot read: {e.strerror or e}") from None
    except BaseException:
        os.close(fd)
        raise
    return fd, st.st_size


def _stream_seal(path, fd, size, trusted_keys):
    """Verify the seal reading the file in 1 MiB chunks; returns (Seal, whole-file SHA-256,
    per-block digests of the bytes that were hashed)."""
    head = os.pread(fd, _seal.HEADER_BYTES, 0)
    try:
        s = _seal.parse_header(head)
        if trusted_keys is not None:
            _seal.verify_signature(head, s, trusted_keys)
    except _seal.SealError as e:
        raise ArtifactError(path, e.check, e.detail) from None
    have = size - _seal.HEADER_BYTES
    if have != s.payload_bytes:
        raise ArtifactError(path, "file_digest", f"payload is {have} bytes, the seal says {s.payload_bytes} "
                                                 f"({'truncated' if have < s.payload_bytes else 'bytes added'})")
    whole, payload = hashlib.sha256(), hashlib.sha256()
    blocks = []
    chunk = 64 * LAZY_BLOCK_BYTES            # 256 KiB per read
    off = 0
    while off < size:
        b = os.pread(fd, min(chunk, size - off), off)
        if not b:
            break
        whole.update(b)
        if off + len(b) > _seal.HEADER_BYTES:
            payload.update(memoryview(b)[max(0, _seal.HEADER_BYTES - off):])
        mv = memoryview(b)
        blocks += [_block_digest(mv[i:i + LAZY_BLOCK_BYTES]) for i in range(0, len(b), LAZY_BLOCK_BYTES)]
        off += len(b)
    if off != size or os.pread(fd, 1, size):
        raise ArtifactError(path, "size", "the file changed size while it was read")
    if payload.digest() != s.payload_sha256:
        raise ArtifactError(path, "file_digest", "the file does not match the SHA-256 in its seal (corrupted or edited)")
    return s, whole.hexdigest(), blocks


class _VerifiedMap(_io.RawIOBase):
    """A read-only file over a memory map for h5py's ``fileobj`` driver: every byte handed
    to libhdf5 comes from a private copy of a block that matched its digest from the
    streaming pass (metadata only: dataset data is never read through it)."""

    def __init__(self, mm, blocks):
        self._m, self._blocks, self._p = mm, blocks, 0
        self._cache: dict[int, bytes] = {}
        self.changed = False

    def readable(self):
        return True

    def seekable(self):
        return True

    def seek(self, off, whence=0):
        base = {0: 0, 1: self._p, 2: len(self._m)}[whence]
        self._p = max(0, base + off)
        return self._p

    def tell(self):
        return self._p

    def _block(self, i) -> bytes:
        b = self._cache.get(i)
        if b is None:
            b = bytes(self._m[i * LAZY_BLOCK_BYTES:(i + 1) * LAZY_BLOCK_BYTES])
            if i >= len(self._blocks) or _block_digest(b) != self._blocks[i]:
                self.changed = True
                raise _FileChanged("the file changed on disk after its seal was verified")
            self._cache[i] = b
        return b

    def pread(self, start, n) -> bytes:
        n = max(0, min(n, len(self._m) - start))
        out = bytearray()
        p = start
        while p < start + n:
            i = p // LAZY_BLOCK_BYTES
            b = self._block(i)
            lo = p - i * LAZY_BLOCK_BYTES
            take = min(len(b) - lo, start + n - p)
            out += b[lo:lo + take]
            p += take
        return bytes(out)

    def readinto(self, b):
        data = self.pread(self._p, len(b))
        b[:len(data)] = data
        self._p += len(data)
        return len(data)


class LazyDatasets(Mapping):
    """Datasets by path, each checked against its SHA-256 on its first access (then kept)."""

    def __init__(self, path, loaders: dict):
        self._path, self._loaders, self._done = path, loaders, {}

    def __getitem__(self, key):
        arr = self._done.get(key)
        if arr is None:
            load, dattrs = self._loaders[key]           # KeyError: no such dataset
            arr = _verified_array(self._path, key, load(), dattrs)
            self._done[key] = arr
        return arr

    def __iter__(self):
        return iter(self._loaders)

    def __len__(self):
        return len(self._loaders)

    def __contains__(self, key):
        return key in self._loaders

    @property
    def verified(self) -> tuple:
        """Paths of the datasets checked so far."""
        return tuple(self._done)


def _read_lazy(path, cap, trusted_keys) -> Artifact:
    fd, size = _open_regular(path, cap)
    try:
        s, sha, blocks = _stream_seal(path, fd, size, trusted_keys)
        try:
            mm = mmap.mmap(fd, size, access=mmap.ACCESS_READ) if size else b""
        except (OSError, ValueError) as e:
            raise ArtifactError(path, "readable", f"cannot map the file: {e}") from None
    except OSError as e:
        raise ArtifactError(path, "readable", f"cannot read: {e.strerror or e}") from None
    finally:
        os.close(fd)
    src = _VerifiedMap(mm, blocks)
    try:
        head = src.pread(0, _seal.HEADER_BYTES + 48)
        check_superblock(path, head, size)
        f = h5py.File(src, "r")
    except ArtifactError:
        raise
    except Exception as e:  # noqa: BLE001
        if src.changed:
            raise ArtifactError(path, "file_digest", "the file changed on disk after its seal was verified") from None
        raise ArtifactError(path, "readable", f"not a readable HDF5 file: {type(e).__name__}: {e}") from None
    try:
        with f:
            attrs, found = _read_verified(path, f, size, cap)
            loaders = {}
            for dpath, (ds, shape, dattrs) in found.items():
                contiguous = ds.id.get_create_plist().get_layout() == h5py.h5d.CONTIGUOUS and math.prod(shape) > 0
                if contiguous:
                    off, dt = ds.id.get_offset(), ds.dtype
                    loaders[dpath] = ((lambda off=off, dt=dt, shape=shape:
                                       np.frombuffer(mm, dtype=dt, count=math.prod(shape), offset=off).reshape(shape)),
                                      dattrs)
                else:                      # compact or empty: small, read now through the verified blocks
                    arr = _dataset_array(path, dpath, ds, shape, mm)
                    loaders[dpath] = ((lambda arr=arr: arr), dattrs)
    except ArtifactError:
        raise
    except MemoryError:
        raise ArtifactError(path, "size", "out of memory while reading") from None
    except Exception as e:  # noqa: BLE001
        if src.changed:
            raise ArtifactError(path, "file_digest", "the file changed on disk after its seal was verified") from None
        raise ArtifactError(path, "readable", f"{type(e).__name__}: {e}") from None
    return Artifact(str(path), sha, LazyDatasets(path, loaders), attrs,
                    s.key_id.hex() if (trusted_keys is not None) else None, lazy=True)
