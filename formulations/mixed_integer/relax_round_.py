"""Relax and round: the hull relaxation's bound, two roundings as incumbents, SCIP if needed."""

from __future__ import annotations

import time as _time
from typing import Any

import cvxpy as cp
import numpy as np

from ..plan import PlanStatus
from .model import MIModel, build_model
from .results import Raw, gap_of, n_switches, time_of
from .scip_ import solve_scip


def argmax_rounding(model: MIModel, z_relaxed: np.ndarray) -> np.ndarray:
    """Binary ``z``: per interval the stance of largest relaxed ``z``."""
    rounded = np.zeros(len(z_relaxed))
    best: dict[int, int] = {}
    for i, (zk, k) in enumerate(zip(z_relaxed, model.pair_k, strict=True)):
        if k not in best or zk > z_relaxed[best[k]]:
            best[int(k)] = i
    rounded[list(best.values())] = 1.0
    return rounded


def sum_up_rounding(model: MIModel, z_relaxed: np.ndarray) -> np.ndarray:
    """Sum-up rounding (Sager, Bock & Diehl 2012) weighted by ``dxi``.

    Interval ``k`` takes the valid stance with the largest accumulated deficit
    ``sum_{j<=k} dxi_j z_{j,S} - sum_{j<k} dxi_j w_{j,S}``. The rounded ``w``
    tracks the integral of the relaxed ``z`` to within ``max dxi`` per stance,
    so fractional intervals become alternating stances -- the grid's
    approximation of chatter -- and the rounding error vanishes as the grid
    is refined.
    """
    n_st = len(model.scenario.stances)
    dxi = model.grid.dxi
    dense = np.zeros((model.grid.n_intervals, n_st))
    dense[model.pair_k, model.pair_s] = z_relaxed
    valid = np.zeros_like(dense, dtype=bool)
    valid[model.pair_k, model.pair_s] = True
    deficit = np.zeros(n_st)
    chosen = np.zeros(model.grid.n_intervals, dtype=int)
    for k in range(model.grid.n_intervals):
        deficit += dxi[k] * dense[k]
        score = np.where(valid[k], deficit, -np.inf)
        chosen[k] = int(np.argmax(score))
        deficit[chosen[k]] -= dxi[k]
    rounded = np.zeros(len(z_relaxed))
    lookup = {(int(k), int(s)): i for i, (k, s) in enumerate(zip(model.pair_k, model.pair_s,
                                                                 strict=True))}
    for k, s in enumerate(chosen):
        rounded[lookup[(k, int(s))]] = 1.0
    return rounded


def solve_relax_round(model: MIModel, *, time_limit: float | None, gap: float, **_: Any) -> Raw:
    """Certified bound by relaxation + rounding; SCIP with both bounds as cuts if not enough.

    Lower bound: the hull relaxation (Clarabel). Incumbent: the better of two
    roundings of its ``z`` (:func:`sum_up_rounding`, :func:`argmax_rounding`),
    each solved as a fixed schedule. When ``(U - L) / U <= gap`` the
    incumbent is returned as certified; otherwise SCIP solves the MISOCP for
    the remaining time and the better incumbent and the larger bound are kept
    (no cut-off is passed to SCIP, see :func:`solve_scip`).
    """
    t0 = _time.perf_counter()
    relaxed = model  # built by solve_mi with relaxed=True, z_bounds=True
    sc, grid = relaxed.scenario, relaxed.grid
    rprob = cp.Problem(cp.Minimize(relaxed.objective), relaxed.constraints)
    try:
        rprob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return Raw(PlanStatus.SOLVER_ERROR, solver_status=str(exc),
                    solve_time=_time.perf_counter() - t0)
    if rprob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        return Raw(PlanStatus.INFEASIBLE, solver_status=str(rprob.status),
                    solve_time=_time.perf_counter() - t0)
    if relaxed.z.value is None:
        return Raw(PlanStatus.SOLVER_ERROR, solver_status=str(rprob.status),
                    solve_time=_time.perf_counter() - t0)
    lower = float(rprob.value)
    zr = np.asarray(relaxed.z.value)
    # Two roundings, each solved as the fixed-schedule SOCP that remains: the
    # same compiled problem with z_lo = z_hi = rounding (dwell rows still apply).
    upper: float | None = None
    b: np.ndarray | None = None
    z: np.ndarray | None = None
    tried: dict[str, float | None] = {}
    assert relaxed.z_lo is not None and relaxed.z_hi is not None  # z_bounds=True
    for rule, rounder in (("sum-up", sum_up_rounding), ("argmax", argmax_rounding)):
        g = gap_of(upper, lower)
        if g is not None and g <= gap:
            break  # sum-up already certifies: skip the second SOCP
        rounded = rounder(relaxed, zr)
        relaxed.z_lo.value = rounded
        relaxed.z_hi.value = rounded
        try:
            rprob.solve(solver=cp.CLARABEL)
        except cp.error.SolverError:
            continue
        if rprob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or relaxed.core.b.value is None:
            tried[rule] = None
            continue
        b_r = np.asarray(relaxed.core.b.value)
        value = time_of(grid, b_r) + relaxed.switch_cost * n_switches(relaxed.labels(rounded))
        tried[rule] = value
        if upper is None or value < upper:
            upper, b, z = value, b_r, rounded.copy()
    elapsed = _time.perf_counter() - t0
    extras = {"relaxation_bound": lower, "rounding_value": upper, "roundings": tried}
    g = gap_of(upper, lower)
    if g is not None and g <= gap:
        return Raw(PlanStatus.SUCCESS, b, z, objective=upper, bound=lower, nodes=0,
                    solver_status="certified by relaxation", solve_time=elapsed, extras=extras)
    remaining = None if time_limit is None else max(time_limit - elapsed, 0.01)
    model = build_model(sc, grid, switch_cost=relaxed.switch_cost, min_dwell=relaxed.min_dwell,
                        formulation=relaxed.formulation)
    raw = solve_scip(model, time_limit=remaining, gap=gap)
    raw.solve_time += elapsed
    raw.extras.update(extras)
    scip_value = None
    if raw.b is not None and raw.z is not None:
        scip_value = time_of(grid, raw.b) + model.switch_cost * n_switches(model.labels(raw.z))
    if b is not None and upper is not None and (scip_value is None or upper < scip_value):
        # The rounding stays the incumbent (SCIP stopped early or found nothing better).
        status = raw.status if raw.status in (PlanStatus.TIME_LIMIT, PlanStatus.SUCCESS) \
            else PlanStatus.TIME_LIMIT
        raw = Raw(status, b, z, objective=upper, bound=max(lower, raw.bound or lower),
                   nodes=raw.nodes, solver_status=raw.solver_status, solve_time=raw.solve_time,
                   extras=extras)
    elif raw.bound is not None:
        raw.bound = max(raw.bound, lower)
    return raw
