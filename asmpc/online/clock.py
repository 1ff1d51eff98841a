"""The clock the step's budget cuts run on: this thread's CPU time.

The budget bounds the step's own *work* (obstacles, points, detours). If the operating system
preempts the process, the step comes late whatever it does, and cutting work after the stall
would only make the decision worse (measured: on a machine loaded 3× over its cores, cuts
driven by wall time skipped detours and collided in 6 of 150 noisy corridor runs). So the
cuts compare this thread's CPU time with the budget, and the status compares the wall time:
a preempted step keeps its complete decision and still reports ``budget_exceeded``.
"""

from __future__ import annotations

import time


def _pick():
    try:
        time.thread_time_ns()
        return time.thread_time_ns
    except (AttributeError, OSError):      # a platform without a per-thread CPU clock
        return time.perf_counter_ns


#: ns of CPU time used by this thread (monotonic within a thread)
work_ns = _pick()
