"""The planning methods by name, and the layer that resolves their schedules.

:data:`METHODS` is the method registry (a :class:`~formulations.registry.Registry`:
name, description, the modules it needs, an install hint, and the runner). Each
runner takes a scenario and keyword options and returns a
:class:`~formulations.plan.Plan`. The command line, the harness and
:func:`mctopp.plan` all go through :func:`run_method`. Imports are lazy so that
``mctopp list`` does not pay for CVXPY or CasADi.

This module sits above both :mod:`formulations` and :mod:`automaton`: the
fixed-schedule formulations (SOCP, toppra) take an already-resolved
:class:`~formulations.schedules.Schedule`, and :func:`resolve_schedule`
derives the ``auto``, ``auto-after`` and ``auto-before`` schedules here from
the automaton's plan (computed once per scenario and process, see
:func:`automaton_plan_of`). When the automaton proves a path untraversable no
schedule can traverse it either (its profile is the pointwise maximum of all
feasible ones), so a fixed-schedule method then returns an infeasible plan
with the automaton's failure instead of an error.

Options are checked here (bad values raise :class:`~formulations.errors.OptionError`
naming the option); a :class:`~formulations.errors.SolverError` raised inside a
method becomes a plan with status ``solver_error``.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections import OrderedDict
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from formulations.errors import OptionError, ScheduleError, SolverError, SolverNotFound
from formulations.model import Scenario
from formulations.plan import Failure, Plan, PlanStatus
from formulations.registry import MI_SOLVERS, Entry, Registry

if TYPE_CHECKING:  # imported where a fixed-schedule method needs them, not by `mctopp plan`
    from formulations.discretize import Grid
    from formulations.schedules import Schedule

# Per-process cache of the automaton plans that the auto* schedules are derived
# from (a sweep runs many SOCP/toppra runs per scenario): the most recent ones.
_AUTOMATON_CACHE: OrderedDict[tuple, Plan] = OrderedDict()
_CACHE_SIZE = 64


def _cache_key(scenario: Scenario) -> tuple:
    return (scenario.name, repr(sorted(scenario.source.items())) if scenario.source else "",
            id(scenario) if not scenario.source else 0)


def remember_automaton_plan(scenario: Scenario, plan: Plan) -> None:
    """Keep ``plan`` (the faces-backend automaton plan of ``scenario``) for its schedules."""
    key = _cache_key(scenario)
    _AUTOMATON_CACHE[key] = plan
    _AUTOMATON_CACHE.move_to_end(key)
    while len(_AUTOMATON_CACHE) > _CACHE_SIZE:
        _AUTOMATON_CACHE.popitem(last=False)


def automaton_plan_of(scenario: Scenario) -> Plan:
    """The automaton's plan of ``scenario`` (faces backend), computed once per process."""
    key = _cache_key(scenario)
    if key not in _AUTOMATON_CACHE:
        from automaton import plan_automaton

        remember_automaton_plan(scenario, plan_automaton(scenario, backend="faces"))
    return _AUTOMATON_CACHE[key]


def resolve_schedule(scenario: Scenario, spec: str | Schedule | list[str], grid: int | Grid,
                     *, plan: Plan | None = None, chatter: str = "alternate",
                     method: str = "socp", backend: str = "") -> Schedule | Plan:
    """A :class:`Schedule` for ``spec`` on ``grid``, or the verdict that none exists.

    ``auto*`` specs of a scenario with several stances are derived from ``plan``
    (default: :func:`automaton_plan_of`); any other spec is handed to
    :func:`~formulations.schedules.make_schedule` as it is. Returns an infeasible
    :class:`Plan` of ``method`` when the automaton proves the path untraversable.
    """
    from formulations.schedules import CHATTER_RULES, grid_for, make_schedule, needs_automaton

    g = grid_for(scenario, grid, spec)
    if chatter not in CHATTER_RULES:
        raise OptionError("chatter", f"must be one of {', '.join(CHATTER_RULES)}, "
                          f"got {chatter!r}")
    if not needs_automaton(scenario, spec):
        return make_schedule(scenario, spec, g, chatter=chatter)
    if plan is None:
        plan = automaton_plan_of(scenario)
    if plan.status is PlanStatus.INFEASIBLE:
        failure = plan.failure or Failure(0.0, "automaton: infeasible")
        return Plan(scenario, method, PlanStatus.INFEASIBLE, xi=g.xi, speed=np.zeros(0),
                    failure=Failure(failure.xi, f"automaton: {failure.reason}"),
                    grid=g.n_intervals, backend=backend,
                    extras={"solver_status": "automaton: infeasible", "schedule": str(spec)})
    if not plan.stance:
        raise ScheduleError(f"schedule: the automaton found no plan to derive a schedule from "
                            f"(status {plan.status.value}"
                            + (f", {plan.failure.reason}" if plan.failure else "") + ")")
    return make_schedule(scenario, spec, g, plan=plan, chatter=chatter)


# -- option checks -------------------------------------------------------------
def _positive_int(name: str, value: Any) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value <= 0:
        raise OptionError(name, f"must be a positive number of intervals, got {value!r}")


def _nonnegative(name: str, value: Any, unit: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) \
            or not np.isfinite(value) or value < 0:
        raise OptionError(name, f"must be a finite number >= 0 {unit}, got {value!r}")


def _positive_or_none(name: str, value: Any, unit: str) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
        raise OptionError(name, f"must be > 0 {unit}, got {value!r}")


def _check_grid(grid: Any) -> None:
    from formulations.discretize import Grid  # lazy: see the imports above

    if not isinstance(grid, Grid):
        _positive_int("grid", grid)


def _choice(registry: Registry, option: str, value: str | None) -> None:
    if value is not None and value not in registry:
        raise OptionError(option, f"unknown {registry.kind} {value!r}; choose from "
                          f"{', '.join(registry)}")


@contextlib.contextmanager
def quiet_native_stdout() -> Iterator[None]:
    """Discard what native code writes to file descriptor 1 meanwhile.

    CVXPY's HiGHS interface constructs ``highspy.Highs()`` objects before it
    passes ``output_flag``, and each construction prints HiGHS' banner on the C
    stdout; no option reaches it earlier. Python's ``sys.stdout`` is untouched.
    """
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


# -- the runners -----------------------------------------------------------------
def _automaton(scenario: Scenario, *, backend: str | None = None, **_: Any) -> Plan:
    from automaton import plan_automaton
    from formulations.oracle import ORACLE_BACKENDS

    _choice(ORACLE_BACKENDS, "backend", backend)
    plan = plan_automaton(scenario, backend=backend or "faces")
    if (backend or "faces") == "faces":
        remember_automaton_plan(scenario, plan)
    return plan


def _fixed_schedule(scenario: Scenario, method: str, schedule: Any, grid: Any, backend: str,
                    chatter: str | None) -> Schedule | Plan:
    from formulations.schedules import Schedule  # lazy: see the imports above

    _check_grid(grid)
    if schedule is not None and not isinstance(schedule, str | Schedule | list | tuple):
        raise OptionError("schedule", f"must be a schedule source, got {schedule!r}")
    spec = list(schedule) if isinstance(schedule, tuple) else schedule
    return resolve_schedule(scenario, spec or "auto", grid or 200,
                            chatter=chatter or "alternate", method=method, backend=backend)


def _socp(scenario: Scenario, *, backend: str | None = None, schedule: Any = None,
          grid: Any = None, chatter: str | None = None, time_limit: float | None = None,
          **_: Any) -> Plan:
    from formulations.socp import SOCP_BACKENDS, solve_socp

    _choice(SOCP_BACKENDS, "backend", backend)
    _positive_or_none("time_limit", time_limit, "s")
    sched = _fixed_schedule(scenario, "socp", schedule, grid, backend or "cvxpy", chatter)
    if isinstance(sched, Plan):
        return sched
    return solve_socp(scenario, sched, sched.grid, backend=backend or "cvxpy",
                      time_limit=time_limit)


def _toppra(scenario: Scenario, *, schedule: Any = None, grid: Any = None,
            chatter: str | None = None, at: str | None = None, **_: Any) -> Plan:
    from formulations.toppra_adapter import AT_RULES, solve_toppra

    if at is not None and at not in AT_RULES:
        raise OptionError("at", f"must be one of {', '.join(AT_RULES)}, got {at!r}")
    sched = _fixed_schedule(scenario, "toppra", schedule, grid, "seidel", chatter)
    if isinstance(sched, Plan):
        return sched
    # at: gridpoint (toppra's collocation, default) | midpoint | interpolation (conservative)
    return solve_toppra(scenario, sched, sched.grid, at=at or "gridpoint")


def _copp(scenario: Scenario, *, schedule: Any = None, grid: Any = None,
          chatter: str | None = None, at: str | None = None, **_: Any) -> Plan:
    from formulations.copp_adapter import AT_RULES, solve_copp

    if at is not None and at not in AT_RULES:
        raise OptionError("at", f"must be one of {', '.join(AT_RULES)}, got {at!r}")
    sched = _fixed_schedule(scenario, "copp", schedule, grid, "copp", chatter)
    if isinstance(sched, Plan):
        return sched
    # at: midpoint (default, any schedule) | interpolation (toppra's rule; single stance)
    return solve_copp(scenario, sched, sched.grid, at=at or "midpoint")


def _mi_options(grid: Any, switch_cost: Any, min_dwell: Any) -> None:
    _check_grid(grid)
    _nonnegative("switch_cost", switch_cost, "s per switch")
    _nonnegative("min_dwell", min_dwell, "m")


def _mi(scenario: Scenario, *, solver: str | None = None, grid: Any = None,
        switch_cost: float = 0.0, min_dwell: float = 0.0, time_limit: float | None = None,
        **_: Any) -> Plan:
    from formulations.mixed_integer import solve_mi

    _choice(MI_SOLVERS, "solver", solver)
    _mi_options(grid, switch_cost, min_dwell)
    _positive_or_none("time_limit", time_limit, "s")
    name = solver or "scip"
    MI_SOLVERS.require(name)
    quiet = quiet_native_stdout() if name == "highs" else contextlib.nullcontext()
    with quiet:
        return solve_mi(scenario, grid=grid or 50, solver=name, switch_cost=switch_cost,
                        min_dwell=min_dwell, time_limit=time_limit)


def _relaxation(scenario: Scenario, *, grid: Any = None, switch_cost: float = 0.0,
                min_dwell: float = 0.0, **_: Any) -> Plan:
    from formulations.mixed_integer import solve_relaxation

    _mi_options(grid, switch_cost, min_dwell)
    return solve_relaxation(scenario, grid=grid or 50, switch_cost=switch_cost,
                            min_dwell=min_dwell)


METHODS = Registry("method", [
    Entry("automaton", "hybrid bang-bang automaton on the exact admissible set (paper Fig. 7)",
          ("automaton", "scipy"), "pip install mctopp (the automaton package of this project)",
          target=_automaton),
    Entry("socp", "Lipp-Boyd minimum-time SOCP on a fixed stance schedule",
          ("cvxpy", "clarabel"), "pip install cvxpy clarabel", target=_socp),
    Entry("toppra", "TOPP-RA reachability on a fixed stance schedule", ("toppra",),
          "pip install toppra", target=_toppra),
    Entry("copp", "COPP's compiled TOPP-RA (copp-py) on a fixed stance schedule", ("copp_py",),
          "pip install copp-py", target=_copp),
    Entry("mi", "minimum-time stance selection on a grid (mixed-integer)", ("cvxpy",),
          "pip install cvxpy pyscipopt", target=_mi),
    Entry("relaxation", "continuous relaxation of the MI (a lower bound)",
          ("cvxpy", "clarabel"), "pip install cvxpy clarabel", target=_relaxation),
])

# Keyword options each method understands (mctopp.plan rejects any other).
METHOD_OPTIONS: dict[str, tuple[str, ...]] = {
    "automaton": ("backend",),
    "socp": ("backend", "schedule", "grid", "chatter", "time_limit"),
    "toppra": ("schedule", "grid", "chatter", "at"),
    "copp": ("schedule", "grid", "chatter", "at"),
    "mi": ("solver", "grid", "switch_cost", "min_dwell", "time_limit"),
    "relaxation": ("grid", "switch_cost", "min_dwell"),
}


def run_method(scenario: Scenario, method: str, **options: Any) -> Plan:
    """Plan ``scenario`` with ``method`` (a name of :data:`METHODS`).

    ``"fault:KIND"`` names a deliberate fault of :mod:`comparisons.faults` (a crash or
    a hang, for the harness' isolation tests); the worker running the task resolves
    it from the installed package, so it works in any worker process.

    A terrain scenario whose body disc meets the terrain
    (:attr:`formulations.terrain.TerrainModel.collision`) is untraversable
    whatever the contacts allow: every method returns an infeasible plan at
    the first collision ``xi`` without running.

    Options of other methods are ignored (the command line passes all of its
    flags); ``None`` means the method's default. A solver failure raised as
    :class:`~formulations.errors.SolverError` becomes status ``solver_error``.
    """
    if method.startswith("fault:"):
        from comparisons.faults import FAULTS

        kind = method.removeprefix("fault:")
        if kind not in FAULTS:
            raise SolverNotFound(f"unknown fault {kind!r}; choose from {', '.join(FAULTS)}")
        return FAULTS[kind](scenario, **options)
    entry = METHODS.require(method)
    terrain = scenario.terrain
    if terrain is not None and terrain.collision is not None:
        return Plan(scenario, method, PlanStatus.INFEASIBLE,
                    failure=Failure(terrain.collision[0], terrain.collision_reason()),
                    grid=options.get("grid"), extras={"body_collision": terrain.collision[1]})
    try:
        return entry.target(scenario, **options)
    except SolverError as exc:
        grid = options.get("grid")
        return Plan(scenario, method, PlanStatus.SOLVER_ERROR,
                    grid=grid if isinstance(grid, int) else None,
                    backend=options.get("backend") or options.get("solver"),
                    extras={"solver_status": f"SolverError: {exc}"})


__all__ = ["METHODS", "METHOD_OPTIONS", "automaton_plan_of", "remember_automaton_plan",
           "resolve_schedule", "run_method"]
