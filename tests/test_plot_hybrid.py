"""Issue 11: ``--plot`` of a hybrid run (asmpc/report/plot.py): the trajectory coloured by the
supervisor mode, the operating area, sensor-cone snapshots, contours, masked shapes, crossover
points and a mode timeline strip naming the final mode; the plain plot when ``result.hybrid``
is None."""

from __future__ import annotations

import copy
import dataclasses

import pytest

from tests.conftest import EXAMPLES

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def flown(default_build, default_config):
    """examples/fig6_12_b.toml flown on the default tables: (result, tables, scenario)."""
    from asmpc.config import load_scenario_config
    from asmpc.online import Controller, load_tables
    from asmpc.sim import run_mission
    tables = load_tables(default_build.path)
    sc = load_scenario_config(EXAMPLES / "fig6_12_b.toml")
    res = run_mission(Controller(tables), default_config.model, default_config.cost, sc)
    assert res.hybrid is not None
    return res, tables, sc


@pytest.fixture
def figures(monkeypatch):
    """The figures plot_mission closes, kept open for inspection."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    kept, close = [], plt.close

    def keep(fig=None):
        kept.append(fig)
    monkeypatch.setattr(plt, "close", keep)
    yield kept
    for f in kept:
        close(f)


def _texts(fig) -> list:
    return [t.get_text() for a in fig.axes for t in a.texts] + [a.get_title() for a in fig.axes]


def test_hybrid_plot_draws_modes_cones_contours_and_crossovers(flown, figures, tmp_path):
    from matplotlib.patches import Rectangle, Wedge

    from asmpc.report.plot import MAX_WEDGES, MODE_COLOURS, plot_mission
    res, tables, sc = flown
    h = res.hybrid
    png = tmp_path / "hybrid.png"
    plot_mission(png, res, tables, sc)
    data = png.read_bytes()
    assert data[:8] == PNG and len(data) > 10_000
    fig = figures[-1]
    traj = fig.axes[0]
    # one more axis than the plain figure: the mode strip, last, naming the final mode
    assert len(fig.axes) == 1 + len([c for c in res.log if c.endswith("_cmd")]) + 1
    assert any(f"final mode: {h['final_mode']}" in t for t in _texts(fig))
    assert h["final_mode"] in traj.get_title()
    # the trajectory in the colour of each supervisor mode it went through
    labels = traj.get_legend_handles_labels()[1]
    modes = {e["mode"] for e in h["mode_timeline"]}
    assert {"normal_mpc", "explore", "collision_avoidance"} <= modes
    for m in modes:
        assert f"trajectory: {m}" in labels
    assert "trajectory" not in labels
    line_colours = {ln.get_label(): ln.get_color() for ln in traj.get_lines()}
    assert line_colours["trajectory: collision_avoidance"] == MODE_COLOURS["collision_avoidance"]
    # a handful of sensor cones, not one per sweep
    wedges = [p for p in traj.patches if isinstance(p, Wedge)]
    assert 1 <= len(wedges) <= MAX_WEDGES + len(h["mode_timeline"]) < len(h["sweeps"])
    assert any(isinstance(p, Rectangle) and p.get_linestyle() == "--" for p in traj.patches)   # area_m
    assert "operating area" in labels and "contours (end)" in labels and "crossover point chosen" in labels
    assert "masked circle" in labels or "masked chain" in labels
    assert any(t.get_text().startswith(f"t={h['crossovers'][0]['t_s']:.1f} s") for t in traj.texts)
    # the wedges (8 m) do not widen the view far past the area and the path
    x0, x1, y0, y1 = sc.area
    assert traj.get_xlim()[1] < x1 + 3 and traj.get_ylim()[0] > y0 - 3
    # one legend, outside the data
    assert traj.get_legend() is not None


def test_hybrid_dict_with_empty_lists(flown, figures, tmp_path):
    from matplotlib.patches import Wedge

    from asmpc.report.plot import plot_mission
    res, tables, sc = flown
    h = copy.deepcopy(res.hybrid)
    for k in ("sweeps", "crossovers", "contours", "shapes", "sensed_circles", "transitions"):
        h[k] = []
    png = tmp_path / "empty.png"
    plot_mission(png, dataclasses.replace(res, hybrid=h), tables, sc)
    assert png.read_bytes()[:8] == PNG
    assert not [p for p in figures[-1].axes[0].patches if isinstance(p, Wedge)]
    # nothing at all: no timeline, no sensor, no final mode
    bare = {"final_mode": None, "mode_timeline": [], "sweeps": [], "crossovers": []}
    png2 = tmp_path / "bare.png"
    plot_mission(png2, dataclasses.replace(res, hybrid=bare), tables, dataclasses.replace(sc, area=None))
    assert png2.read_bytes()[:8] == PNG
    assert any("final mode: n/a" in t for t in _texts(figures[-1]))


def test_an_abort_at_the_end_is_shown(flown, figures, tmp_path):
    """A mode entered at the last instant (Abort Mission) still shows as a bar with its name."""
    from asmpc.report.plot import plot_mission
    res, tables, sc = flown
    h = copy.deepcopy(res.hybrid)
    h["mode_timeline"].append({"t_s": float(res.sim_time_s), "mode": "abort_mission"})
    h["final_mode"] = "mission_aborted"
    png = tmp_path / "abort.png"
    plot_mission(png, dataclasses.replace(res, hybrid=h), tables, sc)
    assert png.read_bytes()[:8] == PNG
    strip = figures[-1].axes[-1]
    assert any("abort mission" in t.get_text() for t in strip.texts)
    assert any("final mode: mission_aborted" in t.get_text() for t in strip.texts)


def test_without_hybrid_the_plot_is_the_plain_one(flown, figures, tmp_path):
    from matplotlib.patches import Wedge

    from asmpc.report.plot import plot_mission
    res, tables, sc = flown
    plain = dataclasses.replace(res, hybrid=None)
    png = tmp_path / "plain.png"
    plot_mission(png, plain, tables, sc)
    assert png.read_bytes()[:8] == PNG
    fig = figures[-1]
    assert len(fig.axes) == 1 + len([c for c in res.log if c.endswith("_cmd")])
    traj = fig.axes[0]
    labels = traj.get_legend_handles_labels()[1]
    assert "trajectory" in labels and not any(lb.startswith("trajectory: ") for lb in labels)
    assert not [p for p in traj.patches if isinstance(p, Wedge)]
    assert not any("final mode" in t for t in _texts(fig))
