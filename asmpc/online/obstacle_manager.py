"""The obstacle management system of thesis Ch. 6 (SPEC §8), on line: from range sweeps to the
automata's context, the circles the step masks, and the crossover point flown in Collision
Avoidance mode.

One :class:`ObstacleManager` per vehicle. Per sweep (:meth:`ObstacleManager.sweep`, the returns
of one full sweep of the forward range sensor, world points [m]):

1. the returns join the :class:`~asmpc.online.contours.ContourMap`; clusters closer than
   ``link_m`` are one obstacle. The default link, 2 max(d_s, margin), merges every gap that a
   vehicle keeping both the safety distance d_s and the step's obstacle margin on each side
   could not fly through: such a gap is closed by construction (the fitted circle covers both
   obstacles);
2. each contour becomes a circle (:func:`~asmpc.online.contour_circles.contour_circle`, grown
   by ``pad_m``, which holds the range noise, and further only to contain every return): what
   the step masks and what the detour cost goes around; a contour that is
   no circle is masked as a chain, and where the points at one of its ends are an arc, that
   arc's circle is masked too (the flank of an obstacle whose far side the sensor has not seen:
   a vehicle rounding the end of the chain would otherwise meet the rest of that obstacle);
3. the crossover candidates (SPEC §8: extreme points of the contours in view, ordered right to
   left) are kept when they are usable:

   * an *outer* extreme (the right side of the rightmost contour in view, the left side of the
     leftmost) is usable when that side is resolved: the sweep's outermost beam on that side
     did not hit the contour (an obstacle wider than the view has no extreme point yet), and
     the extreme lies nearer than the maximum range less margin + d_s + pad + max(d_s,
     margin) (beyond, the free beam beside it does not reach where the crossover point
     would be: a wall may go on out of range). Its
     crossover point is the extreme moved square to the line of sight by margin + d_s + pad +
     one map cell;
   * the *gap* between two neighbouring contours (the left extreme of one, the right of the
     next) is usable when it passes the safe-passage test of Fig. 6.7
     (:func:`~asmpc.online.passage.safe_passage`, d_s the safety distance, obstacle 1 the one
     nearer the vehicle; P_L the far point the range finder sees along the line from the
     vehicle through the gap's middle: the range of the beam nearest that bearing in this sweep,
     or the sensor's maximum range when that beam returned nothing; a beam stopped short of the
     gap means no passage) *and* the gap between the two sides exceeds 2 max(d_s, margin) — the
     formula as written does not involve the gap's width (docs/hybrid.md). A side is the
     contour's circle, or for a chain the arc circle of its points near the facing extreme
     (within 2 links, else 1, else 0.5: the obstacle at that end, unseen flank included), else the
     chain's enclosing circle. Its
     crossover point is the middle of the gap on the line between the two sides' centres (half
     the gap from each), and the point flown to lies beyond it, max(d_s, margin) + the
     controller's target tolerance (``target_tolerance_m``; default 2 max(d_s, margin)) along
     the normal of that line away from the vehicle, when that point is clear: reaching the
     controller's target set then means having gone through;
   * an outer crossover point closer than margin + d_s to another contour's solid (a gap's
     middle: closer than max(d_s, margin)), or one outside the
     mission's operating area (``[mission] area_m``) when one is given, is dropped.

The automata's context (:meth:`context`): an obstacle is present while the latest sweep
returned something; ``time_in_range_s`` counts from the first sweep of the present run of
sweeps with returns, ``time_clear_s`` from the last sweep that returned something (from 0 if
none ever did). ``contour_time_s`` counts from the "obstacle in range" event while the
manager reads the contour. ``contour_detected`` holds once the reading has held still over one
sweep period — the contours in view (holding a return of the sweep) keep their number and
their extreme points, or one of the sweep's crossover points keeps its place, two sweeps
agreeing within the map's ``fixed_tol_m`` plus two beam spacings of arc at the point's range
(the extreme return of a far obstacle jumps by a beam when one drops out); with no crossover
point (which aborts), over two sweep periods — and stays latched until the obstacle is
overcome. Contours out of view are left out: with a long-range sensor the extremes of an
obstacle beside or behind the vehicle, seen from the moving vehicle, swing while nothing new is
learned about it, and new obstacles keep coming into view far ahead. ``crossover_points`` is
the number of usable candidates: those of the latest sweep with a contour in view, and those of
the sweeps of the last 3 T_rd not replaced since and still usable (the thesis fixes crossover
points for 3 T_rd; a vehicle turning in Explore loses part of a wide obstacle from its view) —
a gap for as long as its middle keeps max(d_s, margin) from every contour (a vehicle lining up
with a gap sees it obliquely or not at all); less the points given up (below);
while avoiding (Update Obs. Contour) the chosen crossover point counts as one more as long as
it keeps max(d_s, margin) from every contour, so that an obstacle passing out of the aperture
is not taken for one without crossover points; and an
open straight line from the vehicle to the target (clear of every circle by max(d_s, margin))
counts as one, in both places.

Crossover choice (:meth:`crossover_target`, SPEC §8 "choose the crossover by minimum V"): the
usable point c minimising cpm |c − p| + V(c → target), V the tables' value at c with the heading
from c to the target (or cpm |target − c| where V is not known), cpm the table's cost per metre.
The choice is kept while the point stays usable, unless another is cheaper by more than 10 %
(no chattering between two near-equal sides). It is the controller's target until the straight
line from the vehicle to the mission target clears every circle by the margin, or the vehicle
is within d_s of it. A point not reached within GIVE_UP_FACTOR x its straight-line time (cost
per metre x distance from where it was first chosen) + GIVE_UP_HORIZONS x Δ — one clock per
point, kept when the choice goes back to it — is given up for the mission (``given_up``): the
next cheapest is flown, and with none left the reading has no crossover point (abort).

Numpy and the standard library only (the runtime's dependency rule); nothing raises on
malformed returns (non-finite points are skipped).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Iterable, NamedTuple, Optional

import numpy as np

from asmpc.online.contour_circles import arc_residual, contour_circle, fit_circle
from asmpc.online.contours import ContourMap, RangeReturn
from asmpc.online.passage import safe_passage

#: candidates are remembered for this many sweep periods (thesis: crossover points fixed for 3 T_rd)
MEMORY_SWEEPS = 3
#: another candidate must be cheaper by this fraction to replace the chosen crossover point
SWITCH_FRACTION = 0.10
#: a crossover point not reached within GIVE_UP_FACTOR x the straight-line time to it (cost per
#: metre x distance, from where it was chosen) plus GIVE_UP_HORIZONS x Δ is given up for the mission
GIVE_UP_FACTOR = 2.0
GIVE_UP_HORIZONS = 4.0
#: remembered crossover points at most (gaps are remembered while they stay clear)
MAX_GAPS = 64


#: a contour is masked as its circle when it fits one (within the config's rms residual) of at
#: most this radius [m]; otherwise as a chain along its polyline
MAX_ARC_RADIUS_M = 10.0
#: ... and the arc spans at least this angle about the centre [rad] (or the centre lies beyond it)
MIN_ARC_SPAN_RAD = math.radians(60.0)
#: a contour is taken for a circle only when its points span at least this much of the fitted
#: circle: a short arc leaves the radius ill-determined (a 1.1 m obstacle seen from the side
#: once came out as a 7.8 m circle that held the target, and the mission aborted at 2 s)
MIN_FIT_SPAN_RAD = math.radians(30.0)


#: sweep periods a reading with no crossover point waits longer before it concludes when a side
#: in view is unresolved only because its extreme lies near the maximum range (context)
RANGE_HOLD_SWEEPS = 2


#: how far from a chain's extreme [links] the points of its side circle are taken, tried in
#: turn until they fit one arc: the obstacle at that end alone (in a wall of small circles the
#: first reach also takes in the next one, and the side fell back to the whole chain's circle;
#: circles of 0.15 m radius 0.1 m apart need the third)
SIDE_REACH_LINKS = (2.0, 1.0, 0.5)


def _arc_span(points, circle) -> float:
    """The angle [rad] the points span about the circle's centre (the complement of the
    largest empty angular gap)."""
    a = np.sort(np.arctan2(points[:, 1] - circle[1], points[:, 0] - circle[0]))
    if len(a) < 2:
        return 0.0
    gaps = np.diff(np.concatenate([a, [a[0] + 2.0 * math.pi]]))
    return float(2.0 * math.pi - gaps.max())


class Shape(NamedTuple):
    """One contour as the step masks it: ``kind`` "circle" (``circle`` is its fitted circle,
    grown) or "chain" (its ``points`` masked as a chain; ``circle`` contains it, for the
    detour cost and the drawing); the :class:`~asmpc.online.contours.Contour` itself."""

    kind: str
    circle: tuple
    points: np.ndarray
    contour: object


class Crossover(NamedTuple):
    """One usable crossover candidate: the point flown to (x, y) [m], its kind ("right",
    "left": an outer extreme; "gap": between two contours) and the contours it belongs to."""

    point: tuple
    kind: str
    contours: tuple
    through: Optional[tuple] = None   # a gap's: the point flown to, beyond its neck (None: ``point``)


@dataclass(frozen=True)
class ManagerConfig:
    """The obstacle manager's settings. ``T_rd_s`` the sweep period [s], ``delta_s`` the
    control horizon Δ [s], ``safety_distance_m`` d_s [m], ``margin_m`` the step's obstacle
    margin [m], ``pad_m`` the growth of fitted circles [m], ``aperture_rad`` the sensor's
    half-aperture [rad], ``rays`` its beams per sweep and ``max_range_m`` its range [m], ``area`` the operating area (x_min, x_max, y_min, y_max) [m] or None, ``arc_residual_m`` the rms residual within which a contour counts as an arc of its fitted
    circle [m] (set it above the range noise), ``link_m`` the clustering distance
    [m] (None: 2 max(d_s, margin)), ``resolution_m`` the contour map's cell [m],
    ``target_tolerance_m`` the controller's target position tolerance [m] (a gap's point flown
    to is pushed through by max(d_s, margin) + this; None: 2 max(d_s, margin))."""

    T_rd_s: float
    delta_s: float
    safety_distance_m: float
    margin_m: float = 0.5
    pad_m: float = 0.2
    aperture_rad: float = math.radians(45.0)
    rays: int = 91
    max_range_m: float = 20.0
    area: Optional[tuple] = None
    arc_residual_m: float = 0.05
    link_m: Optional[float] = None
    resolution_m: float = 0.1
    target_tolerance_m: Optional[float] = None

    @property
    def link(self) -> float:
        return float(self.link_m) if self.link_m else max(2.0 * self.keep_m, 0.3)

    @property
    def through_tolerance_m(self) -> float:
        """The controller's target tolerance [m] a gap's point is pushed through by, beyond
        max(d_s, margin) (None: 2 max(d_s, margin))."""
        return float(self.target_tolerance_m) if self.target_tolerance_m is not None else 2.0 * self.keep_m

    @property
    def keep_m(self) -> float:
        """The clearance a passage must leave on each side: max(d_s, margin) [m]."""
        return max(self.safety_distance_m, self.margin_m)


class ObstacleManager:
    """Contours, circles, the automata's context and the crossover choice (module docstring)."""

    def __init__(self, config: ManagerConfig):
        self.config = c = config
        beam = 2.0 * c.aperture_rad / max(c.rays - 1, 1)
        self.map = ContourMap(link_m=c.link, resolution_m=c.resolution_m, angular_tol_rad=2.0 * beam)
        self.shapes: list = []               # Shape per contour
        self.circles: list = []              # (x, y, r) [m] of the circle contours: what the step masks
        self.polylines: list = []            # (m, 2) [m] of the chain contours: masked as chains
        self.candidates: list = []           # usable Crossover s (remembered for MEMORY_SWEEPS T_rd)
        self._memory: list = []              # (t_s, Crossover) of the recent sweeps
        self.sweeps = 0
        self._first_seen: Optional[float] = None
        self._last_seen: Optional[float] = None
        self._present = False
        self._read_since: Optional[float] = None
        self._detected = False
        self._place = None
        self.chosen: Optional[Crossover] = None
        self._chosen_at: Optional[tuple] = None   # (t_s, deadline_s) of the chosen point's attempt
        self.given_up: list = []             # (t_s, x, y, kind) of the crossover points given up
        self._attempts: list = []            # (t_s, x, y, deadline_s) of every point chosen so far
        self.choices: list = []              # (t_s, x, y, kind) each time a crossover point is chosen
        self._v_cache: dict = {}             # (candidate x, y, target x, y) -> V from the candidate
        self._chain_pts = np.zeros((0, 2))   # every chain contour's points, for the clearance tests
        self._view_ext: Optional[list] = None   # extreme points of the contours in view at the last sweep
        self._range_unresolved = False          # a side in view unresolved only by the maximum range
        self._view_fixed_since: Optional[float] = None
        self._cand_prev: list = []              # this sweep's fresh crossover points, for the next
        self._cand_fixed_since: Optional[float] = None
        half = c.aperture_rad
        self._spacing = 2.0 * half / max(c.rays - 1, 1) if c.rays > 1 else 2.0 * half
        self._edge = half - self._spacing * 0.25 if c.rays > 1 else math.inf

    # -- sweeps ----------------------------------------------------------------------------------------
    def sweep(self, returns: Iterable[RangeReturn], pose, t: float) -> None:
        """One full sweep's returns from ``pose`` (x, y, ψ) at time ``t`` [s]."""
        rets = [r for r in returns if math.isfinite(r.point[0]) and math.isfinite(r.point[1])]
        self.sweeps += 1
        cs = self.map.update(rets, pose, t)
        c = self.config
        self.shapes = [sh for sh in (self._shape(k, pose) for k in cs) if sh is not None]
        self.circles = [sh.circle for sh in self.shapes if sh.kind == "circle"]
        self.polylines = [sh.points for sh in self.shapes if sh.kind == "chain"]
        # a chain's ends are the flanks of obstacles whose far side the sensor has not seen: where
        # the points near an end are an arc, its circle is masked too (the unseen flank included),
        # or a vehicle turning round the end of the chain meets the rest of that obstacle
        for sh in self.shapes:
            if sh.kind == "chain":
                for end in (sh.contour.right, sh.contour.left):
                    side = self._side(sh, end)
                    if side is not sh.circle and side not in self.circles:
                        self.circles.append(side)
        self._chain_pts = np.vstack([sh.points for sh in self.shapes if sh.kind == "chain"] or [np.zeros((0, 2))])
        if rets:
            if not self._present:
                self._first_seen = float(t)
            self._present, self._last_seen = True, float(t)
        else:
            self._present = False              # nothing new learned: the candidates stay
            return
        # the contours in view: those holding a return of this sweep
        pts = np.array([r.point for r in rets], float)
        bear = np.array([r.bearing_rad for r in rets], float)
        tol2 = (1.5 * c.resolution_m) ** 2 + 1e-12
        view = []
        self._range_unresolved = False
        px, py = pts[:, 0:1], pts[:, 1:2]
        for sh in self.shapes:
            dx, dy = px - sh.points[:, 0], py - sh.points[:, 1]
            mine = (dx * dx + dy * dy).min(axis=1) <= tol2
            if mine.any():
                b = bear[mine]
                # a side is unresolved when the outermost beam on it hit this contour, or when
                # its extreme lies so near the maximum range that the free beam beside it says
                # nothing about where the crossover point would be (a wall going on out of range)
                far = c.max_range_m - (c.margin_m + c.safety_distance_m + c.pad_m + c.keep_m)
                rr = math.hypot(sh.contour.right[0] - pose[0], sh.contour.right[1] - pose[1]) > far
                rl = math.hypot(sh.contour.left[0] - pose[0], sh.contour.left[1] - pose[1]) > far
                er, el = bool((b <= -self._edge).any()), bool((b >= self._edge).any())
                # unresolved by range alone: resolved as the vehicle closes in (context)
                self._range_unresolved |= (rr and not er) or (rl and not el)
                view.append((sh, er or rr, el or rl))
        self._fixed_in_view([sh.contour for sh, _, _ in view], pose, t)
        if view:
            fresh = self._usable(view, pose, bear, np.array([r.range_m for r in rets], float))
            self._fixed_candidates(fresh, pose, t)
            self.candidates = self._remember(fresh, t)

    def _fixed_candidates(self, fresh, pose, t) -> None:
        """Restart the candidates' "fixed" clock unless one of this sweep's crossover points lies
        within the map's tolerance of one of the last sweep's (the contour reading has given a
        crossover point that holds still, whatever new obstacles come into view farther on)."""
        m = self.map
        vx, vy = float(pose[0]), float(pose[1])
        held = False
        for f in fresh:
            tol = m.fixed_tol_m + m.angular_tol_rad * math.hypot(f.point[0] - vx, f.point[1] - vy)
            if any((f.point[0] - q[0]) ** 2 + (f.point[1] - q[1]) ** 2 <= tol * tol for q in self._cand_prev):
                held = True
                break
        if not held:
            self._cand_fixed_since = float(t) if fresh else None
        self._cand_prev = [f.point for f in fresh]

    def _fixed_in_view(self, contours, pose, t) -> None:
        """Restart the "fixed" clock unless the contours in view (holding a return of this sweep)
        are as many as at the last sweep with their extreme points within the map's tolerance
        (``fixed_tol_m`` plus its angular tolerance times the range). Contours out of view are
        left out: their extremes as seen from a vehicle passing them swing with the viewpoint
        while nothing is learned about them (a 40 m sensor keeps obstacles beside and behind in
        the map)."""
        ext = [(k.right, k.left) for k in contours]
        m = self.map
        same = self._view_ext is not None and len(ext) == len(self._view_ext) and bool(ext)
        if same:
            vx, vy = float(pose[0]), float(pose[1])
            for (ra, la), (rb, lb) in zip(self._view_ext, ext):
                for p, q in ((ra, rb), (la, lb)):
                    tol = m.fixed_tol_m + m.angular_tol_rad * math.hypot(q[0] - vx, q[1] - vy)
                    if (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 > tol * tol:
                        same = False
        if not same:
            self._view_fixed_since = float(t)
        self._view_ext = ext

    def fixed_s(self, t: float) -> float:
        """How long [s] the contour reading has held still: the contours in view their number
        and extreme points (:meth:`_fixed_in_view`), or some crossover point its place
        (:meth:`_fixed_candidates`), whichever is longer; 0 before a sweep with a contour in view."""
        out = 0.0
        if self._view_fixed_since is not None and self._view_ext:
            out = max(0.0, float(t) - self._view_fixed_since)
        if self._cand_fixed_since is not None and self._cand_prev:
            out = max(out, float(t) - self._cand_fixed_since)
        return out

    def _remember(self, fresh, t) -> list:
        """The usable candidates after a sweep with a contour in view: this sweep's, and those
        of the last MEMORY_SWEEPS sweep periods that no fresh one replaced (within the link distance) and that still keep max(d_s,
        margin) from every contour and lie in the area. A vehicle turning in Explore loses part
        of a wide obstacle from its ±aperture view; what it saw a sweep ago is still there
        (the thesis fixes the crossover points for 3 T_rd)."""
        c = self.config
        link = c.link
        old = [(ts, x) for ts, x in self._memory
               if (x.kind == "gap" or t - ts <= MEMORY_SWEEPS * c.T_rd_s + 1e-9) and
               all(math.hypot(x.point[0] - f.point[0], x.point[1] - f.point[1]) >= link for f in fresh)]
        # a gap that passed the test stays a crossover point while its middle keeps max(d_s,
        # margin) from every contour (both sides as the map now has them: the gap is still wider
        # than 2 max(d_s, margin) there): the vehicle lining up with it sees it obliquely or not
        # at all, and would otherwise lose it after 3 T_rd
        old = [(ts, x) for ts, x in old if x.kind != "gap" or self._clear(x.point, c.keep_m)][-MAX_GAPS:]
        self._memory = old + [(float(t), f) for f in fresh]
        return list(fresh) + [x for _, x in old if self._clear(x.point, c.keep_m)]

    def _shape(self, contour, pose) -> Optional["Shape"]:
        """A contour as the step will mask it: its Kåsa circle when the contour is an arc of it
        (rms residual within ``arc_residual_m``, radius at most MAX_ARC_RADIUS_M, the arc
        spanning MIN_FIT_SPAN_RAD of it, and the centre beyond the points seen from the vehicle
        or the arc spanning MIN_ARC_SPAN_RAD: a vehicle beside or past an obstacle sees its far
        side closer than the centre; grown by the pad and to contain every point), else a chain along the
        polyline (walls, clusters of several obstacles) with the circle that contains it for
        the detour cost."""
        pts = contour.points
        pad = self.config.pad_m
        if len(pts) == 0:
            return None
        fit = self._arc_fit(pts, 3)
        if fit is not None:
            cen = pts.mean(axis=0)
            vx, vy = float(pose[0]), float(pose[1])
            beyond = math.hypot(fit[0] - vx, fit[1] - vy) > math.hypot(cen[0] - vx, cen[1] - vy)
            span = _arc_span(pts, fit)
            if span >= MIN_FIT_SPAN_RAD and (beyond or span >= MIN_ARC_SPAN_RAD):
                return Shape("circle", self._grown(pts, fit), pts, contour)
        enc = contour_circle(pts, pose, pad_m=pad)
        return None if enc is None else Shape("chain", enc, pts, contour)

    def _seen_range(self, bearing, bear, rng) -> float:
        """The range [m] the sweep saw at body ``bearing`` [rad]: that of the return on the beam
        nearest it (within one beam spacing), else the maximum range (nothing there)."""
        c = self.config
        b = (bearing + math.pi) % (2.0 * math.pi) - math.pi
        if abs(b) > c.aperture_rad:
            return 0.0                                  # outside the view: not seen
        if bear.size:
            i = int(np.argmin(np.abs(bear - b)))
            if abs(bear[i] - b) <= self._spacing:
                return float(rng[i])
        return c.max_range_m

    def _side(self, sh: "Shape", extreme) -> tuple:
        """The circle (cx, cy, r) [m] standing for a contour's side facing a gap, at its extreme
        point ``extreme``: a circle contour's own circle; for a chain, the Kåsa circle of its
        points within 2 links of that extreme when they are an arc of one, else of those within
        1 link, else 0.5 (:data:`SIDE_REACH_LINKS`): the obstacle at that end, its unseen flank
        included; else the circle that contains the whole chain (no gap is trusted next to a
        shape nothing is known of)."""
        if sh.kind == "circle":
            return sh.circle
        c = self.config
        pts = sh.points
        d = np.hypot(pts[:, 0] - extreme[0], pts[:, 1] - extreme[1])
        for k in SIDE_REACH_LINKS:
            near = pts[d <= k * c.link]
            fit = self._arc_fit(near, 5)
            if fit is not None:
                return self._grown(near, fit)
        return sh.circle

    def _arc_fit(self, pts, least: int):
        """The Kåsa circle of ``pts`` when they are an arc of it (at least ``least`` points, radius
        at most MAX_ARC_RADIUS_M, rms residual within ``arc_residual_m``), else None."""
        fit = fit_circle(pts) if len(pts) >= least else None
        if fit is not None and fit[2] <= MAX_ARC_RADIUS_M and arc_residual(pts, fit) <= self.config.arc_residual_m:
            return fit
        return None

    def _grown(self, pts, fit) -> tuple:
        """``fit`` grown by the pad and to contain every point of ``pts`` (cx, cy, r) [m]."""
        reach = float(np.max(np.hypot(pts[:, 0] - fit[0], pts[:, 1] - fit[1])))
        return fit[0], fit[1], max(fit[2] + self.config.pad_m, reach)

    def _usable(self, view, pose, bear, rng) -> list:
        c = self.config
        grow = c.margin_m + c.safety_distance_m
        out = []
        pv = (float(pose[0]), float(pose[1]))
        psi = float(pose[2]) if len(pose) > 2 else 0.0
        first, right_edge, _ = view[0]
        if not right_edge:
            out.append(Crossover(self._aside(first.contour.right, pv, -1.0, grow + c.pad_m + c.resolution_m), "right", (first,)))
        for (sa, _, _), (sb, _, _) in zip(view[:-1], view[1:]):
            ea, eb = sa.contour.left, sb.contour.right          # the extremes facing the gap
            (ax, ay, ra), (bx, by, rb) = self._side(sa, ea), self._side(sb, eb)
            dab = math.hypot(bx - ax, by - ay)
            gap = dab - ra - rb
            if gap <= 2.0 * c.keep_m:
                continue
            # the gap's middle on the line of centres (Fig. 6.7's C1C2): half the gap from each
            # side. The middle of the two facing extremes is not: seen obliquely, one extreme
            # lies on the near flank of its obstacle and the other on the far one, and their
            # middle can come closer than the keep distance to a side
            f = (ra + 0.5 * gap) / dab
            mx, my = ax + f * (bx - ax), ay + f * (by - ay)
            ca, cb = (ax, ay), (bx, by)
            # obstacle 1 is the nearer one; P_L what the range finder sees through the gap
            near_a = math.hypot(ca[0] - pv[0], ca[1] - pv[1]) <= math.hypot(cb[0] - pv[0], cb[1] - pv[1])
            (c1, r1), (c2, r2) = ((ca, ra), (cb, rb)) if near_a else ((cb, rb), (ca, ra))
            dx, dy = mx - pv[0], my - pv[1]
            dd = math.hypot(dx, dy)
            if dd <= 0:
                continue
            seen = self._seen_range(math.atan2(dy, dx) - psi, bear, rng)
            if seen < dd:
                continue                               # the beam through the gap stops short of it
            pl = (pv[0] + dx / dd * seen, pv[1] + dy / dd * seen)
            try:
                ok = safe_passage(pv, c1, r1, c2, r2, pl, c.safety_distance_m).safe
            except ValueError:
                ok = False
            if ok:
                # flown to: beyond the neck, along the normal of C1C2 away from the vehicle, by
                # max(d_s, margin) + the controller's target tolerance, so that reaching the
                # controller's target set means having gone through (the middle itself is
                # "reached" from the mouth of the gap, at any heading, sliding along the wall)
                nx_, ny_ = -(by - ay) / dab, (bx - ax) / dab
                if nx_ * (mx - pv[0]) + ny_ * (my - pv[1]) < 0.0:
                    nx_, ny_ = -nx_, -ny_
                push = c.keep_m + c.through_tolerance_m
                thr = (mx + push * nx_, my + push * ny_)
                out.append(Crossover((mx, my), "gap", (sa, sb), thr if self._clear(thr, c.keep_m) else None))
        last, _, left_edge = view[-1]
        if not left_edge:
            out.append(Crossover(self._aside(last.contour.left, pv, 1.0, grow + c.pad_m + c.resolution_m), "left", (last,)))
        a = c.area
        # an outer point keeps margin + d_s from every other contour too; a gap's middle keeps
        # half the gap (> max(d_s, margin), tested above)
        return [x for x in out if self._clear(x.point, grow if x.kind != "gap" else c.keep_m) and
                (a is None or (a[0] <= x.point[0] <= a[1] and a[2] <= x.point[1] <= a[3]))]

    @staticmethod
    def _aside(extreme, pv, side, dist):
        """``extreme`` moved ``dist`` [m] square to the line of sight from ``pv``, to the left
        (``side`` = 1) or the right (-1)."""
        ex, ey = float(extreme[0]), float(extreme[1])
        ux, uy = ex - pv[0], ey - pv[1]
        n = math.hypot(ux, uy)
        if n <= 0:
            return ex, ey
        return ex - side * uy / n * dist, ey + side * ux / n * dist

    def _clear(self, p, grow) -> bool:
        """Whether ``p`` keeps ``grow`` from every contour's solid (less a hair, so a point put
        exactly at that distance stays)."""
        if any(math.hypot(p[0] - x, p[1] - y) < r + grow - 1e-9 for x, y, r in self.circles):
            return False
        ch = self._chain_pts
        if len(ch):
            if float(np.min(np.hypot(ch[:, 0] - p[0], ch[:, 1] - p[1]))) < self.config.pad_m + grow - 1e-9:
                return False
        return True

    # -- the automata's context ---------------------------------------------------------------------
    def context(self, t: float, place: str, position=None, target=None) -> dict:
        """The :class:`~asmpc.online.automata.context.MissionContext` fields the obstacle manager
        fills at time ``t`` [s], given the obstacle automaton's current ``place``, and the
        vehicle's ``position`` and the mission ``target`` (x, y) [m] when known: a straight line
        between them that clears every circle by max(d_s, margin) counts as one crossover
        point (the way is open)."""
        c = self.config
        if place != self._place:
            if place == "read_contour":
                self._read_since = float(t)
            if place == "no_obstacle_in_range":
                self._detected, self._read_since, self.chosen, self._chosen_at = False, None, None, None
            self._place = place
        in_range = (t - self._first_seen) if self._present and self._first_seen is not None else 0.0
        clear = 0.0 if self._present else (t - self._last_seen if self._last_seen is not None else t)
        n = sum(not self._banned(x.point) for x in self.candidates)
        if position is not None and target is not None and \
                self._line_clear(float(position[0]), float(position[1]), float(target[0]), float(target[1]), c.keep_m):
            n += 1
        if place == "update_contour" and self.chosen is not None and \
                self._clear(self.chosen.point, c.keep_m):
            n += 1
        # the reading concludes once it held still for one sweep period; with no crossover point
        # (which aborts the mission) only after a second one: a point seen on the next sweep
        # (a gap resolved as the vehicle closes in, the way to the target opening) counts
        # (a side unresolved only because its extreme lies near the maximum range is resolved as
        # the vehicle closes in: then "no crossover point" waits RANGE_HOLD_SWEEPS more sweep
        # periods, not longer: a vehicle that turns away meanwhile loses the obstacle from view)
        need = 1 if n > 0 else 2 + (RANGE_HOLD_SWEEPS if self._range_unresolved else 0)
        if place == "read_contour" and not self._detected and self.fixed_s(t) >= need * c.T_rd_s - 1e-9:
            self._detected = True
        reading = place == "read_contour" and self._read_since is not None
        return {"T_rd_s": c.T_rd_s, "delta_s": c.delta_s, "time_in_range_s": max(in_range, 0.0),
                "time_clear_s": max(clear, 0.0),
                "contour_time_s": (t - self._read_since) if reading and not self._detected else 0.0,
                "contour_detected": self._detected, "crossover_points": n}

    # -- Collision Avoidance: the crossover point ---------------------------------------------------
    def crossover_target(self, position, target, cost: Callable[[tuple], float], cost_per_m: float,
                         t: float = math.nan, costs: Optional[Callable[[list], Any]] = None) -> Optional[tuple]:
        """The point (x, y) [m] to fly to instead of ``target`` (x, y, ...) in Collision Avoidance
        mode, or None when the mission target itself is to be flown (module docstring).
        ``cost(point)`` is V from that point to the target (NaN/inf where unknown); ``costs``
        (optional) the same for a list of points at once (one interpolation pass for the new
        candidates of a sweep: :meth:`asmpc.online.Controller.values`)."""
        c = self.config
        px, py = float(position[0]), float(position[1])
        tx, ty = float(target[0]), float(target[1])
        if self._line_clear(px, py, tx, ty):
            return None
        best, best_j, kept_j = None, math.inf, math.inf
        if self.chosen is not None and self._chosen_at is not None and math.isfinite(t) and \
                t > self._chosen_at[1]:
            # not reached in time (a gap the vehicle cannot line up with, a side it keeps
            # circling): given up, and the next cheapest point is tried
            self.given_up.append((float(t), float(self.chosen.point[0]), float(self.chosen.point[1]),
                                  self.chosen.kind))
            self.chosen = self._chosen_at = None
        if costs is not None:              # the candidates whose V is not cached, in one call
            self.prime_values(tx, ty, costs)
        for cand in self.candidates:
            if self._banned(cand.point):
                continue
            j = self._cost(cand.point, px, py, tx, ty, cost, cost_per_m)
            if j < best_j:
                best, best_j = cand, j
            if self.chosen is not None and math.hypot(cand.point[0] - self.chosen.point[0],
                                                      cand.point[1] - self.chosen.point[1]) < c.link:
                if j < kept_j:
                    kept_j, kept = j, cand
        if best is None:
            ch = self.chosen
            if ch is None or not self._clear(ch.point, c.keep_m):
                return None
        elif self.chosen is not None and math.isfinite(kept_j) and kept_j <= (1.0 + SWITCH_FRACTION) * best_j:
            self.chosen = kept
        else:
            if self.chosen is None or math.hypot(best.point[0] - self.chosen.point[0],
                                                 best.point[1] - self.chosen.point[1]) >= c.link:
                # the attempt's deadline: that of an earlier attempt at this point (within the
                # link distance) when there was one, so that switching back and forth between
                # two points does not restart it
                prior = [a for a in self._attempts if math.hypot(best.point[0] - a[1], best.point[1] - a[2]) < c.link]
                if prior:
                    self._chosen_at = (prior[0][0], prior[0][3])
                else:
                    d = math.hypot(best.point[0] - px, best.point[1] - py)
                    t0 = float(t) if math.isfinite(t) else 0.0
                    self._chosen_at = (t0, t0 + GIVE_UP_FACTOR * cost_per_m * d + GIVE_UP_HORIZONS * c.delta_s)
                    self._attempts.append((t0, float(best.point[0]), float(best.point[1]), self._chosen_at[1]))
            self.chosen = best
            self.choices.append((float(t), float(best.point[0]), float(best.point[1]), best.kind))
        p = self.chosen.through or self.chosen.point
        if math.hypot(p[0] - px, p[1] - py) <= c.safety_distance_m:
            self._chosen_at = None                # reached: never given up
            return None
        return p

    def prime_values(self, tx: float, ty: float, costs: Callable[[list], Any]) -> int:
        """V to the target (tx, ty) [m] of the candidates not banned and not yet cached, in one
        ``costs(points)`` call (as :meth:`crossover_target` takes it); the number computed. A
        caller whose V does not depend on the vehicle's state beyond the point (pose-only tables)
        can call it when a sweep arrives, between ticks, so the next crossover choice finds them.
        Never raises (a failing ``costs`` leaves them to ``cost`` one by one)."""
        new = [cand.point for cand in self.candidates if not self._banned(cand.point)
               and (cand.point[0], cand.point[1], tx, ty) not in self._v_cache]
        if not new:
            return 0
        try:
            vals = [float(v) for v in costs(new)]
        except Exception:                  # crossover_target falls back to cost() one by one
            return 0
        if len(vals) != len(new):
            return 0
        if len(self._v_cache) + len(new) > 256:
            self._v_cache.clear()
        for q, v in zip(new, vals):
            self._v_cache[(q[0], q[1], tx, ty)] = v
        return len(new)

    def _banned(self, p) -> bool:
        """Whether ``p`` lies within the link distance of a crossover point given up."""
        link = self.config.link
        return any(math.hypot(p[0] - x, p[1] - y) < link for _, x, y, _ in self.given_up)

    def _cost(self, p, px, py, tx, ty, cost, cpm) -> float:
        key = (p[0], p[1], tx, ty)
        v = self._v_cache.get(key)
        if v is None:                      # V from a candidate: once per candidate and target
            if len(self._v_cache) > 256:
                self._v_cache.clear()
            v = self._v_cache[key] = cost(p)
        if not (isinstance(v, float) and math.isfinite(v)):
            v = cpm * math.hypot(tx - p[0], ty - p[1])
        return cpm * math.hypot(p[0] - px, p[1] - py) + v

    def _line_clear(self, px, py, tx, ty, m=None) -> bool:
        """The segment vehicle -> target clears every contour's solid by ``m`` (default: the margin)."""
        m = self.config.margin_m if m is None else m
        dx, dy = tx - px, ty - py
        L2 = dx * dx + dy * dy
        for x, y, r in self.circles:
            s = 0.0 if L2 <= 0 else min(max(((x - px) * dx + (y - py) * dy) / L2, 0.0), 1.0)
            if math.hypot(px + s * dx - x, py + s * dy - y) < r + m:
                return False
        ch = self._chain_pts
        if len(ch):
            s = np.zeros(len(ch)) if L2 <= 0 else np.clip(((ch[:, 0] - px) * dx + (ch[:, 1] - py) * dy) / L2, 0.0, 1.0)
            if float(np.min(np.hypot(px + s * dx - ch[:, 0], py + s * dy - ch[:, 1]))) < self.config.pad_m + m:
                return False
        return True
