"""COPP adapter (formulations.copp_adapter): agreement with toppra, known answers, bounds.

Tolerances (reason):

==========================  ==================  ==========================================
check                       tolerance           why
==========================  ==================  ==========================================
copp vs toppra,             b: 0 .. N * 1e-8    the same rows and the same TOPP-RA maths;
at="interpolation",         T: 0 .. 1e-6 T      toppra lowers each forward step by its TINY
same schedule and grid                          (1e-8 m^2/s^2) so its b lags COPP's by up to
                                                N * 1e-8 on an accelerating stretch (measured
                                                5e-7 at N = 100, 2e-6 at N = 400); COPP's own
                                                LP tolerances are 1e-8; never the other sign
double integrators          1e-12 rel           both station rules reproduce the bang-bang
                                                profile exactly when its switch points are
                                                stations (L/2; capped: 0.25 and 0.75 m):
                                                N a multiple of 4
odd N, interpolation        ratio >= 3.5        L/2 between nodes: a second-order error
                                                (measured 3.9..4.0 per doubling)
automaton <= copp + tol     2 |T(N) - T(2N)|    the harness's first-order Richardson
                            + dA + 1e-6 T       error, the automaton's step-halving change,
                                                the solver margin
copp (midpoint) vs SOCP     b >= b_SOCP         exact: the SOCP's node profile with the
                            - 1e-6 b_cap        mean b at each midpoint is feasible for
                                                COPP, whose profile is the pointwise maximum
                                                (Clarabel's feasibility ~1e-8 relative)
==========================  ==================  ==========================================
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import automaton_plan as _automaton
from conftest import lipm_flight_text, run_cli

from formulations import load_scenario
from formulations.copp_adapter import failed_station, solve_copp, station_rows
from formulations.discretize import uniform_grid
from formulations.errors import OptionError
from formulations.plan import PlanStatus
from formulations.scenario_io import parse_scenario
from formulations.schedules import make_schedule, schedule_from_entries
from formulations.socp import solve_socp
from formulations.toppra_adapter import solve_toppra

SINGLE = ("double_integrator", "double_integrator_capped", "arc_single", "hill_single")
TOPPRA_TINY = 1e-8  # toppra's per-step forward-pass margin (toppra.constants.TINY), m^2/s^2


@pytest.mark.parametrize("name", SINGLE)
def test_agrees_with_toppra_interpolation(name):
    sc = load_scenario(name)
    n = 200
    copp = solve_copp(sc, "auto", n, at="interpolation")
    tp = solve_toppra(sc, "auto", n, at="interpolation")
    assert copp.ok and tp.ok and copp.extras["solver_status"] == "Ok"
    assert np.array_equal(copp.xi, tp.xi) and copp.stance == tp.stance
    db = copp.b - tp.b
    assert db.min() >= -1e-12 and db.max() <= n * TOPPRA_TINY, (db.min(), db.max())
    gap = tp.duration - copp.duration
    assert -1e-12 <= gap <= 1e-6 * copp.duration, gap


@pytest.mark.parametrize(("name", "exact"), [("double_integrator", np.sqrt(2.0)),
                                             ("double_integrator_capped", 1.5)])
@pytest.mark.parametrize("at", ["midpoint", "interpolation"])
def test_known_answers(name, exact, at):
    sc = load_scenario(name)
    for n in (100, 200, 400):
        plan = solve_copp(sc, "auto", n, at=at)
        assert plan.ok and plan.backend == "topp2_ra" and plan.grid == n
        assert len(plan.xi) == (2 * n + 1 if at == "midpoint" else n + 1)
        assert abs(plan.duration - exact) <= 1e-12 * exact, (n, plan.duration)


def test_known_answer_converges_between_nodes():
    """Odd N: the double integrator's switch point L/2 lies between two nodes, so the
    interpolation rule's error is second order; the midpoint rule has L/2 as a station."""
    sc = load_scenario("double_integrator")
    err = [solve_copp(sc, "auto", n, at="interpolation").duration - np.sqrt(2.0)
           for n in (51, 101, 201, 401)]
    assert all(e > 0 for e in err), err  # conservative: it cannot switch at L/2
    assert all(a / b >= 3.5 for a, b in zip(err, err[1:], strict=False)), err
    mid = solve_copp(sc, "auto", 51).duration
    assert abs(mid - np.sqrt(2.0)) <= 1e-12


@pytest.mark.parametrize("name", ["arc_single", "hill_single", "lipm"])
def test_automaton_below_copp(name):
    sc = load_scenario(name)
    t = [solve_copp(sc, "auto", n).duration for n in (100, 200, 400)]
    auto, auto_fine = _automaton(name).duration, _automaton(name, fine=True).duration
    d_auto = abs(auto - auto_fine)
    for coarse, fine in ((t[0], t[1]), (t[1], t[2])):
        tol = 2.0 * abs(coarse - fine) + d_auto + 1e-6 * auto
        assert auto <= coarse + tol and auto <= fine + tol, (name, t, auto)
    # converging to the automaton (the midpoint rule is O(dxi) optimistic here)
    gaps = [abs(x - auto_fine) for x in t]
    assert gaps[2] < gaps[1] < gaps[0], (name, t, auto_fine)


@pytest.mark.parametrize("name", ["arc_single", "hill_single"])
def test_interpolation_rule_conservative(name):
    """As toppra's interpolation rule (the same rows): above the automaton."""
    sc = load_scenario(name)
    auto = _automaton(name, fine=True).duration
    tol = abs(auto - _automaton(name).duration)
    t = [solve_copp(sc, "auto", n, at="interpolation").duration for n in (100, 200)]
    assert t[0] > t[1] >= auto - tol, (name, t, auto)


def test_midpoint_rule_dominates_socp_pointwise():
    """Multi-stance, fixed switches (gap_hop: start -> bridge at 0.45 m -> end at 0.7 m).

    The SOCP's node profile, with the mean b at each midpoint, satisfies every
    COPP row of the midpoint rule on the same grid; TOPP-RA's profile is the
    pointwise maximum of COPP's feasible set."""
    sc = load_scenario("gap_hop")
    n = 100
    sched = schedule_from_entries(sc, uniform_grid(sc, n), [
        {"stance": "start", "until": 0.45}, {"stance": "bridge", "until": 0.7},
        {"stance": "end"}])
    copp, socp = solve_copp(sc, sched, n), solve_socp(sc, sched, n)
    assert copp.ok and socp.ok
    assert np.allclose(copp.xi[0::2], socp.xi) and copp.stance[0::2] == socp.stance
    assert np.min(copp.b[0::2] - socp.b) >= -1e-6 * sc.b_cap
    # the interpolation rule cannot hold the switch intervals to both stances here
    inter = solve_copp(sc, sched, n, at="interpolation")
    assert inter.status is PlanStatus.INFEASIBLE and inter.failure is not None
    assert 0.0 <= inter.failure.xi <= sc.length


def test_station_rows_midpoint_layout():
    sc = load_scenario("gap_hop")
    grid = uniform_grid(sc, 10)
    sched = make_schedule(sc, ["start"] * 4 + ["bridge"] * 2 + ["end"] * 4, grid)
    s, acc_a, acc_b, acc_max, dead = station_rows(sc, sched, "midpoint")
    assert not dead and len(s) == 21 and acc_a.shape == acc_b.shape == acc_max.shape
    assert np.allclose(s[0::2], grid.xi) and np.allclose(s[1::2], grid.mid)
    # nodes: no finite row (COPP skips them); midpoints: unit rows of their stance
    assert np.all(np.isinf(acc_max[0::2]))
    live = np.isfinite(acc_max[1::2])
    norms = np.hypot(acc_a[1::2], acc_b[1::2])
    assert live.any(axis=1).all() and np.allclose(norms[live], 1.0)


def test_infeasible_with_xi():
    sc = parse_scenario(lipm_flight_text(end_speed=1.2))
    grid = uniform_grid(sc, 100)
    names = ["single_support"] * 50 + ["flight"] * 10 + ["single_support"] * 40
    plan = solve_copp(sc, names, grid)
    assert plan.status is PlanStatus.INFEASIBLE and plan.duration is None
    assert plan.extras["solver_status"] == "presolve: empty polygon"
    assert plan.failure.xi == pytest.approx(grid.mid[50]) and "'flight'" in plan.failure.reason
    # Non-empty polygons but an unreachable end speed (pendulum energy): COPP says so.
    sc = parse_scenario(lipm_flight_text(end_speed=1.0))
    plan = solve_copp(sc, "single:single_support", 100)
    assert plan.status is PlanStatus.INFEASIBLE and plan.speed.size == 0
    assert "reported an infeasibility" in plan.extras["solver_status"]
    j = failed_station(plan.extras["solver_status"])
    assert j is not None and plan.failure.xi == pytest.approx(plan.xi[j])


def test_failed_station_parsing():
    assert failed_station("reach_set2 reported an infeasibility: The reachable set is empty "
                          "at k = 3 (idx_s = 7) during the backward pass") == 7
    assert failed_station("topp2_ra reported an infeasibility: ... at index 12 during") == 12
    assert failed_station("something else") is None


@pytest.mark.parametrize(("option", "value"), [("at", "gridpoint"), ("lp_feas_tol", -1.0),
                                               ("a_cmp_abs_tol", float("nan")),
                                               ("a_cmp_rel_tol", "1e-8")])
def test_bad_option_is_our_error(option, value):
    sc = load_scenario("double_integrator")
    with pytest.raises(OptionError, match=f"^{option}"):
        solve_copp(sc, "auto", 50, **{option: value})


def test_cli_plan_copp_json(capsys):
    code, stdout, _ = run_cli(capsys, "plan", "double_integrator", "--method", "copp",
                              "--grid", "50", "--schedule", "single:both", "--json")
    out = json.loads(stdout)
    assert code == 0 and out["status"] == "success" and out["method"] == "copp"
    assert out["duration"] == pytest.approx(np.sqrt(2.0), rel=1e-12)
