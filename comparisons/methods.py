"""One entry point per planning method, shared by the CLI and the harness.

Each method takes a scenario and keyword options and returns a
:class:`~formulations.plan.Plan`. Imports are lazy so that ``mctopp list``
does not pay for CVXPY or CasADi.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from formulations.errors import SolverNotFound
from formulations.model import Scenario
from formulations.plan import Failure, Plan, PlanStatus


def _automaton(scenario: Scenario, *, backend: str | None = None, **_: Any) -> Plan:
    from automaton import plan_automaton

    return plan_automaton(scenario, backend=backend or "faces")


def _socp(scenario: Scenario, *, backend: str | None = None, schedule: str | None = None,
          grid: int | None = None, automaton_plan: Plan | None = None, **_: Any) -> Plan:
    from formulations.socp import solve_socp

    # automaton_plan: reuse an automaton plan for the auto* schedules (the harness)
    return solve_socp(scenario, schedule=schedule or "auto", grid=grid or 200,
                      backend=backend or "cvxpy", automaton_plan=automaton_plan)


def _toppra(scenario: Scenario, *, schedule: str | None = None, grid: int | None = None,
            automaton_plan: Plan | None = None, at: str | None = None, **_: Any) -> Plan:
    from formulations.toppra_adapter import solve_toppra

    # at: gridpoint (toppra's collocation, default) | midpoint | interpolation (conservative)
    return solve_toppra(scenario, schedule=schedule or "auto", grid=grid or 200,
                        automaton_plan=automaton_plan, at=at or "gridpoint")


def _copp(scenario: Scenario, *, schedule: str | None = None, grid: int | None = None,
          automaton_plan: Plan | None = None, at: str | None = None, **_: Any) -> Plan:
    from formulations.copp_adapter import solve_copp

    # at: midpoint (default, any schedule) | interpolation (toppra's rule; single stance)
    return solve_copp(scenario, schedule=schedule or "auto", grid=grid or 200,
                      automaton_plan=automaton_plan, at=at or "midpoint")


def _mi(scenario: Scenario, *, solver: str | None = None, grid: int | None = None,
        switch_cost: float = 0.0, min_dwell: float = 0.0, time_limit: float | None = None,
        **_: Any) -> Plan:
    from formulations.mixed_integer import solve_mi

    return solve_mi(scenario, grid=grid or 50, solver=solver or "scip", switch_cost=switch_cost,
                    min_dwell=min_dwell, time_limit=time_limit)


def _relaxation(scenario: Scenario, *, grid: int | None = None, switch_cost: float = 0.0,
                min_dwell: float = 0.0, **_: Any) -> Plan:
    from formulations.mixed_integer import solve_relaxation

    return solve_relaxation(scenario, grid=grid or 50, switch_cost=switch_cost,
                            min_dwell=min_dwell)


METHODS: dict[str, Callable[..., Plan]] = {
    "automaton": _automaton,
    "socp": _socp,
    "toppra": _toppra,
    "copp": _copp,
    "mi": _mi,
    "relaxation": _relaxation,
}


def run_method(scenario: Scenario, method: str, **options: Any) -> Plan:
    """Plan ``scenario`` with ``method`` (a key of :data:`METHODS`).

    ``"fault:KIND"`` names a deliberate fault of :mod:`comparisons.faults` (a crash or
    a hang, for the harness' isolation tests); the worker running the task resolves
    it from the installed package, so it works in any worker process.

    A terrain scenario whose body disc meets the terrain
    (:attr:`formulations.terrain.TerrainModel.collision`) is untraversable
    whatever the contacts allow: every method returns an infeasible plan at
    the first collision ``xi`` without running.
    """
    if method.startswith("fault:"):
        from comparisons.faults import FAULTS

        kind = method.removeprefix("fault:")
        if kind not in FAULTS:
            raise SolverNotFound(f"unknown fault {kind!r}; choose from {', '.join(FAULTS)}")
        return FAULTS[kind](scenario, **options)
    if method not in METHODS:
        raise SolverNotFound(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    terrain = scenario.terrain
    if terrain is not None and terrain.collision is not None:
        return Plan(scenario, method, PlanStatus.INFEASIBLE,
                    failure=Failure(terrain.collision[0], terrain.collision_reason()),
                    grid=options.get("grid"), extras={"body_collision": terrain.collision[1]})
    return METHODS[method](scenario, **options)
