"""The identification pipeline: a log -> the regression rows -> least squares or a Kalman filter
-> validation on the held-out part. What ``asmpc-identify`` runs (asmpc.cli.identify_main).

1. Split by time: the first ``split`` of the record identifies, the rest validates.
2. The identification part's regular intervals (asmpc.ident.log) give the rows y_k, H_k
   (asmpc.ident.regressors); the part must hold >= 10 rows per parameter and >= 2 s.
3. y and H are low-passed alike (asmpc.ident.prefilter). ``filter_hz="auto"``: a first least-squares
   pass at fs/20 estimates the equation's time constant τ, the cut-off is then 3/(2π τ);
   a number fixes it; 0 turns the filter off.
4. The excitation checks (asmpc.ident.least_squares: cond(H), then whether the least-squares
   standard errors determine every parameter) refuse an unexcited record.
5. ``method="ls"``: batch least squares (C.22), and moving windows when ``window_s`` is given;
   ``method="kf"``: the Kalman filter (asmpc.ident.kalman) over the same rows. Standard errors:
   the sandwich covariance of the final estimate (least_squares), for either method.
6. Free-run validation and J (asmpc.ident.validate) on the validation part.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from asmpc.ident import kalman as kf_mod
from asmpc.ident.least_squares import (DEFAULT_MAX_CONDITION, DEFAULT_MAX_REL_STDERR, batch_ls, check_determined,
                                      check_excitation, check_signal, covariance, windowed_ls)
from asmpc.ident.log import Log, LogError, regular_intervals, require_length
from asmpc.ident.prefilter import auto_cutoff, gaussian_kernel, prefilter
from asmpc.ident.regressors import ModeSpec, regression, time_constant
from asmpc.ident.validate import Validation, validate

METHODS = ("ls", "kf")


@dataclass(frozen=True)
class Options:
    """What to identify and how (the CLI's options; defaults as there)."""

    method: str = "ls"
    split: float = 0.5
    window_s: float | None = None
    discretisation: str = "trapezoid"
    filter_hz: float | str = "auto"
    max_condition: float = DEFAULT_MAX_CONDITION
    max_rel_stderr: float = DEFAULT_MAX_REL_STDERR
    known: dict = field(default_factory=dict)
    kf_q: float = kf_mod.DEFAULT_Q
    kf_r: float = kf_mod.DEFAULT_R
    kf_p0: float = kf_mod.DEFAULT_P0


@dataclass(frozen=True)
class Result:
    """The estimate and everything reported about it (:meth:`as_dict` is the CLI's --json)."""

    spec: ModeSpec
    options: Options
    theta: np.ndarray
    stderr: np.ndarray
    info: dict
    validation: Validation | None
    windows: list | None = None
    kalman: kf_mod.KalmanResult | None = None

    @property
    def parameters(self) -> dict:
        return {k: float(v) for k, v in zip(self.spec.parameters, self.theta)}

    @property
    def standard_errors(self) -> dict:
        return {k: float(v) for k, v in zip(self.spec.parameters, self.stderr)}

    @property
    def J(self) -> float | None:
        """J of the regressed output on the validation part (None before validation)."""
        return None if self.validation is None else float(self.validation.J[self.spec.output])

    def as_dict(self) -> dict:
        d = {"mode": self.spec.mode, "form": self.spec.form, "equation": self.spec.equation,
             "method": self.options.method, "parameters": self.parameters,
             "standard_errors": self.standard_errors, "J": self.J,
             "J_per_state": None if self.validation is None else
             {k: float(v) for k, v in self.validation.J.items()}, **self.info}
        if self.windows is not None:
            d["windows"] = window_summary(self.spec, self.windows)
        return d


def window_summary(spec, windows) -> dict:
    """Per-window estimates and their spread (mean, std, min, max per parameter)."""
    ok = [w for w in windows if w.theta is not None]
    per = [{"t0_s": w.t0, "t1_s": w.t1, "rows": w.rows, "condition": w.condition,
            "parameters": None if w.theta is None else dict(zip(spec.parameters, map(float, w.theta)))}
           for w in windows]
    spread = {}
    if ok:
        a = np.array([w.theta for w in ok])
        for j, name in enumerate(spec.parameters):
            spread[name] = {"mean": float(a[:, j].mean()), "std": float(a[:, j].std(ddof=1)) if len(ok) > 1 else 0.0,
                            "min": float(a[:, j].min()), "max": float(a[:, j].max())}
    return {"count": len(windows), "ill_conditioned": len(windows) - len(ok), "spread": spread, "windows": per}


def _rows(log: Log, split: float):
    """(the identification part's regular intervals, its sample count n_id) for a split fraction:
    samples [0, n_id) identify, samples [n_id − 1, N) validate."""
    t = log.t
    t_split = t[0] + split * (t[-1] - t[0])
    n_id = int(np.searchsorted(t, t_split, side="right"))      # samples [0, n_id) identify
    regular = regular_intervals(t)
    rows = np.flatnonzero(regular[: max(n_id - 1, 0)])
    return rows, n_id


def identify(log: Log, spec: ModeSpec, options: Options = Options()) -> Result:
    """Identify ``spec`` from ``log`` (:func:`fit`) and validate it on the held-out part (free run, J);
    raises LogError (too short) or ExcitationError (not enough excitation)."""
    res = fit(log, spec, options)
    n_id = res.info["identification"]["samples"]
    return replace(res, validation=validate(spec, res.theta, log.t, log.columns, n_id - 1))


def fit(log: Log, spec: ModeSpec, options: Options = Options()) -> Result:
    """Steps 1-5 of the module docstring (no validation: ``Result.validation`` is None)."""
    o = options
    if o.method not in METHODS:
        raise ValueError(f"method {o.method!r}: expected one of {', '.join(METHODS)}")
    if not 0.0 < o.split < 1.0:
        raise ValueError(f"split {o.split!r}: expected a fraction in (0, 1)")
    unknown = [k for k in o.known if k not in spec.parameters]
    if unknown:
        raise ValueError(f"known parameter {unknown[0]!r}: not a parameter of {spec.mode} "
                         f"({', '.join(spec.parameters)})")
    known = {spec.parameters.index(k): float(v) for k, v in o.known.items()}
    if len(known) == spec.n_params:
        raise ValueError("every parameter is known: nothing is left to identify")
    rows, n_id = _rows(log, o.split)
    t = log.t
    dur_id = float(t[n_id - 1] - t[0]) if n_id > 0 else 0.0
    p_free = spec.n_params - len(known)
    require_length(log.source, len(rows), dur_id, max(p_free, 1), f"identification part (first {o.split:g})")
    n_val = log.n - n_id + 1
    require_length(log.source, n_val - 1, float(t[-1] - t[n_id - 1]), 1,
                   f"validation part (last {1 - o.split:g})")
    free = [j for j in range(spec.n_params) if j not in known]
    sub = _sub(spec, free)
    check_signal({c: log.columns[c][:n_id] for c in spec.columns}, sub)
    reg = regression(spec, t, log.columns, rows, o.discretisation)
    ts = float(np.median(reg.ts))
    y, H, t_rows = reg.y, reg.H, t[reg.rows]

    cutoff, tau = None, None
    if o.filter_hz == "auto":
        f1 = auto_cutoff(None, ts, len(y))
        k1 = gaussian_kernel(f1, ts)
        if len(k1) <= len(y) // 2:
            y1, h1, _ = prefilter(y, H, k1)
            try:
                check_excitation(h1[:, free], sub, o.max_condition)
                tau = time_constant(spec, batch_ls(h1, y1, known=known).theta,
                                    {c: log.columns[c][:n_id] for c in spec.columns})
            except ValueError:
                tau = None
        cutoff = auto_cutoff(tau, ts, len(y))
    elif o.filter_hz:
        cutoff = float(o.filter_hz)
    lag = 0
    if cutoff:
        from asmpc.ident.prefilter import SIGMA_PER_CUTOFF
        krows = 2 * math.ceil(4.0 * SIGMA_PER_CUTOFF / cutoff / ts) + 1 if cutoff > 0 else math.inf
        if not krows <= len(y) // 2:                         # before building the kernel: no huge allocation
            raise LogError(log.source, f"record too short for a prefilter at {cutoff:g} Hz (a kernel of "
                                       f"{krows:.3g} rows, {len(y)} rows in the identification part): raise "
                                       f"--filter-hz or use a longer log")
        kern = gaussian_kernel(cutoff, ts)
        if len(kern) > len(y) // 2:
            raise LogError(log.source, f"record too short for a prefilter at {cutoff:g} Hz (kernel of {len(kern)} "
                                       f"rows, {len(y)} rows in the identification part): raise --filter-hz or use a "
                                       f"longer log")
        y, H, keep = prefilter(y, H, kern)
        t_rows = t_rows[keep]
        lag = len(kern)
    diag = check_excitation(H[:, free], sub, o.max_condition)
    ls = batch_ls(H, y, lag=lag, known=known)
    check_determined(H[:, free], ls.theta[free], ls.stderr[free], sub, diag, o.max_rel_stderr)
    theta, kres, windows = ls.theta, None, None
    if o.method == "kf":
        kres = kf_mod.kalman_identify(H, y, q=o.kf_q, r=o.kf_r, p0=o.kf_p0, known=known)
        theta = kres.theta
    e = y - H @ theta
    stderr = ls.stderr if kres is None else np.sqrt(np.clip(np.diag(covariance(H, e, lag, known)), 0.0, None))
    if o.window_s is not None:
        windows = windowed_ls(H, y, t_rows, o.window_s, known=known, limit=o.max_condition)
    n_irregular = int(np.sum(~regular_intervals(t)))
    info = {"log": log.source, "sha256": log.sha256, "samples": log.n, "split": o.split,
            "identification": {"t0_s": float(t[0]), "t1_s": float(t[n_id - 1]), "samples": int(n_id),
                               "rows_used": int(len(y)), "irregular_intervals_skipped": int(n_id - 1 - len(rows))},
            "validation": {"t0_s": float(t[n_id - 1]), "t1_s": float(t[-1]), "samples": int(n_val)},
            "irregular_intervals": n_irregular, "median_ts_s": ts, "discretisation": o.discretisation,
            "prefilter_hz": cutoff, "time_constant_s": tau, "condition_number": diag.condition,
            "vif": {spec.regressors[j]: float(v) for j, v in zip(free, diag.vif)},
            "residual_rms": float(np.sqrt(np.mean(e * e))),
            "known": {spec.parameters[j]: v for j, v in known.items()}}
    if kres is not None:
        settled = kres.settled_row(0.05)
        info["kalman"] = {"q": o.kf_q, "r": o.kf_r, "p0": o.kf_p0, "rows": int(len(y)),
                          "settled_within_5pct_at_row": settled,
                          "settled_within_5pct_at_s": None if settled is None else float(t_rows[settled] - t_rows[0]),
                          "max_rel_diff_from_ls": float(np.max(np.abs(theta - ls.theta) /
                                                               np.maximum(np.abs(ls.theta), 1e-300)))}
    return Result(spec, o, theta, stderr, info, None, windows, kres)


def _sub(spec: ModeSpec, free):
    """The spec restricted to the free parameters' regressors (for the excitation message)."""
    return replace(spec, parameters=tuple(spec.parameters[j] for j in free),
                   regressors=tuple(spec.regressors[j] for j in free), sources=tuple(spec.sources[j] for j in free))


def relative_errors(estimate: dict, truth: dict) -> dict:
    """|estimate/truth − 1| per parameter (a helper for tests and benchmarks)."""
    return {k: abs(estimate[k] / truth[k] - 1.0) if truth[k] else math.inf for k in truth}
