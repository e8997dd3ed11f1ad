"""What a solver front end returns (:class:`Raw`) and how it becomes a :class:`Plan`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np

from ..discretize import Grid
from ..plan import Failure, Plan, PlanStatus
from ..timelaw import traversal_time_b
from .model import MIModel

# Default relative MIP gap: SCIP's own default (1e-4) is kept for "optimal".
DEFAULT_GAP = 1e-4

@dataclass
class Raw:
    """What one solver run produced, before it becomes a Plan."""

    status: PlanStatus
    b: np.ndarray | None = None
    z: np.ndarray | None = None
    objective: float | None = None
    bound: float | None = None
    nodes: int | None = None
    solver_status: str = ""
    solve_time: float = 0.0
    extras: dict[str, Any] = field(default_factory=dict)


def time_of(grid: Grid, b: np.ndarray) -> float:
    """Traversal time of node values ``b`` on ``grid`` (s): the chord rule of
    :mod:`formulations.timelaw` (exact for the model's piecewise-linear ``b``)."""
    return traversal_time_b(grid.xi, b)


def n_switches(labels: list[str]) -> int:
    return sum(1 for k in range(1, len(labels)) if labels[k] != labels[k - 1])


def switch_points(grid: Grid, labels: list[str]) -> list[dict[str, Any]]:
    return [{"xi": float(grid.xi[k]), "from": labels[k - 1], "to": labels[k]}
            for k in range(1, len(labels)) if labels[k] != labels[k - 1]]


def gap_of(upper: float | None, lower: float | None) -> float | None:
    """Relative gap ``(U - L) / U`` (>= 0), None when either side is missing."""
    if upper is None or lower is None or not (math.isfinite(upper) and math.isfinite(lower)):
        return None
    return max(0.0, (upper - lower) / max(abs(upper), 1e-12))


def plan_from_raw(model: MIModel, raw: Raw, method: str, solver: str, build_time: float,
                   labels: list[str] | None = None) -> Plan:
    sc, grid = model.scenario, model.grid
    extras: dict[str, Any] = {"solver": solver, "solver_status": raw.solver_status,
                              "formulation": model.formulation, "switch_cost": model.switch_cost,
                              "nodes": raw.nodes}
    extras.update(raw.extras)
    if raw.b is None or raw.z is None:
        extras["gap"] = None
        failure = Failure(0.0, "no stance schedule satisfies the dynamics on this grid") \
            if raw.status is PlanStatus.INFEASIBLE else None
        return Plan(scenario=sc, method=method, status=raw.status, failure=failure,
                    solve_time=raw.solve_time, build_time=build_time, grid=grid.n_intervals,
                    backend=solver, extras=extras)
    b = np.clip(raw.b, 0.0, sc.b_cap)
    if labels is None:
        labels = model.fractional_labels(raw.z) if model.relaxed else model.labels(raw.z)
    duration = time_of(grid, b)
    n_sw = n_switches(labels)
    objective = duration + model.switch_cost * n_sw
    extras.update({
        "switch_points": switch_points(grid, labels), "n_switches": n_sw,
        "objective": objective,
        "lower_bound": raw.bound,
        "gap": gap_of(objective, raw.bound) if raw.bound is not None else None,
    })
    if raw.objective is not None:
        extras["solver_objective"] = raw.objective
    return Plan(scenario=sc, method=method, status=raw.status, xi=grid.xi.copy(),
                speed=np.sqrt(b), stance=labels, duration=duration, solve_time=raw.solve_time,
                build_time=build_time, grid=grid.n_intervals, backend=solver, extras=extras)


def values(model: MIModel) -> tuple[np.ndarray | None, np.ndarray | None]:
    b = model.core.b.value
    z = model.z.value
    if b is None or z is None:
        return None, None
    return np.asarray(b, float), np.asarray(z, float)


CVXPY_STATUS = {
    cp.OPTIMAL: PlanStatus.SUCCESS,
    cp.OPTIMAL_INACCURATE: PlanStatus.SUCCESS,
    cp.INFEASIBLE: PlanStatus.INFEASIBLE,
    cp.INFEASIBLE_INACCURATE: PlanStatus.INFEASIBLE,
    cp.UNBOUNDED: PlanStatus.SOLVER_ERROR,
    cp.UNBOUNDED_INACCURATE: PlanStatus.SOLVER_ERROR,
    "infeasible_or_unbounded": PlanStatus.INFEASIBLE,
    cp.USER_LIMIT: PlanStatus.TIME_LIMIT,
    cp.SOLVER_ERROR: PlanStatus.SOLVER_ERROR,
}
