"""Range-sensor sweeps processed in their own process, off the control loop (issue 11's budget).

Why a process, not a thread: processing one sweep (clustering the returns into contours, circle
fits, crossover candidates; :meth:`ObstacleManager.sweep`) takes 0.7–1.5 ms of Python and numpy
on this project's reference machine, once per sweep period T_rd. Done in the control loop, a
decision that coincides with a sweep misses a 2 ms budget. A thread does not help: under
CPython's GIL the sweep's Python code and the step's run one at a time whatever their OS
priorities, so the step still waits. A process of its own runs the sweep on another core, or
(on one core) is preempted by a control process at SCHED_FIFO (:func:`asmpc.onboard.set_realtime`).

The split of :class:`~asmpc.online.obstacle_manager.ObstacleManager`'s state:

* the **sensor side** (this module's child process) owns a manager that takes every sweep: the
  contour map, the shapes, the circles and chains, the candidates and their clocks;
* the **control side** owns a manager that never sweeps: it :func:`adopt` s the newest
  :func:`sweep_snapshot` of the sensor side (a dict of the attributes a sweep writes, less the
  contour map and its memory) at the start of a tick, and keeps what only it writes (the
  automaton's place, the read-contour clock, the detection latch, the chosen crossover point and
  the V cache: :data:`CONTROL_SIDE`). Its ``context`` and ``crossover_target`` then answer as one
  manager that did both (tests/test_sweep_process.py replays whole missions both ways).

The cost on the control side is one ``recv`` (unpickling the snapshot: tens of µs) per sweep;
the sweep's result arrives one processing time after the sweep (up to a tick later than in the
single-process simulation, where it is used at once).

Failure handling (never raises in the loop): a sweep that raises in the child is reported back
(:attr:`SweepProcess.errors`, its message) and the control side keeps the previous snapshot;
a dead child makes :attr:`SweepProcess.alive` False. Either way :meth:`SweepProcess.age_s`
grows: a caller must treat a snapshot older than a few T_rd as "the sensor is blind" (abort the
mission or hold), as it would a sensor that stopped. numpy + the standard library only.
"""

from __future__ import annotations

import multiprocessing as mp
import time
import traceback
from typing import Optional

#: ObstacleManager attributes written outside ``sweep`` (by ``context`` and ``crossover_target``):
#: the control side's own, never taken from a snapshot
CONTROL_SIDE = frozenset({"config", "_place", "_read_since", "_detected", "chosen", "choices", "_v_cache"})
#: attributes only the sweeping side needs (the contour map and the candidates' memory): not sent
SENSOR_ONLY = frozenset({"map", "_memory"})


def sweep_snapshot(manager) -> dict:
    """What a sweep wrote into ``manager`` (every attribute but :data:`CONTROL_SIDE` and
    :data:`SENSOR_ONLY`): references, so a sweep's later reassignments do not change it."""
    return {k: v for k, v in vars(manager).items() if k not in CONTROL_SIDE and k not in SENSOR_ONLY}


def adopt(manager, snap: dict) -> None:
    """Make the control-side ``manager`` see the sensor side's state ``snap`` (its own
    :data:`CONTROL_SIDE` attributes are kept)."""
    for k, v in snap.items():
        if k not in CONTROL_SIDE:
            setattr(manager, k, v)


def _serve(conn, config) -> None:
    """The child: a manager that takes every sweep sent and answers each with its snapshot."""
    from asmpc.online.obstacle_manager import ObstacleManager
    manager = ObstacleManager(config)
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        returns, pose, t = msg
        w0 = time.perf_counter()
        try:
            manager.sweep(returns, pose, t)
            reply = ("ok", float(t), (time.perf_counter() - w0) * 1e6, sweep_snapshot(manager))
        except Exception as e:                 # reported to the control side, never fatal here
            reply = ("error", float(t), (time.perf_counter() - w0) * 1e6,
                     f"{type(e).__name__}: {e}\n{traceback.format_exc(limit=3)}")
        try:
            conn.send(reply)
        except (EOFError, OSError, BrokenPipeError):
            return


class SweepProcess:
    """A child process that owns the sensor side of an obstacle manager (module docstring).

    ``config``: the :class:`~asmpc.online.obstacle_manager.ManagerConfig`. ``start_method``:
    multiprocessing's ("spawn" by default: the child imports numpy and asmpc.online only, and
    is safe whatever threads the parent runs). Set up once; :meth:`submit` from the sensor
    driver's thread, :meth:`latest` from the control thread."""

    def __init__(self, config, start_method: str = "spawn"):
        ctx = mp.get_context(start_method)
        self._conn, child = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(target=_serve, args=(child, config), daemon=True, name="asmpc-sweeps")
        self._proc.start()
        child.close()
        self.errors: list = []            # (t_s, message) of sweeps that raised in the child
        self.sweep_us: list = []          # the child's processing time of each sweep [µs]
        self.last_t: Optional[float] = None
        self._last_wall: Optional[float] = None

    @property
    def alive(self) -> bool:
        return self._proc.is_alive()

    def submit(self, returns, pose, t: float) -> bool:
        """Send one sweep (its returns, the pose (x, y, ψ) it was taken from, its time [s]).
        False (and nothing sent) if the child is gone."""
        try:
            self._conn.send((list(returns), tuple(float(v) for v in pose[:3]), float(t)))
            return True
        except (EOFError, OSError, BrokenPipeError, ValueError):
            return False

    def latest(self, timeout_s: float = 0.0) -> Optional[dict]:
        """The newest snapshot the child has sent since the last call, or None (nothing new, or
        the child is gone). Waits up to ``timeout_s`` [s] for the first one (0: never waits)."""
        snap = None
        try:
            wait = timeout_s
            while self._conn.poll(wait):
                kind, t, us, body = self._conn.recv()
                self.sweep_us.append(us)
                if kind == "ok":
                    snap, self.last_t, self._last_wall = body, t, time.monotonic()
                else:
                    self.errors.append((t, body))
                wait = 0.0
        except (EOFError, OSError):
            pass
        return snap

    def wait(self, timeout_s: float) -> bool:
        """Block up to ``timeout_s`` [s] until the child has sent something (a replay or a
        bench that must stay in step with simulated time; the control loop never waits)."""
        try:
            return bool(self._conn.poll(timeout_s))
        except (EOFError, OSError):
            return False

    def age_s(self) -> float:
        """Wall seconds since the last good snapshot arrived (inf before the first)."""
        return float("inf") if self._last_wall is None else time.monotonic() - self._last_wall

    def close(self, timeout_s: float = 2.0) -> None:
        """Stop the child (it finishes the sweep in hand)."""
        try:
            self._conn.send(None)
        except (EOFError, OSError, BrokenPipeError):
            pass
        self._proc.join(timeout_s)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout_s)
        self._conn.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
