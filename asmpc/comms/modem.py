"""Acoustic modem presets: bit rate [bit/s], frame size [bytes], fixed latency [s].

The rates and frame sizes follow the WHOI Micro-Modem's published packet types (rate 0: FH-FSK,
80 bit/s, 32-byte frames; rates 1–5: PSK, up to ~5300 bit/s with 256-byte frames); the latencies
are this project's choice (the modem's processing/turn-around time, not a datasheet figure).
``ideal`` has no latency and an infinite bit rate (delay = propagation only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class ModemPreset:
    name: str
    bit_rate_bps: float          # payload bit rate [bit/s]; math.inf: no serialisation time
    frame_bytes: int             # largest payload of one frame [bytes]
    latency_s: float             # fixed modem latency [s]
    modulation: str = ""

    def airtime_s(self, n_bytes: int) -> float:
        """Serialisation time of n_bytes of payload [s]: 8·n_bytes / bit rate."""
        return 0.0 if math.isinf(self.bit_rate_bps) else 8.0 * n_bytes / self.bit_rate_bps

    def frames(self, n_bytes: int) -> int:
        """Frames needed for n_bytes (a packet larger than a frame is sent as several)."""
        return max(1, math.ceil(n_bytes / self.frame_bytes))


PRESETS: dict[str, ModemPreset] = {p.name: p for p in (
    ModemPreset("ideal", math.inf, 1 << 30, 0.0, "none"),
    ModemPreset("micromodem-rate0", 80.0, 32, 0.5, "FH-FSK"),
    ModemPreset("micromodem-rate1", 250.0, 64, 0.5, "PSK"),
    ModemPreset("micromodem-rate2", 500.0, 64, 0.5, "PSK"),
    ModemPreset("micromodem-rate3", 1200.0, 256, 0.5, "PSK"),
    ModemPreset("micromodem-rate5", 5300.0, 256, 0.5, "PSK"),
)}
