"""toppra adapter: agreement with the SOCP and the automaton, statuses, limitations.

Tolerances (reason):

======================  =============  =============================================
check                   tolerance      why
======================  =============  =============================================
double integrators      1e-6 rel       Lipp-Boyd-exact instances; toppra's reachable
                                       sets are shrunk by a small safety margin per
                                       step (measured 2e-7 rel at N = 400)
toppra vs SOCP          shrinks        issue 4: the gap is the collocation (gridpoint)
                                       vs midpoint discretisation difference, O(dxi)
toppra vs automaton     dT + dA + dS   dT = |T(N) - T(2N)|, dA = automaton change when
                                       its steps are halved, dS = 1e-6 T (toppra margin)
midpoint residual       halves         toppra imposes the polygon at gridpoints, so the
                                       Lipp-Boyd midpoint check sees an O(dxi) residual
======================  =============  =============================================
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import automaton_plan as _automaton
from conftest import lipm_flight_text, run_cli

from comparisons.methods import resolve_schedule
from formulations import load_scenario
from formulations.discretize import uniform_grid
from formulations.plan import PlanStatus
from formulations.scenario_io import parse_scenario
from formulations.schedules import schedule_from_entries
from formulations.socp import solve_socp
from formulations.toppra_adapter import gridpoint_stances, polygon_rows, solve_toppra


@pytest.mark.parametrize(("name", "exact"), [("double_integrator", np.sqrt(2.0)),
                                             ("double_integrator_capped", 1.5)])
def test_known_answers(name, exact):
    plan = solve_toppra(load_scenario(name), "auto", 400)
    assert plan.status is PlanStatus.SUCCESS and plan.extras["solver_status"] == "Ok"
    assert abs(plan.duration - exact) <= 1e-6 * exact, plan.duration
    assert plan.backend == "seidel" and len(plan.speed) == 401


def _fixed(name: str, n: int):
    """A grid-independent schedule: ``auto`` for one stance, else explicit switches.

    gap_hop's automaton-derived schedule alternates over the chatter stretch with
    a pattern that changes with N, which makes the toppra-SOCP difference erratic;
    fixed switch points (start -> bridge at 0.45 m, bridge -> end at 0.7 m) isolate
    the discretisation difference.
    """
    sc = load_scenario(name)
    if len(sc.stances) == 1:
        return "auto"
    return schedule_from_entries(sc, uniform_grid(sc, n), [
        {"stance": "start", "until": 0.45}, {"stance": "bridge", "until": 0.7},
        {"stance": "end"}])


@pytest.mark.parametrize("name", ["arc_single", "hill_single", "gap_hop"])
def test_agrees_with_socp_as_grid_refines(name):
    sc = load_scenario(name)
    gaps, t_toppra, residual = [], [], []
    for n in (100, 200, 400):
        tp = solve_toppra(sc, _fixed(name, n), n)
        so = solve_socp(sc, _fixed(name, n), n)
        assert tp.ok and so.ok, (tp.extras, so.extras)
        gaps.append(abs(tp.duration - so.duration))
        t_toppra.append(tp.duration)
        residual.append(tp.check().dynamics_residual)
    assert gaps[2] < gaps[1] < gaps[0], f"{name}: toppra - SOCP gaps {gaps}"
    # First-order midpoint residual: at least a factor 1.8 per halving of dxi.
    assert residual[1] <= residual[0] / 1.8 and residual[2] <= residual[1] / 1.8, residual
    auto, auto_fine = _automaton(name).duration, _automaton(name, fine=True).duration
    # + 1e-6 T: toppra's per-step safety margin (see the known answers above).
    tol = abs(t_toppra[1] - t_toppra[2]) + abs(auto - auto_fine) + 1e-6 * auto_fine
    assert t_toppra[2] >= auto_fine - tol, f"{name}: toppra {t_toppra} vs automaton {auto_fine}"
    if len(sc.stances) == 1:
        assert abs(t_toppra[2] - auto_fine) <= tol, f"{name}: toppra {t_toppra} vs {auto_fine}"


@pytest.mark.parametrize("name", ["arc_single", "gap_hop"])
def test_midpoint_rule_closer_to_socp(name):
    sc = load_scenario(name)
    for n in (100, 200):
        so = solve_socp(sc, _fixed(name, n), n).duration
        grid_rule = solve_toppra(sc, _fixed(name, n), n).duration
        mid_rule = solve_toppra(sc, _fixed(name, n), n, at="midpoint").duration
        # Only "closer": the midpoint-rule gap is already at the 1e-7..1e-5 level
        # (x_i in place of the mean b), too small to be monotone in N.
        assert abs(mid_rule - so) < abs(grid_rule - so), (name, n, so, grid_rule, mid_rule)


@pytest.mark.parametrize("name", ["arc_single", "complex"])
def test_interpolation_rule_conservative(name):
    sc = load_scenario(name)
    plan = _automaton(name) if len(sc.stances) > 1 else None
    auto = _automaton(name, fine=True).duration
    t = [solve_toppra(sc, resolve_schedule(sc, "auto", n, plan=plan), n,
                      at="interpolation").duration for n in (100, 200, 400)]
    excess = np.asarray(t) - auto
    # Above the automaton (minus its own step-halving change) and converging to it.
    assert np.all(excess >= -abs(auto - _automaton(name).duration)), (name, t, auto)
    assert excess[2] < excess[1] < excess[0], (name, t, auto)


def test_gridpoint_stance_rule():
    sc = load_scenario("gap_hop")
    grid = uniform_grid(sc, 10)
    names = ["start"] * 4 + ["bridge"] * 2 + ["end"] * 4
    from formulations.schedules import make_schedule

    sched = make_schedule(sc, names, grid)
    # Gridpoint i takes interval i's stance (its u_i); the last takes interval N-1's.
    assert gridpoint_stances(sched) == names + ["end"]
    F, g, dead = polygon_rows(sc, sched)
    assert dead.size == 0 and F.shape[:2] == g.shape and F.shape[0] == 11
    norms = np.linalg.norm(F, axis=2)
    assert np.allclose(norms[norms > 0], 1.0)  # rows normalised to unit (u, b) norm



def test_infeasible_schedule():
    sc = parse_scenario(lipm_flight_text(end_speed=1.2))
    grid = uniform_grid(sc, 100)
    names = ["single_support"] * 50 + ["flight"] * 10 + ["single_support"] * 40
    plan = solve_toppra(sc, names, grid)
    assert plan.status is PlanStatus.INFEASIBLE and plan.duration is None
    assert plan.extras["solver_status"] == "presolve: empty polygon"
    assert plan.failure.xi == pytest.approx(grid.xi[50]) and "'flight'" in plan.failure.reason
    # Non-empty polygons but an unreachable end speed (pendulum energy): toppra itself says so.
    sc = parse_scenario(lipm_flight_text(end_speed=1.0))
    plan = solve_toppra(sc, "single:single_support", 100)
    assert plan.status is PlanStatus.INFEASIBLE
    assert plan.extras["solver_status"] == "FailUncontrollable" and plan.failure is not None


def test_lipm_collocation_limitation():
    """Known limitation: on the pendulum u is fixed by xi, and toppra's collocation
    (u_i at gridpoint xi_i) integrates it by a left Riemann sum, so the conserved
    energy is missed by O(dxi) and the end speed is unreachable; the SOCP's
    midpoint rule integrates it exactly. The adapter reports infeasible, not NaN."""
    sc = load_scenario("lipm")
    plan = solve_toppra(sc, "auto", 200)
    assert plan.status is PlanStatus.INFEASIBLE and plan.failure is not None
    assert solve_socp(sc, "auto", 200).ok


def test_cli_plan_toppra_json(capsys):
    code, stdout, _ = run_cli(capsys, "plan", "double_integrator", "--method", "toppra",
                              "--grid", "50", "--schedule", "single:both", "--json")
    out = json.loads(stdout)
    assert code == 0 and out["status"] == "success" and out["method"] == "toppra"
    assert out["duration"] == pytest.approx(np.sqrt(2.0), rel=1e-6)
