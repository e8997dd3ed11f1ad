"""The MISOCP through CVXPY + SCIP, cross-checked against the HiGHS surrogate."""

from __future__ import annotations

import math
import time as _time
import warnings
from typing import Any

import cvxpy as cp
import numpy as np

from ..plan import PlanStatus
from .highs_ import has_highs, solve_highs
from .model import MIModel
from .results import DEFAULT_GAP, Raw, time_of, values

# SCIP's feasibility tolerance: at its default 1e-6 SCIP 10 (pyscipopt 6.3) prunes
# the optimum of this MISOCP on some grids and reports "optimal" with a dual bound
# above a feasible point (complex, N = 50 with a node on every validity end:
# 1.885584 s vs 1.871404 s; uniform N = 52: 1.875671 vs 1.875087 s); 1e-8 made it
# worse (1.908535 s). At 1e-5 the right optimum was found on every grid tried
# (complex and tripod_3d, uniform / validity / jittered grids, N = 48 .. 100), and
# Plan.check() still finds the profiles admissible (residual <= 1e-5 N).
# _cross_check_scip guards against what remains.
SCIP_DEFAULTS: dict[str, Any] = {"numerics/feastol": 1e-5}


def has_scip() -> bool:
    return "SCIP" in cp.installed_solvers()


def solve_scip(model: MIModel, *, time_limit: float | None, gap: float, **_: Any) -> Raw:
    """The MISOCP through CVXPY + SCIP; gap and node count read from SCIP's model.

    No objective cut-off is ever added: ``T <= U`` as a constraint (a second
    copy of the conic time epigraph) made SCIP 10.x report a dual bound above
    the true optimum on ``complex`` at N = 50 (1.87319 vs 1.87166, measured).
    """
    params: dict[str, Any] = {"limits/gap": float(gap), **SCIP_DEFAULTS}
    if time_limit is not None:
        params["limits/time"] = float(time_limit)
    prob = cp.Problem(cp.Minimize(model.objective), model.constraints)
    t0 = _time.perf_counter()
    # Through the solving chain by hand so that SCIP's own status survives a
    # time limit without incumbent (CVXPY would raise a bare SolverError).
    try:
        data, chain, inverse = prob.get_problem_data(cp.SCIP)
        result = chain.solver.solve_via_data(data, False, False, {"scip_params": params})
    except cp.error.SolverError as exc:
        return Raw(PlanStatus.SOLVER_ERROR, solver_status=str(exc),
                    solve_time=_time.perf_counter() - t0)
    elapsed = _time.perf_counter() - t0
    scip = result.get("model")
    scip_status = str(result.get("scip_status", "unknown"))
    nodes = int(scip.getNNodes()) if scip is not None else None
    bound = float(scip.getDualbound()) if scip is not None else None
    if bound is not None and not math.isfinite(bound):
        bound = None
    b = z = None
    value = None
    if "primal" in result:
        try:
            with warnings.catch_warnings():  # "may be inaccurate": SCIP's gap limit; our status
                warnings.simplefilter("ignore")
                prob.unpack_results(result, chain, inverse)
            b, z = values(model)
            value = prob.value
        except cp.error.SolverError:
            b = z = None
    if scip_status == "timelimit":
        status = PlanStatus.TIME_LIMIT
    elif scip_status in ("optimal", "gaplimit"):
        status = PlanStatus.SUCCESS if b is not None else PlanStatus.SOLVER_ERROR
    elif scip_status in ("infeasible", "inforunbd"):
        status = PlanStatus.INFEASIBLE
    else:
        status = PlanStatus.SOLVER_ERROR
    raw = Raw(status, b, z, objective=value, bound=bound, nodes=nodes,
               solver_status=scip_status, solve_time=elapsed)
    remaining = None if time_limit is None else max(time_limit - elapsed, 0.01)
    return _cross_check_scip(model, raw, remaining, gap)


# SCIP's answer counts as contradicted when a feasible point of the same model is
# better by more than the gap asked for plus this relative slack (HiGHS' and SCIP's
# feasibility tolerances, 1e-7 and 1e-6 on O(1) rows, move T by far less).
_CONTRADICTION_RTOL = 1e-6


def _cross_check_scip(model: MIModel, raw: Raw, time_limit: float | None, gap: float) -> Raw:
    """Check SCIP's claim (optimal or infeasible) against the HiGHS surrogate's profile.

    Why: SCIP 10 (pyscipopt 6.3) sometimes prunes the optimum of this MISOCP
    and reports ``optimal`` with a dual bound above a feasible point, e.g. on
    ``complex`` at N = 50 (node on every validity end): 1.885584 s where the
    surrogate's schedule gives 1.871404 s, which SCIP itself confirms with
    ``z`` fixed to it; also on the uniform grid at N = 52 (1.875671 vs
    1.875087 s). The surrogate (:func:`solve_highs`, same linear rows)
    yields a feasible ``b`` whose exact time ``T`` is an upper bound on the
    optimum. When ``T_surrogate < T_SCIP (1 - gap - 1e-6)`` (or SCIP said
    infeasible), the surrogate's profile is returned instead, the dual bound
    is dropped (it is contradicted, so nothing is certified) and
    ``extras["scip_contradicted"]`` is True. Not run for a switching cost
    (the surrogate cannot price switches) nor after a time limit (SCIP then
    claims nothing). ``extras["cross_check"]`` records both values and the
    surrogate's time, which is included in ``solve_time``.
    """
    if raw.status not in (PlanStatus.SUCCESS, PlanStatus.INFEASIBLE) \
            or model.switch_cost > 0.0 or not has_highs():
        return raw
    b_scip = None if raw.b is None else np.array(raw.b, float)
    z_scip = None if raw.z is None else np.array(raw.z, float)
    t_scip = time_of(model.grid, b_scip) if b_scip is not None else math.inf
    check = solve_highs(model, time_limit=time_limit, gap=DEFAULT_GAP)
    raw.solve_time += check.solve_time
    t_check = time_of(model.grid, check.b) if check.b is not None else None
    contradicted = t_check is not None and (
        raw.status is PlanStatus.INFEASIBLE
        or t_check < t_scip * (1.0 - gap - _CONTRADICTION_RTOL))
    raw.extras["cross_check"] = {"solver": "highs surrogate", "scip_time": t_scip,
                                 "surrogate_time": t_check, "seconds": check.solve_time}
    raw.extras["scip_contradicted"] = bool(contradicted)
    if not contradicted:
        raw.b, raw.z = b_scip, z_scip
        return raw
    return Raw(PlanStatus.SUCCESS, np.array(check.b, float), np.array(check.z, float),
                objective=t_check, bound=None, nodes=raw.nodes,
                solver_status=f"{raw.solver_status} (contradicted by the highs surrogate)",
                solve_time=raw.solve_time, extras=raw.extras)
