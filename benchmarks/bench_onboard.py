"""Deadline under load (issue 14): the onboard loop at 10 Hz, closed around a synthetic DUNE vehicle
(asmpc.onboard.synth), while N busy-loop processes load the CPU; plus the runtime's footprint.

The stress: ``--stress N`` processes, each ``while True: pass`` (default: one per core, so every
core is contended and the loop shares one with a busy process). The loop runs in real time
(``time.sleep`` to an absolute 10 Hz schedule, as asmpc-serve does) unless ``--fast``; "simulated
time" is the vehicle's time, one tick = 0.1 s of it. The vehicle flies a square of waypoints
40 m apart (next when within 5 m) and changes depth between 5 and 15 m every 60 s, so the
horizontal and the depth channel both decide all along.

Reported: step wall time p50 / p99 / p99.9 / max (both channels together, and each), steps over the
2 ms budget, the loop's own deadline misses (half a tick), RSS every 10 s of the run (and its
spread after the first minute), the runtime's RSS with the default tables (build/unicycle.h5) and
with the LAUV depth tables, in fresh processes, and the import time of asmpc.online (median of 5
fresh processes).

    python benchmarks/bench_onboard.py --minutes 10                   # the full run (10 min wall)
    python benchmarks/bench_onboard.py --minutes 1 --stress 1         # a short one
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _busy():
    while True:
        pass


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


FOOTPRINT = """
import os, sys, time
from asmpc.online import load_tables, Controller, DepthController
t = load_tables(sys.argv[1]); c = Controller(t)
z = [0.0] * len(t.state_names)
c.step(z, (5.0, 5.0, 0.0))
if "depth" in (t.channels or {}):
    DepthController(t).step((5.0, 0.0, 0.0, 0.0), 8.0)
with open("/proc/self/statm") as f:
    print(int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20)
"""

IMPORT = "import time; t = time.perf_counter(); import asmpc.online; print(time.perf_counter() - t)"


def footprint(path: str) -> float:
    out = subprocess.run([sys.executable, "-c", FOOTPRINT, path], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def import_time(n: int = 5) -> dict:
    ts = [float(subprocess.run([sys.executable, "-c", IMPORT], capture_output=True, text=True, check=True).stdout)
          for _ in range(n)]
    return {"median_ms": statistics.median(ts) * 1e3, "min_ms": min(ts) * 1e3, "max_ms": max(ts) * 1e3, "runs": n}


def run(args) -> dict:
    from asmpc.online import Controller, DepthController, load_tables
    from asmpc.onboard import DuneAdapter, FixedRateLoop
    from asmpc.onboard.synth import AutopilotVehicle

    tables = load_tables(args.tables)
    has_depth = "depth" in (tables.channels or {})
    ticks = int(round(args.minutes * 60 * args.rate))
    loop = FixedRateLoop(Controller(tables), DepthController(tables) if has_depth else None, rate_hz=args.rate,
                         history=ticks + 10)
    ad = DuneAdapter(tables, depth=has_depth)
    v = AutopilotVehicle(u=1.2, depth=5.0)
    square = [(40.0, 0.0), (40.0, 40.0), (0.0, 40.0), (0.0, 0.0)]
    wp = 0
    depth = 10.0
    loop.set_target(ad.target_from_ned(*square[wp]), depth_m=depth)
    dt = 1.0 / args.rate
    rss = []
    reached = 0
    stress = [mp.Process(target=_busy, daemon=True) for _ in range(args.stress)]
    for p in stress:
        p.start()
    time.sleep(0.5 if args.stress else 0.0)
    if args.realtime:                # the loop only (the stress processes stay ordinary)
        from asmpc.onboard import set_realtime
        try:
            set_realtime(args.realtime)
        except (OSError, ValueError) as e:   # not root / no CAP_SYS_NICE: measured at ordinary priority
            print(f"bench_onboard: --realtime {args.realtime} refused ({e}); ordinary priority", file=sys.stderr)
            args.realtime = 0
    start = time.monotonic()
    try:
        for k in range(ticks):
            t = k * dt
            if not args.fast:
                wait = start + t - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
            s, ds = ad.state_from(v.state())
            loop.feed(t, s, ds)
            cmd = loop.tick(t)
            v.follow(ad.messages(cmd, loop.target_depth), dt)
            if math.hypot(v.north - square[wp][0], v.east - square[wp][1]) < 5.0:
                wp = (wp + 1) % len(square)
                reached += 1
                loop.set_target(ad.target_from_ned(*square[wp]), depth_m=loop.target_depth)
            if k % int(60 * args.rate) == 0 and k:
                loop.set_target(loop.target, depth_m=5.0 if loop.target_depth > 10 else 15.0)
            if k % int(10 * args.rate) == 0:
                rss.append((round(t, 1), round(rss_mb(), 2)))
    finally:
        for p in stress:
            p.terminate()
        for p in stress:
            p.join()
    wall = time.monotonic() - start
    rss.append((round(ticks * dt, 1), round(rss_mb(), 2)))
    tm = loop.timing(args.budget_us)
    after = [r for t, r in rss if t >= 60.0] or [r for _, r in rss]
    return {"tables": args.tables, "rate_hz": args.rate, "sim_s": ticks * dt, "wall_s": round(wall, 1),
            "stress_processes": args.stress, "cpus": os.cpu_count(), "realtime": not args.fast,
            "sched_fifo_priority": args.realtime or None,
            "waypoints_reached": reached, "budget_us": args.budget_us, "timing": tm,
            "rss_mb": rss, "rss_spread_after_60s_mb": round(max(after) - min(after), 2),
            "loadavg": os.getloadavg()}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tables", default=str(ROOT / "build" / "lauv_depth.h5"))
    ap.add_argument("--default-tables", default=str(ROOT / "build" / "unicycle.h5"),
                    help="the tables whose runtime footprint is reported as the default's")
    ap.add_argument("--minutes", type=float, default=10.0, help="simulated minutes (default 10)")
    ap.add_argument("--rate", type=float, default=10.0)
    ap.add_argument("--stress", type=int, default=os.cpu_count() or 1, help="busy-loop processes (default: cores)")
    ap.add_argument("--budget-us", type=float, default=2000.0)
    ap.add_argument("--fast", action="store_true", help="do not sleep between ticks")
    ap.add_argument("--realtime", type=int, default=0, metavar="PRIO",
                    help="run the loop under SCHED_FIFO at this priority (1-99; Linux, root or CAP_SYS_NICE), "
                         "after the stress processes start (default 0: ordinary scheduling)")
    ap.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = ap.parse_args()
    res = run(args)
    res["footprint_mb"] = {Path(p).name: round(footprint(p), 1) for p in (args.default_tables, args.tables)
                           if Path(p).exists()}
    res["import_asmpc_online"] = import_time()
    tm = res["timing"]
    print(f"bench_onboard: {res['sim_s']:.0f} s simulated at {res['rate_hz']:g} Hz in {res['wall_s']:.0f} s wall, "
          f"{res['stress_processes']} busy processes on {res['cpus']} cores, {res['waypoints_reached']} waypoints")
    for name in ("step_us", "horizontal_us", "depth_us"):
        s = tm.get(name)
        if s:
            print(f"  {name[:-3]:>10} wall us: p50 {s['p50']:7.0f}  p99 {s['p99']:7.0f}  p99.9 {s['p99.9']:7.0f}  "
                  f"max {s['max']:7.0f}  ({s['n']} steps)")
    print(f"  steps over {res['budget_us']:g} us: {tm['over_budget']} of {tm['steps']}; loop deadline "
          f"({tm['deadline_us'] / 1e3:g} ms) missed {tm['missed']}; statuses {tm['statuses']}")
    r = [x for _, x in res["rss_mb"]]
    print(f"  RSS MB over the run: first {r[0]:.1f}, last {r[-1]:.1f}, min {min(r):.1f}, max {max(r):.1f}; "
          f"spread after 60 s {res['rss_spread_after_60s_mb']:.2f} MB")
    print(f"  runtime RSS (fresh process, tables loaded, one step): {res['footprint_mb']}")
    it = res["import_asmpc_online"]
    print(f"  import asmpc.online: median {it['median_ms']:.0f} ms (min {it['min_ms']:.0f}, max {it['max_ms']:.0f}, "
          f"{it['runs']} fresh processes); load average {res['loadavg']}")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
