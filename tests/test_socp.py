"""Lipp-Boyd SOCP on fixed schedules: known answers, backend agreement, bounds.

Tolerances (reason):

=====================  ==========  ===================================================
check                  tolerance   why
=====================  ==========  ===================================================
cvxpy vs casadi T      1e-6 rel    issue 4's contract; both solvers run at 1e-9..1e-10
Plan.check forces      1e-6        N / N m and per-contact sum(phi) - 1: solver
                                   feasibility 1e-9 relative on O(1e3) N data (IPOPT's
                                   bound relaxation set to 1e-11 on phi)
DI order               >= 1        issue 4 (observed order from N, 2N, 4N)
capped trapezoid       1e-7 abs    exact discretisation (switches on nodes); solver
                                   tolerance on b near 0 amplified by 1/(2 sqrt b)
schedule >= automaton  dT+dA+dS   dT = |T(N) - T(2N)| of the method (first-order
                                   Richardson estimate of its error at 2N), dA = the
                                   automaton's change when its steps are halved,
                                   dS = 1e-8 T solver precision (SOLVER_RTOL)
=====================  ==========  ===================================================
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import automaton_plan as _automaton
from conftest import lipm_flight_text, run_cli

from comparisons.methods import resolve_schedule, run_method
from formulations import builtin_names, load_scenario
from formulations.discretize import Grid, uniform_grid
from formulations.errors import ScheduleError, SolverNotFound
from formulations.plan import PlanStatus
from formulations.scenario_io import parse_scenario
from formulations.schedules import schedule_from_entries
from formulations.socp import solve_socp

FORCE_TOL = 1e-6
BACKEND_RTOL = 1e-6
# Solver precision in a duration: tolerances 1e-9..1e-10 on b, amplified by the
# 1/(2 sqrt b) of the speed next to the rest points (measured <= 2.4e-9 rel).
SOLVER_RTOL = 1e-8


def _chain_schedule(sc, grid):
    """Stances in file order, switching at the middle of consecutive validity overlaps.

    Used where the automaton gives no plan to derive ``auto`` from.
    """
    entries = []
    for i, stance in enumerate(sc.stances):
        entry = {"stance": stance.name}
        if i < len(sc.stances) - 1:
            entry["until"] = 0.5 * (sc.stances[i + 1].valid[0][0] + stance.valid[0][1])
        entries.append(entry)
    return schedule_from_entries(sc, grid, entries, source="chain")


def _schedule(name: str, grid):
    sc = load_scenario(name)
    if len(sc.stances) == 1:
        return "auto", None
    plan = _automaton(name)
    if plan.ok:
        return "auto", plan
    return _chain_schedule(sc, grid), None


def test_double_integrator_converges_first_order():
    """T -> 2 sqrt(L / a) = sqrt(2) s with observed order >= 1 (from N, 2N, 4N).

    A uniform grid with an even N puts the switch at L/2 on a node, where the
    Lipp-Boyd discretisation is exact (constant u per interval); the warped grid
    ``xi = L (t + 0.3 t (1 - t))`` keeps the switch inside an interval so the
    discretisation error is visible. The order is not a clean 2 because the
    switch's position within its interval changes with N.
    """
    sc = load_scenario("double_integrator")
    exact = 2.0 * np.sqrt(sc.length / 2.0)
    errors = []
    for n in (40, 80, 160):
        t = np.linspace(0.0, 1.0, n + 1)
        plan = solve_socp(sc, "auto", Grid(sc.length * (t + 0.3 * t * (1.0 - t))))
        assert plan.status is PlanStatus.SUCCESS, plan.extras
        errors.append(plan.duration - exact)
    errors = np.asarray(errors)
    assert np.all(errors > 0), f"discrete optimum below the continuous one: {errors}"
    orders = np.log2(errors[:-1] / errors[1:])
    assert np.all(orders >= 1.0), f"observed orders {orders}, errors {errors}"


@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
def test_capped_trapezoid_exact(backend):
    # Switches at xi = 0.25 and 0.75 are nodes for N = 200: the discretisation is exact.
    plan = solve_socp(load_scenario("double_integrator_capped"), "auto", 200, backend)
    assert plan.ok and abs(plan.duration - 1.5) <= 1e-7, (plan.duration, plan.extras)
    assert plan.backend == backend and plan.build_time > 0 and plan.solve_time > 0
    assert plan.extras["solver_status"] in ("Solved", "Solve_Succeeded")


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n == "tripod_3d" else n
                                  for n in builtin_names()])
def test_backends_agree_and_plans_check(name):
    sc = load_scenario(name)
    grid = uniform_grid(sc, 200)
    schedule, plan = _schedule(name, grid)
    sched = resolve_schedule(sc, schedule, grid, plan=plan)
    out = {b: solve_socp(sc, sched, grid, b) for b in ("cvxpy", "casadi")}
    for backend, p in out.items():
        assert p.status is PlanStatus.SUCCESS, (name, backend, p.extras)
        report = p.check()
        assert report.ok(FORCE_TOL), f"{name}/{backend}: {report}"
        assert len(p.speed) == 201 and len(p.stance) == 200
    a, b = out["cvxpy"].duration, out["casadi"].duration
    assert abs(a - b) <= BACKEND_RTOL * a, f"{name}: cvxpy {a!r} vs casadi {b!r}"


@pytest.mark.parametrize("name", ["arc_single", "hill_single", "lipm", "double_integrator"])
def test_single_stance_matches_automaton(name):
    sc = load_scenario(name)
    coarse = solve_socp(sc, "auto", 200).duration
    fine = solve_socp(sc, "auto", 400).duration
    auto = _automaton(name).duration
    tol = abs(coarse - fine) + abs(auto - _automaton(name, fine=True).duration) + SOLVER_RTOL * auto
    assert abs(fine - auto) <= tol, f"{name}: SOCP {fine} vs automaton {auto} (tol {tol:.2e})"


@pytest.mark.parametrize("name", ["gap_hop", "complex"])
@pytest.mark.parametrize("variant", ["auto", "auto-after", "auto-before"])
def test_schedules_no_faster_than_automaton(name, variant):
    sc = load_scenario(name)
    plan = _automaton(name)
    assert plan.ok, plan.failure
    t = [solve_socp(sc, resolve_schedule(sc, variant, n, plan=plan), n).duration
         for n in (400, 800)]
    t_auto = _automaton(name, fine=True).duration
    tol = abs(t[0] - t[1]) + abs(plan.duration - t_auto) + SOLVER_RTOL * t_auto
    assert t[1] >= t_auto - tol, f"{name}/{variant}: {t} vs automaton {t_auto} (tol {tol:.2e})"
    if name == "gap_hop" and variant == "auto":
        assert t[0] <= 1.02 * plan.duration, f"auto schedule {t[0]} vs automaton {plan.duration}"


def test_single_stance_schedules_on_gap_hop_rejected():
    sc = load_scenario("gap_hop")
    with pytest.raises(ScheduleError, match="stance 'start' is not valid at xi = "):
        solve_socp(sc, "single:start", 100)
    with pytest.raises(ScheduleError, match="unknown stance 'nope'"):
        solve_socp(sc, "single:nope", 100)
    with pytest.raises(SolverNotFound, match="SOCP backend 'mosek'"):
        solve_socp(sc, "auto", 100, backend="mosek")



@pytest.mark.parametrize("backend", ["cvxpy", "casadi"])
def test_infeasible_schedules(backend):
    # Energy b - (g/h)(xi - p)^2 is conserved on the pendulum: end speed 1.0 != 1.2 is
    # unreachable although every polygon is non-empty (the solver must say so).
    sc = parse_scenario(lipm_flight_text(end_speed=1.0))
    plan = solve_socp(sc, "single:single_support", 100, backend)
    assert plan.status is PlanStatus.INFEASIBLE, plan.extras
    assert plan.failure is not None and plan.duration is None
    assert plan.extras["solver_status"] in ("PrimalInfeasible", "Infeasible_Problem_Detected")
    # Flight on a horizontal path cannot carry gravity: the polygon is empty.
    sc = parse_scenario(lipm_flight_text(end_speed=1.2))
    grid = uniform_grid(sc, 100)
    names = ["single_support"] * 50 + ["flight"] * 10 + ["single_support"] * 40
    plan = solve_socp(sc, names, grid, backend)
    assert plan.status is PlanStatus.INFEASIBLE
    assert plan.failure.xi == pytest.approx(grid.mid[50]) and "'flight'" in plan.failure.reason
    plan = solve_socp(sc, names, grid, backend, presolve=False)
    assert plan.status is PlanStatus.INFEASIBLE, plan.extras


def test_status_mapping_limits():
    sc = load_scenario("gap_hop")
    auto = resolve_schedule(sc, "auto", 200, plan=_automaton("gap_hop"))
    plan = solve_socp(sc, auto, 200, "cvxpy", solver_opts={"max_iter": 2})
    assert plan.status is PlanStatus.SOLVER_ERROR
    assert plan.extras["solver_status"] == "MaxIterations"
    plan = solve_socp(sc, auto, 200, "casadi", solver_opts={"max_iter": 2})
    assert plan.status is PlanStatus.SOLVER_ERROR
    assert plan.extras["solver_status"] == "Maximum_Iterations_Exceeded"
    plan = solve_socp(sc, auto, 200, "cvxpy", time_limit=1e-9)
    assert plan.status is PlanStatus.TIME_LIMIT and plan.extras["solver_status"] == "MaxTime"
    assert plan.duration is None and plan.to_dict()["duration"] is None


def test_cli_plan_socp_json(capsys):
    code, stdout, _ = run_cli(capsys, "plan", "double_integrator_capped", "--method", "socp",
                              "--grid", "100", "--backend", "casadi", "--json")
    out = json.loads(stdout)
    assert code == 0 and out["status"] == "success" and out["grid"] == 100
    assert out["duration"] == pytest.approx(1.5, abs=1e-7)
    assert len(out["xi"]) == 101 and out["stance"] == ["both"] * 100


def test_untraversable_path_gives_infeasible_plan():
    # With both stances the automaton proves the pendulum cannot end at 1.0 m/s, so
    # an automaton-derived schedule is an infeasible verdict, not an error (resolved
    # above the formulations, by comparisons.methods).
    sc = parse_scenario(lipm_flight_text(end_speed=1.0))
    for plan in (run_method(sc, "socp", schedule="auto", grid=50),
                 run_method(sc, "toppra", schedule="auto-after", grid=50)):
        assert plan.status is PlanStatus.INFEASIBLE, plan.extras
        assert plan.extras["solver_status"] == "automaton: infeasible"
        assert plan.failure.reason.startswith("automaton: ")


def test_formulations_do_not_run_the_automaton():
    # auto* on several stances needs a plan from above: the SOCP says so, naming it
    sc = load_scenario("gap_hop")
    with pytest.raises(ScheduleError, match="needs an automaton plan"):
        solve_socp(sc, "auto", 50)
