"""asmpc-serve: --help explains every option; bad input exits 2 naming the option or file, never a
traceback; a short live run over UDP on localhost sends set-points at the loop's rate."""

import math
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from asmpc import serve_cli
from asmpc.onboard import imc
from asmpc.onboard.synth import AutopilotVehicle, straight_log

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def tables_path(request):
    p = ROOT / "build" / "unicycle.h5"
    return str(p) if p.exists() else str(request.getfixturevalue("small_build").path)


def test_help_explains_every_option(capsys):
    with pytest.raises(SystemExit) as e:
        serve_cli.main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for action in serve_cli.parser()._actions:
        for opt in action.option_strings:
            assert opt in out
        assert action.help, action.dest
    assert "exit codes" in out and "NED" in out


@pytest.mark.parametrize("args, needle", [
    (["--target", "1"], "--target"),
    (["--target", "1,2", "--rate", "0"], "--rate"),
    (["--target", "1,2", "--listen", "nohost"], "--listen"),
    (["--target", "1,2", "--obstacle", "1,2,-3"], "--obstacle"),
    (["--target", "1,2", "--speed-units", "knots"], "--speed-units"),
    (["--target", "1,2", "--speed-units", "rpm", "--dry-run", "x"], "--rpm-per-unit"),
    (["--target", "1,2", "--dry-run", "/nonexistent/log.lsf"], "--dry-run '/nonexistent/log.lsf': no such file"),
    (["--target", "1,2", "--dry-run", str(ROOT / "README.md")], "no EstimatedState"),
    (["--target", "1,2", "--out", "x.lsf"], "--out is for --dry-run only"),
    (["--target", "1,2", "--vehicle-id", "0x10000"], "--vehicle-id"),
    (["--target", "1,2", "--rate", "1e9", "--dry-run", "x"], "--rate"),            # would tick forever
    (["--target", "1,2", "--depth", "1e308", "--dry-run", "x"], "--depth"),        # was an fp32 OverflowError
    (["--target", "1,2", "--listen", "[::1]:6000"], "IPv6"),
    (["--target", "1,2", "--skip-bad-frames"], "--skip-bad-frames is for --dry-run only"),
])
def test_bad_input_exits_2_naming_the_option(tables_path, capsys, args, needle):
    with pytest.raises(SystemExit) as e:
        sys.exit(serve_cli.main([tables_path, *args]))
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err          # one line, not argparse's usage block


def _log_files(tmp_path):
    import gzip
    good = straight_log(3.0)
    files = {"good.lsf": good, "trunc.lsf": good[:1000], "empty.lsf": b"",
             "broken.lsf.gz": gzip.compress(good)[:200], "garbage.gz": b"\x1f\x8b" + b"xxxx" * 20}
    bad = bytearray(good)
    bad[500:600] = b"\0" * 100
    files["corrupt.lsf"] = bytes(bad)
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    (tmp_path / "adir").mkdir()
    return tmp_path


@pytest.mark.parametrize("name, extra, needle", [
    ("trunc.lsf", [], "truncated frame"),
    ("corrupt.lsf", [], "bad CRC"),
    ("empty.lsf", [], "no EstimatedState"),
    ("broken.lsf.gz", [], "not a readable gzip file"),
    ("garbage.gz", [], "not a readable gzip file"),
    ("adir", [], "Is a directory"),
    ("good.lsf", ["--out", "good.lsf"], "is the --dry-run log"),        # was overwritten
    ("good.lsf", ["--out", "adir"], "--out"),
    ("good.lsf", ["--out", "/nonexistent/dir/x.lsf"], "--out"),
    ("good.lsf", ["--origin", "10,10"], "--origin"),                    # 4,000 km from the log
])
def test_bad_logs_exit_2_with_one_line(tables_path, tmp_path, capsys, monkeypatch, name, extra, needle):
    monkeypatch.chdir(_log_files(tmp_path))
    rc = serve_cli.main([tables_path, "--target", "1,2", "--dry-run", name, *extra])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1, err
    assert (tmp_path / "good.lsf").read_bytes() == straight_log(3.0)    # the input log untouched


def test_damaged_log_replays_with_skip_bad_frames(tables_path, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(_log_files(tmp_path))
    for name in ("trunc.lsf", "corrupt.lsf"):
        assert serve_cli.main([tables_path, "--target", "1,2", "--dry-run", name, "--skip-bad-frames"]) == 0
    capsys.readouterr()


def test_unreadable_log_exits_2(tables_path, tmp_path, capsys, monkeypatch):
    # (chmod 000 does not stop root: the error is simulated)
    def refuse(path):
        raise PermissionError(13, "Permission denied", str(path))
    monkeypatch.setattr(imc, "read_lsf", refuse)
    assert serve_cli.main([tables_path, "--target", "1,2", "--dry-run", str(tmp_path / "x.lsf")]) == 2
    err = capsys.readouterr().err
    assert "--dry-run" in err and "Permission denied" in err


def test_clock_jump_in_a_log_is_jumped_over_not_ticked_through(tables_path, tmp_path, capsys):
    """A vehicle's clock set from GPS mid-log (1970 -> today): the replay used to tick 1.7e10 times."""
    log = tmp_path / "jump.lsf"
    log.write_bytes(straight_log(2.0, t0=10.0) + straight_log(3.0))
    t0 = time.monotonic()
    assert serve_cli.main([tables_path, "--target", "1,2", "--dry-run", str(log), "--json"]) == 0
    assert time.monotonic() - t0 < 20.0
    import json
    s = json.loads(capsys.readouterr().out)
    assert s["gaps"] == 1 and s["sent"]["DesiredHeading"] == pytest.approx(52, abs=2)
    assert s["rates_hz"]["DesiredHeading"] == pytest.approx(10.0, rel=0.05)


def test_port_in_use_exits_2(tables_path):
    """A port bound by another process (even one that allows address reuse, as another asmpc-serve
    did) is an error, not a silent second listener."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    s.bind(("127.0.0.1", 0))
    try:
        port = s.getsockname()[1]
        with pytest.raises(SystemExit) as e:
            sys.exit(serve_cli.main([tables_path, "--target", "1,2", "--listen", f"127.0.0.1:{port}",
                                     "--duration", "0.2"]))
        assert e.value.code == 2
    finally:
        s.close()


def test_broken_pipe_on_the_summary_is_not_a_traceback(tables_path, tmp_path):
    log = tmp_path / "s.lsf"
    log.write_bytes(straight_log(2.0))
    code = (f"import sys; from asmpc import serve_cli; sys.exit(serve_cli.main([{tables_path!r}, '--target', '1,2', "
            f"'--dry-run', {str(log)!r}, '--json']))")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()                                    # the reader (`| head`) is gone
    err = p.stderr.read().decode()
    p.wait(timeout=60)
    assert "Traceback" not in err and p.returncode == 0, err


def test_bad_tables_exit_2_in_a_subprocess(tmp_path):
    bad = tmp_path / "t.h5"
    bad.write_bytes(b"not tables")
    for path in (str(bad), str(tmp_path / "missing.h5")):
        r = subprocess.run([sys.executable, "-m", "asmpc.serve_cli", path, "--target", "1,2", "--dry-run", "x"],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and f"TABLES {path!r}" in r.stderr and "Traceback" not in r.stderr, r.stderr


def _free_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def test_live_udp_loop_sends_setpoints_at_its_rate(tables_path):
    listen, dune = _free_port(), _free_port()
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", dune))
    rx.settimeout(0.02)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    proc = subprocess.Popen([sys.executable, "-m", "asmpc.serve_cli", tables_path, "--target", "6,5", "--depth", "3",
                             "--listen", f"127.0.0.1:{listen}", "--dune", f"127.0.0.1:{dune}", "--duration", "4",
                             "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    v = AutopilotVehicle(u=0.5)
    got = []
    try:
        t_end = time.monotonic() + 12.0
        next_send = time.monotonic()
        while time.monotonic() < t_end and proc.poll() is None:
            if time.monotonic() >= next_send:          # the vehicle at 20 Hz
                tx.sendto(imc.encode(v.state(), timestamp=time.time(), src=0x16, src_ent=0x1A), ("127.0.0.1", listen))
                v.apply(0.05)
                next_send += 0.05
            try:
                data, _ = rx.recvfrom(65536)
                got.append((time.monotonic(), *imc.decode(data)))
            except socket.timeout:
                pass
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        rx.close()
        tx.close()
    assert proc.returncode == 0, err
    heads = [(t, h, m) for t, h, m in got if isinstance(m, imc.DesiredHeading) and not math.isnan(m.value)]
    assert len(heads) > 10, (len(got), err)
    # the loop's rate: 10 Hz (measured on arrival; generous for a loaded CI machine)
    span = heads[-1][0] - heads[0][0]
    assert 7.0 <= (len(heads) - 1) / span <= 13.0
    assert all(h.dst == 0x16 and h.src == 0x4001 for _, h, _ in heads)
    assert {m.value for _, _, m in got if isinstance(m, imc.DesiredZ)} == {3.0}
