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
* the **control side** owns a manager that never sweeps: it :func:`adopt` s the newest snapshot
  of the sensor side (:class:`SensorSide`: the attributes its sweeps write, less the contour map
  and its memory) when it arrives, between ticks, and keeps what only it writes (the automaton's place,
  the read-contour clock, the detection latch, the chosen crossover point, the V cache). Its ``context`` and ``crossover_target`` then answer as one
  manager that did both (tests/test_sweep_process.py replays whole missions both ways).

The cost on the control side is one ``recv`` (unpickling the snapshot) and the preparation of
its new contours on the controller: 0.2-0.9 ms per sweep in the loop (bench_hybrid), once per
T_rd. It is not a tick's work: the control loop polls the connection between ticks and adopts a
snapshot when it arrives (:func:`adopt`; a snapshot that arrives when the next tick is due
sooner than that is adopted right after that tick's decision), so the decisions keep the
budget. The sweep's result arrives one processing time after the sweep (up to a tick later than
in the single-process simulation, where it is used at once).

Failure handling (never raises in the loop): a sweep that raises in the child is reported back
(:attr:`SweepProcess.errors`, its message) and the control side keeps the previous snapshot;
a dead child makes :attr:`SweepProcess.alive` False. Either way :meth:`SweepProcess.age_s`
grows: a caller must treat a snapshot older than a few T_rd as "the sensor is blind" (abort the
mission or hold), as it would a sensor that stopped. numpy + the standard library only.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import traceback
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Optional

#: attributes only the sweeping side needs (the contour map and the candidates' memory): not sent
SENSOR_ONLY = frozenset({"map", "_memory"})


def _fingerprint(v):
    """Identity, and the length of a container (an in-place append changes it)."""
    try:
        return id(v), len(v) if isinstance(v, (list, dict, set)) else None
    except TypeError:
        return id(v), None


class SensorSide:
    """The manager that takes every sweep, and the attributes its sweeps have written: what a
    snapshot carries. Found by watching, not listed: an attribute is the sensor side's once a
    ``sweep`` has reassigned it (or grown it in place), so what ``context`` and
    ``crossover_target`` alone write (the control side's: the automaton's place, the reading
    clock, the latch, the chosen point, the V cache, whatever the manager adds later) is never
    sent, and the control side keeps its own."""

    def __init__(self, config):
        from asmpc.online.obstacle_manager import ObstacleManager
        self.manager = ObstacleManager(config)
        self.written: set = set()

    def sweep(self, returns, pose, t) -> dict:
        """Process one sweep; its snapshot (the written attributes, by reference)."""
        m = self.manager
        before = {k: _fingerprint(v) for k, v in vars(m).items()}
        m.sweep(returns, pose, t)
        for k, v in vars(m).items():
            if k not in SENSOR_ONLY and before.get(k) != _fingerprint(v):
                self.written.add(k)
        return {k: getattr(m, k) for k in self.written}


def adopt(manager, snap: dict, prepare=()) -> None:
    """Make the control-side ``manager`` see the sensor side's state ``snap`` (a
    :meth:`SensorSide.sweep` snapshot; the manager's own other attributes are kept), and prepare
    its contours on each controller of ``prepare`` (:meth:`Controller.prepare_contours`), so that
    the next step does not compute their shapes. Call it when the snapshot arrives, between
    ticks (module docstring), not at a tick."""
    for k, v in snap.items():
        setattr(manager, k, v)
    prepare_contours(manager, prepare)


def prepare_contours(manager, controllers) -> None:
    """The ``manager``'s contour polylines prepared on each of ``controllers``
    (:meth:`Controller.prepare_contours`): what a sweep's arrival does, between ticks."""
    polys = getattr(manager, "polylines", None)
    if polys:
        polys = list(polys)
        for c in controllers:
            c.prepare_contours(polys)


def _serve(conn, config) -> None:
    """The child: a manager that takes every sweep sent and answers each with its snapshot."""
    side = SensorSide(config)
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
            snap = side.sweep(returns, pose, t)
            reply = ("ok", float(t), (time.perf_counter() - w0) * 1e6, snap)
        except Exception as e:                 # reported to the control side, never fatal here
            reply = ("error", float(t), (time.perf_counter() - w0) * 1e6,
                     f"{type(e).__name__}: {e}\n{traceback.format_exc(limit=3)}")
        try:
            conn.send(reply)
        except (EOFError, OSError, BrokenPipeError):
            return


def _child_main(fd: int) -> None:
    """Entry point of the child interpreter: the socket ``fd``, the config as its first message."""
    conn = Connection(fd)
    try:
        config = conn.recv()
    except (EOFError, OSError):
        return
    _serve(conn, config)


class SweepProcess:
    """A child process that owns the sensor side of an obstacle manager (module docstring).

    ``config``: the :class:`~asmpc.online.obstacle_manager.ManagerConfig`. The child is a fresh
    interpreter (``python -c``, importing numpy and asmpc.online only) joined by a socket pair:
    not a fork (safe whatever threads the parent runs) and not multiprocessing's "spawn", which
    re-runs the caller's main script and so needs an ``if __name__ == "__main__"`` guard in it.
    Set up once; :meth:`submit` from the sensor driver's thread, :meth:`latest` from the
    control thread."""

    def __init__(self, config):
        parent, child = socket.socketpair()
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[2])          # this asmpc, whatever the cwd
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        code = f"from asmpc.onboard.sweeps import _child_main; _child_main({child.fileno()})"
        self._proc = subprocess.Popen([sys.executable, "-c", code], pass_fds=(child.fileno(),), env=env,
                                      stdin=subprocess.DEVNULL, close_fds=True)
        child.close()
        self._conn = Connection(parent.detach())
        self._conn.send(config)
        self.errors: list = []            # (t_s, message) of sweeps that raised in the child
        self.sweep_us: list = []          # the child's processing time of each sweep [µs]
        self.last_t: Optional[float] = None
        self._last_wall: Optional[float] = None

    @property
    def alive(self) -> bool:
        return self._proc.poll() is None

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
        """Stop the child (it finishes the sweep in hand); idempotent."""
        try:
            self._conn.send(None)
        except (EOFError, OSError, BrokenPipeError, ValueError):
            pass
        try:
            self._proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait(timeout_s)
        self._conn.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
