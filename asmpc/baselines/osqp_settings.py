"""OSQP settings that make a baseline solve reproducible (the same iterates, hence comparable
timings, on every run and machine).

- ``adaptive_rho_interval = 25``: OSQP's default (0) adapts ρ at an interval derived from the
  measured setup time, so the iteration count depends on the machine's load; a fixed interval
  removes that;
- ``max_iter = 4000``, ``eps_abs = eps_rel = 1e-6``: fixed stopping rules (no time limit);
- ``polish = False``: OSQP 1.x's polish prints "Polishing not needed ..." on stdout even with
  ``verbose = False``, which would corrupt ``--json`` output; the tolerances above make two
  vehicles solving the same problem agree to ~1e-6 (the deterministic cells of Table 4.2);
- ``warm_start = True``: each step starts from the previous solution (x and y);
- ``verbose = False``.
"""

SETTINGS = dict(verbose=False, warm_start=True, polish=False, eps_abs=1e-6, eps_rel=1e-6,
                max_iter=4000, adaptive_rho_interval=25, check_termination=25)


def osqp_settings(**overrides) -> dict:
    """SETTINGS (plus overrides) under the names of the installed OSQP (1.x renamed ``polish`` →
    ``polishing`` and ``warm_start`` → ``warm_starting``; 0.6 knows only the old names)."""
    import osqp
    d = dict(SETTINGS, **overrides)
    major = int(str(getattr(osqp, "__version__", "0")).split(".")[0] or 0)
    if major >= 1:
        for old, new in (("polish", "polishing"), ("warm_start", "warm_starting")):
            if old in d:
                d[new] = d.pop(old)
    return d


def solved(res) -> bool:
    """Whether an OSQP result is usable (solved, or solved to the reduced accuracy)."""
    return str(res.info.status).startswith("solved")


def solve(solver):
    """solver.solve() without raising on a non-solved status (OSQP 1.x: raise_error=False)."""
    try:
        return solver.solve(raise_error=False)
    except TypeError:
        return solver.solve()
