"""Random byte flips against the artifact loader: every load in its own process, under a timeout.

    python benchmarks/bench_tamper.py --tables build/unicycle.h5 [--flips 1000] [--seed 0]

For each flip a copy of the artifact gets one random bit flipped at a uniformly random
offset, and ``load_tables`` runs on it in a forked child (the parent imported everything
and loaded the clean file once, so the child allocates only what the load allocates). The
child reports its outcome and its peak memory; the parent kills it after ``--timeout``
seconds. Outcome classes: ``ArtifactError (CHECK)``, ``other exception (TYPE)``,
``crash (SIGNAL)``, ``timeout``, ``accepted, same content`` (the flip hit bytes libhdf5
does not use; tables and attributes equal the clean file's) or ``accepted, content differs``.

Three modes, each with ``--flips`` flips:

- ``plain``: the flipped file as it is (what an accident does: the seal refuses it);
- ``resealed``: the flip, then the seal recomputed over the flipped payload (what anyone
  can do without a key): the flip reaches libhdf5 and the post-seal checks;
- ``resealed-metadata``: as ``resealed``, with the flip inside HDF5 metadata only (not in
  dataset bytes, which the per-dataset digests catch trivially).

Memory before a refusal, per child: the growth of the process's peak RSS (VmHWM after
``/proc/self/clear_refs``, so libhdf5's own mallocs count too) and, in every K-th child
(``--tracemalloc-every``), the ``tracemalloc`` peak (Python and numpy allocations), both
against the file size. Each child first loads the clean file (so code pages it shares
with the parent are faulted in before the measurement) and trims its heap.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import select
import signal
import sys
import tempfile
import time
import tracemalloc
from collections import Counter
from pathlib import Path

import h5py
import numpy as np

from asmpc.artifacts_schema.seal import HEADER_BYTES, pack_header
from asmpc.online import ArtifactError, load_tables

MODES = ("plain", "resealed", "resealed-metadata")
LAZY = False          # --lazy: load_tables(lazy=True); every table is then touched (verified) by the comparison


def same_content(t, ref) -> bool:
    """Every attribute and every table (all clouds and value tables, fallbacks) equal the clean file's."""
    if t.attrs != ref.attrs or set(t.clouds) != set(ref.clouds) or set(t.values) != set(ref.values):
        return False
    arrays = [(t.fallback_controls, ref.fallback_controls), (t.fallback_point, ref.fallback_point),
              (t.control_levels, ref.control_levels)]
    for k in ref.clouds:
        a, b = t.clouds[k], ref.clouds[k]
        arrays += [(a.points, b.points), (a.controls, b.controls), (a.cost, b.cost), (a.paths, b.paths)]
    for k in ref.values:
        a, b = t.values[k], ref.values[k]
        arrays += [(a.V, b.V)] + ([(a.V_T, b.V_T)] if b.V_T is not None else [])
    return all(np.array_equal(x, y) for x, y in arrays)


def _status_kb(field: str) -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return -1


def _child(path: str, wfd: int, use_tracemalloc: bool, clean: str) -> None:
    # A forked child faults in the parent's shared code pages (libhdf5, numpy) as it first
    # runs them, which would count as growth: load the clean file once to touch them, give
    # free heap back (malloc_trim), then reset the peak and measure the flipped load alone.
    ref = load_tables(clean)
    try:
        import ctypes
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass
    try:
        with open("/proc/self/clear_refs", "w") as fh:      # VmHWM := VmRSS
            fh.write("5")
        rss0 = _status_kb("VmRSS")
    except OSError:
        rss0 = -1
    if use_tracemalloc:
        tracemalloc.start()
    try:
        t = load_tables(path, lazy=LAZY)
        out = "accepted, same content" if same_content(t, ref) else "accepted, content differs"
    except ArtifactError as e:
        out = f"ArtifactError ({e.check})"
    except BaseException as e:  # noqa: BLE001 -- what the bench counts
        out = f"other exception ({type(e).__name__})"
    hwm = _status_kb("VmHWM") if rss0 >= 0 else -1
    if use_tracemalloc:     # its own tables inflate the RSS: report only the traced peak then
        rep = {"outcome": out, "tracemalloc": tracemalloc.get_traced_memory()[1]}
    else:
        rep = {"outcome": out, "rss_growth": (hwm - rss0) * 1024 if rss0 >= 0 else None}
    os.write(wfd, json.dumps(rep).encode())
    os._exit(0)


def load_in_child(path: str, timeout: float, use_tracemalloc: bool, clean: str) -> dict:
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        try:
            _child(path, w, use_tracemalloc, clean)
        finally:
            os._exit(3)
    os.close(w)
    deadline = time.monotonic() + timeout
    data = b""
    timed_out = False
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            timed_out = True
            break
        ready, _, _ = select.select([r], [], [], left)
        if not ready:
            continue
        chunk = os.read(r, 1 << 16)
        if not chunk:
            break
        data += chunk
    if timed_out:
        os.kill(pid, signal.SIGKILL)
    _, status = os.waitpid(pid, 0)
    os.close(r)
    if timed_out:
        return {"outcome": "timeout"}
    if os.WIFSIGNALED(status):
        return {"outcome": f"crash ({signal.Signals(os.WTERMSIG(status)).name})"}
    try:
        return json.loads(data)
    except ValueError:
        return {"outcome": f"crash (exit {os.WEXITSTATUS(status)}, no report)"}


def data_ranges(path) -> list[tuple[int, int]]:
    """[start, end) byte ranges of contiguous dataset data (everything else is metadata)."""
    out = []
    with h5py.File(path, "r") as f:
        def visit(_, o):
            if isinstance(o, h5py.Dataset) and o.id.get_storage_size() > 0:
                off = o.id.get_offset()
                if off is not None:
                    out.append((off, off + o.id.get_storage_size()))
        f.visititems(visit)
    return sorted(out)


def run(tables: Path, flips: int, seed: int, timeout: float, modes, tracemalloc_every: int = 10) -> dict:
    clean = tables.read_bytes()
    load_tables(tables)                                   # warm: imports and first-load allocations
    size = len(clean)
    ranges = data_ranges(tables)
    in_data = np.zeros(size, bool)
    for a, b in ranges:
        in_data[a:b] = True
    meta_offsets = np.flatnonzero(~in_data[HEADER_BYTES:]) + HEADER_BYTES
    rng = random.Random(seed)
    results = {}
    with tempfile.TemporaryDirectory() as d:
        work = os.path.join(d, "flipped.h5")
        for mode in modes:
            rows = []
            t0 = time.perf_counter()
            for i in range(flips):
                buf = bytearray(clean)
                if mode == "plain":
                    off = rng.randrange(size)
                elif mode == "resealed":
                    off = rng.randrange(HEADER_BYTES, size)
                else:
                    off = int(meta_offsets[rng.randrange(len(meta_offsets))])
                bit = rng.randrange(8)
                buf[off] ^= 1 << bit
                if mode != "plain":
                    import hashlib
                    payload = memoryview(buf)[HEADER_BYTES:]
                    buf[:HEADER_BYTES] = pack_header(hashlib.sha256(payload).digest(), len(payload))
                with open(work, "wb") as fh:
                    fh.write(buf)
                r = load_in_child(work, timeout, tracemalloc_every > 0 and i % tracemalloc_every == 0, str(tables))
                r["offset"], r["bit"] = off, bit
                rows.append(r)
            results[mode] = {"rows": rows, "seconds": time.perf_counter() - t0}
    return {"file_bytes": size, "metadata_bytes": int(len(meta_offsets)), "results": results}


def _pct(v, q):
    return float(np.percentile(v, q)) if len(v) else float("nan")


def report(res: dict, tables: Path) -> str:
    size = res["file_bytes"]
    lines = [f"# tamper bench: {tables} ({size} bytes, {res['metadata_bytes']} of them HDF5 metadata)"
             + (", lazy loads" if LAZY else ""), ""]
    for mode, r in res["results"].items():
        rows = r["rows"]
        c = Counter(x["outcome"] for x in rows)
        lines.append(f"## {mode}: {len(rows)} single-bit flips, {r['seconds']:.1f} s "
                     f"({1e3 * r['seconds'] / max(1, len(rows)):.1f} ms per load in its own process)")
        lines.append("")
        lines.append("| outcome | count |")
        lines.append("| --- | ---: |")
        for k, v in sorted(c.items(), key=lambda kv: -kv[1]):
            lines.append(f"| {k} | {v} |")
        refused = [x for x in rows if x["outcome"].startswith("ArtifactError")]
        tm = [x["tracemalloc"] / size for x in refused if "tracemalloc" in x]
        rss = [x["rss_growth"] / size for x in refused if x.get("rss_growth") is not None]
        rss_mb = [x["rss_growth"] / 2 ** 20 for x in refused if x.get("rss_growth") is not None]
        bad = sum(1 for x in rows if not x["outcome"].startswith(("ArtifactError", "accepted")))
        lines.append("")
        lines.append(f"crashes + timeouts + other exceptions: {bad}")
        if tm:
            lines.append(f"peak Python/numpy allocation before a refusal (tracemalloc, {len(tm)} loads): "
                         f"median {_pct(tm, 50):.2f}x, max {max(tm):.2f}x the file size")
        if rss:
            lines.append(f"peak RSS growth before a refusal ({len(rss)} loads, libhdf5 included): median "
                         f"{_pct(rss, 50):.2f}x, max {max(rss):.2f}x the file size "
                         f"({_pct(rss_mb, 50):.1f} / {max(rss_mb):.1f} MiB)")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--tables", type=Path, default=Path("build/unicycle.h5"))
    p.add_argument("--flips", type=int, default=1000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timeout", type=float, default=10.0, help="seconds per load before the child is killed")
    p.add_argument("--modes", default=",".join(MODES), help=f"comma-separated, of {MODES}")
    p.add_argument("--json", type=Path, default=None, help="also write every row to this JSON file")
    p.add_argument("--tracemalloc-every", type=int, default=10,
                   help="trace Python allocations in every K-th child (slower; 0: never)")
    p.add_argument("--lazy", action="store_true", help="load with load_tables(lazy=True) (memory-mapped)")
    a = p.parse_args(argv)
    global LAZY
    LAZY = a.lazy
    modes = [m for m in a.modes.split(",") if m]
    if any(m not in MODES for m in modes):
        p.error(f"--modes: choose from {MODES}")
    res = run(a.tables, a.flips, a.seed, a.timeout, modes, a.tracemalloc_every)
    print(report(res, a.tables))
    if a.json:
        a.json.write_text(json.dumps(res))
    fails = 0
    for mode, r in res["results"].items():
        for x in r["rows"]:
            if not x["outcome"].startswith(("ArtifactError", "accepted")):
                fails += 1
            if x["outcome"] == "accepted, content differs" or (mode == "plain" and x["outcome"].startswith("accepted")):
                fails += 1                       # an accident the seal let through
            if x["outcome"].startswith("ArtifactError") and max(x.get("tracemalloc", 0), x.get("rss_growth") or 0) \
                    >= 2 * res["file_bytes"]:
                fails += 1
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
