"""Reading an identification log (CSV) and refusing the ones that cannot be identified.

The log is CSV with a header row: ``t`` [s] and the mode's columns (asmpc.ident.regressors:
surge u, n; yaw r, v, delta_r (or r, u, delta_r for the lauv form); pitch theta, q, w, delta_s;
heave w, q, delta_s), in SI units (m/s, rad/s, rad; n in the propeller's own unit). Other columns
are ignored, as are blank lines. Every refusal is a :class:`LogError` naming the file, the column,
the line (1 = the header) and the reason.

Time must increase strictly (a repeated or decreasing stamp is refused: it gives a zero or
negative Ts). It need not be uniform: the regression uses each interval's own Ts_k (no
resampling, which would smear the held inputs' switches); an interval far from the median step
(outside [median/3, 3 median]: a dropout or a burst) is left out of the regression
(:func:`regular_intervals`) and reported, the free-run validation integrates across it.
"""

from __future__ import annotations

import csv
import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: an interval outside [median/IRREGULAR_FACTOR, median·IRREGULAR_FACTOR] is left out of the regression
IRREGULAR_FACTOR = 3.0
#: a record needs at least this many usable intervals per parameter, and MIN_DURATION_S
MIN_ROWS_PER_PARAMETER = 10
MIN_DURATION_S = 2.0
MAX_LOG_BYTES = 2 << 30
#: a data cell (not time) larger in magnitude is refused: no SI signal of a vehicle comes near it
MAX_ABS_VALUE = 1e12


class LogError(ValueError):
    """A log that cannot be identified: ``source``, ``column`` (or None), ``line`` (or None), ``reason``."""

    def __init__(self, source, reason, column=None, line=None):
        self.source, self.column, self.line, self.reason = str(source), column, line, reason
        where = "".join([f", column {column!r}" if column is not None else "",
                         f", line {line}" if line is not None else ""])
        super().__init__(f"{self.source}{where}: {reason}")


@dataclass(frozen=True)
class Log:
    """A parsed log: ``t`` [s], ``columns`` {name: array}, ``lines`` (the file line of each sample),
    ``header`` (all column names), ``sha256`` of the file and its ``source`` path."""

    source: str
    t: np.ndarray
    columns: dict
    lines: np.ndarray
    header: tuple
    sha256: str

    @property
    def n(self) -> int:
        return len(self.t)


def read_log(path, columns, what: str = "", time: str = "t") -> Log:
    """Read the ``time`` column (default ``t``) and ``columns`` from the CSV at ``path``; :class:`LogError`
    on a missing file or column, a non-numeric or non-finite cell, a short row or time that does not
    increase. ``what`` ("--mode surge") says in the missing-column message who needs them."""
    p = Path(path)
    src = str(path)
    try:
        if p.is_dir():
            raise LogError(src, "is a directory, not a CSV log")
        size = p.stat().st_size
        if size > MAX_LOG_BYTES:
            raise LogError(src, f"{size} bytes: logs over {MAX_LOG_BYTES >> 20} MiB are refused")
        raw = p.read_bytes()
    except LogError:
        raise
    except OSError as e:
        raise LogError(src, f"cannot read the log: {e.strerror or e}") from None
    digest = hashlib.sha256(raw).hexdigest()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise LogError(src, f"not UTF-8 text (byte {e.start})") from None
    reader = csv.reader(text.splitlines())
    header, line = None, 0
    for row in reader:
        line += 1
        if any(c.strip() for c in row):
            header = [c.strip() for c in row]
            break
    if header is None:
        raise LogError(src, "empty file: expected a CSV header row (t, ...) and samples")
    hline = line
    need = [time] + [c for c in columns if c != time]
    missing = [c for c in need if c not in header]
    if missing:
        who = f" ({what} needs {', '.join(need)})" if what else ""
        raise LogError(src, f"missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)}{who}; "
                            f"the header has: {', '.join(header) or '(nothing)'}", column=missing[0], line=hline)
    for c in need:
        if header.count(c) > 1:
            raise LogError(src, f"the header names {c!r} {header.count(c)} times (ambiguous)", column=c, line=hline)
    idx = {c: header.index(c) for c in need}
    width = max(idx.values()) + 1
    rows, lines = [], []
    for row in reader:
        line += 1
        if not any(c.strip() for c in row):
            continue
        if len(row) < width:
            short = next(c for c in need if idx[c] >= len(row))
            raise LogError(src, f"row has {len(row)} fields, the header {len(header)}", column=short, line=line)
        if len(row) > len(header) and any(c.strip() for c in row[len(header):]):
            raise LogError(src, f"row has {len(row)} fields, the header {len(header)} (a shifted or merged row?)",
                           line=line)
        rows.append(row)
        lines.append(line)
    if not rows:
        raise LogError(src, "no samples after the header")
    data = {}
    for c in need:
        j = idx[c]
        try:
            if any("_" in r[j] for r in rows):       # Python's float() reads "1_0" as 10; a log does not
                raise ValueError("underscore")
            vals = np.array([float(r[j]) for r in rows])
        except ValueError:
            for r, ln in zip(rows, lines):
                try:
                    if "_" in r[j]:
                        raise ValueError(r[j])
                    float(r[j])
                except ValueError:
                    raise LogError(src, f"not a number: {r[j].strip()!r}", column=c, line=ln) from None
            raise
        bad = np.flatnonzero(~np.isfinite(vals))
        if len(bad):
            raise LogError(src, f"{rows[bad[0]][j].strip()} (NaN or infinite values are refused; "
                                f"{len(bad)} such cell{'s' if len(bad) > 1 else ''} in this column)",
                           column=c, line=lines[bad[0]])
        big = np.flatnonzero(np.abs(vals) > MAX_ABS_VALUE) if c != time else ()
        if len(big):
            raise LogError(src, f"{rows[big[0]][j].strip()}: magnitude above {MAX_ABS_VALUE:g} (expected SI units)",
                           column=c, line=lines[big[0]])
        data[c] = vals
    t = data.pop(time)
    dt = np.diff(t)
    bad = np.flatnonzero(~(dt > 0))
    if len(bad):
        k = bad[0]
        kind = "repeated" if dt[k] == 0 else "decreasing"
        raise LogError(src, f"time not strictly increasing ({kind}: t = {t[k + 1]:.9g} s after {t[k]:.9g} s)",
                       column=time, line=lines[k + 1])
    return Log(src, t, data, np.asarray(lines), tuple(header), digest)


def regular_intervals(t) -> np.ndarray:
    """Boolean mask over the intervals (len(t) − 1): Ts_k within [median/3, 3·median]."""
    dt = np.diff(np.asarray(t, dtype=float))
    med = float(np.median(dt))
    return (dt >= med / IRREGULAR_FACTOR) & (dt <= med * IRREGULAR_FACTOR)


def require_length(source, rows: int, duration_s: float, n_params: int, part: str) -> None:
    """Refuse (:class:`LogError`) a part with fewer than 10·p usable intervals or under 2 s."""
    need = MIN_ROWS_PER_PARAMETER * n_params
    if rows < need or not duration_s >= MIN_DURATION_S:
        raise LogError(source, f"record too short to identify: the {part} has {rows} usable sample interval"
                               f"{'s' if rows != 1 else ''} over {duration_s:.3g} s; {n_params} parameter"
                               f"{'s need' if n_params != 1 else ' needs'} at least {need} intervals and "
                               f"{MIN_DURATION_S:g} s (a longer log, or a "
                               f"{'smaller' if 'validation' in part else 'larger'} --split)")

