"""The acoustic channel between vehicles (thesis §4.6).

One-way delay of a packet of b bytes over d metres:
    delay = d / c + 8·b / bit_rate + latency        (c = 1500 m/s by default)
plus, for fault injection, ``extra_delay_s`` and a Gaussian jitter (std ``jitter_std_s``).
Packets carry the time stamp of the data; the receiver discards a packet whose measured delay
(arrival − stamp) is more than ``window_s``/2 away from the delay it expects from its own distance
estimate (None: no window). Loss: a packet is delivered with probability
    (1 − loss_prob) · [exp(−d²/(2·750²)) · exp(−b²/(2·800²))  if ``range_size_loss``]
(d [m], b [bytes]; the second factor is LSTS DUNE's simulated modem). Collisions: two packets
from different senders whose reception intervals [arrival − airtime, arrival] overlap at the same
receiver are both lost (checked when the later one is sent, against packets not yet delivered).
All randomness comes from one ``numpy.random.Generator``: the same seed, the same outcomes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from asmpc.comms.modem import PRESETS, ModemPreset


def dune_delivery_probability(distance_m: float, n_bytes: float) -> float:
    """P(delivered) = exp(−d²/(2·750²)) · exp(−b²/(2·800²)) (DUNE's simulated acoustic modem)."""
    return math.exp(-distance_m ** 2 / (2 * 750.0 ** 2)) * math.exp(-n_bytes ** 2 / (2 * 800.0 ** 2))


@dataclass
class Packet:
    src: str
    dst: str
    stamp_s: float               # the time the data refers to [s]
    payload: object
    n_bytes: int
    sent_s: float
    arrival_s: float
    airtime_s: float
    distance_m: float
    fate: str = "pending"        # pending, delivered, lost, collided, late


@dataclass
class ChannelStats:
    sent: int = 0
    delivered: int = 0
    lost: int = 0
    collided: int = 0
    late: int = 0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class AcousticChannel:
    rng: np.random.Generator
    modem: ModemPreset = field(default_factory=lambda: PRESETS["ideal"])
    sound_speed_mps: float = 1500.0
    loss_prob: float = 0.0
    range_size_loss: bool = False
    window_s: float | None = None
    extra_delay_s: float = 0.0
    jitter_std_s: float = 0.0
    collisions: bool = True

    def __post_init__(self):
        if not (0.0 <= self.loss_prob <= 1.0):
            raise ValueError(f"loss_prob must be in [0, 1], got {self.loss_prob!r}")
        if not self.sound_speed_mps > 0:
            raise ValueError(f"sound_speed_mps must be > 0, got {self.sound_speed_mps!r}")
        if self.window_s is not None and not self.window_s > 0:
            raise ValueError(f"window_s must be > 0 (or None), got {self.window_s!r}")
        if self.extra_delay_s < 0 or self.jitter_std_s < 0:
            raise ValueError("extra_delay_s and jitter_std_s must be ≥ 0")
        self._pending: list[Packet] = []
        self.stats = ChannelStats()

    def expected_delay_s(self, distance_m: float, n_bytes: int) -> float:
        """distance / sound speed + 8·n_bytes / bit rate + modem latency [s]."""
        return distance_m / self.sound_speed_mps + self.modem.airtime_s(n_bytes) + self.modem.latency_s

    def delivery_probability(self, distance_m: float, n_bytes: int) -> float:
        p = 1.0 - self.loss_prob
        if self.range_size_loss:
            p *= dune_delivery_probability(distance_m, n_bytes)
        return p

    def send(self, src: str, dst: str, t_s: float, payload, n_bytes: int, distance_m: float,
             stamp_s: float | None = None) -> Packet:
        """Transmit at time t_s [s] over distance_m [m]; the packet's fate is drawn now."""
        air = self.modem.airtime_s(n_bytes)
        delay = self.expected_delay_s(distance_m, n_bytes) + self.extra_delay_s
        u_loss = self.rng.random()                     # always drawn: outcomes stay aligned per seed
        jit = self.rng.normal(0.0, self.jitter_std_s) if self.jitter_std_s > 0 else 0.0
        pk = Packet(src, dst, t_s if stamp_s is None else stamp_s, payload, int(n_bytes), t_s,
                    t_s + max(0.0, delay + jit), air, float(distance_m))
        self.stats.sent += 1
        if u_loss >= self.delivery_probability(distance_m, n_bytes):
            pk.fate = "lost"
            self.stats.lost += 1
            return pk
        if self.collisions and air > 0:
            for q in self._pending:
                if q.dst == dst and q.src != src and q.fate in ("pending", "collided") and \
                        pk.arrival_s - air < q.arrival_s and q.arrival_s - q.airtime_s < pk.arrival_s:
                    if q.fate == "pending":
                        q.fate = "collided"
                        self.stats.collided += 1
                    pk.fate = "collided"
            if pk.fate == "collided":
                self.stats.collided += 1
        self._pending.append(pk)
        return pk

    def receive(self, dst: str, t_now_s: float, expected_distance_m=None) -> list[Packet]:
        """Packets for ``dst`` that have arrived by t_now_s [s], in arrival order; those collided
        or outside the window are dropped. ``expected_distance_m``: {src: distance [m]} the
        receiver believes (the window is centred on the delay at that distance; default: the
        true distance at sending)."""
        out, keep = [], []
        for pk in self._pending:
            if pk.dst != dst or pk.arrival_s > t_now_s + 1e-9:
                keep.append(pk)
                continue
            if pk.fate == "collided":
                continue
            if self.window_s is not None:
                d = pk.distance_m if expected_distance_m is None else expected_distance_m.get(pk.src, pk.distance_m)
                if abs((pk.arrival_s - pk.stamp_s) - self.expected_delay_s(d, pk.n_bytes)) > self.window_s / 2:
                    pk.fate = "late"
                    self.stats.late += 1
                    continue
            pk.fate = "delivered"
            self.stats.delivered += 1
            out.append(pk)
        self._pending = keep
        out.sort(key=lambda p: p.arrival_s)
        return out
