"""The three thesis automata run together: main (Fig. 6.3) over the system supervisor
(Fig. 6.4) and the obstacle collision-avoidance manager (Fig. 6.6).

One :meth:`HybridSystem.tick` per decision, in this order (deterministic, never raises):

1. nothing unless the main automaton is in its active place (after :meth:`start`);
2. the obstacle manager evaluates its guards (at most one edge); the event of an edge it
   took is given to the supervisor (``fire``): this is how "Obs. in range", "Obs.
   Crossover points detected", "Obs. Overcome" and "Obs. M. S. Error" reach Fig. 6.4;
3. the supervisor evaluates its own guards (no feasible reach-set trajectory);
4. a supervisor in Abort mission gives the main automaton ``mission_aborted``; then the
   main automaton evaluates (failed mission, destination reached).

:attr:`HybridSystem.transitions` is the joint log, in the order the edges were taken:
(t_s, automaton, from, to, event).
"""

from __future__ import annotations

from typing import NamedTuple, Optional

from asmpc.online.automata import collision_avoidance, main, supervisor
from asmpc.online.automata.context import MissionContext
from asmpc.online.automaton import Automaton, Runner


class JointEntry(NamedTuple):
    """One edge taken by one of the automata: time [s], which automaton ("main",
    "supervisor", "obstacles"), source and target places, event."""

    t_s: float
    automaton: str
    source: str
    target: str
    event: str


class HybridSystem:
    """Runners for the three automata (defaults: the thesis's) and their joint log."""

    def __init__(self, main_automaton: Automaton = main.MAIN, supervisor_automaton: Automaton = supervisor.SUPERVISOR,
                 obstacle_automaton: Automaton = collision_avoidance.COLLISION_AVOIDANCE_MANAGER, t0_s: float = 0.0):
        self.main = Runner(main_automaton, t0_s)
        self.supervisor = Runner(supervisor_automaton, t0_s)
        self.obstacles = Runner(obstacle_automaton, t0_s)
        self.transitions: list[JointEntry] = []

    # -- operator events (the figures' "(Manual)" edges) ---------------------------------------------

    def start(self, ctx: MissionContext, t: Optional[float] = None) -> bool:
        """Mission Start (Manual). True if the main automaton left its beginning."""
        return self._fire(self.main, "main", "mission_start", ctx, t) is not None

    def end(self, ctx: MissionContext, t: Optional[float] = None) -> bool:
        """Outcome -> End (the run stops). True if the main automaton moved."""
        return self._fire(self.main, "main", "end", ctx, t) is not None

    # -- one decision ------------------------------------------------------------------------------

    def tick(self, ctx: MissionContext, t: Optional[float] = None) -> None:
        """Advance the automata for the context at time ``t`` (default ``ctx.t_s``) [s]."""
        t = ctx.t_s if t is None else t
        if self.main.place != main.ACTIVE:
            return
        tr = self._run(self.obstacles, "obstacles", self.obstacles.evaluate, ctx, t)
        if tr is not None:
            self._fire(self.supervisor, "supervisor", tr.event, ctx, t)
        self._run(self.supervisor, "supervisor", self.supervisor.evaluate, ctx, t)
        if self.supervisor.place == supervisor.ABORT_MISSION:
            self._fire(self.main, "main", "mission_aborted", ctx, t)
        self._run(self.main, "main", self.main.evaluate, ctx, t)

    # -- what a run reports --------------------------------------------------------------------------

    @property
    def mode(self) -> str:
        """The supervisor's place: the AS-MPC mode in force."""
        return self.supervisor.place

    @property
    def tables(self) -> Optional[str]:
        """The tables the supervisor's place binds (None = the mission's)."""
        return self.supervisor.current.tables

    @property
    def final_mode(self) -> Optional[str]:
        """The mission outcome (``destination_reached``, ``mission_aborted``, ``mission_failed``)
        once the main automaton has reached one, else None."""
        for e in reversed(self.main.log):
            if e.target in main.OUTCOMES:
                return e.target
        return None

    @property
    def finished(self) -> bool:
        return self.final_mode is not None

    def places(self, which: str) -> list[str]:
        """The places visited by ``which`` ("main", "supervisor" or "obstacles"), in order."""
        return {"main": self.main, "supervisor": self.supervisor, "obstacles": self.obstacles}[which].places_visited()

    # -- internals -------------------------------------------------------------------------------------

    def _record(self, runner: Runner, name: str, n_before: int) -> None:
        for e in runner.log[n_before:]:
            self.transitions.append(JointEntry(e.t_s, name, e.source, e.target, e.event))

    def _run(self, runner, name, method, ctx, t):
        n = len(runner.log)
        tr = method(ctx, t)
        self._record(runner, name, n)
        return tr

    def _fire(self, runner, name, event, ctx, t):
        t = ctx.t_s if t is None else t
        n = len(runner.log)
        tr = runner.fire(event, ctx, t)
        self._record(runner, name, n)
        return tr
