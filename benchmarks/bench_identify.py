"""Identification time for a 1-hour log at 10 Hz (36,000 samples), per mode (issue 12's bench).

For each decoupled model (surge, yaw in the thesis and the LAUV form, pitch, heave) a synthetic
3600 s log (asmpc.ident.synthetic, seed 0) is identified by least squares and by the Kalman filter
(asmpc.ident.identify.fit: the regression rows, the prefilter with its first pass, the excitation
checks, the estimate and its standard errors; the CSV parse is timed apart, the free-run validation
too). Each time is the median of ``--repeats`` (5) runs. Prints a table; ``--json PATH`` writes it.

    python benchmarks/bench_identify.py [--repeats 5] [--duration-s 3600] [--json build/bench_identify.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from asmpc.ident import synthetic  # noqa: E402
from asmpc.ident.identify import Options, fit, relative_errors  # noqa: E402
from asmpc.ident.log import read_log  # noqa: E402
from asmpc.ident.regressors import mode_spec  # noqa: E402
from asmpc.ident.validate import validate  # noqa: E402

CASES = [("surge", "thesis"), ("yaw", "thesis"), ("yaw", "lauv"), ("pitch", "thesis"), ("heave", "thesis")]


def median_time(fn, repeats):
    ts, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    ts.sort()
    return ts[len(ts) // 2], out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--duration-s", type=float, default=3600.0)
    ap.add_argument("--json", default=None, help="also write the rows as JSON to this path")
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for mode, form in CASES:
            spec = mode_spec(mode, form)
            syn = synthetic.make_log(mode, form, duration_s=a.duration_s, seed=0)
            path = syn.write_csv(Path(d) / f"{mode}_{form}.csv")
            t_read, log = median_time(lambda: read_log(path, spec.columns), a.repeats)
            t_ls, ls = median_time(lambda: fit(log, spec, Options(method="ls")), a.repeats)
            t_kf, kf = median_time(lambda: fit(log, spec, Options(method="kf")), a.repeats)
            n_id = ls.info["identification"]["samples"]
            t_val, val = median_time(lambda: validate(spec, ls.theta, log.t, log.columns, n_id - 1), 1)
            rows.append({"mode": mode, "form": form, "samples": log.n, "rows": ls.info["identification"]["rows_used"],
                         "read_s": t_read, "ls_s": t_ls, "kf_s": t_kf, "validation_s": t_val,
                         "ls_max_rel_error": max(relative_errors(ls.parameters, syn.parameters).values()),
                         "kf_max_rel_error": max(relative_errors(kf.parameters, syn.parameters).values()),
                         "J": float(val.J[spec.output])})
    print(f"identification of a {a.duration_s:g} s log at 10 Hz, median of {a.repeats} (seconds)")
    print(f"{'mode':<13} {'samples':>7} {'rows':>6} {'read CSV':>9} {'LS':>7} {'KF':>7} {'validate':>9} "
          f"{'LS err':>7} {'KF err':>7} {'J':>7}")
    for r in rows:
        name = r["mode"] + (f"/{r['form']}" if r["mode"] == "yaw" else "")
        print(f"{name:<13} {r['samples']:>7} {r['rows']:>6} {r['read_s']:>9.3f} {r['ls_s']:>7.3f} {r['kf_s']:>7.3f} "
              f"{r['validation_s']:>9.3f} {r['ls_max_rel_error']:>7.2%} {r['kf_max_rel_error']:>7.2%} {r['J']:>7.4f}")
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps({"duration_s": a.duration_s, "repeats": a.repeats, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
