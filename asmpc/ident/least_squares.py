"""Batch least squares (C.22) over a record or a moving window, its standard errors and the
excitation check (condition number of the regressor matrix, variance inflation per regressor).

θ = (Σ H_kᵀ H_k)⁻¹ Σ H_kᵀ y_k, solved by ``numpy.linalg.lstsq`` (an SVD: no normal equations
formed). Standard errors: the sandwich (Newey–West) covariance (HᵀH)⁻¹ S (HᵀH)⁻¹ with
S = Σ_{|l|<=L} (1 − |l|/(L+1)) Σ_k e_k e_{k−l} h_k h_{k−l}ᵀ, L = the residuals' correlation length
in rows (the prefilter kernel's length; asmpc.ident.prefilter); with L = 0 it is White's form,
close to σ² (HᵀH)⁻¹ for white residuals. Filtered rows are correlated, so σ² (HᵀH)⁻¹ alone
would be optimistic by about sqrt(L).

Excitation, three checks (:class:`ExcitationError` names the regressor and the input to excite):

1. :func:`check_signal`: a regressed state that does not move (std < 1.25 x its sample-to-sample
   noise: no response), an input held constant (std < 1.25 x its noise: its gain is a constant
   term), or a regressor's column that is only noise (RMS < 1.25 x that noise).
2. :func:`check_excitation`: with the columns scaled to unit norm, cond(H) = σ_max/σ_min and the
   variance inflation VIF_j = [(HᵀH)⁻¹]_jj = 1/(1 − R_j²), R_j² the uncentred fit of column j on
   the others. cond > ``limit`` (default 1000) or an all-zero column is refused outright.
3. :func:`check_determined`, after the fit: cond alone does not separate a poor record from a good
   one (a log at a constant input that starts at rest carries one transient: cond ~20..300, a
   well-excited log 2..40), so a parameter is also refused when the data do not determine it:
   its standard error exceeds ``max_rel`` (0.10) of |θ_j| *and* of the modelled rate, i.e.
   SE_j · RMS(h_j) > ``max_rel`` · RMS(H θ). The second condition spares a parameter that is truly
   about zero (its term is then small and well known), the first a record whose signal is small but
   whose parameters are still well determined.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: cond(H) with unit-norm columns above which a record is refused outright
DEFAULT_MAX_CONDITION = 1000.0
#: a regressed state whose std (a source column whose RMS) is under this multiple of its noise level
#: carries no signal (pure white noise measures 1.0)
NOISE_ONLY_RATIO = 1.25
#: a parameter whose standard error exceeds this fraction of |θ_j| and of the modelled rate is refused
DEFAULT_MAX_REL_STDERR = 0.10


class ExcitationError(ValueError):
    """The regressor matrix is too ill-conditioned: not enough excitation."""

    def __init__(self, message, *, regressor, excite, condition, limit):
        self.regressor, self.excite, self.condition, self.limit = regressor, excite, condition, limit
        super().__init__(message)


@dataclass(frozen=True)
class Diagnosis:
    """cond(H) of the unit-norm columns, each column's VIF and its weight in the weakest direction."""

    condition: float
    vif: np.ndarray
    weakest: np.ndarray
    zero_columns: tuple


def diagnose(H) -> Diagnosis:
    H = np.asarray(H, dtype=float)
    norms = np.linalg.norm(H, axis=0)
    zero = tuple(int(j) for j in np.flatnonzero(~(norms > 1e-12 * max(1.0, float(norms.max(initial=0.0))))))
    if zero:
        return Diagnosis(float("inf"), np.full(H.shape[1], np.inf), np.eye(H.shape[1])[zero[0]], zero)
    hn = H / norms
    _, s, vt = np.linalg.svd(hn, full_matrices=False)
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    vif = np.sum((vt.T / s) ** 2, axis=1)                    # diag((HnᵀHn)⁻¹) = Σ_i v_ji² / s_i²
    return Diagnosis(cond, vif, np.abs(vt[-1]), ())


def _noise(x) -> float:
    """The white-noise level of a sampled signal: RMS(sample-to-sample difference)/√2."""
    return float(np.sqrt(np.mean(np.diff(x) ** 2) / 2.0)) if len(x) > 1 else 0.0


def check_signal(columns, spec) -> None:
    """Refuse (:class:`ExcitationError`) a log whose regressed state does not move (its standard
    deviation below ``NOISE_ONLY_RATIO`` x its noise level: no response to identify), or a regressor
    source column that carries no signal (its RMS below that: a column that is only sensor noise,
    such as v of a plant without sway). Noise level: RMS(sample-to-sample difference)/√2."""
    x = np.asarray(columns[spec.output], dtype=float)
    sd, noise = float(np.std(x)), _noise(x)
    if sd == 0.0 or sd < NOISE_ONLY_RATIO * noise:
        excite = spec.actuators[0] if spec.actuators else spec.output
        level = f"is constant ({x[0]:.6g})" if sd == 0.0 else \
            f"does not vary above its noise (standard deviation {sd:.3g} vs noise about {noise:.3g})"
        raise ExcitationError(
            f"column {spec.output} (the regressed state) {level} over the identification part: the log shows no "
            f"response to identify; not enough excitation, excite the input {excite} (a square wave over its range, "
            f"holds of 1.5-2 time constants; docs/identification.md)",
            regressor=spec.output, excite=excite, condition=float("inf"), limit=NOISE_ONLY_RATIO)
    for a in spec.actuators:
        # an actuator held constant: its gain is a constant term the state's transient may mimic
        # (heave at a constant stern plane from rest fits with 10-18 % errors yet passes checks 2-3)
        u = np.asarray(columns[a], dtype=float)
        sd, noise = float(np.std(u)), _noise(u)
        if sd == 0.0 or sd < NOISE_ONLY_RATIO * noise:
            level = f"is constant ({u[0]:.6g})" if sd == 0.0 else \
                f"does not vary above its noise (standard deviation {sd:.3g} vs noise about {noise:.3g})"
            raise ExcitationError(
                f"column {a} (the input) {level} over the identification part: its gain cannot be told apart "
                f"from a constant offset; not enough excitation, excite the input {a} (a square wave over its "
                f"range, holds of 1.5-2 time constants; docs/identification.md)",
                regressor=a, excite=a, condition=float("inf"), limit=NOISE_ONLY_RATIO)
    for j, srcs in enumerate(spec.sources):
        for c in srcs:
            x = np.asarray(columns[c], dtype=float)
            rms = float(np.sqrt(np.mean(x * x)))
            noise = _noise(x)
            if rms == 0.0 or rms < NOISE_ONLY_RATIO * noise:
                hint = ""
                if spec.mode == "yaw" and spec.form == "thesis" and c == "v":
                    hint = (" (a plant without sway, such as this repo's LAUV model, logs v = 0: use "
                            "--yaw-form lauv)")
                level = "is zero" if rms == 0.0 else (f"carries no signal above its noise (RMS {rms:.3g} vs noise "
                                                      f"about {noise:.3g} from sample-to-sample differences)")
                excite = c if c in spec.actuators else (spec.actuators[0] if spec.actuators else c)
                raise ExcitationError(
                    f"column {c} {level} over the identification part: regressor {spec.regressors[j]} is "
                    f"noise, so {spec.parameters[j]} cannot be identified; excite {excite}{hint}",
                    regressor=spec.regressors[j], excite=excite, condition=float("inf"), limit=NOISE_ONLY_RATIO)


def check_excitation(H, spec, limit: float = DEFAULT_MAX_CONDITION) -> Diagnosis:
    """Refuse (:class:`ExcitationError`) a regressor matrix with cond > ``limit``; the message names
    the regressor with the largest VIF (or the all-zero column) and the input to excite."""
    d = diagnose(H)
    if d.condition <= limit:
        return d
    names = spec.regressors
    if d.zero_columns:
        j = d.zero_columns[0]
        src = ", ".join(spec.sources[j])
        excite = next((a for a in spec.sources[j] if a in spec.actuators), spec.sources[j][0])
        hint = ""
        if spec.mode == "yaw" and spec.form == "thesis" and names[j] == "v":
            hint = " (a plant without sway, such as this repo's LAUV model, logs v = 0: use --yaw-form lauv)"
        raise ExcitationError(
            f"regressor {names[j]} (column {src}) is zero over the identification part: it carries no "
            f"signal, so {spec.parameters[j]} cannot be identified; excite {excite}{hint}",
            regressor=names[j], excite=excite, condition=d.condition, limit=limit)
    j = int(np.argmax(d.vif))
    raise ExcitationError(
        f"regressor matrix too ill-conditioned: condition number {d.condition:.3g} > {limit:g} (columns scaled "
        f"to unit norm); {_culprit(spec, d, j)}", regressor=spec.regressors[j], excite=_excite(spec, d, j),
        condition=d.condition, limit=limit)


def _excite(spec, d: Diagnosis, j: int) -> str:
    """The actuator to excite: the one whose regressor weighs most in the weakest direction."""
    act = [i for i, srcs in enumerate(spec.sources) if any(a in spec.actuators for a in srcs)]
    if not act:
        return spec.sources[j][0]
    k = max(act, key=lambda i: d.weakest[i])
    return next(a for a in spec.sources[k] if a in spec.actuators)


def _culprit(spec, d: Diagnosis, j: int) -> str:
    names = spec.regressors
    partners = [names[i] for i in np.argsort(-d.weakest) if i != j and d.weakest[i] > 0.1][:2]
    with_ = f", nearly a combination of {' and '.join(partners)}" if partners else ""
    return (f"regressor {names[j]} has variance inflation {d.vif[j]:.3g}{with_}: not enough excitation, excite "
            f"the input {_excite(spec, d, j)} (a square wave over its range, holds of 1.5-2 time constants; "
            f"docs/identification.md)")


def check_determined(H, theta, stderr, spec, d: Diagnosis, max_rel: float = DEFAULT_MAX_REL_STDERR) -> None:
    """Refuse (:class:`ExcitationError`) when a parameter is not determined by the data: SE_j >
    ``max_rel`` |θ_j| and SE_j RMS(h_j) > ``max_rel`` RMS(H θ) (module docstring). ``H``, ``theta``
    and ``stderr`` over the same (free) parameters as ``spec`` and ``d``."""
    H = np.asarray(H, dtype=float)
    theta = np.asarray(theta, dtype=float)
    stderr = np.asarray(stderr, dtype=float)
    model = float(np.sqrt(np.mean((H @ theta) ** 2)))
    term = stderr * np.sqrt(np.mean(H * H, axis=0))
    rel = stderr / np.maximum(np.abs(theta), 1e-300)
    bad = np.flatnonzero((rel > max_rel) & (term > max_rel * model))
    if len(bad) == 0:
        return
    j = int(bad[np.argmax(term[bad])])
    name = spec.parameters[j]
    raise ExcitationError(
        f"{name} is not determined by the data: {theta[j]:.4g} ± {stderr[j]:.2g} (standard error "
        f"{rel[j]:.0%} of the value and {term[j] / max(model, 1e-300):.0%} of the modelled rate, limit "
        f"{max_rel:.0%}); condition number {d.condition:.3g}; {_culprit(spec, d, j)}",
        regressor=spec.regressors[j], excite=_excite(spec, d, j), condition=d.condition, limit=max_rel)


@dataclass(frozen=True)
class LSResult:
    """θ, its standard errors and covariance, the residual RMS and the rows used."""

    theta: np.ndarray
    stderr: np.ndarray
    cov: np.ndarray
    residual_rms: float
    rows: int


def _free(n, known):
    known = dict(known or {})
    return [j for j in range(n) if j not in known], known


def solve(H, y, known=None) -> np.ndarray:
    """The least-squares θ; ``known`` {index: value} are held at their value (their columns moved to y)."""
    H = np.asarray(H, dtype=float)
    y = np.asarray(y, dtype=float)
    free, known = _free(H.shape[1], known)
    theta = np.zeros(H.shape[1])
    for j, v in known.items():
        theta[j] = v
    rhs = y - H @ theta
    if free:
        theta[free] = np.linalg.lstsq(H[:, free], rhs, rcond=None)[0]
    return theta


def covariance(H, e, lag: int = 0, known=None) -> np.ndarray:
    """The sandwich covariance of θ (module docstring) from the rows H, residuals e and the
    correlation length ``lag`` [rows]; known parameters get zero variance."""
    H = np.asarray(H, dtype=float)
    free, _ = _free(H.shape[1], known)
    cov = np.zeros((H.shape[1], H.shape[1]))
    if not free:
        return cov
    hf = H[:, free]
    g = hf * np.asarray(e, dtype=float)[:, None]
    s = g.T @ g
    for l in range(1, min(int(lag), len(g) - 1) + 1):
        c = g[l:].T @ g[:-l]
        s += (1.0 - l / (lag + 1.0)) * (c + c.T)
    a = np.linalg.pinv(hf.T @ hf)
    cov[np.ix_(free, free)] = a @ s @ a
    return cov


def batch_ls(H, y, lag: int = 0, known=None) -> LSResult:
    """Least squares over all the rows (C.22) with sandwich standard errors (``lag``: module docstring)."""
    theta = solve(H, y, known)
    e = np.asarray(y, dtype=float) - np.asarray(H, dtype=float) @ theta
    cov = covariance(H, e, lag, known)
    return LSResult(theta, np.sqrt(np.clip(np.diag(cov), 0.0, None)), cov, float(np.sqrt(np.mean(e * e))), len(e))


@dataclass(frozen=True)
class Window:
    """One moving-window estimate over rows [start, stop) spanning [t0, t1] [s] (theta None when
    the window's own regressor matrix is ill-conditioned)."""

    t0: float
    t1: float
    rows: int
    theta: np.ndarray | None
    condition: float


def windowed_ls(H, y, t_rows, window_s: float, step_s: float | None = None, known=None,
                limit: float = DEFAULT_MAX_CONDITION) -> list[Window]:
    """Least squares over moving windows of ``window_s`` seconds of rows (times ``t_rows``), one every
    ``step_s`` (default window_s / 2). Each window solves its own normal equations from running sums
    of HᵀH and Hᵀy (O(rows) in all)."""
    H = np.asarray(H, dtype=float)
    y = np.asarray(y, dtype=float)
    t_rows = np.asarray(t_rows, dtype=float)
    step_s = window_s / 2.0 if step_s is None else step_s
    p = H.shape[1]
    free, known = _free(p, known)
    th_known = np.zeros(p)
    for j, v in known.items():
        th_known[j] = v
    rhs = y - H @ th_known
    hf = H[:, free]
    outer = np.concatenate([np.zeros((1, len(free), len(free))), np.cumsum(hf[:, :, None] * hf[:, None, :], axis=0)])
    cross = np.concatenate([np.zeros((1, len(free))), np.cumsum(hf * rhs[:, None], axis=0)])
    out = []
    start_t = t_rows[0]
    while start_t + window_s <= t_rows[-1] + 1e-9:
        a, b = np.searchsorted(t_rows, [start_t, start_t + window_s])
        if b - a >= max(2 * p, 3):
            m = outer[b] - outer[a]
            d = np.sqrt(np.diag(m))
            cond = float(np.linalg.cond(m / np.outer(d, d)) ** 0.5) if np.all(d > 0) else float("inf")
            theta = None
            if cond <= limit:
                theta = th_known.copy()
                theta[free] = np.linalg.solve(m, cross[b] - cross[a])
            out.append(Window(float(t_rows[a]), float(t_rows[b - 1]), int(b - a), theta, cond))
        start_t += step_s
    return out
