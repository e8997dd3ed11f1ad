"""The MILP surrogate through CVXPY + HiGHS: maximise ``sum dxi b``, exact time afterwards."""

from __future__ import annotations

import math
import time as _time
from typing import Any

import cvxpy as cp
import numpy as np

from ..errors import ScenarioError
from ..plan import PlanStatus
from .model import MIModel
from .results import CVXPY_STATUS, Raw, values


def has_highs() -> bool:
    return "HIGHS" in cp.installed_solvers()


def solve_highs(model: MIModel, *, time_limit: float | None, gap: float, **_: Any) -> Raw:
    """MILP surrogate: maximise ``sum dxi (b_k + b_{k+1})/2`` with HiGHS (no SOC, no ``c``)."""
    if model.switch_cost > 0.0:
        raise ScenarioError("switch_cost", "the highs surrogate maximises sum b and cannot "
                            "price switches in seconds; use --solver scip or bonmin")
    grid = model.grid
    weight = np.zeros(grid.n_intervals + 1)
    weight[:-1] += 0.5 * grid.dxi
    weight[1:] += 0.5 * grid.dxi
    # threads = 1: HiGHS has one global task scheduler per process, sized by the first
    # run; the oracle's LPs (Plan.check's residual LP among them) ask for 1 thread and
    # fail with status "Not Set" once a default-threads run has sized it otherwise.
    opts: dict[str, Any] = {"mip_rel_gap": float(gap), "output_flag": False, "threads": 1}
    if time_limit is not None:
        opts["time_limit"] = float(time_limit)
    prob = cp.Problem(cp.Maximize(weight @ model.core.b), model.linear_constraints())
    t0 = _time.perf_counter()
    try:
        prob.solve(solver=cp.HIGHS, **opts)
    except cp.error.SolverError as exc:
        return Raw(PlanStatus.SOLVER_ERROR, solver_status=str(exc),
                    solve_time=_time.perf_counter() - t0)
    elapsed = _time.perf_counter() - t0
    info = prob.solver_stats.extra_stats
    nodes = int(getattr(info, "mip_node_count", -1)) if info is not None else None
    mip_gap = float(getattr(info, "mip_gap", float("nan"))) if info is not None else float("nan")
    b, z = values(model)
    status = CVXPY_STATUS.get(prob.status, PlanStatus.SOLVER_ERROR)
    if prob.status == cp.OPTIMAL_INACCURATE or (prob.status == cp.USER_LIMIT):
        status = PlanStatus.TIME_LIMIT
    if b is None and status is PlanStatus.SUCCESS:
        status = PlanStatus.SOLVER_ERROR
    extras = {"surrogate": "max sum dxi b",
              "surrogate_value": prob.value if b is not None else None,
              "surrogate_gap": mip_gap if math.isfinite(mip_gap) else None}
    # No bound on T: the surrogate optimum is not a certificate for the time objective.
    return Raw(status, b, z, objective=None, bound=None, nodes=nodes,
                solver_status=str(prob.status), solve_time=elapsed, extras=extras)
