"""Writing the identification result as TOML, atomically (a temporary file, then a rename).

Layout (docs/identification.md): ``[parameters]`` the fitted coefficients under the thesis's
names (alpha_u, beta_u, ...: the table a vehicle config's ``model.parameters_file`` reads, so the
output of ``--mode surge`` and ``--mode yaw --yaw-form lauv`` plugs into model "lauv"),
``[standard_errors]``, ``[fit]`` (J on the validation part, method, form, prefilter, conditioning),
``[source]`` (the log, its SHA-256, the samples used), ``[windows]`` (moving-window spread, when
asked) and ``[physical]`` (when mass and geometry are given). Floats are written as Python's
repr (they read back bit for bit).
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

from asmpc._version import __version__


def _key(k: str) -> str:
    if k and all(c.isalnum() or c in "_-" for c in k):
        return k
    return '"' + k.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        s = repr(v)                       # the shortest string that reads back as the same float
        return s if any(c in s for c in ".eni") else s + ".0"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if v is None:
        raise TypeError("None has no TOML form")
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def dumps(data: dict, header: str = "") -> str:
    """A small TOML emitter: nested dicts become [tables], None values are left out."""
    lines = [f"# {ln}" if ln else "#" for ln in header.splitlines()]

    def emit(table: dict, prefix: str):
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict) and v is not None}
        subs = {k: v for k, v in table.items() if isinstance(v, dict)}
        if prefix and (scalars or not subs):
            lines.append("")
            lines.append(f"[{prefix}]")
        for k, v in scalars.items():
            lines.append(f"{_key(k)} = {_value(v)}")
        for k, v in subs.items():
            emit(v, f"{prefix}.{_key(k)}" if prefix else _key(k))

    emit(data, "")
    return "\n".join(lines).lstrip("\n") + "\n"


def result_document(result, physical: dict | None = None) -> dict:
    """The TOML document (a dict) of an asmpc.ident.identify.Result."""
    d = result.as_dict()
    info = result.info
    fit = {"J": d["J"], "J_output": result.spec.output,
           **{f"J_{k}": v for k, v in d["J_per_state"].items() if k != result.spec.output},
           "mode": d["mode"], "form": d["form"], "equation": d["equation"], "method": d["method"],
           "discretisation": info["discretisation"], "prefilter_hz": info["prefilter_hz"],
           "time_constant_s": info["time_constant_s"], "condition_number": info["condition_number"],
           "residual_rms": info["residual_rms"], "vif": info["vif"]}
    if info.get("known"):
        fit["known"] = info["known"]
    if "kalman" in info:
        fit["kalman"] = {k: v for k, v in info["kalman"].items() if v is not None}
    ident, val = info["identification"], info["validation"]
    source = {"log": info["log"], "sha256": info["sha256"], "samples": info["samples"], "split": info["split"],
              "identification_t_s": [ident["t0_s"], ident["t1_s"]], "identification_samples": ident["samples"],
              "rows_used": ident["rows_used"], "validation_t_s": [val["t0_s"], val["t1_s"]],
              "validation_samples": val["samples"], "irregular_intervals": info["irregular_intervals"],
              "median_ts_s": info["median_ts_s"], "asmpc_version": __version__}
    doc = {"parameters": d["parameters"], "standard_errors": d["standard_errors"], "fit": fit, "source": source}
    if "windows" in d:
        w = d["windows"]
        doc["windows"] = {"window_s": result.options.window_s, "count": w["count"],
                          "ill_conditioned": w["ill_conditioned"], "spread": w["spread"]}
    if physical:
        doc["physical"] = physical
    return doc


def write_result(path, result, physical: dict | None = None) -> Path:
    """Write :func:`result_document` to ``path`` atomically; returns the path."""
    spec = result.spec
    header = (f"asmpc-identify {__version__}: {spec.mode} ({spec.equation}) from {result.info['log']}\n"
              f"method {result.options.method}; J = {result.J:.4g} on the validation part (fit index (C.4))\n"
              f"use in a vehicle config: [model] parameters_file = \"{Path(path).name}\" (docs/identification.md)")
    text = dumps(result_document(result, physical), header)
    return atomic_write_text(path, text)


def publish(tmp, path) -> None:
    """Move the finished temporary file ``tmp`` onto ``path`` with the permissions a plain
    ``open(path, "w")`` would give (mkstemp creates 0600; the umask decides, as for any file)."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)
    os.replace(tmp, path)


def atomic_write_text(path, text: str) -> Path:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=str(path.parent))
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        publish(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
