"""The IMC adapter for LSTS DUNE: EstimatedState in, DesiredHeading / DesiredSpeed / DesiredZ
(or DesiredPath) out. numpy + standard library; the codec is :mod:`asmpc.onboard.imc`.

Frames (the one place where they meet; docs/onboard.md draws them)
------------------------------------------------------------------
IMC's EstimatedState gives NED offsets (x north, y east, z down) [m] from its reference point
(lat, lon, height) [rad, rad, m, WGS-84], Euler angles (φ, θ, ψ) with ψ the yaw from true north,
clockwise seen from above, body velocities (u forward, v starboard, w down) [m/s] and body rates
(p, q, r) [rad/s] (r positive turning to starboard).

asmpc's controller state lives in a right-handed plane with the heading measured from its x axis,
counter-clockwise (the models' kinematics x' = u cos ψ, y' = u sin ψ). The adapter takes that
plane as the local **east-north** plane (x east, y north) at a fixed origin, so

    x = east = y_ned,   y = north = x_ned,   heading = π/2 − ψ  (wrapped to (−π, π]),
    u = u,   v_asmpc = −v_ned (port positive),   r_asmpc = −r_ned (counter-clockwise positive),

and back for the set-points: DesiredHeading = π/2 − heading. Targets, obstacles and currents given
to the loop are in this east-north frame too (:meth:`DuneAdapter.target_from_ned` converts).

**The origin** is fixed at the reference point (lat, lon) of the first EstimatedState (or the one
given). DUNE may move its reference point during a mission; every sample's offsets are carried
to the fixed origin: the reference point's displacement from the origin on the WGS-84 tangent
plane at the origin (meridian radius M and prime-vertical radius N at the origin's latitude:
dn = M (lat − lat0), de = N cos(lat0) (lon − lon0); < 1 cm over 1 km against DUNE's ECEF
displacement) is added to (x, y). DesiredPath's end points go back to WGS-84 the same way.

**The depth channel** (z, θ, w, q): z = ``depth`` (m below the surface; when DUNE reports it as
negative, "not available", z of the NED offsets), θ = ``theta`` (nose up positive, as the depth
model), w = ``w`` (down positive), q = ``q`` (nose-up rate) — the same conventions, no sign change.

Set-points
----------
Every tick (the loop's rate): DesiredHeading (rad from true north, the plan's reference heading),
DesiredSpeed (the plan's speed: a ``speed`` control directly [m/s]; the LAUV's ``propeller`` [V]
at its steady speed n sqrt(β_u / −α_u) from u' = α_u u|u| + β_u n|n|; else the reference surge
speed ``u``; or ``speed_units="rpm"``: ``rpm_per_unit`` × the speed control (RPM per V, per m/s);
``"percent"``: the control over its upper bound × 100), and DesiredZ (``z_units`` DEPTH: the target
depth, clamped into the depth channel's band when the tables hold one; not sent without a target
depth). Why not the depth channel's planned depth: its plan lasts replan_s = 1 s, over which the
stern planes move the depth by centimetres from level flight, so as a set-point it would never
make DUNE's depth loop pitch the vehicle (tried: 3.0 -> 3.09 m in 55 s towards a 10 m target). The
channel's decision (stern planes, predicted (z, θ, w, q)) stays in the Command for an integration
that drives the fins itself. With ``path=True`` instead: one DesiredPath per new decision, from the sample's
position to the decision's predicted point (flag START; NO_Z without a depth), at the plan's speed,
plus DesiredZ every tick; a fallback's onset sends one path straight ahead (10 s at its speed). A fallback tick's set-points are the fallback's: heading and depth of
the last valid sample, the fallback control's speed.
"""

from __future__ import annotations

import math

from asmpc.onboard import imc

WGS84_A = 6378137.0
WGS84_E2 = 6.69437999014e-3

_HEADINGS = ("psi", "theta", "heading")
#: DesiredZ is never sent deeper than this [m] (the deepest ocean; fp32 carries it exactly enough)
MAX_DEPTH_M = 12000.0


def _wrap(a: float) -> float:
    a = (a + math.pi) % (2.0 * math.pi) - math.pi
    return math.pi if a == -math.pi else a


def psi_to_heading(psi: float) -> float:
    """IMC yaw ψ (from north, clockwise) -> asmpc heading (from east, counter-clockwise) [rad]."""
    return _wrap(math.pi / 2.0 - psi)


def heading_to_psi(heading: float) -> float:
    """asmpc heading -> IMC yaw from true north [rad] (the same map: it is its own inverse)."""
    return _wrap(math.pi / 2.0 - heading)


def radii(lat: float) -> tuple[float, float]:
    """(meridian M, prime vertical N) radii of curvature of WGS-84 at ``lat`` [m]."""
    s2 = math.sin(lat) ** 2
    d = 1.0 - WGS84_E2 * s2
    return WGS84_A * (1.0 - WGS84_E2) / d ** 1.5, WGS84_A / math.sqrt(d)


class DuneAdapter:
    """Between one DUNE vehicle's IMC stream and one :class:`~asmpc.onboard.loop.FixedRateLoop`.

    ``tables``: the loop's Tables (state and control names, model parameters); ``depth``: the
    tables hold a depth channel the loop flies. ``speed_units``: "mps" | "rpm" | "percent";
    ``rpm_per_unit``: RPM per unit of the speed control (required for "rpm"); ``path``: send
    DesiredPath per decision instead of DesiredHeading / DesiredSpeed every tick; ``origin``:
    (lat, lon) [rad] of the local frame (default: the first EstimatedState's reference point);
    ``imc_id`` / ``imc_ent``: this process's IMC address; ``dst``: the vehicle's (default: the
    source of the EstimatedState stream)."""

    def __init__(self, tables, *, depth: bool = False, speed_units: str = "mps", rpm_per_unit: float | None = None,
                 path: bool = False, origin=None, imc_id: int = 0x4001, imc_ent: int = imc.ENT_ANY,
                 dst: int | None = None, dst_ent: int = imc.ENT_ANY):
        if speed_units not in ("mps", "rpm", "percent"):
            raise ValueError(f"speed_units must be mps, rpm or percent, got {speed_units!r}")
        if speed_units == "rpm" and not (isinstance(rpm_per_unit, (int, float)) and rpm_per_unit > 0
                                         and math.isfinite(rpm_per_unit)):
            raise ValueError(f"speed_units rpm needs rpm_per_unit > 0 (RPM per unit of the speed control), "
                             f"got {rpm_per_unit!r}")
        self.state_names = tuple(tables.state_names)
        self.control_names = tuple(tables.control_names)
        self.params = dict(tables.model_parameters or {})
        self.depth = bool(depth)
        chans = getattr(tables, "channels", None) or {}
        lim = (getattr(chans["depth"], "limits", None) if "depth" in chans else None) or {}
        self.depth_band = (float(lim.get("depth_min_m", 0.0)), float(lim.get("depth_max_m", math.inf)))
        self.speed_units, self.rpm_per_unit, self.path = speed_units, rpm_per_unit, bool(path)
        self.imc_id, self.imc_ent = int(imc_id), int(imc_ent)
        self.dst, self.dst_ent = dst, int(dst_ent)
        self.origin = None
        if origin is not None:
            self.set_origin(*origin)
        self.heading_axis = int(tables.symmetry["pose_axes"][2])
        unknown = [nm for nm in self.state_names if nm not in ("x", "y", "u", "v", "r") + _HEADINGS]
        if unknown:
            raise ValueError(f"the model's state {self.state_names} has values the adapter cannot read from "
                             f"EstimatedState: {unknown}")
        self._speed_i, self._speed_kind = self._speed_control()
        self.path_ref = 0
        self.samples = 0
        self.rejected = 0
        self.unencodable = 0

    # ------------------------------------------------------------------ frames
    def set_origin(self, lat: float, lon: float) -> None:
        if not (math.isfinite(lat) and math.isfinite(lon) and abs(lat) < math.pi / 2):
            raise ValueError(f"origin ({lat!r}, {lon!r}) rad: not a latitude / longitude")
        self.origin = (float(lat), float(lon))
        self._M, self._N = radii(lat)
        self._coslat = math.cos(lat)

    def ned_of(self, es: imc.EstimatedState) -> tuple[float, float]:
        """(north, east) [m] of the vehicle from the fixed origin."""
        lat0, lon0 = self.origin
        dn = self._M * (es.lat - lat0)
        de = self._N * self._coslat * _wrap(es.lon - lon0)
        return es.x + dn, es.y + de

    def latlon_of(self, north: float, east: float) -> tuple[float, float]:
        lat0, lon0 = self.origin
        return lat0 + north / self._M, _wrap(lon0 + east / (self._N * self._coslat))

    def target_from_ned(self, north: float, east: float, psi: float = 0.0) -> tuple[float, float, float]:
        """A target given as NED offsets from the origin and a yaw from north -> the loop's (x, y, heading)."""
        return (float(east), float(north), psi_to_heading(float(psi)))

    def obstacle_from_ned(self, north: float, east: float, radius: float) -> tuple[float, float, float]:
        return (float(east), float(north), float(radius))

    def state_from(self, es: imc.EstimatedState):
        """(controller state, depth state or None) of one EstimatedState, or None when a field is not
        finite or the reference point is no (lat, lon) in radians (the sample is rejected and counted
        in :attr:`rejected`: the loop's state then ages into the stale fallback). Never raises."""
        try:
            vals = tuple(float(v) for v in (es.lat, es.lon, es.x, es.y, es.z, es.psi, es.u, es.v, es.r, es.theta,
                                            es.w, es.q, es.depth))
        except (TypeError, ValueError, OverflowError, AttributeError):
            vals = (math.nan,)
        if not all(math.isfinite(v) for v in vals) or not abs(es.lat) < math.pi / 2 or \
                not abs(es.lon) <= 2 * math.pi:
            # not finite, or a reference point that is no latitude / longitude in radians (degrees
            # sent by mistake): rejected, never raised (the sensor thread must not die on it)
            self.rejected += 1
            return None
        if self.origin is None:
            self.set_origin(es.lat, es.lon)
        n, e = self.ned_of(es)
        out = []
        for name in self.state_names:
            if name == "x":
                out.append(e)
            elif name == "y":
                out.append(n)
            elif name in _HEADINGS:
                out.append(psi_to_heading(es.psi))
            elif name == "u":
                out.append(float(es.u))
            elif name == "v":
                out.append(-float(es.v))
            elif name == "r":
                out.append(-float(es.r))
        dstate = None
        if self.depth:
            z = float(es.depth) if es.depth >= 0.0 else float(es.z)
            dstate = (z, float(es.theta), float(es.w), float(es.q))
        self.samples += 1
        return tuple(out), dstate

    # ------------------------------------------------------------------ set-points
    def _speed_control(self):
        names = self.control_names
        if "speed" in names:
            return names.index("speed"), "speed"
        if "propeller" in names and {"alpha_u", "beta_u"} <= set(self.params):
            return names.index("propeller"), "propeller"
        if "u" in self.state_names:
            return self.state_names.index("u"), "reference_u"
        raise ValueError(f"no speed in the model's controls {names} or state {self.state_names}")

    def speed_of(self, controls, reference) -> float:
        """The DesiredSpeed value in ``speed_units`` for the control in force / the reference state."""
        i, kind = self._speed_i, self._speed_kind
        if kind == "reference_u":
            c = float(reference[i])
        else:
            c = float(controls[i])
        if self.speed_units == "rpm":
            return self.rpm_per_unit * c
        if self.speed_units == "percent":
            top = {"speed": self.params.get("max_speed_mps"), "propeller": self.params.get("propeller_max")}.get(kind)
            return 100.0 * c / float(top) if top else math.nan
        if kind == "propeller":
            return abs(c) * math.sqrt(float(self.params["beta_u"]) / -float(self.params["alpha_u"]))
        return c

    @property
    def _units(self) -> int:
        return {"mps": imc.SPEED_MPS, "rpm": imc.SPEED_RPM, "percent": imc.SPEED_PERCENT}[self.speed_units]

    def desired_depth(self, cmd, target_depth) -> float | None:
        """DesiredZ's depth [m]: the target depth clamped into the channel's band; None without one."""
        if target_depth is None or not math.isfinite(target_depth):
            return None
        lo, hi = self.depth_band
        # and into what DesiredZ's fp32 can carry (the deepest ocean is 11 km)
        return float(min(max(float(target_depth), lo, 0.0), hi, MAX_DEPTH_M))

    def messages(self, cmd, target_depth=None) -> list:
        """The IMC messages for one loop Command (none while the reference is unknown: no valid
        sample has been seen yet)."""
        ref = cmd.reference
        hx = ref[self.heading_axis]
        out = []
        speed = self.speed_of(cmd.controls, ref)
        z = self.desired_depth(cmd, target_depth)
        if not math.isfinite(hx) or not math.isfinite(speed):
            return out
        if self.path:
            if cmd.new_decision or (cmd.fallback and not getattr(self, "_in_fallback", False)):
                out.append(self._path(cmd, ref, speed, z))
            self._in_fallback = cmd.fallback
        else:
            out.append(imc.DesiredHeading(heading_to_psi(hx)))
            out.append(imc.DesiredSpeed(speed, self._units))
        if z is not None:
            out.append(imc.DesiredZ(z, imc.Z_DEPTH))
        return out

    def _path(self, cmd, ref, speed, z):
        self.path_ref += 1
        ix, iy = self.state_names.index("x"), self.state_names.index("y")
        d = cmd.decision
        if cmd.fallback or d is None or d.is_fallback:
            # straight ahead from the last valid position: 10 s at the fallback speed (at least 5 m)
            h = ref[self.heading_axis]
            ahead = max(speed if self.speed_units == "mps" else 1.0, 0.5) * 10.0
            sx, sy = ref[ix], ref[iy]
            ex, ey = sx + ahead * math.cos(h), sy + ahead * math.sin(h)
        else:
            s0 = d.predicted_state
            sx, sy = cmd.reference[ix], cmd.reference[iy]
            ex, ey = float(s0[ix]), float(s0[iy])
        slat, slon = self.latlon_of(sy, sx)
        elat, elon = self.latlon_of(ey, ex)
        zu = imc.Z_NONE if z is None else imc.Z_DEPTH
        flags = imc.PATH_START | (imc.PATH_NO_Z if z is None else 0)
        return imc.DesiredPath(self.path_ref & 0xFFFFFFFF, slat, slon, 0.0 if z is None else z, zu, elat, elon,
                               0.0 if z is None else z, zu, speed, self._units, 0.0, flags)

    def frames(self, cmd, timestamp: float, target_depth=None) -> list[bytes]:
        """The messages of :meth:`messages`, encoded (IMC header: this process as the source, the
        vehicle as the destination). Never raises: a message whose values do not fit its IMC fields
        is left out and counted in :attr:`unencodable`."""
        dst = imc.ADDR_ANY if self.dst is None else self.dst
        out = []
        for m in self.messages(cmd, target_depth):
            try:
                out.append(imc.encode(m, timestamp=timestamp, src=self.imc_id, src_ent=self.imc_ent, dst=dst,
                                      dst_ent=self.dst_ent))
            except imc.ImcError:          # a value no IMC field can carry: not sent, counted, never raised
                self.unencodable += 1
        return out

    def enable_loops(self, timestamp: float, enable: bool = True) -> bytes:
        """A ControlLoops frame enabling (or disabling) DUNE's yaw, speed and depth loops."""
        dst = imc.ADDR_ANY if self.dst is None else self.dst
        mask = (imc.CL_PATH if self.path else imc.CL_YAW | imc.CL_SPEED) | imc.CL_DEPTH
        return imc.encode(imc.ControlLoops(1 if enable else 0, mask, 0), timestamp=timestamp, src=self.imc_id,
                          src_ent=self.imc_ent, dst=dst, dst_ent=self.dst_ent)
