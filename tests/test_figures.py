"""Figures render headless, with the expected pixel size and the plan's own data.

Plans here are built from known answers (the double integrator's bang-bang
profile) so the figure code is tested independently of the planners.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image

from comparisons import figures, plotting
from formulations import load_scenario, parse_scenario
from formulations.oracle import Oracle
from formulations.plan import Plan, PlanStatus, Segment

DPI = 40  # low resolution keeps the tests fast; sizes are figsize * dpi


def _bang_bang(scenario_name: str = "double_integrator", n: int = 41) -> Plan:
    """Double integrator, u = +-a with a = 2 m/s^2: b = 2 a xi, then 2 a (L - xi)."""
    sc = load_scenario(scenario_name)
    a = 2.0
    xi = np.linspace(0.0, sc.length, n)
    speed = np.sqrt(2.0 * a * np.minimum(xi, sc.length - xi))
    segments = [Segment("AF", 0.0, 0.5, "both"), Segment("DB", 0.5, 1.0, "both")]
    return Plan(sc, "test", PlanStatus.SUCCESS, xi, speed, ["both"] * (n - 1), segments=segments)


def _png_size(fig, path) -> tuple[int, int]:
    figures._save(fig, path)
    assert path.stat().st_size > 0
    with Image.open(path) as im:
        return im.size


def _expected(fig) -> tuple[int, int]:
    w, h = fig.get_size_inches()
    return int(round(w * fig.dpi)), int(round(h * fig.dpi))


def test_phase_plane_plots_exactly_the_plan_samples(tmp_path):
    plan = _bang_bang()
    fig = figures.figure_phase_plane(plan, Oracle(plan.scenario), dpi=DPI)
    ax = fig.axes[0]
    lines = [ln for ln in ax.get_lines() if ln.get_gid() == "plan"]
    assert len(lines) == 1
    np.testing.assert_array_equal(lines[0].get_xdata(), plan.xi)
    np.testing.assert_array_equal(lines[0].get_ydata(), plan.speed)
    # The MVC of the double integrator is the speed cap s_max^2 = 9 (u is
    # independent of b), so the plotted max speed is s_max = 3 m/s everywhere.
    mvc = [ln for ln in ax.get_lines() if ln.get_gid() == "mvc"][0]
    np.testing.assert_allclose(mvc.get_ydata(), 3.0, rtol=1e-9)
    assert _png_size(fig, tmp_path / "phase.png") == _expected(fig) == (9 * DPI, int(4.2 * DPI))


def test_chatter_interval_drawn_in_both_stance_colours():
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import to_hex
    from matplotlib.figure import Figure

    sc = load_scenario("gap_hop")
    xi = np.linspace(0.0, sc.length, 5)
    plan = Plan(sc, "test", PlanStatus.SUCCESS, xi, np.full(5, 1.0),
                ["start", "bridge|end", "bridge|end", "end"])
    fig = Figure()
    FigureCanvasAgg(fig)
    ax = plotting.plot_plan_phase(fig.add_subplot(), plan, legend=False)
    colors = plotting.stance_colors(sc)
    chatter = [ln for ln in ax.get_lines() if ln.get_gapcolor() is not None]
    assert len(chatter) == 1
    assert to_hex(chatter[0].get_color()) == colors["bridge"]
    assert to_hex(chatter[0].get_gapcolor()) == colors["end"]
    np.testing.assert_array_equal(chatter[0].get_xdata(), xi[1:4])


def test_frames_render_with_times_in_titles(tmp_path):
    plan = _bang_bang()
    times = [0.25, 1.0]
    fig = figures.figure_frames(plan, times, dpi=DPI)
    titles = [ax.get_title() for ax in fig.axes]
    assert titles[0].startswith("t = 0.250 s") and titles[1].startswith("t = 1.000 s")
    assert _png_size(fig, tmp_path / "frames.png") == _expected(fig)


def test_animation_has_one_frame_per_time(tmp_path):
    plan = _bang_bang()
    times = np.linspace(0.0, plan.duration, 4)
    written = figures.write_animation(plan, times, tmp_path / "motion.gif", dpi=20)
    assert written[0].stat().st_size > 0
    with Image.open(written[0]) as im:
        assert im.n_frames == len(times)


def test_algorithm_figures_draw_the_automatons_own_runs(tmp_path):
    """Figs. 3-6 come from plan.extras["trace"], the automaton's exploration."""
    from automaton import plan_automaton

    sc = load_scenario("complex")
    plan = plan_automaton(sc)
    ill = figures.illustration_from_plan(plan)
    states = [r.state for r in ill.runs]
    # complex: AF from rest, FF on the cap, SA to a critical point, DB back,
    # ..., and the final DB from the end (scenario description).
    assert states[0] == "AF" and "FF" in states and "SA" in states
    assert ill.runs[-1].state == "DB"
    assert any(r.note == "critical point" for r in ill.runs if r.state == "SA")
    assert any(r.note == "final DB from the end" for r in ill.runs)
    # The splice after the first critical point discards part of a forward run.
    assert any(math.isfinite(r.cut_at) for r in ill.runs if r.state in ("AF", "FF"))
    # The final profile is the plan itself.
    np.testing.assert_array_equal(ill.final_xi, plan.xi)
    np.testing.assert_array_equal(ill.final_speed, plan.speed)
    figs = figures.figures_algorithm(ill, Oracle(sc), dpi=DPI)
    assert set(figs) == {name for _, name, _ in figures.ILLUSTRATION_STEPS}
    for name, fig in figs.items():
        assert _png_size(fig, tmp_path / f"{name}.png") == _expected(fig)


def test_trace_of_the_known_trapezoid():
    # double_integrator_capped: AF to the cap, FF along it, DB from the end;
    # the runs are the plan's own pieces, so the final time is the known 1.5 s.
    from automaton import plan_automaton

    plan = plan_automaton(load_scenario("double_integrator_capped"))
    ill = figures.illustration_from_plan(plan)
    assert [r.state for r in ill.runs] == ["AF", "FF", "DB"]
    # 1e-6: the automaton's duration accuracy on this known answer.
    assert figures._duration(ill) == pytest.approx(1.5, rel=1e-6)


def test_comparison_figures_render(tmp_path):
    ref = _bang_bang(n=201)
    coarse = _bang_bang(n=11)
    coarse.method = "socp"
    coarse.speed = coarse.speed * 0.95
    fig = figures.figure_speed_profiles({"double_integrator": (ref, [coarse])}, dpi=DPI)
    assert _png_size(fig, tmp_path / "profiles.png") == _expected(fig)
    rows = [{"scenario": "double_integrator", "method": m, "grid": n, "gap": 1.0 / n,
             "solve_time": 1e-3 * n} for m in ("socp", "toppra") for n in (10, 20, 40)]
    for draw in (plotting.plot_gap_vs_grid, plotting.plot_work_precision):
        fig = figures.figure_rows(draw, rows, "test", dpi=DPI)
        ax = fig.axes[0]
        assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
        assert len(ax.get_lines()) == 2
        assert _png_size(fig, tmp_path / f"{draw.__name__}.png") == _expected(fig)


_SCENARIO_3D = """
name = "box_push_3d"
mass = 10.0
gravity = [0.0, 0.0, -9.81]
max_speed = 2.0
[path]
points = [[0.0, 0.0, 0.5], [1.0, 0.0, 0.5]]
[[contacts]]
name = "left"
position = [0.5, 0.3, 0.0]
normal = [0.0, 0.0, 1.0]
friction = 0.8
max_force = 400.0
[[contacts]]
name = "right"
position = [0.5, -0.3, 0.0]
normal = [0.0, 0.0, 1.0]
friction = 0.8
max_force = 400.0
[[stances]]
name = "both"
contacts = ["left", "right"]
"""


def test_3d_scenario_renders_in_3d(tmp_path):
    sc = parse_scenario(_SCENARIO_3D)
    xi = np.linspace(0.0, sc.length, 11)
    plan = Plan(sc, "test", PlanStatus.SUCCESS, xi, 0.1 + np.zeros(11), ["both"] * 10)
    fig = figures.figure_3d(plan, times=[0.0, 0.5 * plan.duration], dpi=DPI)
    assert fig.axes[0].name == "3d"
    assert _png_size(fig, tmp_path / "scene3d.png") == _expected(fig)


def test_command_writes_every_figure_of_one_scenario(tmp_path, capsys, monkeypatch):
    from comparisons.cli import main

    monkeypatch.setattr(figures, "ANIMATION_FRAMES", 3)  # keep the GIF cheap
    monkeypatch.setattr(figures, "OPTIMIZE_FIGURE_ITERATIONS", 1)  # and the optimisation
    assert main(["figures", "--scenario", "lipm", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out.split()
    expected = ["phase_lipm.png", "frames_lipm.png", "lipm.gif", "optimized_lipm.png"] + [
        f"{name}_lipm.png" for _, name, _ in figures.ILLUSTRATION_STEPS]
    for name in expected:
        assert str(tmp_path / name) in printed, name
        assert (tmp_path / name).stat().st_size > 0
    with Image.open(tmp_path / "phase_lipm.png") as im:
        assert im.size == (9 * figures.DPI, int(4.2 * figures.DPI))
    with Image.open(tmp_path / "lipm.gif") as im:
        assert im.n_frames == 3


def test_harness_csv_rows_feed_the_comparison_figures(tmp_path):
    import csv

    from comparisons.harness import CSV_COLUMNS

    path = tmp_path / "comparison.csv"
    rows = [
        {"scenario": "s", "method": "automaton", "grid": "", "gap_rel": "0", "solve_time": "0.01"},
        {"scenario": "s", "method": "socp", "backend": "cvxpy", "schedule": "auto", "grid": "50",
         "gap_rel": "2e-3", "solve_time": "0.02", "status": "success"},
        {"scenario": "s", "method": "socp", "backend": "cvxpy", "schedule": "auto", "grid": "100",
         "gap_rel": "-1e-4", "solve_time": "0.04", "status": "success"},
        {"scenario": "s", "method": "mi", "backend": "scip", "grid": "50", "switch_cost": "0.1",
         "gap_rel": "", "solve_time": "3", "status": "time_limit"},
    ]
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=CSV_COLUMNS, extrasaction="raise")
        writer.writeheader()
        writer.writerows(rows)
    got = figures.read_comparison_csv(path)
    assert [r["series"] for r in got] == ["socp/cvxpy/auto", "socp/cvxpy/auto", "mi/scip/λ=0.1"]
    assert [r["grid"] for r in got[:2]] == [50.0, 100.0]
    assert got[1]["gap"] == -1e-4 and np.isnan(got[2]["gap"])
    fig = figures.figure_rows(plotting.plot_gap_vs_grid, got, "gap", dpi=DPI)
    # One line for the socp series plus its hollow (negative-gap) overlay; the
    # MI row has no gap and draws nothing.
    assert len(fig.axes[0].get_lines()) == 2
