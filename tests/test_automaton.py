"""The hybrid-automaton engine and the thesis automata (Figs. 6.3, 6.4, 6.6; SPEC §8)."""

from dataclasses import dataclass

import pytest

from asmpc.online.automata import (COLLISION_AVOIDANCE_MANAGER, MAIN, OUTCOMES, SUPERVISOR, HybridSystem,
                                   MissionContext)
from asmpc.online.automata import context as rule
from asmpc.online.automaton import Automaton, LogEntry, Place, Transition


@dataclass
class Ctx:
    x: float = 0.0
    go: bool = False


def _toy(**kw):
    places = [Place("a"), Place("b", tables="b_tables"), Place("c", final=True)]
    transitions = [Transition("a", "b", "first", guard=lambda c: c.x > 1),
                   Transition("a", "c", "second", guard=lambda c: c.x > 0),
                   Transition("b", "c", "go", external=True),
                   Transition("c", "a", "reset", external=True)]
    return Automaton("toy", kw.get("places", places), kw.get("transitions", transitions), kw.get("initial", "a"))


# -- engine semantics ---------------------------------------------------------------------------------

def test_first_enabled_transition_in_declaration_order_wins():
    r = _toy().runner()
    assert r.evaluate(Ctx(x=0.0), 0.0) is None and r.place == "a"
    tr = r.evaluate(Ctx(x=2.0), 1.0)              # both guards hold: the first declared is taken
    assert (tr.event, r.place) == ("first", "b")
    assert r.log == [LogEntry(1.0, "a", "b", "first")]
    assert r.current.tables == "b_tables"


def test_at_most_one_transition_per_evaluate_and_external_edges_need_fire():
    r = _toy().runner()
    r.evaluate(Ctx(x=2.0), 0.0)
    assert r.evaluate(Ctx(x=2.0), 1.0) is None    # b -> c is external: evaluate never takes it
    assert r.fire("nope", Ctx(), 2.0) is None and r.place == "b"
    assert r.fire("go", Ctx(), 3.0).target == "c" and r.final
    assert r.fire("reset", Ctx(), 4.0) is not None and r.place == "a"
    assert r.places_visited() == ["a", "b", "c", "a"]
    assert [e.t_s for e in r.log] == [0.0, 3.0, 4.0]
    assert r.state.since_s == 4.0 and r.time_in_place(6.5) == 2.5


def test_fire_respects_guards():
    a = Automaton("g", [Place("a"), Place("b")], [Transition("a", "b", "e", guard=lambda c: c.go, external=True)], "a")
    r = a.runner()
    assert r.fire("e", Ctx(go=False), 0.0) is None
    assert r.fire("e", Ctx(go=True), 1.0) is not None and r.place == "b"


def test_raising_guard_counts_as_false_and_is_logged():
    def boom(c):
        raise RuntimeError("sensor gone")
    a = Automaton("r", [Place("a"), Place("b"), Place("c")],
                  [Transition("a", "b", "bad", guard=boom), Transition("a", "c", "good", guard=lambda c: True)], "a")
    r = a.runner()
    assert r.evaluate(Ctx(), 0.5).event == "good"
    assert len(r.faults) == 1
    f = r.faults[0]
    assert (f.t_s, f.place, f.event, f.what) == (0.5, "a", "bad", "guard") and "sensor gone" in f.message


def test_raising_reset_still_takes_the_edge_and_reset_runs_before_entry():
    seen = []

    def reset(c):
        seen.append(c.x)
        c.x = 0.0

    def bad_reset(c):
        raise ValueError("x")
    a = Automaton("r", [Place("a"), Place("b")],
                  [Transition("a", "b", "e", guard=lambda c: c.x > 0, reset=reset),
                   Transition("b", "a", "f", reset=bad_reset)], "a")
    r, c = a.runner(), Ctx(x=3.0)
    r.evaluate(c, 0.0)
    assert seen == [3.0] and c.x == 0.0 and r.place == "b"
    r.evaluate(c, 1.0)
    assert r.place == "a" and r.faults[-1].what == "reset"


def test_invariants_are_checked_and_violations_recorded_once_per_visit():
    a = Automaton("i", [Place("a", invariant=lambda c: c.x < 5), Place("b")],
                  [Transition("a", "b", "e", guard=lambda c: c.go)], "a")
    r = a.runner()
    r.evaluate(Ctx(x=1.0), 0.0)
    assert r.state.invariant_ok and not r.faults
    r.evaluate(Ctx(x=9.0), 1.0)
    r.evaluate(Ctx(x=9.0), 2.0)
    assert not r.state.invariant_ok and [f.what for f in r.faults] == ["invariant"]
    r.evaluate(Ctx(x=9.0, go=True), 3.0)          # the edge out is still taken
    assert r.place == "b" and r.state.invariant_ok


def test_runner_never_raises_on_odd_time_or_context():
    r = _toy().runner()
    assert r.evaluate(None, "not a time") is None         # guard raises on None.x -> false, logged
    assert r.faults and r.place == "a"


@pytest.mark.parametrize("kw, match", [
    ({"places": [Place("a"), Place("a")]}, "duplicate place name 'a'"),
    ({"places": [Place("")]}, "non-empty name"),
    ({"places": []}, "no places"),
    ({"initial": "zz"}, "initial place 'zz'"),
    ({"transitions": [Transition("a", "q", "e")]}, "unknown target place 'q'"),
    ({"transitions": [Transition("q", "a", "e")]}, "unknown source place 'q'"),
    ({"transitions": [Transition("a", "b", "")]}, "non-empty event name"),
    ({"transitions": [Transition("a", "b", "e", guard=3)]}, "guard is not callable"),
    ({"transitions": [Transition("a", "b", "e"), Transition("b", "a", "f")]}, r"\['c'\] unreachable"),
])
def test_validation_errors(kw, match):
    with pytest.raises(ValueError, match=match):
        _toy(**kw)


# -- the thesis automata -----------------------------------------------------------------------------

def test_figure_automata_places_and_events():
    assert MAIN.place_names == ("beginning", "active", "destination_reached", "mission_failed", "mission_aborted",
                                "end")
    assert set(OUTCOMES) == {p.name for p in MAIN.places if p.final}
    assert SUPERVISOR.place_names == ("normal_mpc", "explore", "collision_avoidance", "abort_mission")
    assert COLLISION_AVOIDANCE_MANAGER.place_names == ("no_obstacle_in_range", "read_contour", "update_contour",
                                                       "failed")
    # every event the manager emits is one the supervisor listens to
    assert set(COLLISION_AVOIDANCE_MANAGER.events) <= set(SUPERVISOR.events)
    for a in (MAIN, SUPERVISOR, COLLISION_AVOIDANCE_MANAGER):
        assert all(p.label for p in a.places)


def test_rules_are_strict():
    c = MissionContext(T_rd_s=5.0, delta_s=2.0)
    c.time_in_range_s = 15.0
    assert not rule.in_range(c)
    c.time_in_range_s = 15.01
    assert rule.in_range(c)
    c.time_clear_s = 15.0
    assert not rule.overcome(c)
    c.time_clear_s = 15.5
    assert rule.overcome(c)
    c.contour_time_s = 6.0
    assert not rule.contour_too_slow(c)
    c.contour_time_s = 6.1
    assert rule.contour_too_slow(c)
    c.time_in_range_s = float("nan")
    assert not rule.in_range(c)


class Script:
    """Drives a HybridSystem through scripted contexts, one tick per decision period."""

    def __init__(self, dt=1.0, **ctx):
        self.sys = HybridSystem()
        self.ctx = MissionContext(**ctx)
        self.dt = dt
        assert self.sys.start(self.ctx, 0.0)

    def run(self, seconds, **fields):
        for k, v in fields.items():
            setattr(self.ctx, k, v)
        for _ in range(int(round(seconds / self.dt))):
            self.ctx.t_s += self.dt
            self.sys.tick(self.ctx)
        return self

    def seeing(self, seconds, **fields):
        """An obstacle in view for ``seconds``: time_in_range grows, time_clear is 0."""
        for k, v in fields.items():
            setattr(self.ctx, k, v)
        for _ in range(int(round(seconds / self.dt))):
            self.ctx.t_s += self.dt
            self.ctx.time_in_range_s += self.dt
            self.ctx.time_clear_s = 0.0
            if self.sys.obstacles.place == "read_contour":
                self.ctx.contour_time_s += self.dt
            self.sys.tick(self.ctx)
        return self

    def clear(self, seconds):
        for _ in range(int(round(seconds / self.dt))):
            self.ctx.t_s += self.dt
            self.ctx.time_in_range_s = 0.0
            self.ctx.time_clear_s += self.dt
            self.sys.tick(self.ctx)
        return self


def test_scripted_obstacle_crossing_reaches_destination():
    s = Script()
    s.run(5.0)
    assert s.sys.mode == "normal_mpc"
    s.seeing(15.0)                                    # exactly 3 T_rd: not yet in range
    assert s.sys.mode == "normal_mpc"
    s.seeing(1.0)
    assert s.sys.mode == "explore" and s.sys.obstacles.place == "read_contour"
    s.seeing(3.0, contour_detected=True, crossover_points=4)
    assert s.sys.mode == "collision_avoidance" and s.sys.obstacles.place == "update_contour"
    s.seeing(10.0)
    s.clear(15.0)                                     # exactly 3 T_rd clear: not yet overcome
    assert s.sys.mode == "collision_avoidance"
    s.clear(1.0)
    assert s.sys.mode == "normal_mpc" and s.sys.obstacles.place == "no_obstacle_in_range"
    s.run(3.0, target_reached=True)
    assert s.sys.final_mode == "destination_reached"
    assert s.sys.places("supervisor") == ["normal_mpc", "explore", "collision_avoidance", "normal_mpc"]
    assert s.sys.places("obstacles") == ["no_obstacle_in_range", "read_contour", "update_contour",
                                         "no_obstacle_in_range"]
    assert s.sys.places("main") == ["beginning", "active", "destination_reached"]
    log = [(e.automaton, e.target) for e in s.sys.transitions]
    assert log == [("main", "active"), ("obstacles", "read_contour"), ("supervisor", "explore"),
                   ("obstacles", "update_contour"), ("supervisor", "collision_avoidance"),
                   ("obstacles", "no_obstacle_in_range"), ("supervisor", "normal_mpc"),
                   ("main", "destination_reached")]
    assert [e.t_s for e in s.sys.transitions if e.automaton == "supervisor"] == [21.0, 22.0, 50.0]
    assert s.sys.end(s.ctx) and s.sys.main.place == "end" and s.sys.final_mode == "destination_reached"


def test_no_crossover_points_aborts_the_mission():
    s = Script().seeing(16.0)
    assert s.sys.mode == "explore"
    s.seeing(2.0, contour_detected=True, crossover_points=0)
    assert s.sys.final_mode == "mission_aborted"
    assert s.sys.places("supervisor") == ["normal_mpc", "explore", "abort_mission"]
    assert s.sys.places("obstacles") == ["no_obstacle_in_range", "read_contour", "failed"]
    n = len(s.sys.transitions)
    s.seeing(5.0, target_reached=True)                # the outcome is final: nothing moves any more
    assert len(s.sys.transitions) == n and s.sys.final_mode == "mission_aborted"


def test_contour_too_slow_aborts_after_3_delta():
    s = Script(delta_s=2.0).seeing(16.0)
    assert s.sys.obstacles.place == "read_contour"
    s.seeing(6.0)                                     # contour_time_s = 6 = 3Δ: not yet
    assert s.sys.mode == "explore"
    s.seeing(1.0)
    assert s.sys.final_mode == "mission_aborted"
    assert [e.event for e in s.sys.transitions if e.automaton == "supervisor"] == ["obstacle_in_range",
                                                                                    "obstacle_management_error"]
    assert s.sys.transitions[-1][1:] == ("main", "active", "mission_aborted", "mission_aborted")


def test_no_feasible_trajectory_in_collision_avoidance_aborts():
    s = Script().seeing(16.0).seeing(1.0, contour_detected=True, crossover_points=2)
    assert s.sys.mode == "collision_avoidance"
    s.seeing(1.0, feasible=False)
    assert s.sys.final_mode == "mission_aborted"
    assert s.sys.supervisor.log[-1].event == "no_feasible_trajectory"


def test_collision_fails_the_mission_and_wins_over_reaching_the_target():
    s = Script().run(2.0, collided=True, target_reached=True)
    assert s.sys.final_mode == "mission_failed"
    t = Script(time_limit_s=10.0).run(11.0)
    assert t.sys.final_mode == "mission_failed" and t.sys.main.log[-1].t_s == 11.0


def test_nothing_moves_before_mission_start():
    sys_ = HybridSystem()
    ctx = MissionContext(time_in_range_s=100.0, target_reached=True)
    sys_.tick(ctx, 1.0)
    assert sys_.transitions == [] and sys_.final_mode is None


def test_manual_resets_of_the_figures():
    r = COLLISION_AVOIDANCE_MANAGER.runner()
    c = MissionContext(time_in_range_s=20.0, contour_time_s=7.0)
    r.evaluate(c, 0.0)
    r.evaluate(c, 1.0)
    assert r.place == "failed"
    assert r.fire("reset", c, 2.0) and r.place == "no_obstacle_in_range"
    s = SUPERVISOR.runner()
    s.fire("obstacle_in_range", c, 0.0)
    s.fire("obstacle_management_error", c, 1.0)
    assert s.place == "abort_mission" and s.fire("reset", c, 2.0) and s.place == "normal_mpc"


def test_the_hybrid_modules_pull_in_no_heavy_module():
    import subprocess
    import sys
    heavy = ("jax", "jaxlib", "scipy", "osqp", "click", "casadi", "matplotlib", "tqdm")
    code = ("import sys, asmpc.online.automaton, asmpc.online.automata, asmpc.online.passage; "
            f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({heavy!r})))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
