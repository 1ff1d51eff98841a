"""What the runtime accepts from its caller, checked without ever raising.

A pose (state or target) is exactly three real, finite numbers (x, y, θ): a tuple, a list
or a 1-D numpy array of shape (3,), whose elements are Python or numpy floats or integers
(an integer beyond float range is refused, not rounded to inf). bool, str, bytes, complex,
masked arrays, object arrays, arrays of any other shape and nested sequences are refused.

Obstacles are None or any iterable (a list, a tuple, a generator, a numpy (k, 3) array) of
exact triples (x, y, r) of real, finite numbers with r >= 0, at most ``MAX_OBSTACLES`` of
them. A row of any other length is refused, never reshaped.

Both parsers return ``(value, None)`` or ``(None, reason)``; ``reason`` is a short
phrase naming what was wrong ("element 0 is a bool", "obstacle 2: 2 elements, not 3") (never the repr of a large object). The common cases (a
tuple or list of Python floats, a float64 array) take a fast path of a few hundred ns.

:func:`local_obstacles` then puts the obstacles in the terms the step computes in, so that
nothing overflows: which contain the vehicle, and, for circles whose centre is more than
``FAR_M`` from the vehicle, either "out of reach" (dropped) or, for a huge circle whose edge
passes near the vehicle, a conservative circle of radius ``FAR_M`` that contains every part
of it the vehicle can reach (so the step's squared distances stay below ~1e12).
"""

from __future__ import annotations

import itertools
import math
import numbers

import numpy as np

MAX_OBSTACLES = 10_000       # more is refused (it also bounds an endless generator)
FAR_M = 1e6                  # beyond this distance from the vehicle a centre is "far" [m]
_REAL_KINDS = "fiu"          # numpy dtype kinds accepted: float, signed and unsigned int
_isfinite = math.isfinite
# element types converted on the fast path (bool is not int here: type(True) is bool)
_FAST_TYPES = frozenset({float, int, np.float64, np.float32, np.int64, np.int32})


def _kind(v) -> str:
    return type(v).__name__


def _a(v) -> str:
    """'a float', 'an int': the type of ``v`` with its article."""
    n = type(v).__name__
    return ("an " if n[:1].lower() in "aeiou" else "a ") + n


_CONCRETE_REAL = (float, int, np.floating, np.integer)     # cheap isinstance before the ABC


def _real(e, i: int):
    """Element ``i`` of a pose as a finite Python float, or (None, reason)."""
    if isinstance(e, (bool, np.bool_)):
        return None, f"element {i} is a bool"
    if not (isinstance(e, _CONCRETE_REAL) or isinstance(e, numbers.Real)):
        return None, f"element {i} is {_a(e)}, not a real number"
    try:
        f = float(e)
    except OverflowError:
        return None, f"element {i} is an integer beyond float range"
    if not _isfinite(f):
        return None, f"element {i} is not finite ({f!r})"
    return f, None


def _parse_pose_slow(v, n: int = 3):
    if isinstance(v, np.ma.MaskedArray):
        return None, "a masked array"
    if isinstance(v, np.ndarray):
        if v.dtype.kind not in _REAL_KINDS:
            return None, f"an array of dtype {v.dtype}, not of real numbers"
        if v.shape != (n,):
            return None, f"an array of shape {v.shape}, not ({n},)"
        items = v.tolist()
    elif isinstance(v, (tuple, list)):
        if len(v) != n:
            return None, f"{len(v)} element(s), not {n}"
        items = v
    else:
        return None, f"{_a(v)}, not a tuple, list or 1-D array of {n} numbers"
    out = []
    for i, e in enumerate(items):
        f, why = _real(e, i)
        if why is not None:
            return None, why
        out.append(f)
    return tuple(out), None


def parse_vector(v, n: int):
    """``v`` as a tuple of ``n`` finite Python floats (a full vehicle state, a current):
    ``(values, None)`` or ``(None, reason)``, with the rules of :func:`parse_pose`. Never
    raises. ``n == 3`` is :func:`parse_pose`."""
    if n == 3:
        return parse_pose(v)
    t = type(v)
    if t is np.ndarray and v.shape == (n,) and v.dtype.char == "d":
        out = v.tolist()
        if sum(e - e for e in out) == 0.0:
            return tuple(out), None
        return None, "not all finite"
    if (t is tuple or t is list) and len(v) == n and all(type(e) is float for e in v):
        if sum(e - e for e in v) == 0.0:
            return tuple(v), None
        return None, "not all finite"
    try:
        return _parse_pose_slow(v, n)
    except Exception as exc:        # e.g. a number whose __float__ raises
        return None, f"unreadable ({_kind(exc)})"


def parse_pose(v):
    """``v`` as a finite (x, y, θ) tuple of Python floats: ``(pose, None)``, or
    ``(None, reason)``. Never raises.

    Python floats, not a numpy array: the step's scalar arithmetic on them is several times
    cheaper than on numpy scalars."""
    t = type(v)
    if t is tuple or t is list:
        if len(v) == 3:
            x, y, th = v
            if type(x) is float and type(y) is float and type(th) is float:
                if (x - x) + (y - y) + (th - th) == 0.0:      # NaN unless all three are finite
                    return (x, y, th), None
                return None, "not all finite"
            if type(x) in _FAST_TYPES and type(y) in _FAST_TYPES and type(th) in _FAST_TYPES:
                try:
                    x, y, th = float(x), float(y), float(th)
                except OverflowError:
                    pass                                        # the slow path says which
                else:
                    if (x - x) + (y - y) + (th - th) == 0.0:
                        return (x, y, th), None
    elif t is np.ndarray and v.shape == (3,) and v.dtype.char == "d":
        x, y, th = v.tolist()
        if (x - x) + (y - y) + (th - th) == 0.0:
            return (x, y, th), None
        return None, "not all finite"
    try:
        return _parse_pose_slow(v)
    except Exception as exc:        # e.g. a number whose __float__ raises
        return None, f"unreadable ({_kind(exc)})"


def _parse_row(o, i: int):
    p, why = parse_pose(o)
    if why is not None:
        return None, f"obstacle {i}: {why}"
    if p[2] < 0.0:
        return None, f"obstacle {i}: negative radius ({p[2]!r})"
    return p, None


def _parse_obstacles_slow(obstacles):
    if isinstance(obstacles, np.ma.MaskedArray):
        return None, "a masked array"
    if isinstance(obstacles, np.ndarray):
        a = obstacles
        if a.dtype.kind not in _REAL_KINDS:
            return None, f"an array of dtype {a.dtype}, not of real numbers"
        if a.size == 0 and (a.ndim == 1 or (a.ndim == 2 and a.shape[1] == 3)):
            return None, None
        if a.ndim != 2 or a.shape[1] != 3:
            return None, f"an array of shape {a.shape}, not (k, 3) rows (x, y, r)"
        if a.shape[0] > MAX_OBSTACLES:
            return None, f"{a.shape[0]} obstacles (at most {MAX_OBSTACLES})"
        if a.dtype.kind != "f":
            # integers beyond float range do not exist in numpy int dtypes: exact conversion
            a = a.astype(np.float64)
        elif a.dtype != np.float64:
            with np.errstate(over="ignore"):
                a = a.astype(np.float64)       # float128 beyond float64 range becomes inf: refused
        if not np.isfinite(a).all():
            return None, "a value that is not finite"
        if (a[:, 2] < 0.0).any():
            return None, "a negative radius"
        return np.ascontiguousarray(a), None
    if isinstance(obstacles, (str, bytes, bytearray, memoryview)):
        return None, f"{_a(obstacles)}, not an iterable of (x, y, r) triples"
    try:
        it = iter(obstacles)
    except TypeError:
        return None, f"{_a(obstacles)}, not an iterable of (x, y, r) triples"
    rows = []
    for i, o in enumerate(it):
        if i >= MAX_OBSTACLES:
            return None, f"more than {MAX_OBSTACLES} obstacles"
        p, why = _parse_row(o, i)
        if why is not None:
            return None, why
        rows.append(p)
    if not rows:
        return None, None
    return np.array(rows, dtype=np.float64), None


def parse_obstacles(obstacles):
    """``obstacles`` as a float64 (k, 3) array of (x, y, r) or None when there are none:
    ``(array_or_None, None)``, or ``(None, reason)``. Never raises."""
    if obstacles is None:
        return None, None
    try:
        t = type(obstacles)
        if (t is list or t is tuple) and len(obstacles) <= MAX_OBSTACLES:
            if not obstacles:
                return None, None
            for o in obstacles:         # fast path: tuples of 3 finite Python floats, r >= 0
                if type(o) is tuple and len(o) == 3:
                    x, y, r = o
                    if (type(x) is float and type(y) is float and type(r) is float
                            and (x - x) + (y - y) + (r - r) == 0.0 and r >= 0.0):
                        continue
                break
            else:
                return np.array(obstacles, dtype=np.float64), None
        elif t is np.ndarray and obstacles.dtype.char == "d" and obstacles.ndim == 2 and obstacles.shape[1] == 3 \
                and 0 < len(obstacles) <= 32:
            for x, y, r in obstacles.tolist():      # fast path: a small float64 (k, 3) array
                if not ((x - x) + (y - y) + (r - r) == 0.0 and r >= 0.0):
                    break
            else:
                return obstacles, None
        return _parse_obstacles_slow(obstacles)
    except Exception as exc:        # a generator that raises, an __iter__ that fails, ...
        return None, f"unreadable ({_kind(exc)}: {_short(exc)})"


def parse_contours(contours, max_vertices: int = 100_000, max_contours: int = 1_000):
    """``contours`` (None, or an iterable of polylines, each an iterable of (x, y) [m]) as a list
    of float64 (m, 2) arrays (None when there are none): ``(list_or_None, None)``, or ``(None,
    reason)``. Every vertex must be finite and within FAR_M of the origin; at most
    ``max_contours`` contours and ``max_vertices`` vertices in all (an endless iterator is
    refused, not followed). Never raises."""
    if contours is None:
        return None, None
    if isinstance(contours, (str, bytes, bytearray, memoryview, np.ma.MaskedArray)):
        return None, f"{_a(contours)}, not an iterable of polylines"
    try:
        out, total = [], 0
        for i, c in enumerate(contours):
            if i >= max_contours:
                return None, f"more than {max_contours} contours"
            a, why = _contour_array(c, max_vertices - total)
            if why is not None:
                return None, f"contour {i}: {why}"
            if a.ndim != 2 or a.shape[1] != 2 or len(a) == 0:
                return None, f"contour {i}: expected a non-empty sequence of (x, y) points, got shape {a.shape}"
            if not np.all(np.isfinite(a)):
                return None, f"contour {i}: a vertex is not finite"
            if np.abs(a).max() > FAR_M:
                return None, f"contour {i}: a vertex beyond {FAR_M:g} m (a contour is what a sensor saw nearby)"
            total += len(a)
            if total > max_vertices:
                return None, f"more than {max_vertices} contour vertices"
            out.append(a)
        return (out or None), None
    except Exception as exc:        # ragged input, an iterator that raises, ...
        return None, f"unreadable ({_kind(exc)}: {_short(exc)})"


def _contour_array(c, room: int):
    """One polyline as a float64 array, or (None, reason), with the obstacles' rules: real
    numbers only (no bool, str, complex; no masked or object arrays), never coerced; any
    iterable of (x, y) points (a generator too), at most ``room`` + 1 of them read."""
    if isinstance(c, np.ma.MaskedArray):
        return None, "a masked array"
    if isinstance(c, np.ndarray):
        if c.dtype.kind not in _REAL_KINDS:
            return None, f"an array of dtype {c.dtype}, not of real numbers"
        with np.errstate(over="ignore"):
            return c.astype(np.float64, copy=False), None
    if isinstance(c, (str, bytes, bytearray, memoryview)):
        return None, f"{_a(c)}, not a sequence of (x, y) points"
    pts = c if type(c) in (list, tuple) else list(itertools.islice(iter(c), max(room, 0) + 1))
    if len(pts) > room:
        return np.zeros((len(pts), 2)), None          # the caller counts and refuses
    for p in pts:                                      # fast path: pairs of Python / numpy reals
        if not (type(p) in (tuple, list) and len(p) == 2 and type(p[0]) in _FAST_TYPES
                and type(p[1]) in _FAST_TYPES):
            break
    else:
        return np.array(pts, dtype=np.float64).reshape(-1, 2), None
    for k, p in enumerate(pts):
        v, why = parse_vector(p, 2)
        if why is not None:
            return None, f"point {k}: {why}"
    return np.array([parse_vector(p, 2)[0] for p in pts], dtype=np.float64).reshape(-1, 2), None


def _short(exc) -> str:
    try:
        return str(exc)[:120]
    except Exception:
        return "?"


def local_obstacles(s, obs, reach: float):
    """The obstacles ``obs`` (k, 3) as seen from the vehicle at ``s`` (x, y, θ), in numbers
    that cannot overflow. Returns ``(obs2, inside)``: ``inside`` lists (index, distance to
    centre, radius) of the obstacles that contain the vehicle (distance < r); ``obs2`` is
    ``obs`` itself when every centre is within ``FAR_M`` (the common case: no copy), else a
    copy where a far circle that the vehicle cannot reach within ``reach`` [m] (its path
    length plus margins) is dropped, and one whose edge is within reach is replaced by a
    circle of radius ``FAR_M`` + δ, centred on the same ray, that contains every point of
    the original within ``reach`` of the vehicle (δ = reach² / (2 FAR_M) plus rounding, so
    it is conservative by at most δ, 0.2 mm for reach = 20 m). None if nothing is left.

    Distances are |c − p| by ``hypot`` of Python floats (an overflowing difference gives
    inf, never NaN), compared with r: no squares of large numbers."""
    sx, sy = s[0], s[1]
    hypot = math.hypot
    inside, far = [], False
    if len(obs) <= 32:
        for i, (ox, oy, r) in enumerate(obs.tolist()):
            d = hypot(ox - sx, oy - sy)
            if d < r:
                inside.append((i, d, r))
            elif d > FAR_M:
                far = True
    else:
        with np.errstate(over="ignore", invalid="ignore"):
            dx, dy = obs[:, 0] - sx, obs[:, 1] - sy
            if max(np.abs(dx).max(), np.abs(dy).max()) < 1e150:
                d = np.sqrt(dx * dx + dy * dy)      # 10x cheaper than np.hypot; squares < 1e300
            else:
                d = np.hypot(dx, dy)
        ins = np.flatnonzero(d < obs[:, 2])
        inside = [(int(i), float(d[i]), float(obs[i, 2])) for i in ins]
        far = bool((d > FAR_M).any())
    if not far:
        return obs, inside
    rows = []
    for ox, oy, r in obs.tolist():
        dx, dy = ox - sx, oy - sy
        d = hypot(dx, dy)
        if d <= FAR_M or d < r:
            rows.append((ox, oy, r))            # near, or containing the vehicle: as given
            continue
        gap = d - r                             # >= 0, finite or inf
        if not gap <= reach:
            continue                            # out of reach of every path
        R = FAR_M
        # rounding allowance: of the gap (ulp of d) and of the new centre's coordinates
        delta = reach * reach / (2.0 * R) * 1.01 + 8.0 * (math.ulp(d) + math.ulp(abs(sx) + abs(sy) + R)) + 1e-9
        ux, uy = dx / d, dy / d
        rows.append((sx + ux * (gap + R), sy + uy * (gap + R), R + delta))
    if not rows:
        return None, inside
    return np.array(rows, dtype=np.float64), inside


def path_clearance(paths, s, obs):
    """Clearance [m] (distance to the edge; negative inside) of body-frame paths ``paths``
    (N, S, >=2) flown from ``s``, to the world circles ``obs`` (k, 3), over the samples
    after the start: returns (along, end), each (N,): the smallest over samples and
    obstacles, and the smallest over obstacles at the last sample. Stable for any finite
    input: for a centre farther than ``FAR_M`` it uses |p − b| − r = (|b| − r) +
    (|p|²/|b| − 2 p·b̂) / (|p − b|/|b| + 1), which squares nothing large."""
    px, py = paths[:, 1:, 0], paths[:, 1:, 1]
    along = np.full(len(paths), math.inf)
    end = np.full(len(paths), math.inf)
    c, sn = math.cos(s[2]), math.sin(s[2])
    q = None
    for ox, oy, r in np.asarray(obs, dtype=np.float64).reshape(-1, 3).tolist():
        dx, dy = ox - s[0], oy - s[1]
        d = math.hypot(dx, dy)
        if not _isfinite(d):
            continue                            # farther than any float, so than r: clearance inf
        if d == 0.0:
            clr = np.hypot(px, py) - r
        else:
            ux, uy = dx / d, dy / d                             # unit vector to the centre, body frame:
            bux, buy = c * ux + sn * uy, -sn * ux + c * uy
            if d <= FAR_M:
                clr = np.hypot(px - d * bux, py - d * buy) - r
            else:
                if q is None:
                    q = px * px + py * py
                clr = (d - r) + (q / d - 2.0 * (px * bux + py * buy)) / (np.hypot(px / d - bux, py / d - buy) + 1.0)
        np.minimum(along, clr.min(axis=1), out=along)
        np.minimum(end, clr[:, -1], out=end)
    return along, end

