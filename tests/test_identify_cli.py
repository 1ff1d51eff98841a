"""asmpc-identify end to end: success output (TOML, JSON, plot) and every refusal an exit 2 naming the
problem (file, column, line, reason), never a traceback."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from asmpc.cli import identify_main
from asmpc.ident import synthetic


def run(*args):
    r = CliRunner().invoke(identify_main, [str(a) for a in args])
    out = r.output                        # stdout and stderr (click >= 8.2 mixes them here)
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        raise r.exception                 # a Python exception is a failure of the CLI promise
    assert "Traceback" not in out
    return r.exit_code, out


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli_logs")
    surge = synthetic.surge_log(seed=3)
    return {"dir": d, "surge": surge, "surge_csv": surge.write_csv(d / "surge.csv"),
            "pitch_csv": synthetic.pitch_log(seed=3).write_csv(d / "pitch.csv")}


def write(path: Path, header, rows):
    path.write_text(",".join(header) + "\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))
    return path


def surge_rows(logs, n=None):
    s = logs["surge"]
    k = len(s.t) if n is None else n
    return [[f"{s.t[i]:.10g}", f"{s.columns['u'][i]:.10g}", f"{s.columns['n'][i]:.10g}"] for i in range(k)]


def test_surge_writes_the_toml_json_and_plot(logs, tmp_path):
    out, png = tmp_path / "surge.toml", tmp_path / "v.png"
    code, text = run(logs["surge_csv"], "--mode", "surge", "-o", out, "--json", "--plot", png, "--mass-kg", "18",
                     "--diameter-m", "0.16", "--length-m", "1.1", "--prop-diameter-m", "0.1")
    assert code == 0, text
    d = json.loads(text)
    truth = logs["surge"].parameters
    for k in ("alpha_u", "beta_u"):
        assert abs(d["parameters"][k] / truth[k] - 1) < 0.05
    assert d["J"] < 0.1 and d["method"] == "ls" and d["physical"]["K_T"] > 0
    doc = tomllib.loads(out.read_text())
    assert doc["parameters"] == d["parameters"] and doc["fit"]["J"] == d["J"]
    assert doc["source"]["sha256"] == d["sha256"] and doc["physical"]["C_D"] == d["physical"]["C_D"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_kalman_windows_known_and_renamed_columns(logs, tmp_path):
    s = logs["surge"]
    renamed = write(tmp_path / "run.csv", ["time", "speed", "propeller", "extra"],
                    [r + ["1"] for r in surge_rows(logs)])
    code, text = run(renamed, "--mode", "surge", "--method", "kf", "-o", tmp_path / "k.toml", "--json",
                     "--column", "t=time", "--column", "u=speed", "--column", "n=propeller", "--window-s", "100",
                     "--known", f"beta_u={s.parameters['beta_u']}")
    assert code == 0, text
    d = json.loads(text)
    assert d["method"] == "kf" and d["parameters"]["beta_u"] == s.parameters["beta_u"]
    assert abs(d["parameters"]["alpha_u"] / s.parameters["alpha_u"] - 1) < 0.05
    assert d["windows"]["count"] >= 4 and d["kalman"]["settled_within_5pct_at_s"] is not None
    assert "[windows.spread.alpha_u]" in (tmp_path / "k.toml").read_text()


def test_human_summary(logs, tmp_path):
    code, text = run(logs["pitch_csv"], "--mode", "pitch", "-o", tmp_path / "p.toml")
    assert code == 0, text
    assert "epsilon_q" in text and "J(q) =" in text and "J(theta) =" in text and "condition number" in text


def test_help_explains_every_option():
    code, text = run("--help")
    assert code == 0
    for opt in ("--mode", "--method", "--output", "--yaw-form", "--split", "--window-s", "--plot", "--json",
                "--discretisation", "--filter-hz", "--max-condition", "--max-rel-stderr", "--known", "--column",
                "--kf-q", "--kf-r", "--kf-p0", "--mass-kg", "--length-m", "--diameter-m", "--prop-diameter-m",
                "--rho", "--speed-mps", "--fin-x-m", "--fin-area-m2"):
        assert opt in text, opt


def bad(tmp_path, header, rows):
    return write(tmp_path / "bad.csv", header, rows)


@pytest.mark.parametrize("case,pattern", [
    ("missing_columns", r"bad\.csv, column 'n', line 1: missing column n \(--mode surge needs t, u, n\)"),
    ("non_monotonic", r"bad\.csv, column 't', line 12: time not strictly increasing \(decreasing"),
    ("repeated_time", r"bad\.csv, column 't', line 12: time not strictly increasing \(repeated"),
    ("nan", r"bad\.csv, column 'u', line 7: nan \(NaN or infinite values are refused"),
    ("not_a_number", r"bad\.csv, column 'n', line 5: not a number: 'abc'"),
    ("short_row", r"bad\.csv, column 'n', line 4: row has 2 fields"),
    ("too_short", r"bad\.csv: record too short to identify: the identification part \(first 0\.5\) has 9 usable"),
    ("empty", r"bad\.csv: empty file"),
    ("huge", r"bad\.csv, column 'u', line 9: 1e\+200: magnitude above 1e\+12"),
])
def test_bad_logs_exit_2_naming_the_problem(logs, tmp_path, case, pattern):
    rows = surge_rows(logs, 400)
    header = ["t", "u", "n"]
    if case == "missing_columns":
        header, rows = ["t", "u"], [r[:2] for r in rows]
    elif case == "non_monotonic":
        rows[10][0] = "0.5"
    elif case == "repeated_time":
        rows[10][0] = rows[9][0]
    elif case == "nan":
        rows[5][1] = "nan"
    elif case == "not_a_number":
        rows[3][2] = "abc"
    elif case == "short_row":
        rows[2] = rows[2][:2]
    elif case == "too_short":
        rows = rows[:20]
    elif case == "huge":
        rows[7][1] = "1e+200"
    path = bad(tmp_path, header, rows)
    if case == "empty":
        path.write_text("\n\n")
    code, text = run(path, "--mode", "surge", "-o", tmp_path / "o.toml")
    assert code == 2, text
    assert __import__("re").search(pattern, text), text
    assert not (tmp_path / "o.toml").exists()


def test_constant_input_is_refused_naming_the_input_to_excite(tmp_path):
    # at a constant propeller from its steady speed, u is noise about a constant: no response
    p = synthetic.surge_log(n_range=(3.0, 3.0)).write_csv(tmp_path / "const.csv")
    code, text = run(p, "--mode", "surge", "-o", tmp_path / "o.toml")
    assert code == 2
    assert "const.csv: column u (the regressed state) does not vary above its noise" in text
    assert "excite the input n" in text
    # constant stern planes from rest: one transient, theta/w/delta_s nearly collinear
    p = synthetic.pitch_log(stern_range=(0.1, 0.1)).write_csv(tmp_path / "pconst.csv")
    code, text = run(p, "--mode", "pitch", "-o", tmp_path / "o.toml")
    assert code == 2 and "column delta_s (the input)" in text and "excite the input delta_s" in text
    # heave at a constant stern plane: fitted 10-18 % off before the input check; now refused
    p = synthetic.heave_log(stern_range=(0.1, 0.1)).write_csv(tmp_path / "hconst.csv")
    code, text = run(p, "--mode", "heave", "-o", tmp_path / "o.toml")
    assert code == 2 and "column delta_s (the input)" in text and "excite the input delta_s" in text
    # a propeller that barely moves: the condition number limit
    p = synthetic.surge_log(n_range=(2.9, 3.1)).write_csv(tmp_path / "narrow.csv")
    code, text = run(p, "--mode", "surge", "-o", tmp_path / "o.toml", "--max-condition", "10")
    assert code == 2 and "too ill-conditioned: condition number" in text and "> 10" in text
    assert "excite the input n" in text and not (tmp_path / "o.toml").exists()


def test_a_log_without_sway_points_to_the_lauv_yaw_form(tmp_path):
    syn = synthetic.lauv_log(300.0)
    p = syn.write_csv(tmp_path / "lauv.csv")
    code, text = run(p, "--mode", "yaw", "-o", tmp_path / "o.toml")
    assert code == 2 and "missing column v" in text and "--yaw-form lauv" in text
    cols = dict(syn.columns, v=np.zeros(len(syn.t)))                     # v logged as exactly 0
    p = synthetic.SyntheticLog("yaw", syn.t, cols, syn.truth, syn.parameters).write_csv(tmp_path / "v0.csv")
    code, text = run(p, "--mode", "yaw", "-o", tmp_path / "o.toml")
    assert code == 2 and "column v is zero" in text and "--yaw-form lauv" in text
    code, text = run(p, "--mode", "yaw", "--yaw-form", "lauv", "-o", tmp_path / "o.toml")
    assert code == 0, text


@pytest.mark.parametrize("args,pattern", [
    (["--mode", "roll"], r"Invalid value for '--mode'"),
    (["--mode", "surge", "--method", "rls"], r"Invalid value for '--method'"),
    (["--mode", "surge", "--split", "1.0"], r"--split 1\.0: expected a fraction"),
    (["--mode", "surge", "--known", "gamma_r=1"], r"--known 'gamma_r=1': 'gamma_r' is not a parameter of --mode surge"),
    (["--mode", "surge", "--known", "alpha_u=x"], r"--known 'alpha_u=x': 'x' is not a finite number"),
    (["--mode", "surge", "--filter-hz", "-1"], r"--filter-hz '-1': expected 'auto'"),
    (["--mode", "surge", "--window-s", "0"], r"--window-s 0\.0: expected a positive"),
    (["--mode", "surge", "--mass-kg", "18"], r"--mass-kg and --diameter-m: both are needed"),
    (["--mode", "surge", "--mass-kg", "1800", "--diameter-m", "0.16"], r"outside Table C\.2"),
])
def test_bad_options_exit_2(logs, tmp_path, args, pattern):
    code, text = run(logs["surge_csv"], *args, "-o", tmp_path / "o.toml")
    assert code == 2, text
    assert __import__("re").search(pattern, text), text


def test_missing_log_and_unwritable_outputs_exit_2(logs, tmp_path):
    code, text = run(tmp_path / "nope.csv", "--mode", "surge", "-o", tmp_path / "o.toml")
    assert code == 2 and "nope.csv: cannot read the log" in text
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, text = run(logs["surge_csv"], "--mode", "surge", "-o", blocker / "o.toml")
    assert code == 2 and "cannot write" in text and "(-o)" in text
    code, text = run(logs["surge_csv"], "--mode", "surge", "-o", tmp_path)
    assert code == 2 and "Invalid value for '-o' / '--output'" in text and "is a directory" in text
    code, text = run(logs["surge_csv"], "--mode", "surge", "-o", logs["surge_csv"])
    assert code == 2 and "is the same file as the log" in text
    code, text = run(logs["surge_csv"], "--mode", "surge", "-o", tmp_path / "o.toml", "--plot", blocker / "v.png")
    assert code == 2 and "(--plot)" in text and not (tmp_path / "o.toml").exists()


def test_installed_entry_point_exit_codes(logs, tmp_path):
    exe = Path(sys.executable).with_name("asmpc-identify")
    if not exe.exists():
        pytest.skip("asmpc-identify not installed in this environment (pip install -e .)")
    ok = subprocess.run([exe, logs["surge_csv"], "--mode", "surge", "-o", tmp_path / "o.toml"],
                        capture_output=True, text=True)
    assert ok.returncode == 0 and "alpha_u" in ok.stdout, ok.stderr
    bad_log = bad(tmp_path, ["t", "u"], [[0, 1], [1, 1]])
    r = subprocess.run([exe, bad_log, "--mode", "surge", "-o", tmp_path / "x.toml"], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.startswith("error: ") and "missing column n" in r.stderr
    assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1


def test_a_tiny_filter_cutoff_is_refused_before_anything_is_allocated(logs, tmp_path):
    """A stranger's trial: --filter-hz 1e-9 asked numpy for a 79 GiB kernel (a traceback)."""
    for hz in ("1e-9", "1e-300", "3e-8"):
        code, out = run(logs["surge_csv"], "--mode", "surge", "-o", tmp_path / "x.toml", "--filter-hz", hz)
        assert code == 2 and "record too short for a prefilter" in out


def test_output_files_follow_the_umask(logs, tmp_path):
    import os
    import stat
    code, out = run(logs["surge_csv"], "--mode", "surge", "-o", tmp_path / "x.toml")
    assert code == 0, out
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE((tmp_path / "x.toml").stat().st_mode) == 0o666 & ~mask


def test_cells_python_reads_but_a_log_does_not_are_refused(tmp_path):
    """A stranger's trial: '1_0' was read as 10, a row longer than the header was accepted, and a
    one-row log printed numpy warnings before its error."""
    cases = (("t,u,n\n0,1_0,2\n0.1,1,2\n", "not a number: '1_0'"),
             ("t,u,n\n0,1,2,5\n0.1,1,2\n", "row has 4 fields, the header 3"),
             ("t,u,n\n0,1,2,\n", "record too short"))
    for k, (text, words) in enumerate(cases):
        p = tmp_path / f"l{k}.csv"
        p.write_text(text)
        code, out = run(p, "--mode", "surge", "-o", tmp_path / "x.toml")
        assert code == 2 and words in out and "Warning" not in out, out


def test_plot_writes_the_format_its_suffix_names_and_refuses_others(logs, tmp_path):
    out = tmp_path / "o.toml"
    code, text = run(logs["surge_csv"], "--mode", "surge", "-o", out, "--plot", tmp_path / "v.pdf")
    assert code == 0, text
    assert (tmp_path / "v.pdf").read_bytes()[:5] == b"%PDF-"
    code, text = run(logs["surge_csv"], "--mode", "surge", "-o", tmp_path / "p.toml", "--plot", tmp_path / "v.txt")
    assert code == 2 and "--plot" in text and ".txt" in text and not (tmp_path / "p.toml").exists()
