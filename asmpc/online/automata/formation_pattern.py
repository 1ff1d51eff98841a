"""Fig. 6.9(c), the formation-pattern automaton: which pattern a formation flies (thesis §6.5).

The figure (places A–E)::

    A Begin --Start Survey--> B (Tx data: the survey, in the wide pattern)
    B --Thin Passage / Obstacle in range--> C (the line)
    C --Obstacle Overcome--> D (Wide Passage: back to the wide pattern, the triangle)
    D --EOT--> E End (Mission accomplished)

Here, as data on the engine (:mod:`asmpc.online.automaton`)::

    begin --start_survey (manual)--> triangle                      A -> B
    triangle --thin_passage--> to_line --line_formed--> line         B -> C
    line --obstacle_overcome--> to_triangle --triangle_formed--> triangle   C -> D -> B
    triangle --end_of_track--> end (final)                          D/B -> E

The figure draws a switch as one edge; a formation cannot change its pattern in an instant, so
each of its two switches is a place of its own here (``to_line``, ``to_triangle``) in which the
slots move from one pattern to the other over ``switch_s`` (their reset stamps the start; the
slots are :func:`asmpc.formation.patterns.blended_slots` of the place and the time in it). The
figure's D ("Wide Passage") is ``to_triangle``; when its switch is done the formation is in
the triangle again (B), where the next thin passage or the end of track is waited for.

Guards (:class:`PatternContext`, filled by the caller each tick; distances along the track):

* ``thin_passage``: a passage is ahead, its entry within ``switch_distance_m`` of the front of
  the formation (and the front not past its exit), narrower than the triangle needs
  (``gap_width_m < triangle_width_m``) but wide enough for the line (``>= line_width_m``);
  a gap the triangle fits through keeps the triangle; one the line does not fit is not a
  "thin passage" either (the vehicles' own obstacle avoidance is left with it);
* ``line_formed`` / ``triangle_formed``: ``switch_s`` has passed since the switch began;
* ``obstacle_overcome``: every vehicle (as this vehicle believes it: its own estimate, its
  neighbours' predicted positions) is more than ``clear_m`` past the passage's exit;
* ``end_of_track``: the front has reached the end of the track.

Every vehicle runs its own copy (the thesis's decentralised scheme): the first two guards read
only the shared plan (the track, the map and the clock), so all copies switch at the same
instant without a message; ``obstacle_overcome`` reads the neighbours' positions as the comms
deliver them. Standard library only; predicates never raise on NaN (a NaN compares false).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from asmpc.online.automaton import Automaton, Place, Transition

BEGIN = "begin"
TRIANGLE = "triangle"
TO_LINE = "to_line"
LINE = "line"
TO_TRIANGLE = "to_triangle"
END = "end"

#: the pattern each place flies: (from, to) while switching
PATTERN_OF = {BEGIN: ("triangle", "triangle"), TRIANGLE: ("triangle", "triangle"), TO_LINE: ("triangle", "line"),
              LINE: ("line", "line"), TO_TRIANGLE: ("line", "triangle"), END: ("triangle", "triangle")}


@dataclass
class PatternContext:
    """What the guards read; lengths [m] along the track, times [s].

    - ``t_s``: mission time; ``front_along_m``: where the formation's front (the leader's slot,
      the reference) is along the track; ``track_length_m``: where the track ends.
    - ``gap_entry_along_m``, ``gap_exit_along_m``, ``gap_width_m``: the next passage (inf/inf/inf
      when none is ahead): where it begins and ends along the track, and its free width (edge to
      edge of the obstacles across the track).
    - ``triangle_width_m``, ``line_width_m``: the free width each pattern needs (its lateral span
      plus, on each side, the vehicle radius and the controller's obstacle margin).
    - ``switch_distance_m``: switch to the line when the passage entry is this close to the front
      (at least the distance covered while switching, plus the triangle's length).
    - ``vehicles_along_m``: every vehicle's position along the track as this vehicle believes it.
    - ``clear_m``: past the exit by more than this, a vehicle has overcome the passage.
    - ``switch_s``: how long a switch of pattern takes; ``switch_started_s``: when the present
      one began (set by the switch edges' resets).
    """

    t_s: float = 0.0
    front_along_m: float = 0.0
    track_length_m: float = math.inf
    gap_entry_along_m: float = math.inf
    gap_exit_along_m: float = math.inf
    gap_width_m: float = math.inf
    triangle_width_m: float = 0.0
    line_width_m: float = 0.0
    switch_distance_m: float = 0.0
    vehicles_along_m: tuple = field(default_factory=tuple)
    clear_m: float = 1.0
    switch_s: float = 8.0
    switch_started_s: float = math.nan


# -- guards -----------------------------------------------------------------------------------------

def passage_ahead(c: PatternContext) -> bool:
    """The next passage's entry is within ``switch_distance_m`` of the front, and the front is not past its exit."""
    return c.gap_entry_along_m - c.front_along_m <= c.switch_distance_m and c.front_along_m < c.gap_exit_along_m


def thin_passage(c: PatternContext) -> bool:
    """Fig. 6.9(c) "Thin Passage / Obstacle in range": a passage ahead that the triangle does not
    fit through and the line does."""
    return passage_ahead(c) and c.line_width_m <= c.gap_width_m < c.triangle_width_m


def switch_done(c: PatternContext) -> bool:
    """``switch_s`` has passed since the present switch began."""
    return c.t_s - c.switch_started_s >= c.switch_s


def obstacle_overcome(c: PatternContext) -> bool:
    """Fig. 6.9(c) "Obstacle Overcome": every vehicle more than ``clear_m`` past the passage's exit."""
    v = tuple(c.vehicles_along_m)
    line = c.gap_exit_along_m + c.clear_m
    return bool(v) and all(x > line for x in v)        # all(): a NaN position is not past (min() is not NaN-safe)


def end_of_track(c: PatternContext) -> bool:
    """Fig. 6.9(c) "EOT": the front has reached the end of the track."""
    return c.front_along_m >= c.track_length_m


def start_switch(c: PatternContext) -> None:
    """Reset of the switch edges: the switch of pattern begins now."""
    c.switch_started_s = c.t_s


PLACES = (
    Place(BEGIN, label="A: Begin"),
    Place(TRIANGLE, label="B: Tx data (the survey, wide pattern: triangle)"),
    Place(TO_LINE, label="C, entering: triangle -> line (the slots move over switch_s)"),
    Place(LINE, label="C: line formation"),
    Place(TO_TRIANGLE, label="D: Wide Passage (line -> triangle, the slots move over switch_s)"),
    Place(END, final=True, label="E: End (Mission accomplished)"),
)

TRANSITIONS = (
    Transition(BEGIN, TRIANGLE, "start_survey", external=True, label="Start Survey"),
    Transition(TRIANGLE, END, "end_of_track", guard=end_of_track, label="EOT"),
    Transition(TRIANGLE, TO_LINE, "thin_passage", guard=thin_passage, reset=start_switch,
               label="Thin Passage / Obstacle in range"),
    Transition(TO_LINE, LINE, "line_formed", guard=switch_done, label="(not drawn: the line is formed)"),
    Transition(LINE, TO_TRIANGLE, "obstacle_overcome", guard=obstacle_overcome, reset=start_switch,
               label="Obstacle Overcome"),
    Transition(TO_TRIANGLE, TRIANGLE, "triangle_formed", guard=switch_done,
               label="(Wide Passage: the triangle is formed)"),
)

FORMATION_PATTERN = Automaton("formation pattern (Fig. 6.9c)", PLACES, TRANSITIONS, initial=BEGIN)
