"""asmpc-serve: the onboard loop against a DUNE vehicle's IMC stream over UDP (docs/onboard.md).

numpy + h5py + the standard library only (argparse, socket, threading): it runs where the runtime
runs. Bad input exits 2 with one line naming the option or file and the reason.
"""

from __future__ import annotations

import argparse
import json
import math
import socket
import sys
import threading
import time

EPILOG = """\
frames: --target / --obstacle are NED offsets [m] from the local origin (the reference point of the
first EstimatedState, or --origin), as DUNE's EstimatedState x (north), y (east); yaw in degrees
from true north. DesiredHeading goes out in rad from true north. See docs/onboard.md.

exit codes: 0 done (--duration reached, Ctrl-C, or the end of the --dry-run log); 2 bad input
(option, tables or log file named, with the reason).

examples:
  asmpc-serve build/lauv_depth.h5 --target 50,20 --depth 10 --listen 0.0.0.0:6970 --dune 127.0.0.1:6002
  asmpc-serve build/lauv.h5 --target 40,-10 --dry-run Data.lsf.gz --out commands.lsf --json
"""


class BadInput(Exception):
    """One line for the user: what was wrong and where (exit 2)."""


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad option is one line on stderr (the option and the reason), exit 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


#: the fastest --rate accepted [Hz] (a faster one would make --dry-run tick forever)
MAX_RATE_HZ = 1000.0
#: the deepest --depth accepted [m] (the deepest ocean; DesiredZ is an fp32)
MAX_DEPTH_M = 12000.0
#: --dry-run: a gap between samples longer than this [s] (a clock set from GPS mid-log, a pause)
#: is jumped over, not ticked through
GAP_S = 10.0
#: --origin farther than this [m] from the stream's first position is a mistake (the local
#: tangent plane is meaningless that far): exit 2 in --dry-run, a warning live
MAX_ORIGIN_OFFSET_M = 100e3


def _floats(text, n_min, n_max, what):
    try:
        vals = [float(v) for v in str(text).split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: expected comma-separated numbers, got {text!r}") from None
    if not n_min <= len(vals) <= n_max or not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"{what}: expected {n_min}..{n_max} finite numbers, got {text!r}")
    return vals


def _target(text):
    return _floats(text, 2, 3, "NORTH,EAST[,YAW_DEG]")


def _obstacle(text):
    v = _floats(text, 3, 3, "NORTH,EAST,RADIUS")
    if v[2] < 0:
        raise argparse.ArgumentTypeError(f"radius must be >= 0, got {v[2]:g}")
    return v


def _origin(text):
    v = _floats(text, 2, 2, "LAT_DEG,LON_DEG")
    if abs(v[0]) >= 90 or abs(v[1]) > 180:
        raise argparse.ArgumentTypeError(f"not a latitude / longitude in degrees: {text!r}")
    return v


def _positive(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


def _depth(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and 0 <= v <= MAX_DEPTH_M):
        raise argparse.ArgumentTypeError(f"expected a depth 0..{MAX_DEPTH_M:g} m, got {text!r}")
    return v


def _rate(text):
    v = _positive(text)
    if v > MAX_RATE_HZ:
        raise argparse.ArgumentTypeError(f"expected at most {MAX_RATE_HZ:g} Hz, got {text!r}")
    return v


def _address(text):
    host, sep, port = str(text).rpartition(":")
    if not sep or not host:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    if host.startswith("[") or ":" in host:
        raise argparse.ArgumentTypeError(f"IPv6 addresses are not supported (IPv4 HOST:PORT, as DUNE's UDP "
                                         f"transport), got {text!r}")
    try:
        p = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port must be an integer, got {port!r}") from None
    if not 0 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"port must be 0..65535, got {p}")
    return host, p


def _imc_id(text):
    try:
        v = int(str(text), 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer (0x.. for hex), got {text!r}") from None
    if not 0 <= v <= 0xFFFF:
        raise argparse.ArgumentTypeError(f"an IMC address is 0..0xFFFF, got {text!r}")
    return v


def parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="asmpc-serve", formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EPILOG,
        description="Fly asmpc tables on board: EstimatedState (IMC 350) in over UDP from LSTS DUNE, "
                    "DesiredHeading / DesiredSpeed / DesiredZ (400 / 402 / 401) or DesiredPath (406) out, "
                    "from a fixed-rate loop that falls back to straight and level on a stale state, a "
                    "fallback status or a missed deadline.")
    p.add_argument("tables", metavar="TABLES", help="an artifact from asmpc-build (.h5); a depth channel, when it "
                   "holds one, is flown too")
    p.add_argument("--target", type=_target, required=True, metavar="N,E[,YAW]",
                   help="the target: north, east [m] from the local origin, optional yaw [deg from north] "
                        "(required)")
    p.add_argument("--depth", type=_depth, metavar="M", help="target depth [m, below the surface]: DesiredZ "
                   "(clamped into the tables' depth band) and the depth channel's target; none: no DesiredZ")
    p.add_argument("--obstacle", type=_obstacle, action="append", default=[], metavar="N,E,R",
                   help="a circular obstacle: north, east, radius [m]; repeat for more")
    p.add_argument("--origin", type=_origin, metavar="LAT,LON",
                   help="the local frame's origin [deg]; default: the first EstimatedState's reference point")
    p.add_argument("--listen", type=_address, default=("0.0.0.0", 6970), metavar="HOST:PORT",
                   help="UDP address to receive EstimatedState on (default 0.0.0.0:6970)")
    p.add_argument("--dune", type=_address, default=("127.0.0.1", 6002), metavar="HOST:PORT",
                   help="UDP address of DUNE's Transports.UDP task to send the set-points to (default "
                        "127.0.0.1:6002)")
    p.add_argument("--rate", type=_rate, default=10.0, metavar="HZ", help="control ticks per second "
                   f"(default 10, at most {MAX_RATE_HZ:g}); set-points go out every tick")
    p.add_argument("--max-age", type=_positive, metavar="S", help="a state older than this [s] is stale: the "
                   "fallback is commanded (default 3 ticks)")
    p.add_argument("--deadline-ms", type=_positive, metavar="MS", help="a step slower than this [ms, wall] is "
                   "not applied: the fallback is commanded for that tick (default half a tick)")
    p.add_argument("--speed-units", choices=("mps", "rpm", "percent"), default="mps",
                   help="DesiredSpeed units (default mps)")
    p.add_argument("--rpm-per-unit", type=_positive, metavar="K", help="with --speed-units rpm: RPM per unit of "
                   "the speed control (LAUV: per propeller volt; unicycle: per m/s)")
    p.add_argument("--path", action="store_true", help="send one DesiredPath (to the predicted point) per "
                   "decision instead of DesiredHeading + DesiredSpeed every tick")
    p.add_argument("--enable-loops", action="store_true", help="send a ControlLoops (507) enabling DUNE's yaw, "
                   "speed and depth loops (path and depth with --path) once a second")
    p.add_argument("--imc-id", type=_imc_id, default=0x4001, metavar="ID", help="this process's IMC address "
                   "(default 0x4001)")
    p.add_argument("--vehicle-id", type=_imc_id, metavar="ID", help="the vehicle's IMC address (the frames' "
                   "destination); default: the source of the first EstimatedState")
    p.add_argument("--duration", type=_positive, metavar="S", help="stop after this many seconds (default: run "
                   "until Ctrl-C)")
    p.add_argument("--dry-run", metavar="LOG", help="read EstimatedState from an IMC log (DUNE's Data.lsf or "
                   "Data.lsf.gz: concatenated frames) instead of UDP, in log time, as fast as it goes; sends "
                   "nothing")
    p.add_argument("--skip-bad-frames", action="store_true", help="with --dry-run: replay the valid frames of a "
                   "log with corrupt bytes or a truncated last frame (default: such a log exits 2, naming the "
                   "offset)")
    p.add_argument("--out", metavar="FILE", help="with --dry-run: write the outgoing frames to FILE (an LSF log; "
                   "not the --dry-run log itself)")
    p.add_argument("--realtime", type=int, default=0, metavar="PRIO",
                   help="run under SCHED_FIFO at this priority (1-99; Linux, root or CAP_SYS_NICE): the loop then "
                        "preempts ordinary load, which the 2 ms step deadline needs on a busy CPU (docs/onboard.md)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    return p


def _setup(args):
    from asmpc.online import ArtifactError, Controller, DepthController, load_tables
    from asmpc.onboard import DuneAdapter, FixedRateLoop

    try:
        tables = load_tables(args.tables)
    except FileNotFoundError:
        raise BadInput(f"TABLES {args.tables!r}: no such file") from None
    except ArtifactError as exc:
        raise BadInput(f"TABLES {args.tables!r}: {exc}") from None
    except OSError as exc:
        raise BadInput(f"TABLES {args.tables!r}: {exc.strerror or exc}") from None
    except Exception as exc:
        raise BadInput(f"TABLES {args.tables!r}: not readable tables ({type(exc).__name__}: {exc})") from None
    if args.speed_units == "rpm" and args.rpm_per_unit is None:
        raise BadInput("--speed-units rpm needs --rpm-per-unit (RPM per unit of the speed control)")
    if args.out and not args.dry_run:
        raise BadInput("--out is for --dry-run only")
    if args.skip_bad_frames and not args.dry_run:
        raise BadInput("--skip-bad-frames is for --dry-run only")
    if args.out and args.dry_run:
        import os
        try:
            same = os.path.samefile(args.out, args.dry_run)
        except OSError:
            same = os.path.abspath(args.out) == os.path.abspath(args.dry_run)
        if same:
            raise BadInput(f"--out {args.out!r}: is the --dry-run log (it would be overwritten)")
    try:
        ctl = Controller(tables)
        dc = DepthController(tables) if "depth" in (tables.channels or {}) and args.depth is not None else None
        loop = FixedRateLoop(ctl, dc, rate_hz=args.rate, max_state_age_s=args.max_age,
                             deadline_s=None if args.deadline_ms is None else args.deadline_ms / 1e3)
        origin = None if args.origin is None else (math.radians(args.origin[0]), math.radians(args.origin[1]))
        ad = DuneAdapter(tables, depth=dc is not None, speed_units=args.speed_units, rpm_per_unit=args.rpm_per_unit,
                         path=args.path, origin=origin, imc_id=args.imc_id, dst=args.vehicle_id)
    except ValueError as exc:
        raise BadInput(f"TABLES {args.tables!r}: {exc}") from None
    n, e = args.target[0], args.target[1]
    yaw = math.radians(args.target[2]) if len(args.target) > 2 else 0.0
    loop.set_target(ad.target_from_ned(n, e, yaw), depth_m=args.depth)
    loop.set_obstacles([ad.obstacle_from_ned(*o) for o in args.obstacle])
    return tables, loop, ad


def _summary(loop, ad, counts, seconds, extra):
    out = {"seconds": round(seconds, 3), "rate_hz": loop.rate_hz, "samples": ad.samples, "rejected": ad.rejected,
           "sent": {k: v for k, v in sorted(counts.items())},
           "rates_hz": {k: round(v / seconds, 3) for k, v in sorted(counts.items())} if seconds > 0 else {},
           "timing": loop.timing(2000.0)}
    out.update(extra)
    return out


_NAMES = {350: "EstimatedState", 400: "DesiredHeading", 401: "DesiredZ", 402: "DesiredSpeed", 406: "DesiredPath",
          507: "ControlLoops"}


def dry_run(args, loop, ad):
    """Replay a log in log time: samples fed at their timestamps, a tick every 1 / rate from the
    first sample to the last."""
    from asmpc.onboard import imc
    try:
        raw = imc.read_lsf(args.dry_run)
    except FileNotFoundError:
        raise BadInput(f"--dry-run {args.dry_run!r}: no such file") from None
    except (OSError, imc.ImcError) as exc:
        raise BadInput(f"--dry-run {args.dry_run!r}: {getattr(exc, 'strerror', None) or exc}") from None
    if not args.skip_bad_frames:
        try:
            for _ in imc.iter_frames(raw, strict=True):
                pass
        except imc.ImcError as exc:
            if any(isinstance(m, imc.EstimatedState) for _, m in imc.iter_frames(raw)):
                raise BadInput(f"--dry-run {args.dry_run!r}: {exc} (--skip-bad-frames replays the valid "
                               f"frames)") from None
    states = [(h, m) for h, m in imc.iter_frames(raw) if isinstance(m, imc.EstimatedState)]
    if not states:
        raise BadInput(f"--dry-run {args.dry_run!r}: no EstimatedState (IMC 350) frame in {len(raw)} bytes")
    if any(not math.isfinite(h.timestamp) for h, _ in states):
        raise BadInput(f"--dry-run {args.dry_run!r}: an EstimatedState with a non-finite timestamp")
    states.sort(key=lambda hm: hm[0].timestamp)
    if ad.dst is None:
        ad.dst = states[0][0].src
    if ad.origin is not None:
        far = _origin_offset(ad, states)
        if far is not None:
            raise BadInput(f"--origin: {far / 1e3:.0f} km from the log's first position (more than "
                           f"{MAX_ORIGIN_OFFSET_M / 1e3:g} km: the local frame is meaningless there)")
    t_first, t_last = states[0][0].timestamp, states[-1][0].timestamp
    out = open(args.out, "wb") if args.out else None
    counts, i, k = {}, 0, 0
    period = 1.0 / loop.rate_hz
    base, ticked, gaps = t_first, 0.0, 0
    try:
        while True:
            now = base + k * period
            if now > t_last + 1e-9 or (args.duration is not None and ticked >= args.duration - 1e-9):
                break
            if i < len(states) and states[i][0].timestamp > now + GAP_S:
                # no sample for GAP_S: the loop has gone stale (ticked above); jump to the next one
                gaps += 1
                base, k = states[i][0].timestamp, 0
                continue
            while i < len(states) and states[i][0].timestamp <= now + 1e-9:
                h, m = states[i]
                sd = ad.state_from(m)
                if sd is not None:
                    loop.feed(h.timestamp, sd[0], sd[1])
                i += 1
            cmd = loop.tick(now)
            frames = ad.frames(cmd, now, loop.target_depth)
            if args.enable_loops and k % max(1, int(round(loop.rate_hz))) == 0:
                frames.append(ad.enable_loops(now))
            for f in frames:
                mg = f[2] | (f[3] << 8)
                counts[_NAMES.get(mg, str(mg))] = counts.get(_NAMES.get(mg, str(mg)), 0) + 1
                if out:
                    out.write(f)
            k += 1
            ticked += period
    finally:
        if out:
            out.close()
    return _summary(loop, ad, counts, ticked,
                    {"mode": "dry-run", "log": args.dry_run, "estimated_state_frames": len(states), "gaps": gaps,
                     "unencodable": ad.unencodable, "carrot_steps": loop.carrot_steps})


def _origin_offset(ad, states):
    """The distance [m] of the first valid sample from ``ad.origin`` when over MAX_ORIGIN_OFFSET_M, else None."""
    for _, m in states:
        vals = (m.lat, m.lon, m.x, m.y)
        if all(math.isfinite(v) for v in vals) and abs(m.lat) < math.pi / 2 and abs(m.lon) <= 2 * math.pi:
            d = math.hypot(*ad.ned_of(m))
            return d if d > MAX_ORIGIN_OFFSET_M else None
    return None


def serve(args, loop, ad):
    """Live: a sensor thread receives datagrams into the loop's mailbox; this thread ticks on the
    monotonic clock (absolute schedule: a late tick does not shift the next ones; ticks that could
    not run at all are counted as ``overruns``)."""
    from asmpc.onboard import imc
    try:
        rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # no SO_REUSEADDR: on Linux it lets a second process bind the same UDP port silently (and
        # steal the stream); a port in use must be an error
        rx.bind(args.listen)
        rx.settimeout(0.2)
    except (OSError, OverflowError) as exc:
        raise BadInput(f"--listen {args.listen[0]}:{args.listen[1]}: {getattr(exc, 'strerror', None) or exc}") \
            from None
    try:
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        dest = socket.getaddrinfo(args.dune[0], args.dune[1], socket.AF_INET, socket.SOCK_DGRAM)[0][4]
    except (OSError, OverflowError) as exc:
        raise BadInput(f"--dune {args.dune[0]}:{args.dune[1]}: {getattr(exc, 'strerror', None) or exc}") from None
    stop = threading.Event()
    bad = [0]
    warned = [False]

    def sensor():
        while not stop.is_set():
            try:
                data, _ = rx.recvfrom(65536)
            except socket.timeout:
                continue
            except OSError:
                break
            t = time.monotonic()
            for h, m in imc.iter_frames(data):
                if isinstance(m, imc.EstimatedState):
                    if ad.dst is None:
                        ad.dst = h.src
                    if not warned[0] and ad.origin is not None and args.origin is not None:
                        far = _origin_offset(ad, [(h, m)])
                        if far is not None:
                            warned[0] = True
                            print(f"asmpc-serve: warning: --origin is {far / 1e3:.0f} km from the vehicle",
                                  file=sys.stderr)
                    sd = ad.state_from(m)
                    if sd is not None:
                        loop.feed(t, sd[0], sd[1])
                    else:
                        bad[0] += 1

    th = threading.Thread(target=sensor, name="asmpc-serve-sensor", daemon=True)
    th.start()
    counts, overruns, k = {}, 0, 0
    period = 1.0 / loop.rate_hz
    start = time.monotonic()
    try:
        while args.duration is None or time.monotonic() - start < args.duration:
            due = start + k * period
            wait = due - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            elif wait < -period:                      # fell a whole tick behind: skip to the present
                skip = int(-wait // period)
                overruns += skip
                k += skip
            now = time.monotonic()
            cmd = loop.tick(now)
            frames = ad.frames(cmd, time.time(), loop.target_depth)
            if args.enable_loops and k % max(1, int(round(loop.rate_hz))) == 0:
                frames.append(ad.enable_loops(time.time()))
            for f in frames:
                try:
                    tx.sendto(f, dest)
                except OSError:
                    pass
                mg = f[2] | (f[3] << 8)
                counts[_NAMES.get(mg, str(mg))] = counts.get(_NAMES.get(mg, str(mg)), 0) + 1
            k += 1
    except KeyboardInterrupt:
        pass
    finally:
        stop.set()
        th.join(timeout=1.0)
        rx.close()
        tx.close()
    return _summary(loop, ad, counts, time.monotonic() - start,
                    {"mode": "udp", "listen": f"{args.listen[0]}:{args.listen[1]}",
                     "dune": f"{args.dune[0]}:{args.dune[1]}", "overruns": overruns, "bad_samples": bad[0]})


def _print(summary, as_json):
    try:
        _print_summary(summary, as_json)
        sys.stdout.flush()
    except BrokenPipeError:                   # `asmpc-serve ... | head`: the reader left
        import os
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


def _print_summary(summary, as_json):
    if as_json:
        print(json.dumps(summary, indent=1, sort_keys=True))
        return
    t = summary["timing"]
    print(f"{summary['mode']}: {summary['seconds']:.1f} s, {t['ticks']} ticks at {summary['rate_hz']:g} Hz, "
          f"{summary['samples']} samples ({summary['rejected']} rejected)")
    for k, v in summary["sent"].items():
        print(f"  sent {k}: {v} ({summary['rates_hz'].get(k, 0):.2f} Hz)")
    s = t.get("step_us")
    if s:
        print(f"  step wall us: p50 {s['p50']:.0f}, p99 {s['p99']:.0f}, p99.9 {s['p99.9']:.0f}, max {s['max']:.0f} "
              f"({s['n']} steps); deadline {t['deadline_us'] / 1e3:g} ms missed {t['missed']}; "
              f"over 2 ms {t.get('over_budget', 0)}")
    print(f"  statuses: {t['statuses']}; stale ticks {t['stale_ticks']}, fallback ticks {t['fallback_ticks']}")


def main(argv=None) -> int:
    args = parser().parse_args(argv)          # argparse: exit 2 naming the option on a bad value
    try:
        if args.realtime:
            from asmpc.onboard import set_realtime
            try:
                set_realtime(args.realtime)
            except (OSError, ValueError) as exc:
                raise BadInput(f"--realtime {args.realtime}: {getattr(exc, 'strerror', None) or exc}") from None
        _, loop, ad = _setup(args)
        summary = dry_run(args, loop, ad) if args.dry_run else serve(args, loop, ad)
    except BadInput as exc:
        print(f"asmpc-serve: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:                    # e.g. --out not writable
        name = getattr(exc, "filename", None)
        print(f"asmpc-serve: {('--out ' + repr(name) + ': ') if name else ''}{exc.strerror or exc}", file=sys.stderr)
        return 2
    _print(summary, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
