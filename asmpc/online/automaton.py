"""A small hybrid-automaton engine (SPEC §8): places, guarded transitions, resets, a log.

    H = (Q, X, f, U, Init, Dom, E, Inv, G, R)

Q are the :class:`Place` s (each may name the tables — cloud and V — that the controller
uses there, i.e. its own f, U and cost), E the :class:`Transition` s, each with an event
name, a guard G (``guard(ctx) -> bool``) and a reset R (``reset(ctx) -> None``, may change
the context); Inv(q) is the place's ``invariant(ctx) -> bool``. The continuous part X is not
held here: the guards read a plain context object (see :mod:`asmpc.online.automata.context`)
that the caller fills from the vehicle, the sensor and the controller.

Two kinds of transition:

* *guarded* (``external=False``): taken by :meth:`Runner.evaluate` when its guard holds;
* *external* (``external=True``): taken only when its event is given to :meth:`Runner.fire`
  — by the operator (the figures' "(Manual)" edges) or by another automaton (the events of
  the obstacle manager drive the supervisor); its guard, if any, must hold too.

Semantics (deterministic): from the current place the transitions are tried in declaration
order and the first enabled one is taken — at most one per call. A guard, reset or invariant
that raises does not propagate: a raising guard counts as false, a raising invariant as
violated, a raising reset leaves the transition taken; each is recorded in
:attr:`Runner.faults`. A place whose invariant is false after :meth:`Runner.evaluate` took
nothing is recorded too, once per visit (``Runner.state.invariant_ok`` is then False). Only :class:`Automaton`
construction raises (``ValueError``), so an automaton that builds never raises at run time.

Standard library only (the runtime's dependency rule: numpy + stdlib).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, NamedTuple, Optional, Sequence

#: a guard or invariant: ctx -> bool; a reset: ctx -> None
Predicate = Callable[[Any], bool]
Reset = Callable[[Any], None]


@dataclass(frozen=True)
class Place:
    """One discrete mode q ∈ Q.

    ``tables``: the name of the tables (cloud + V) the controller uses in this place, None =
    the mission's default tables. ``invariant``: Inv(q), ctx -> bool, None = always true.
    ``final``: a mission outcome (the run stops there; external edges such as a manual reset
    may still leave it). ``label``: the place's caption in the thesis figure."""

    name: str
    tables: Optional[str] = None
    invariant: Optional[Predicate] = None
    final: bool = False
    label: str = ""


@dataclass(frozen=True)
class Transition:
    """One edge e ∈ E: ``source`` -> ``target`` on ``event``. ``guard`` G(e): ctx -> bool,
    None = always true. ``reset`` R(e): ctx -> None, run when the edge is taken, None = none.
    ``external``: taken only by :meth:`Runner.fire` (manual or another automaton's event),
    never by :meth:`Runner.evaluate`. ``label``: the edge's caption in the thesis figure."""

    source: str
    target: str
    event: str
    guard: Optional[Predicate] = None
    reset: Optional[Reset] = None
    external: bool = False
    label: str = ""


class LogEntry(NamedTuple):
    """One transition taken: time [s], source place, target place, event."""

    t_s: float
    source: str
    target: str
    event: str


class Fault(NamedTuple):
    """Something that went wrong inside a guard, reset or invariant, caught: time [s], the
    place, the event (or ``"invariant"``), what (``"guard"``, ``"reset"``, ``"invariant"``),
    and a message."""

    t_s: float
    place: str
    event: str
    what: str
    message: str


class Automaton:
    """An immutable, validated automaton: ``places``, ``transitions`` (declaration order is
    priority order) and the ``initial`` place name. Raises ``ValueError`` on an empty or
    duplicate place name, an unknown initial/source/target place, an empty event name, a
    guard/reset/invariant that is not callable, or a place not reachable from ``initial``."""

    def __init__(self, name: str, places: Sequence[Place], transitions: Sequence[Transition], initial: str):
        self.name = str(name)
        self.places: tuple[Place, ...] = tuple(places)
        self.transitions: tuple[Transition, ...] = tuple(transitions)
        self.initial = initial
        self._by_name: dict[str, Place] = {}
        for p in self.places:
            if not isinstance(p, Place):
                raise ValueError(f"automaton {self.name!r}: {p!r} is not a Place")
            if not isinstance(p.name, str) or not p.name:
                raise ValueError(f"automaton {self.name!r}: a place needs a non-empty name, got {p.name!r}")
            if p.name in self._by_name:
                raise ValueError(f"automaton {self.name!r}: duplicate place name {p.name!r}")
            if p.invariant is not None and not callable(p.invariant):
                raise ValueError(f"automaton {self.name!r}: place {p.name!r}: invariant is not callable")
            self._by_name[p.name] = p
        if not self.places:
            raise ValueError(f"automaton {self.name!r}: no places")
        if initial not in self._by_name:
            raise ValueError(f"automaton {self.name!r}: initial place {initial!r} is not one of its places "
                             f"{sorted(self._by_name)}")
        self._out: dict[str, tuple[Transition, ...]] = {}
        for i, tr in enumerate(self.transitions):
            if not isinstance(tr, Transition):
                raise ValueError(f"automaton {self.name!r}: transition #{i} {tr!r} is not a Transition")
            for end in ("source", "target"):
                if getattr(tr, end) not in self._by_name:
                    raise ValueError(f"automaton {self.name!r}: transition #{i} ({tr.source!r} -> {tr.target!r} "
                                     f"on {tr.event!r}): unknown {end} place {getattr(tr, end)!r}")
            if not isinstance(tr.event, str) or not tr.event:
                raise ValueError(f"automaton {self.name!r}: transition #{i} ({tr.source!r} -> {tr.target!r}) "
                                 f"needs a non-empty event name")
            for part in ("guard", "reset"):
                fn = getattr(tr, part)
                if fn is not None and not callable(fn):
                    raise ValueError(f"automaton {self.name!r}: transition #{i} ({tr.source!r} -> {tr.target!r} "
                                     f"on {tr.event!r}): {part} is not callable")
        for p in self.places:
            self._out[p.name] = tuple(tr for tr in self.transitions if tr.source == p.name)
        seen, todo = {initial}, [initial]
        while todo:
            for tr in self._out[todo.pop()]:
                if tr.target not in seen:
                    seen.add(tr.target)
                    todo.append(tr.target)
        lost = [p.name for p in self.places if p.name not in seen]
        if lost:
            raise ValueError(f"automaton {self.name!r}: place(s) {lost} unreachable from the initial place "
                             f"{initial!r}")

    def place(self, name: str) -> Place:
        """The place called ``name`` (KeyError if none)."""
        return self._by_name[name]

    def outgoing(self, name: str) -> tuple[Transition, ...]:
        """The transitions leaving place ``name``, in declaration (priority) order."""
        return self._out[name]

    @property
    def place_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.places)

    @property
    def events(self) -> tuple[str, ...]:
        """The event names, each once, in declaration order."""
        return tuple(dict.fromkeys(tr.event for tr in self.transitions))

    def runner(self) -> "Runner":
        """A fresh :class:`Runner` in the initial place."""
        return Runner(self)


@dataclass(frozen=True)
class AutomatonState:
    """Where a runner is: the place, when it was entered [s], and whether the place's
    invariant held at the last check."""

    place: str
    since_s: float
    invariant_ok: bool = True


def _time(t) -> float:
    try:
        return float(t)
    except Exception:  # noqa: BLE001 - never raise at run time
        return math.nan


def _message(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


@dataclass
class Runner:
    """The run-time state of one :class:`Automaton`: the current place, the transition log
    (:class:`LogEntry` s) and the caught faults (:class:`Fault` s). Never raises."""

    automaton: Automaton
    t0_s: float = 0.0
    state: AutomatonState = field(init=False)
    log: list = field(init=False, default_factory=list)
    faults: list = field(init=False, default_factory=list)

    def __post_init__(self):
        self.state = AutomatonState(self.automaton.initial, _time(self.t0_s))

    @property
    def place(self) -> str:
        """The current place's name."""
        return self.state.place

    @property
    def current(self) -> Place:
        return self.automaton.place(self.state.place)

    @property
    def final(self) -> bool:
        """Whether the current place is a final one (a mission outcome)."""
        return self.current.final

    def places_visited(self) -> list[str]:
        """The initial place and then the target of every logged transition."""
        return [self.automaton.initial] + [e.target for e in self.log]

    def time_in_place(self, t) -> float:
        """Seconds since the current place was entered."""
        return _time(t) - self.state.since_s

    # -- the two ways to move -------------------------------------------------------------------

    def evaluate(self, ctx, t) -> Optional[Transition]:
        """Take the first enabled guarded transition out of the current place (declaration
        order), if any, and return it; then check the (new) place's invariant."""
        t = _time(t)
        taken = None
        for tr in self.automaton.outgoing(self.state.place):
            if not tr.external and self._enabled(tr, ctx, t):
                taken = tr
                break
        if taken is not None:
            self._take(taken, ctx, t)
        self._check_invariant(ctx, t)
        return taken

    def fire(self, event: str, ctx, t) -> Optional[Transition]:
        """Give the automaton ``event`` (manual, or another automaton's): take the first
        transition out of the current place with that event whose guard holds (external or
        not), and return it; None if there is none (the event is ignored here)."""
        t = _time(t)
        for tr in self.automaton.outgoing(self.state.place):
            if tr.event == event and self._enabled(tr, ctx, t):
                self._take(tr, ctx, t)
                self._check_invariant(ctx, t)
                return tr
        return None

    # -- internals -------------------------------------------------------------------------------

    def _enabled(self, tr: Transition, ctx, t: float) -> bool:
        if tr.guard is None:
            return True
        try:
            return bool(tr.guard(ctx))
        except Exception as exc:  # noqa: BLE001 - a raising guard counts as false
            self.faults.append(Fault(t, tr.source, tr.event, "guard", _message(exc)))
            return False

    def _take(self, tr: Transition, ctx, t: float) -> None:
        if tr.reset is not None:
            try:
                tr.reset(ctx)
            except Exception as exc:  # noqa: BLE001 - the edge is still taken
                self.faults.append(Fault(t, tr.source, tr.event, "reset", _message(exc)))
        self.log.append(LogEntry(t, tr.source, tr.target, tr.event))
        self.state = AutomatonState(tr.target, t)

    def _check_invariant(self, ctx, t: float) -> None:
        """Check Inv(current place); a violation is recorded once per visit (when it starts)."""
        inv = self.current.invariant
        ok, why = True, ""
        if inv is not None:
            try:
                ok = bool(inv(ctx))
                why = "invariant violated"
            except Exception as exc:  # noqa: BLE001 - a raising invariant counts as violated
                ok, why = False, _message(exc)
        if not ok and self.state.invariant_ok:
            self.faults.append(Fault(t, self.state.place, "invariant", "invariant", why))
        if ok != self.state.invariant_ok:
            self.state = AutomatonState(self.state.place, self.state.since_s, ok)
