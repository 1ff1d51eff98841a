"""Validation of an identified model on the part of the log it was not fitted on (§C.3).

Free-run simulation (not one-step prediction): the identified equation (asmpc.ident.regressors)
is integrated from the validation part's first measured state, driven by the measured inputs
only, with RK4 over every log interval (``SUBSTEPS`` steps each; the actuators held at their
sample value, the exogenous measured states -- w in pitch, q in heave, v or u in yaw --
interpolated linearly). The fit index (C.4) of each simulated state:

    J = sqrt(Σ (y − ŷ)² / N) / RMS(y),  RMS(y) = sqrt(Σ y² / N)

(0 is a perfect fit; ŷ ≡ 0 gives 1; the sensor noise alone gives about σ/RMS(y)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from asmpc.ident.output import publish

SUBSTEPS = 2


@dataclass(frozen=True)
class Validation:
    """The validation part's times, measured and simulated states {name: array}, J per state and
    the measured inputs (actuators and exogenous states) that drove the simulation."""

    t: np.ndarray
    measured: dict
    simulated: dict
    J: dict
    inputs: dict


def fit_index(y, yhat) -> float:
    """J of (C.4); inf when y is identically zero."""
    y = np.asarray(y, dtype=float)
    yhat = np.asarray(yhat, dtype=float)
    rms = float(np.sqrt(np.mean(y * y)))
    err = float(np.sqrt(np.mean((y - yhat) ** 2)))
    return err / rms if rms > 0 else float("inf")


def simulate(spec, theta, t, columns, start: int = 0, stop: int | None = None) -> dict:
    """Free-run the identified equation over samples [start, stop) of (t, columns) from the
    measured state at ``start``; {state: array}. A state that leaves the floating-point range
    stays inf/nan from there (J is then inf)."""
    stop = len(t) if stop is None else stop
    theta = [float(x) for x in theta]
    tt = np.asarray(t, dtype=float)[start:stop]
    cols = {c: np.asarray(columns[c], dtype=float)[start:stop].tolist() for c in spec.columns}
    states = spec.states
    x = {s: cols[s][0] for s in states}
    out = {s: [x[s]] for s in states}
    exo, act = spec.exogenous, spec.actuators
    with np.errstate(all="ignore"):
        for k in range(len(tt) - 1):
            h = (tt[k + 1] - tt[k]) / SUBSTEPS
            base = {a: cols[a][k] for a in act}
            e0 = {e: cols[e][k] for e in exo}
            e1 = {e: cols[e][k + 1] for e in exo}
            for i in range(SUBSTEPS):
                def at(frac, xs):
                    v = dict(base)
                    for e in exo:
                        v[e] = e0[e] + frac * (e1[e] - e0[e])
                    v.update(xs)
                    return spec.rates(theta, v)
                f0, f1 = i / SUBSTEPS, (i + 0.5) / SUBSTEPS
                k1 = at(f0, x)
                k2 = at(f1, {s: x[s] + 0.5 * h * k1[s] for s in states})
                k3 = at(f1, {s: x[s] + 0.5 * h * k2[s] for s in states})
                k4 = at((i + 1) / SUBSTEPS, {s: x[s] + h * k3[s] for s in states})
                x = {s: x[s] + h / 6.0 * (k1[s] + 2 * k2[s] + 2 * k3[s] + k4[s]) for s in states}
            for s in states:
                out[s].append(x[s])
    return {s: np.asarray(v) for s, v in out.items()}


def validate(spec, theta, t, columns, start: int, stop: int | None = None) -> Validation:
    """Simulate over [start, stop) and compute J of every simulated state against its measurement."""
    stop = len(t) if stop is None else stop
    sim = simulate(spec, theta, t, columns, start, stop)
    meas = {s: np.asarray(columns[s], dtype=float)[start:stop] for s in spec.states}
    j = {s: (fit_index(meas[s], sim[s]) if np.all(np.isfinite(sim[s])) else float("inf")) for s in spec.states}
    inputs = {c: np.asarray(columns[c], dtype=float)[start:stop] for c in spec.actuators + spec.exogenous}
    return Validation(np.asarray(t, dtype=float)[start:stop], meas, sim, j, inputs)


def plot_validation(v: Validation, path, title: str = "", units=None) -> None:
    """A PNG of measured vs simulated, one panel per simulated state, and the measured inputs below
    (matplotlib, Agg backend); written to a temporary file, then renamed."""
    import os
    import tempfile
    from pathlib import Path

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    units = units or {}
    names = list(v.measured)
    n = len(names) + (1 if v.inputs else 0)
    fig, axes = plt.subplots(n, 1, figsize=(10, 2.6 * n), sharex=True, squeeze=False)
    for ax, s in zip(axes[:, 0], names):
        ax.plot(v.t, v.measured[s], lw=0.8, color="0.45", label=f"{s} measured")
        ax.plot(v.t, v.simulated[s], lw=1.4, color="tab:red", label=f"{s} simulated (free run)")
        ax.set_ylabel(f"{s} [{units[s]}]" if units.get(s) else s)
        ax.set_title(f"J = {v.J[s]:.4f}", fontsize=9, loc="right")
        ax.legend(loc="upper left", fontsize=8)
        ax.grid(alpha=0.3)
    if v.inputs:
        ax = axes[-1, 0]
        for c, x in v.inputs.items():
            ax.plot(v.t, x, lw=0.9, label=f"{c} (measured input)")
        ax.set_ylabel("inputs")
        ax.legend(loc="upper left", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".") or "png"       # the image format the file name says (asmpc-identify checks it)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".{fmt}", dir=str(path.parent))
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110, format=fmt)
        publish(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        plt.close(fig)
