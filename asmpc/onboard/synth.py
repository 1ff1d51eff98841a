"""Synthesised EstimatedState streams, for replays, tests and the bench (no DUNE needed).

:class:`AutopilotVehicle` is a crude stand-in for a DUNE vehicle with its BasicAutopilot closed
around DesiredHeading / DesiredSpeed / DesiredZ: first-order heading (rate-limited), speed and
depth responses, integrated in NED. It is not a vehicle model (asmpc.sim has those); it only makes
a stream whose state follows the set-points, so a replay exercises every path of the adapter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from asmpc.onboard import imc


@dataclass
class AutopilotVehicle:
    north: float = 0.0
    east: float = 0.0
    depth: float = 2.0
    psi: float = 0.0             # yaw from north [rad]
    u: float = 1.0               # surge [m/s]
    r: float = 0.0               # yaw rate [rad/s] (NED: positive to starboard)
    lat: float = math.radians(41.185)      # reference point (Leixões harbour, the LSTS test site)
    lon: float = math.radians(-8.706)
    max_rate: float = 0.3        # rad/s
    heading_gain: float = 0.8    # 1/s
    speed_tau: float = 5.0       # s
    dive_rate: float = 0.4       # m/s

    def state(self) -> imc.EstimatedState:
        return imc.EstimatedState(lat=self.lat, lon=self.lon, height=0.0, x=self.north, y=self.east, z=self.depth,
                                  psi=self.psi, u=self.u, r=self.r, depth=self.depth, alt=-1.0)

    def apply(self, dt: float, heading=None, speed=None, depth=None) -> None:
        """Advance ``dt`` [s] towards the set-points (None: hold)."""
        if heading is not None and math.isfinite(heading):
            err = (heading - self.psi + math.pi) % (2 * math.pi) - math.pi
            self.r = max(-self.max_rate, min(self.max_rate, self.heading_gain * err))
        else:
            self.r = 0.0
        if speed is not None and math.isfinite(speed):
            self.u += (speed - self.u) * min(1.0, dt / self.speed_tau)
        if depth is not None and math.isfinite(depth):
            self.depth += max(-self.dive_rate, min(self.dive_rate, 0.5 * (depth - self.depth))) * dt
        self.psi = (self.psi + self.r * dt + math.pi) % (2 * math.pi) - math.pi
        self.north += self.u * math.cos(self.psi) * dt
        self.east += self.u * math.sin(self.psi) * dt

    def follow(self, messages, dt: float) -> None:
        h = s = z = None
        for m in messages:
            if isinstance(m, imc.DesiredHeading):
                h = m.value
            elif isinstance(m, imc.DesiredSpeed) and m.speed_units == imc.SPEED_MPS:
                s = m.value
            elif isinstance(m, imc.DesiredZ):
                z = m.value
        self.apply(dt, h, s, z)


def straight_log(seconds: float, rate_hz: float = 20.0, t0: float = 1.7e9, vehicle: AutopilotVehicle | None = None,
                 src: int = 0x0016) -> bytes:
    """An open-loop EstimatedState log (concatenated frames): the vehicle holding its heading."""
    v = vehicle or AutopilotVehicle()
    out = bytearray()
    dt = 1.0 / rate_hz
    for k in range(int(round(seconds * rate_hz)) + 1):
        out += imc.encode(v.state(), timestamp=t0 + k * dt, src=src, src_ent=0x1A)
        v.apply(dt)
    return bytes(out)
