"""dT/dtheta of the fixed-schedule SOCP and the path optimiser (formulations.sensitivity,
comparisons.optimize, ``mctopp optimize``).

Cross-checks of the envelope gradient: central differences of the SOCP's own value,
the other backend's multipliers (Clarabel vs IPOPT), known answers (the double
integrator) and central differences of the automaton's T on the same fixed schedule.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import mctopp
from automaton import plan_automaton
from comparisons.cli import main
from formulations import builtin_names, load_scenario, parse_scenario
from formulations.discretize import as_grid
from formulations.plan import PlanStatus
from formulations.schedules import make_schedule
from formulations.sensitivity import (
    NormalisedSchedule,
    moved_scenario,
    rederived_scenario,
    restrict_to_schedule,
    socp_sensitivity,
    socp_value,
)
from formulations.terrain import first_collision

TWO_D = [n for n in builtin_names() if load_scenario(n).dim == 2]


def _schedule(sc, n):
    plan = plan_automaton(sc, verify=False) if len(sc.stances) > 1 else None
    return NormalisedSchedule.of(make_schedule(sc, "auto", as_grid(sc, n), plan=plan))


def _unit(v):
    return v / np.linalg.norm(v)


# -- the gradient ------------------------------------------------------------------
@pytest.mark.parametrize("name", ["hill_single", "gap_hop", "triskelion"])
def test_envelope_gradient_matches_central_differences_of_the_socp_value(name):
    """Directional derivatives along the gradient and along a seeded random direction.

    Step 1e-5 m: the SOCP value is accurate to ~1e-9 s, so the difference's noise is
    ~1e-4 s/m, and its truncation error (measured: 2.7e-3 |g| at 1e-3 m, 5e-4 |g| at
    1e-4 m on hill_single, whose T curves most) is below 1e-5 |g| there. Tolerance
    1e-3 |g| (measured worst: 7e-5 |g|, hill_single's random direction).
    """
    sc = load_scenario(name)
    ns = _schedule(sc, 100)
    sens = socp_sensitivity(sc, ns)
    assert sens.status is PlanStatus.SUCCESS
    g = sens.gradient
    theta = sc.path.points
    rng = np.random.default_rng(0)
    h = 1e-5
    for d in (_unit(g), _unit(rng.standard_normal(g.shape))):
        fd = (socp_value(sc, ns, theta + h * d) - socp_value(sc, ns, theta - h * d)) / (2 * h)
        assert abs(fd - np.sum(g * d)) <= 1e-3 * np.linalg.norm(g), (fd, np.sum(g * d))


@pytest.mark.parametrize("name", ["hill_single", "gap_hop"])
def test_clarabel_and_ipopt_multipliers_give_the_same_gradient(name):
    """Two solvers, two multiplier conventions (CVXPY's conic duals, CasADi's lam_g):
    same gradient to 1e-5 |g| (measured 3e-6 on hill_single, 2e-8 on gap_hop; both
    solve to ~1e-9)."""
    sc = load_scenario(name)
    ns = _schedule(sc, 100)
    a = socp_sensitivity(sc, ns, "cvxpy")
    b = socp_sensitivity(sc, ns, "casadi")
    assert abs(a.value - b.value) <= 1e-7 * a.value
    assert np.linalg.norm(a.gradient - b.gradient) <= 1e-5 * np.linalg.norm(a.gradient)


def test_double_integrator_known_gradient():
    """T = 2 sqrt(L / a) with a = 2 m/s^2: moving the last point along the line by dx
    changes L by dx, so dT/dx_N = 1 / sqrt(a L) = 0.70711 s/m and dT/dx_0 is its
    negative. The SOCP is exact here in T (to 1e-10); its multipliers are less accurate
    (the first and last intervals start from b = 0, the apex of c <= sqrt(b)): measured
    1.1e-6 relative, tolerance 1e-5. (Not double_integrator_capped: its profile reaches
    the cap exactly at a node, a degenerate vertex where T_N has a kink, see
    formulations.sensitivity.)"""
    sc = load_scenario("double_integrator")
    g = socp_sensitivity(sc, _schedule(sc, 100)).gradient
    expected = 1.0 / np.sqrt(2.0)
    np.testing.assert_allclose([g[0, 0], g[-1, 0]], [-expected, expected], rtol=1e-5)


@pytest.mark.parametrize("name, grids, richardson", [
    ("arc_single", (1600,), False),      # single stance, no MVC contact
    ("triskelion", (1600,), False),      # eleven stances, schedule fixed
    ("hill_single", (800, 1600), True),  # the plan touches the MVC: O(1/N), extrapolated
])
def test_gradient_matches_central_differences_of_the_automaton(name, grids, richardson):
    """The SOCP's envelope gradient against central differences of the automaton's T on
    the same fixed schedule (stances valid only on their scheduled runs, windows fixed
    in xi / L), along the unit gradient direction; relative 1e-3.

    FD step 1e-4 m: the automaton's T is smooth to ~1e-8 relative (rtol 1e-8), i.e.
    noise ~1e-4 s/m on T ~ 1.4 s, while the truncation error is ~2e-4 relative at
    1e-3 m (arc_single) and 1e-2 at 3e-3 m (hill_single, whose T bends sharply
    along its gradient). The SOCP gradient converges with the grid: measured against
    the FD, 2e-3 / 6e-4 / 9e-5 at N = 400 / 800 / 1600 on arc_single, 2e-4 at 1600
    on triskelion. On hill_single the plan touches the MVC at the crest, where the
    midpoint rule's error in T is O(1/N) (1.5e-3, 3.1e-4, 1.5e-4 at N = 200, 800,
    1600) and the gradient's too (5e-3 at 1600); the Richardson combination
    2 g(2N) - g(N) cancels that term (1.5e-4).
    """
    sc = load_scenario(name)
    plan = plan_automaton(sc, verify=False)
    grads = []
    for n in grids:
        sched = make_schedule(sc, "auto", as_grid(sc, n), plan=plan if len(sc.stances) > 1
                              else None)
        grads.append(socp_sensitivity(sc, NormalisedSchedule.of(sched)).gradient)
    g = 2.0 * grads[1] - grads[0] if richardson else grads[0]
    fixed = restrict_to_schedule(sc, sched)
    d = _unit(g)
    h = 1e-4

    def T(points):
        p = plan_automaton(moved_scenario(fixed, points), verify=False)
        assert p.status is PlanStatus.SUCCESS
        return p.duration

    fd = (T(sc.path.points + h * d) - T(sc.path.points - h * d)) / (2 * h)
    assert fd == pytest.approx(np.sum(g * d), rel=1e-3)


# -- the parametrised problem -------------------------------------------------------
def test_moved_scenario_keeps_windows_in_normalised_arc_length():
    sc = load_scenario("gap_hop")
    pts = sc.path.points.copy()
    pts[-1, 0] += 0.1
    moved = moved_scenario(sc, pts)
    ratio = moved.length / sc.length
    assert ratio > 1.0
    for a, b in zip(sc.stances, moved.stances, strict=True):
        np.testing.assert_allclose(np.array(b.valid), np.array(a.valid) * ratio, rtol=1e-12)
        assert [c.name for c in a.contacts] == [c.name for c in b.contacts]
    # the written source loads back to the same scenario
    again = rederived_scenario(moved, moved.path.points)
    np.testing.assert_allclose(again.path.points, pts)


def test_terrain_scenario_rederives_its_stances():
    sc = load_scenario("triskelion")
    pts = sc.path.points + np.array([0.0, 0.03])
    re = rederived_scenario(sc, pts)
    assert re.terrain is not None
    ends = sorted(v for st in re.stances for iv in st.valid for v in iv)
    moved_ends = sorted(v for st in moved_scenario(sc, pts).stances for iv in st.valid
                        for v in iv)
    assert ends != pytest.approx(moved_ends)  # the derivation moved the windows itself


# -- the optimiser ------------------------------------------------------------------
@pytest.mark.parametrize("name", TWO_D)
def test_optimize_lowers_the_automaton_duration_on_every_2d_builtin(name):
    """Two iterations on a 100-interval grid (every built-in improves within them);
    the result is judged by the automaton, whose plan passes Plan.check(); every
    point within max_shift of its start; a terrain body clear of the terrain."""
    sc = load_scenario(name)
    res = mctopp.optimize(sc, iterations=2, grid=100, max_shift=0.05, reschedule_every=2)
    assert res.plan_before.status is PlanStatus.SUCCESS
    assert res.plan_after.status is PlanStatus.SUCCESS
    assert res.duration_after < res.duration_before
    assert res.plan_after.check().passes(res.scenario)
    assert np.all(res.shift <= 0.05 + 1e-12)
    # the returned plan is the automaton's on the returned scenario
    again = plan_automaton(res.scenario, verify=False)
    assert again.duration == pytest.approx(res.duration_after, rel=1e-9)
    if sc.terrain is not None:
        model = sc.terrain
        assert first_collision(res.scenario.path, model.pieces, model.robot.body_radius) is None


STRAIGHT_DI = """
name = "straight_di"
mass = 10.0
gravity = [0.0, 0.0]
max_speed = 3.0
[path]
points = [[0.0, 0.0], [0.25, 0.0], [0.5, 0.0], [0.75, 0.0], [1.0, 0.0]]
[[contacts]]
name = "pusher"
position = [-1.0, 0.0]
normal = [1.0, 0.0]
friction = 0.0
max_force = 20.0
[[contacts]]
name = "puller"
position = [2.0, 0.0]
normal = [-1.0, 0.0]
friction = 0.0
max_force = 20.0
[[stances]]
name = "both"
contacts = ["pusher", "puller"]
"""


def test_straight_double_integrator_with_fixed_ends_does_not_move():
    """Already optimal: with the ends fixed the straight segment is the shortest path
    (T = 2 sqrt(L / a)), and moving an interior point along the line leaves the path
    unchanged, so the gradient's interior entries vanish (to the 1e-6 m geometric
    difference's rounding) and no step is taken."""
    sc = parse_scenario(STRAIGHT_DI)
    g = socp_sensitivity(sc, _schedule(sc, 100), fix_ends=True).gradient
    assert np.all(g[[0, -1]] == 0.0)
    assert np.max(np.abs(g)) <= 1e-6
    res = mctopp.optimize(sc, iterations=5, grid=100, fix_ends=True)
    np.testing.assert_array_equal(res.scenario.path.points, sc.path.points)
    assert res.duration_after == pytest.approx(np.sqrt(2.0), rel=1e-9)


def test_optimize_rejects_bad_options():
    with pytest.raises(mctopp.OptionError, match="max_shift"):
        mctopp.optimize("double_integrator", max_shift=0.0)
    with pytest.raises(mctopp.OptionError, match="iterations"):
        mctopp.optimize("double_integrator", iterations=0)


# -- the command --------------------------------------------------------------------
def test_cli_optimize_writes_a_loadable_scenario_and_a_report(tmp_path, capsys):
    out = tmp_path / "opt.toml"
    assert main(["optimize", "double_integrator_capped", "--iterations", "2", "--grid", "50",
                 "--out", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["duration_after"] < report["duration_before"]
    assert report["check_after"] is True
    assert "toml" not in report
    sc = load_scenario(str(out))
    # T = L / s + s / a with the ends moved in by up to 0.05 m each (L >= 0.9 m)
    assert sc.length == pytest.approx(report["length_after"])
    duration = plan_automaton(sc, verify=False).duration
    assert duration == pytest.approx(report["duration_after"], rel=1e-9)
    assert duration == pytest.approx(sc.length / 1.0 + 0.5, rel=1e-6)


def test_cli_optimize_toml_on_stdout_for_a_terrain_scenario(capsys):
    assert main(["optimize", "triskelion", "--iterations", "1", "--grid", "50",
                 "--fix-ends"]) == 0
    captured = capsys.readouterr()
    sc = parse_scenario(captured.out)
    assert sc.terrain is not None  # still a terrain scenario (stances derived on load)
    original = load_scenario("triskelion")
    np.testing.assert_array_equal(sc.path.points[[0, -1]], original.path.points[[0, -1]])
    assert "automaton T" in captured.err


@pytest.mark.parametrize("args", [["--max-shift", "-1"], ["--iterations", "0"],
                                  ["--max-shift", "nan"]])
def test_cli_optimize_bad_input_is_one_line_and_exit_2(args, capsys):
    assert main(["optimize", "double_integrator", *args]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1


def test_figure_path_optimization_draws_both_paths_and_profiles():
    from comparisons import figures

    res = mctopp.optimize("double_integrator_capped", iterations=2, grid=50)
    fig = figures.figure_path_optimization(res, dpi=40)
    gids = {ln.get_gid() for ax in fig.axes for ln in ax.get_lines()}
    assert {"path_before", "path_after", "profile_before", "profile_after",
            "history_socp"} <= gids
    after = next(ln for ax in fig.axes for ln in ax.get_lines()
                 if ln.get_gid() == "profile_after")
    np.testing.assert_allclose(after.get_ydata(), res.plan_after.speed)


def test_bench_optimize_report_table():
    """The results table of ``python -m comparisons.bench_optimize`` (structure only:
    one row per scenario and end condition, the change in percent, the check)."""
    from comparisons.bench_optimize import markdown

    rows = [{"scenario": "gap_hop", "fix_ends": False, "duration_before": 1.0,
             "duration_after": 0.9, "check_after": True, "iterations": 3,
             "accepted_steps": 2, "schedule_changes": 1, "max_point_shift": 0.05,
             "stop_reason": "iterations", "wall_s": 1.5}]
    text = markdown(rows, "python -m comparisons.bench_optimize")
    line = [ln for ln in text.splitlines() if ln.startswith("| gap_hop")][0]
    assert "| free |" in line and "-10.00%" in line and "| True |" in line
    assert "- command: `python -m comparisons.bench_optimize`" in text
