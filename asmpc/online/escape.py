"""Can the vehicle still turn away from the known obstacles after a cloud path? (issue 11)

V knows nothing of on-line obstacles, and the cloud spans one horizon Δ only: a vehicle with a
large turning radius and a yaw lag (the LAUV: Δ = 3 s, a cloud ±1–3 m wide) can choose a path
whose end state is free while no continuation from it avoids the obstacle ahead — an (almost)
inevitable collision state. The step (``Controller._escape_pick``) tests the candidate end
points for it, best J first, and adds v_max × (1 − the clear fraction) to J.

:class:`EscapeManeuvers` (set up once per controller, numpy only) chains the cloud's own paths
beyond the horizon, from every end point i of every slice p (its pose and end velocities), for
``links`` more horizons (by default as many as the hardest turn needs to reverse course, π):

* ``left`` / ``right``: at every link the path with the largest / smallest end heading among
  those whose end velocities stay on the slice grid: the tightest turn the tables describe,
  yaw lag included (a vehicle turning right first has to stop its yaw rate);
* ``hold``: the path with the least end heading change and end turn rate (straight on);
* steer-then-hold, a fan of 7: a first link ending at a fraction λ of the way from the
  hardest right to the hardest left heading the vehicle settles at (after one more "hold"
  link), then "hold": lining up with a gap. The step tests the two whose held line passes
  nearest the target (the crossover point in a gap).

A link from velocities w blends, with the multilinear weights of the 2^k slices around w, each
corner slice's own choice, as the step blends values. The maneuvers are stored as chords from
the end point (direction relative to the end heading, unwrapped, and length; float32,
(P, N, C, M, 2)): the step blends the chords of its corner slices and sums them, which stays on
the arcs (blending positions would cut across them: 1.3 m off after a 9 s hard turn).

:func:`clear_fraction`: how far along its best maneuver each candidate stays farther than its
keep radius from every obstacle, the keep radius growing along the maneuver (what one step
finds clear, the next one, a horizon further along, finds clear with room to spare for the
chaining's errors); 1.0 = some maneuver stays clear to its end. Units: m, s, rad.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

#: the maneuvers, in the order of the C axis: (rule of the first link, rule of the later links).
#: Rules: "left" / "right" the hardest turn, "hold" the least heading change and end turn rate,
#: a number λ in [0, 1] the path whose heading after one more "hold" link is nearest
#: ψ_R + λ (ψ_L − ψ_R) over the slice's paths (steer to a heading, then hold it)
MANEUVERS = (("left", "left"), ("right", "right"), ("hold", "hold")) + \
    tuple((j / 6.0, "hold") for j in range(7))
#: the maneuvers tested for every candidate: the first FIXED ones (hardest turns, hold), plus the
#: steer-then-hold ones whose held line passes nearest the target (``Controller.ESCAPE_AIMS``)
FIXED = 3


def corner_weights(v: np.ndarray, lower, upper, points):
    """Multilinear slice weights for many velocity vectors at once: ``v`` (n, k) → (slice
    index (n, 2^k) int, weight (n, 2^k)), in :class:`~asmpc.online.slices.SliceSelector`'s corner
    order; velocities outside the grid are clamped to it (as the step does)."""
    v = np.asarray(v, float).reshape(len(v), -1)
    n, k = v.shape
    pts = [int(p) for p in points]
    strides = [1] * k
    for i in range(k - 2, -1, -1):
        strides[i] = strides[i + 1] * pts[i + 1]
    base = np.zeros(n, dtype=np.int64)
    fr = []
    for i in range(k):
        if pts[i] == 1:
            fr.append(None)
            continue
        step = (float(upper[i]) - float(lower[i])) / (pts[i] - 1)
        q = np.clip((v[:, i] - float(lower[i])) / step, 0.0, pts[i] - 1.0)
        b = np.minimum(np.floor(q).astype(np.int64), pts[i] - 2)
        fr.append(q - b)
        base += b * strides[i]
    corners = list(itertools.product(*[(0, 1) if p > 1 else (0,) for p in pts]))
    idx = np.empty((n, len(corners)), dtype=np.int64)
    w = np.ones((n, len(corners)))
    for c, offs in enumerate(corners):
        idx[:, c] = base + sum(o * s for o, s in zip(offs, strides))
        for i, o in enumerate(offs):
            if fr[i] is not None:
                w[:, c] *= fr[i] if o else (1.0 - fr[i])
    return idx, w


def pick_paths(poses: np.ndarray, leaves: np.ndarray, sample_s: float, rules, settled=None) -> np.ndarray:
    """Per slice, the cloud point of each rule (P, len(rules)) (see :data:`MANEUVERS`):
    ``poses`` (P, N, S, 3) body-frame path poses, ``leaves`` (P, N) points whose end
    velocities leave the slice grid (avoided unless every point does), ``settled`` (P, N) the
    heading [rad] each path reaches after one more "hold" link (needed by the λ rules)."""
    P, N = poses.shape[:2]
    end = poses[:, :, -1]
    psi = end[:, :, 2]
    dist = np.hypot(end[:, :, 0], end[:, :, 1])
    rate = (poses[:, :, -1, 2] - poses[:, :, -2, 2]) / sample_s       # end turn rate [rad/s]
    half = 0.5 * sample_s * (poses.shape[2] - 1)                      # Δ/2 [s]
    out = np.empty((P, len(rules)), dtype=np.int64)
    for p in range(P):
        ok = ~leaves[p] if (~leaves[p]).any() else np.ones(N, bool)
        cand = np.flatnonzero(ok)
        ps, ds, rs, xs = psi[p, cand], dist[p, cand], np.abs(rate[p, cand]), end[p, cand, 0]
        # ties (equal end headings: a unicycle turns alike at every speed): the tightest path
        for j, rule in enumerate(rules):
            if rule == "left":
                k = np.lexsort((ds, -np.round(ps, 9)))[0]
            elif rule == "right":
                k = np.lexsort((ds, np.round(ps, 9)))[0]
            elif rule == "hold":
                k = np.lexsort((-xs, np.round(np.abs(ps) + half * rs, 9)))[0]
            else:                # the heading after one more "hold" link: steer, then hold
                st = settled[p, cand]
                aim = float(st.min()) + float(rule) * float(st.max() - st.min())
                k = np.lexsort((-xs, np.round(np.abs(st - aim), 9)))[0]
            out[p, j] = cand[k]
    return out


class EscapeManeuvers:
    """The maneuvers of every end point (module docstring). ``poses`` (P, N, S, 3): the
    slices' body-frame path poses; ``end_vel`` (P, N, k): the points' end velocities on the
    slice axes (k = 0: one slice); ``leaves`` (P, N); the slice grid ``lower``/``upper``/
    ``points``; ``sample_s`` the path sample time [s]; ``maneuvers`` as :data:`MANEUVERS`."""

    def __init__(self, poses, end_vel, leaves, lower, upper, points, sample_s: float,
                 links: int | None = None, max_links: int = 4, per_link: int = 6, maneuvers=MANEUVERS):
        poses = np.asarray(poses, float)
        P, N, S, _ = poses.shape
        self.P, self.N = P, N
        end_vel = np.asarray(end_vel, float).reshape(P, N, -1)
        k = end_vel.shape[2]
        self.maneuvers = tuple(maneuvers)
        rules = []
        for m in self.maneuvers:
            for r in m:
                if r not in rules:
                    rules.append(r)
        leaves = np.asarray(leaves, bool)
        base = [r for r in rules if isinstance(r, str)]
        pick = pick_paths(poses, leaves, sample_s, base)                              # (P, rules)
        self.stride = max(1, int(round((S - 1) / per_link)))
        sub = np.arange(self.stride, S, self.stride)
        if sub[-1] != S - 1:
            sub = np.append(sub, S - 1)
        delta = sample_s * (S - 1)
        # per rule: the poses and end velocities of each slice's path, (P, len(sub), 3), (P, k)
        mp = {r: poses[np.arange(P), pick[:, j]][:, sub] for j, r in enumerate(base)}
        mv = {r: end_vel[np.arange(P), pick[:, j]] for j, r in enumerate(base)}
        box = (lower, upper, points)
        x0 = poses[:, :, -1, 0].reshape(-1)
        y0 = poses[:, :, -1, 1].reshape(-1)
        h0 = poses[:, :, -1, 2].reshape(-1)
        w0 = end_vel.reshape(P * N, k)
        levels = [r for r in rules if not isinstance(r, str)]
        if levels:              # steer-then-hold rules: the heading each path settles at
            seg, _ = self._link(mp["hold"], mv["hold"], w0, box)
            settled = (h0 + seg[:, -1, 2]).reshape(P, N)
            lp = pick_paths(poses, leaves, sample_s, levels, settled)
            for j, r in enumerate(levels):
                mp[r] = poses[np.arange(P), lp[:, j]][:, sub]
                mv[r] = end_vel[np.arange(P), lp[:, j]]
            pick = np.concatenate([pick, lp], axis=1)
            base = base + levels
        self.rules = tuple(base)
        self.pick = pick
        if links is None:
            links = self._links_to_reverse(mp, mv, box, max_links)
        self.links = int(links)
        # chain from every end point: state (x, y, ψ) in slice p's frame, velocities
        xs, ys = [], []
        for first, rest in self.maneuvers:
            cx, cy, ch, w = x0, y0, h0, w0
            lx, ly = [], []
            for j in range(self.links):
                r = first if j == 0 else rest
                seg, w = self._link(mp[r], mv[r], w, box)                              # (PN, M1, 3)
                cs, sn = np.cos(ch)[:, None], np.sin(ch)[:, None]
                lx.append(cx[:, None] + cs * seg[:, :, 0] - sn * seg[:, :, 1])
                ly.append(cy[:, None] + sn * seg[:, :, 0] + cs * seg[:, :, 1])
                cx, cy, ch = lx[-1][:, -1], ly[-1][:, -1], ch + seg[:, -1, 2]
            xs.append(np.concatenate(lx, axis=1))
            ys.append(np.concatenate(ly, axis=1))
        C, M = len(self.maneuvers), xs[0].shape[1]
        X = np.stack(xs, axis=1).reshape(P, N, C, M)
        Y = np.stack(ys, axis=1).reshape(P, N, C, M)
        # stored as chords from the end point, sample to sample: the direction relative to the end
        # heading (unwrapped along the maneuver, so that corner slices blend smoothly) and the
        # length. Blending chords and summing them (:meth:`samples`) stays on the arcs where
        # blending positions would cut across them (a hard turn over 9 s: 1.3 m off).
        ex, ey, eh = (poses[:, :, -1, j][:, :, None, None] for j in range(3))
        dx = np.diff(np.concatenate([np.broadcast_to(ex, (P, N, C, 1)), X], axis=3), axis=3)
        dy = np.diff(np.concatenate([np.broadcast_to(ey, (P, N, C, 1)), Y], axis=3), axis=3)
        ang = np.unwrap(np.arctan2(dy, dx) - eh, axis=3)
        ang -= 2.0 * math.pi * np.round(ang[..., :1] / (2.0 * math.pi))
        #: (P, N, C, M, 2) float32: chord direction [rad] relative to the end heading, length [m]
        self.chords = np.ascontiguousarray(np.stack([ang, np.hypot(dx, dy)], axis=-1), dtype=np.float32)
        self.end = np.ascontiguousarray(poses[:, :, -1, :3], dtype=np.float32)   # (P, N, 3) end poses
        # the two samples that end the first and the second link, in the frame of the maneuver's
        # own end pose, as complex numbers (P, N, C, 2): where a steer-then-hold maneuver holds
        self.line = (len(sub) - 1, min(2 * len(sub) - 1, M - 1))
        Z = X + 1j * Y
        E = (ex + 1j * ey)
        self.line_local = np.ascontiguousarray(np.stack([Z[..., j] for j in self.line], axis=-1) - E,
                                               dtype=np.complex128)
        self.line_local *= np.exp(-1j * eh)
        self.line_local = self.line_local.astype(np.complex64)
        self._tri = np.triu(np.ones((M, M), dtype=np.float32))     # cumulative sums as one product
        for a in (self.chords, self.end, self.line_local):
            a.setflags(write=False)
        #: time of each sample after the end point [s] (M,)
        self.t = np.concatenate([(j * delta) + sub * sample_s for j in range(self.links)])
        self.horizon_s = float(self.links * delta)
        #: the farthest sample from the vehicle [m]
        self.reach = float(np.sqrt((X ** 2 + Y ** 2).max())) if X.size else 0.0

    def end_pose(self, corners, I) -> np.ndarray:
        """The blended end poses (B, 3) [m, m, rad] (float32) of points ``I`` (body frame) for
        the slice blend ``corners`` [(weight, slice), ...]."""
        if len(corners) == 1:
            return self.end[corners[0][1], I]
        return sum(np.float32(w) * self.end[q, I] for w, q in corners)

    def lines(self, corners, I, end, first: int) -> np.ndarray:
        """Where maneuvers ``first``.. hold their line: the link-1 and link-2 end samples
        (B, C', 2) [m] as complex x + iy in the body frame (corner slices blended in each end
        pose's frame: good enough to choose which maneuvers to test)."""
        if len(corners) == 1:
            L = self.line_local[corners[0][1], I, first:]
        else:
            L = sum(np.float32(w) * self.line_local[q, I, first:] for w, q in corners)
            L /= np.float32(sum(w for w, _ in corners))
        rot = np.exp(1j * end[:, 2]) [:, None, None]
        return (end[:, 0] + 1j * end[:, 1])[:, None, None] + rot * L

    def samples(self, corners, I, end=None, sel=None):
        """Maneuver samples x, y (B, C', M) [m] (float32) of points ``I`` in the vehicle's body
        frame, for the slice blend ``corners`` [(weight, slice), ...]: the blended end pose
        ``end`` (B, 3) (None: computed) plus the blended chords. ``sel`` (B, C') the maneuvers
        of each point (None: all)."""
        if end is None:
            end = self.end_pose(corners, I)
        ix = (I,) if sel is None else (I[:, None], sel)
        if len(corners) == 1:
            g = self.chords[(corners[0][1],) + ix]
        else:
            g = sum(np.float32(w) * self.chords[(q,) + ix] for w, q in corners)
        B, C, M, _ = g.shape
        ang = g[..., 0] + end[:, 2, None, None]
        ln = g[..., 1]
        X = ((ln * np.cos(ang)).reshape(-1, M) @ self._tri).reshape(B, C, M)
        Y = ((ln * np.sin(ang)).reshape(-1, M) @ self._tri).reshape(B, C, M)
        X += end[:, 0, None, None]
        Y += end[:, 1, None, None]
        return X, Y

    @staticmethod
    def _link(mp, mv, w, box):
        """One link from velocities ``w`` (n, k): the blend of the corner slices' paths ``mp``
        (P, M1, 3) and their end velocities ``mv`` (P, k)."""
        if mp.shape[0] == 1 or w.shape[1] == 0:
            n = w.shape[0]
            return np.broadcast_to(mp[0], (n,) + mp.shape[1:]), np.broadcast_to(mv[0], (n, mv.shape[1]))
        idx, wt = corner_weights(w, *box)
        seg = np.einsum("nc,ncsd->nsd", wt, mp[idx])
        vel = np.einsum("nc,nck->nk", wt, mv[idx])
        return seg, vel

    def _links_to_reverse(self, mp, mv, box, max_links) -> int:
        """Links the hardest left and right turns need to turn by π, from the middle slice's
        "hold" end."""
        mid = mp["hold"].shape[0] // 2 if "hold" in mp else 0
        start = mv["hold"][mid].reshape(1, -1) if "hold" in mv else np.zeros((1, 0))
        need = 1
        for rule in ("left", "right"):
            if rule not in mp:
                continue
            w, turned, n = start, 0.0, 0
            while n < max_links:
                seg, w = self._link(mp[rule], mv[rule], np.asarray(w).reshape(1, -1), box)
                turned += abs(float(seg[0, -1, 2]))
                n += 1
                if turned >= math.pi:
                    break
            need = max(need, n)
        return need


def clear_fraction(X, Y, obs_b, drift=None, t=None, grow=None) -> np.ndarray:
    """How far along its best maneuver each candidate stays clear, in [0, 1] (B,).

    ``X``, ``Y`` (B, C, M): maneuver samples in the vehicle's body frame [m]; ``obs_b`` (k, 3):
    obstacles in the body frame (bx, by, keep radius) [m]; ``grow`` (M,) [m] or None: added to
    every keep radius at each sample (a keep distance that grows along the maneuver);
    ``drift`` (dx, dy) [m/s] body-frame current moving every sample by drift · ``t`` [s] (M,)
    (None: no current)."""
    B, C, M = X.shape
    if drift is not None:
        X = X + np.float32(drift[0]) * t
        Y = Y + np.float32(drift[1]) * t
    if len(obs_b) > 4:               # only the obstacles near some sample of this batch
        kr_max = obs_b[:, 2] + (0.0 if grow is None else float(grow.max()))
        near = (obs_b[:, 0] + kr_max >= X.min()) & (obs_b[:, 0] - kr_max <= X.max()) & \
               (obs_b[:, 1] + kr_max >= Y.min()) & (obs_b[:, 1] - kr_max <= Y.max())
        obs_b = obs_b[near]
        if not len(obs_b):
            return np.ones(B)
    kr = obs_b[:, 2].reshape(-1, 1, 1, 1)
    if grow is not None:
        kr = kr + grow
    dx = X[None] - obs_b[:, 0].reshape(-1, 1, 1, 1)
    dy = Y[None] - obs_b[:, 1].reshape(-1, 1, 1, 1)
    hit = (dx * dx + dy * dy < kr * kr).any(axis=0)                   # (B, C, M)
    first = np.where(hit.any(axis=2), hit.argmax(axis=2), M)          # first blocked sample (B, C)
    return first.max(axis=1) / float(M)
