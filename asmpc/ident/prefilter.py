"""A zero-phase low-pass applied alike to y and to every column of H (a "state-variable filter").

Differencing a sampled state amplifies its sensor noise (y_k carries (e_{k+1} − e_k)/Ts: 0.14 m/s²
for 1 cm/s at 10 Hz, several times a surge acceleration). Filtering y and H with the same linear
filter keeps the relation y = H θ exactly (every filtered row is a combination of rows) while it
removes the noise above the cut-off, where the dynamics carry little signal. The filter is a
Gaussian FIR kernel over the row index (σ = ``SIGMA_PER_CUTOFF`` / f_c samples·Ts, truncated at
±4σ), applied in 'valid' mode: the first and last half-kernel of rows are dropped. Its −3 dB
frequency is f_c = sqrt(ln 2)/(2π σ_t) [Hz].

On board (:class:`StreamingPrefilter`) the same kernel runs causally, delayed by half its
length: the rows it returns are the batch filter's, so a Kalman filter fed with them
(asmpc.ident.kalman) converges to the batch estimate.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

#: σ_t · f_c for a Gaussian: its response exp(−(2π f σ_t)²/2) is −3 dB at f_c = sqrt(ln 2)/(2π σ_t)
SIGMA_PER_CUTOFF = math.sqrt(math.log(2.0)) / (2.0 * math.pi)


#: a longer kernel is refused before it is built (a tiny --filter-hz)
MAX_KERNEL_ROWS = 10_000_000


def gaussian_kernel(cutoff_hz: float, ts_s: float) -> np.ndarray:
    """The normalised FIR kernel (odd length, sum 1) of cut-off ``cutoff_hz`` [Hz] at step ``ts_s`` [s]."""
    if not (cutoff_hz > 0 and ts_s > 0):
        raise ValueError(f"cutoff {cutoff_hz!r} Hz, step {ts_s!r} s: expected both > 0")
    sigma = SIGMA_PER_CUTOFF / cutoff_hz / ts_s             # in samples
    if not sigma < MAX_KERNEL_ROWS:                          # never allocate an absurd kernel
        raise ValueError(f"cutoff {cutoff_hz!r} Hz at a {ts_s!r} s step: a kernel of more than {MAX_KERNEL_ROWS} rows")
    half = max(1, int(math.ceil(4.0 * sigma)))
    k = np.arange(-half, half + 1, dtype=float)
    w = np.exp(-0.5 * (k / sigma) ** 2)
    return w / w.sum()


def prefilter(y, H, kernel):
    """(y_f, H_f, keep): y and every column of H filtered with ``kernel`` ('valid': len − len(kernel) + 1
    rows); ``keep`` is the slice of the input rows each output row is centred on."""
    y = np.asarray(y, dtype=float)
    H = np.asarray(H, dtype=float)
    n = len(kernel)
    if len(y) < n:
        raise ValueError(f"{len(y)} rows: fewer than the prefilter kernel's {n}")
    yf = np.convolve(y, kernel, mode="valid")
    Hf = np.column_stack([np.convolve(H[:, j], kernel, mode="valid") for j in range(H.shape[1])])
    half = n // 2
    return yf, Hf, slice(half, len(y) - half)


class StreamingPrefilter:
    """The same filter sample by sample (causal, delayed by len(kernel)//2 rows).

    ``push(h, y)`` -> (h_f, y_f) once the buffer is full, else None."""

    def __init__(self, kernel):
        self.kernel = np.asarray(kernel, dtype=float)
        self._buf = deque(maxlen=len(self.kernel))

    def push(self, h, y):
        self._buf.append(np.append(np.asarray(h, dtype=float), float(y)))
        if len(self._buf) < len(self.kernel):
            return None
        z = self.kernel[::-1] @ np.asarray(self._buf)   # np.convolve flips the kernel (it is symmetric anyway)
        return z[:-1], float(z[-1])


#: the cut-off sits at CUTOFF_PER_BANDWIDTH x the identified equation's bandwidth 1/(2π τ)
CUTOFF_PER_BANDWIDTH = 5.0
#: the first pass (before τ is known) cuts at this fraction of the sampling rate
FIRST_PASS_FRACTION = 0.05


def auto_cutoff(tau_s: float | None, ts_s: float, rows: int) -> float:
    """The cut-off [Hz] for an equation of time constant ``tau_s`` sampled every ``ts_s``: 5/(2π τ),
    within [the lowest whose kernel spans at most a quarter of the ``rows``, a quarter of the
    sampling rate]; fs/20 when τ is unknown (None: an unstable or failed first estimate)."""
    fs = 1.0 / ts_s
    hi = 0.25 * fs
    lo = 8.0 * SIGMA_PER_CUTOFF * fs / max(1.0, rows / 4.0 - 1.0)   # kernel length 8σ+1 <= rows/4
    f = FIRST_PASS_FRACTION * fs if tau_s is None else CUTOFF_PER_BANDWIDTH / (2.0 * math.pi * tau_s)
    return float(min(hi, max(lo, f)))
