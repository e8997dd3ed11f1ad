"""Mixed-integer stance selection on the Lipp-Boyd grid (DESIGN.md §2(c)).

The fixed-schedule SOCP (§2(b)) is extended by one binary ``z_{k,S}`` per
grid interval ``k`` and stance ``S`` valid at the interval midpoint
``xi_m,k`` (on the default grid, :func:`~formulations.discretize.validity_grid`
with a node on every validity end, that is valid on the whole interval), with
exactly one stance per interval::

    sum_S z_{k,S} = 1                                              (one stance)

Same variables ``b_k, c_k, a_k``, kinematics ``b_{k+1} - b_k = 2 a_k dxi_k``,
bounds ``0 <= b <= s_max^2`` and time ``T = sum_k 2 dxi_k / (c_k + c_{k+1})``
with ``c_k <= sqrt(b_k)`` (:func:`~formulations.lipp_boyd.lipp_boyd_core`).

Forces of unselected stances (two formulations, ``formulation=``):

``"hull"`` (default) -- the disaggregated convex hull (Balas 1985). Every
stance gets its own copy ``(a_S, b_S, phi_S)`` of the interval's state,
``a_k = sum_S a_{k,S}``, ``b_m,k = sum_S b_{k,S}``, ``0 <= b_{k,S} <= s_max^2
z_{k,S}`` and the homogenised eqs. (1), (2), (4), (5)::

    m x' a_S + m x'' b_S - B_S phi_S = m g z_S,   arm_S phi_S = 0,
    per-contact sum(phi_S) <= z_S,  phi_S >= 0.

``"scaled"`` -- the scaled-force (big-M-free) form: one ``phi_S`` per stance,
per-contact ``sum(phi_S) <= z_S``, and (4), (5) with the *sum* of all
stances' forces at the shared ``(a_k, b_m,k)``.

Both are exact for binary ``z``. Why the hull is the default: its continuous
relaxation on one interval is the convex hull of the union of the stances'
admissible sets in ``(a, b_m, phi)`` -- the tightest possible (an *ideal*
formulation of the per-interval disjunction), i.e. a convex combination of
points each admissible for one stance, which is also what chatter means
(DESIGN §2(a); the hull additionally lets the stances sit at different
``b``). The scaled form's relaxation lets the fractional stances pool their
contacts at one ``(a, b)`` -- forces of stance A may balance the moment of
stance B's forces -- which is weaker whenever the union of the contacts can
do more than either stance alone (generic in 3-D with vector moments, and
already in 2-D). Its price is size: the hull has ``2`` more continuous
variables and ``dim + (1 or 3)`` more equality rows per (interval, stance);
the scaled form has those rows once per interval. Measured on ``complex``
(2-D, ``comparisons/bench_mi.py``, N = 200) the two relaxations give the
same bound (1.88717 s), SCIP reaches a 1 % gap somewhat faster on the
smaller scaled form, but the hull's relaxed ``z`` rounds to a far better
incumbent (1.88841 s vs 1.90275 s), which is what makes ``relax-round``
work. In 3-D (``tripod_3d``, N = 48) the hull's bound is the higher one,
1.445045 s vs 1.444989 s: pooled contacts balance vector moments that
neither stance balances alone -- small here, but only the hull is ideal.

Options beyond the paper:

* switching cost ``lambda`` (s per switch): switch indicators ``w_k >=
  z_{k,S} - z_{k-1,S}`` (``k = 1..N-1``; ``z_{k-1,S} := 0`` where ``S`` is
  not valid on interval ``k-1``), objective ``T + lambda sum_k w_k``;
* minimum dwell length ``D`` (m): a stance entered on interval ``k``
  (``e_{k,S} = z_{k,S} - z_{k-1,S}``, the first interval counts as entered)
  is kept on every interval ``j > k`` with ``xi_j < xi_k + D`` (disaggregated
  ``z_{j,S} >= e_{k,S}``; windows are cut at the path end). A lift phase of
  length ``>= s_max t_swing`` therefore guarantees a swing time ``t_swing``.

Solvers (:data:`SOLVERS`, availability checked at run time): ``scip``
(the MISOCP through CVXPY + SCIP), ``bonmin`` (the MINLP through CasADi +
Bonmin with the convex ``c_k^2 <= b_k``; the linear rows are CVXPY's own
canonical matrices of the same model, so the model is written once),
``highs`` (an MILP surrogate that maximises ``sum_k dxi_k (b_k + b_{k+1}) / 2``
with HiGHS and evaluates the exact duration of its profile with the time
formula -- optimal for the surrogate, not certified for ``T``; see the
tests) and ``relax-round`` (the hull relaxation as a certified lower bound,
rounded to the stance of largest ``z`` per interval and re-solved as a
fixed-schedule SOCP as the incumbent; returns the certified gap, and falls
back to SCIP with the bounds as cuts when the gap exceeds ``gap``).
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time as _time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from .discretize import Grid, as_grid, interval_dynamics
from .errors import MctoppError, ScenarioError, SolverNotFound
from .lipp_boyd import LippBoydCore, lipp_boyd_core, stance_dynamics_constraints
from .model import Scenario
from .plan import CHATTER_SEPARATOR, Failure, Plan, PlanStatus

FORMULATIONS = ("hull", "scaled")
# A relaxed z above this counts as "used" when labelling relaxation plans;
# Clarabel's feasibility tolerance is 1e-8, so 1e-6 separates noise from use.
_Z_USED = 1e-6
# Default relative MIP gap: SCIP's own default (1e-4) is kept for "optimal".
_DEFAULT_GAP = 1e-4
# SCIP's feasibility tolerance: at its default 1e-6 SCIP 10 (pyscipopt 6.3) prunes
# the optimum of this MISOCP on some grids and reports "optimal" with a dual bound
# above a feasible point (complex, N = 50 with a node on every validity end:
# 1.885584 s vs 1.871404 s; uniform N = 52: 1.875671 vs 1.875087 s); 1e-8 made it
# worse (1.908535 s). At 1e-5 the right optimum was found on every grid tried
# (complex and tripod_3d, uniform / validity / jittered grids, N = 48 .. 100), and
# Plan.check() still finds the profiles admissible (residual <= 1e-5 N).
# _cross_check_scip guards against what remains.
SCIP_DEFAULTS: dict[str, Any] = {"numerics/feastol": 1e-5}


# --------------------------------------------------------------------------
# the model (one CVXPY build, read by every solver)
# --------------------------------------------------------------------------
@dataclass
class MIModel:
    """The CVXPY mixed-integer (or relaxed) model and its index maps."""

    scenario: Scenario
    grid: Grid
    core: LippBoydCore
    z: cp.Variable                  # one entry per valid (interval, stance) pair
    pair_k: np.ndarray              # interval of each pair
    pair_s: np.ndarray              # stance index of each pair
    w: cp.Variable | None           # switch indicators (k = 1..N-1), if any
    constraints: list
    switch_cost: float
    formulation: str
    relaxed: bool
    min_dwell: float = 0.0
    extra_vars: list = field(default_factory=list)
    z_lo: cp.Parameter | None = None  # relaxed bounds as parameters (re-solve with z fixed)
    z_hi: cp.Parameter | None = None

    @property
    def n_switches(self) -> cp.Expression | float:
        return cp.sum(self.w) if self.w is not None else 0.0

    @property
    def objective(self) -> cp.Expression:
        return self.core.time + self.switch_cost * self.n_switches if self.w is not None \
            else self.core.time

    def linear_constraints(self) -> list:
        """Every constraint but ``c <= sqrt(b)`` (the only nonlinear one)."""
        return [c for c in self.constraints if c.expr.is_affine()]

    def labels(self, z_value: np.ndarray) -> list[str]:
        """Per interval: the stance of largest ``z``."""
        best: dict[int, tuple[float, int]] = {}
        for zk, k, s in zip(z_value, self.pair_k, self.pair_s, strict=True):
            if k not in best or zk > best[k][0]:
                best[k] = (zk, s)
        return [self.scenario.stances[best[k][1]].name for k in range(self.grid.n_intervals)]

    def fractional_labels(self, z_value: np.ndarray) -> list[str]:
        """Per interval: ``"A|B"`` of every stance with ``z > 1e-6``, largest ``z`` first."""
        used: dict[int, list[tuple[float, int]]] = {k: [] for k in range(self.grid.n_intervals)}
        for zk, k, s in zip(z_value, self.pair_k, self.pair_s, strict=True):
            if zk > _Z_USED:
                used[int(k)].append((zk, int(s)))
        out = []
        for k in range(self.grid.n_intervals):
            order = sorted(used[k], key=lambda t: (-t[0], t[1]))
            out.append(CHATTER_SEPARATOR.join(self.scenario.stances[s].name for _, s in order))
        return out


def valid_pairs(scenario: Scenario, grid: Grid) -> tuple[np.ndarray, np.ndarray, int | None]:
    """``(pair_k, pair_s, first_empty_interval)`` from validity at the midpoints."""
    mask = scenario.valid_mask(grid.mid).T  # (N, n_stances)
    empty = np.flatnonzero(~mask.any(axis=1))
    k, s = np.nonzero(mask)
    return k, s, (int(empty[0]) if len(empty) else None)


def build_model(
    scenario: Scenario, grid: Grid, *, switch_cost: float = 0.0, min_dwell: float = 0.0,
    formulation: str = "hull", relaxed: bool = False, z_bounds: bool = False,
) -> MIModel:
    """Assemble the MI model (or its relaxation ``0 <= z <= 1``) in CVXPY.

    ``z_bounds`` (relaxed only): the bounds of ``z`` are CVXPY parameters
    ``z_lo``, ``z_hi`` (0 and 1), so that fixing ``z`` to a rounding and
    re-solving reuses the compiled problem.
    """
    if formulation not in FORMULATIONS:
        raise ScenarioError("formulation", f"unknown {formulation!r}; choose from {FORMULATIONS}")
    if not switch_cost >= 0.0 or not math.isfinite(switch_cost):
        raise ScenarioError("switch_cost", f"must be a finite number >= 0, got {switch_cost}")
    if not min_dwell >= 0.0 or not math.isfinite(min_dwell):
        raise ScenarioError("min_dwell", f"must be a finite number >= 0 m, got {min_dwell}")
    n = grid.n_intervals
    pair_k, pair_s, empty = valid_pairs(scenario, grid)
    if empty is not None:
        raise ScenarioError("stances", f"no stance valid at xi = {grid.mid[empty]:.6g}")
    n_pairs = len(pair_k)
    core = lipp_boyd_core(scenario, grid)
    z = cp.Variable(n_pairs, boolean=not relaxed, name="z")
    cons = list(core.constraints)
    z_lo = z_hi = None
    if relaxed and z_bounds:
        z_lo = cp.Parameter(n_pairs, name="z_lo", value=np.zeros(n_pairs))
        z_hi = cp.Parameter(n_pairs, name="z_hi", value=np.ones(n_pairs))
        cons += [z >= z_lo, z <= z_hi]
    elif relaxed:
        cons += [z >= 0, z <= 1]
    # exactly one stance per interval
    one = sp.csr_matrix((np.ones(n_pairs), (pair_k, np.arange(n_pairs))), shape=(n, n_pairs))
    cons.append(one @ z == 1)
    b_mid = core.b_mid
    a_parts, b_parts, force_parts, moment_parts = [], [], [], []
    extra = []
    for s_idx, stance in enumerate(scenario.stances):
        idx = np.flatnonzero(pair_s == s_idx)
        if not len(idx):
            continue
        ks = pair_k[idx]
        scatter = sp.csr_matrix((np.ones(len(ks)), (ks, np.arange(len(ks)))), shape=(n, len(ks)))
        dyn = interval_dynamics(scenario, stance, grid.mid[ks])
        zs = z[idx]
        phi = cp.Variable((len(ks), dyn.n_generators), name=f"phi_{stance.name}") \
            if dyn.n_generators else np.zeros((len(ks), 0))
        if formulation == "hull":
            a_s = cp.Variable(len(ks), name=f"a_{stance.name}")
            b_s = cp.Variable(len(ks), name=f"bm_{stance.name}")
            extra += [a_s, b_s]
            cons += stance_dynamics_constraints(dyn, phi, a_s, b_s, force_scale=zs, rhs_scale=zs)
            cons += [b_s >= 0, b_s <= scenario.b_cap * zs]
            a_parts.append(scatter @ a_s)
            b_parts.append(scatter @ b_s)
        elif dyn.n_generators:
            # (1), (2) with the binaries as force limits; (4), (5) are summed below.
            cons += [phi @ dyn.incidence.T <= cp.reshape(zs, (-1, 1), order="C"), phi >= 0]
            force_parts.append([scatter @ (phi @ dyn.B[r]) for r in range(dyn.B.shape[0])])
            moment_parts.append([scatter @ cp.sum(cp.multiply(dyn.arm[:, j, :], phi), axis=1)
                                 for j in range(dyn.arm.shape[1])])
        if dyn.n_generators:
            extra.append(phi)
    if formulation == "hull":
        cons += [core.a == sum(a_parts), b_mid == sum(b_parts)]
    else:
        # (5) and (4) with the sum of every stance's forces (unselected ones are 0).
        dyn0 = interval_dynamics(scenario, scenario.stances[0], grid.mid)
        for r in range(scenario.dim):
            lhs = cp.multiply(dyn0.tangent[:, r], core.a) + cp.multiply(dyn0.normal[:, r], b_mid)
            for parts in force_parts:
                lhs = lhs - parts[r]
            cons.append(lhs == dyn0.rhs[r])
        for j in range(1 if scenario.dim == 2 else 3):
            if moment_parts:
                cons.append(sum(parts[j] for parts in moment_parts) == 0)
    # switch indicators and minimum dwell, on a dense (N, S) view of z (0 where invalid)
    n_st = len(scenario.stances)
    dense_map = sp.csr_matrix((np.ones(n_pairs), (pair_k * n_st + pair_s, np.arange(n_pairs))),
                              shape=(n * n_st, n_pairs))
    zd = cp.reshape(dense_map @ z, (n, n_st), order="C")
    w = None
    if switch_cost > 0.0 and n > 1:
        w = cp.Variable(n - 1, name="w")
        cons += [w >= 0, w <= 1]
        for s_idx in range(n_st):
            cons.append(w >= zd[1:, s_idx] - zd[:-1, s_idx])
    if min_dwell > 0.0:
        cons += _dwell_constraints(grid, zd, n_st, min_dwell, pair_k, pair_s)
    return MIModel(scenario=scenario, grid=grid, core=core, z=z, pair_k=pair_k, pair_s=pair_s,
                   w=w, constraints=cons, switch_cost=float(switch_cost),
                   formulation=formulation, relaxed=relaxed, min_dwell=float(min_dwell),
                   extra_vars=extra, z_lo=z_lo, z_hi=z_hi)


def _dwell_constraints(grid: Grid, zd: cp.Expression, n_st: int, min_dwell: float,
                       pair_k: np.ndarray, pair_s: np.ndarray) -> list:
    """``z_{j,S} >= z_{k,S} - z_{k-1,S}`` for ``j > k`` with ``xi_j < xi_k + D``."""
    n = grid.n_intervals
    xi = grid.xi
    rows_j, rows_k = [], []
    for k in range(n):
        # 1e-9 m: a window that ends exactly on a node does not claim the next interval.
        j_end = int(np.searchsorted(xi, xi[k] + min_dwell - 1e-9, side="left"))
        for j in range(k + 1, min(j_end, n)):
            rows_j.append(j)
            rows_k.append(k)
    if not rows_j:
        return []
    rows_j = np.asarray(rows_j)
    rows_k = np.asarray(rows_k)
    out = []
    for s_idx in range(n_st):
        entered = zd[rows_k, s_idx] - cp.hstack([0.0, zd[:-1, s_idx]])[rows_k]
        out.append(zd[rows_j, s_idx] >= entered)
    return out


# --------------------------------------------------------------------------
# matrix form (for Bonmin and warm starts), via CVXPY's canonicalisation
# --------------------------------------------------------------------------
@dataclass
class LinearForm:
    """``A x = b, G x <= h, lb <= x <= ub`` with the column offset of each variable."""

    A: sp.csr_matrix
    b: np.ndarray
    G: sp.csr_matrix
    h: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    offsets: dict[int, int]
    n: int

    def cols(self, var: cp.Variable) -> np.ndarray:
        """Columns of ``var`` (CVXPY stacks entries in column-major order)."""
        return self.offsets[var.id] + np.arange(var.size)


def linear_form(model: MIModel) -> LinearForm:
    """The linear rows of ``model`` as matrices, from CVXPY's own reductions."""
    core = model.core
    # A linear objective touching every variable keeps them all in the stuffing.
    touch = cp.sum(core.b) + cp.sum(core.c) + cp.sum(core.a) + cp.sum(model.z)
    prob = cp.Problem(cp.Minimize(0 * touch), model.linear_constraints())
    data, _, inverse = prob.get_problem_data(cp.SCIPY)
    offsets = next(i.var_offsets for i in inverse if hasattr(i, "var_offsets"))
    n = data["c"].shape[0]
    empty = sp.csr_matrix((0, n))
    A = sp.csr_matrix(data["A"]) if data["A"] is not None else empty
    G = sp.csr_matrix(data["G"]) if data["G"] is not None else empty
    lb = data.get("lower_bounds")
    ub = data.get("upper_bounds")
    return LinearForm(
        A=A, b=np.asarray(data["b"]) if data["A"] is not None else np.zeros(0),
        G=G, h=np.asarray(data["h"]) if data["G"] is not None else np.zeros(0),
        lb=np.full(n, -np.inf) if lb is None else np.asarray(lb, float),
        ub=np.full(n, np.inf) if ub is None else np.asarray(ub, float),
        offsets=dict(offsets), n=n)


# --------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------
@dataclass
class _Raw:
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


def _time_of(grid: Grid, b: np.ndarray) -> float:
    s = np.sqrt(np.maximum(b, 0.0))
    with np.errstate(divide="ignore"):
        return float(np.sum(2.0 * grid.dxi / (s[:-1] + s[1:])))


def _n_switches(labels: list[str]) -> int:
    return sum(1 for k in range(1, len(labels)) if labels[k] != labels[k - 1])


def _switch_points(grid: Grid, labels: list[str]) -> list[dict[str, Any]]:
    return [{"xi": float(grid.xi[k]), "from": labels[k - 1], "to": labels[k]}
            for k in range(1, len(labels)) if labels[k] != labels[k - 1]]


def _gap(upper: float | None, lower: float | None) -> float | None:
    """Relative gap ``(U - L) / U`` (>= 0), None when either side is missing."""
    if upper is None or lower is None or not (math.isfinite(upper) and math.isfinite(lower)):
        return None
    return max(0.0, (upper - lower) / max(abs(upper), 1e-12))


def _plan_from_raw(model: MIModel, raw: _Raw, method: str, solver: str, build_time: float,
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
    duration = _time_of(grid, b)
    n_sw = _n_switches(labels)
    objective = duration + model.switch_cost * n_sw
    extras.update({
        "switch_points": _switch_points(grid, labels), "n_switches": n_sw,
        "objective": objective,
        "lower_bound": raw.bound,
        "gap": _gap(objective, raw.bound) if raw.bound is not None else None,
    })
    if raw.objective is not None:
        extras["solver_objective"] = raw.objective
    return Plan(scenario=sc, method=method, status=raw.status, xi=grid.xi.copy(),
                speed=np.sqrt(b), stance=labels, duration=duration, solve_time=raw.solve_time,
                build_time=build_time, grid=grid.n_intervals, backend=solver, extras=extras)


def _values(model: MIModel) -> tuple[np.ndarray | None, np.ndarray | None]:
    b = model.core.b.value
    z = model.z.value
    if b is None or z is None:
        return None, None
    return np.asarray(b, float), np.asarray(z, float)


_CVXPY_STATUS = {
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


# --------------------------------------------------------------------------
# solvers
# --------------------------------------------------------------------------
def _solve_scip(model: MIModel, *, time_limit: float | None, gap: float, **_: Any) -> _Raw:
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
        return _Raw(PlanStatus.SOLVER_ERROR, solver_status=str(exc),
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
            b, z = _values(model)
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
    raw = _Raw(status, b, z, objective=value, bound=bound, nodes=nodes,
               solver_status=scip_status, solve_time=elapsed)
    remaining = None if time_limit is None else max(time_limit - elapsed, 0.01)
    return _cross_check_scip(model, raw, remaining, gap)


# SCIP's answer counts as contradicted when a feasible point of the same model is
# better by more than the gap asked for plus this relative slack (HiGHS' and SCIP's
# feasibility tolerances, 1e-7 and 1e-6 on O(1) rows, move T by far less).
_CONTRADICTION_RTOL = 1e-6


def _cross_check_scip(model: MIModel, raw: _Raw, time_limit: float | None, gap: float) -> _Raw:
    """Check SCIP's claim (optimal or infeasible) against the HiGHS surrogate's profile.

    Why: SCIP 10 (pyscipopt 6.3) sometimes prunes the optimum of this MISOCP
    and reports ``optimal`` with a dual bound above a feasible point, e.g. on
    ``complex`` at N = 50 (node on every validity end): 1.885584 s where the
    surrogate's schedule gives 1.871404 s, which SCIP itself confirms with
    ``z`` fixed to it; also on the uniform grid at N = 52 (1.875671 vs
    1.875087 s). The surrogate (:func:`_solve_highs`, same linear rows)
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
            or model.switch_cost > 0.0 or not _has_highs():
        return raw
    b_scip = None if raw.b is None else np.array(raw.b, float)
    z_scip = None if raw.z is None else np.array(raw.z, float)
    t_scip = _time_of(model.grid, b_scip) if b_scip is not None else math.inf
    check = _solve_highs(model, time_limit=time_limit, gap=_DEFAULT_GAP)
    raw.solve_time += check.solve_time
    t_check = _time_of(model.grid, check.b) if check.b is not None else None
    contradicted = t_check is not None and (
        raw.status is PlanStatus.INFEASIBLE
        or t_check < t_scip * (1.0 - gap - _CONTRADICTION_RTOL))
    raw.extras["cross_check"] = {"solver": "highs surrogate", "scip_time": t_scip,
                                 "surrogate_time": t_check, "seconds": check.solve_time}
    raw.extras["scip_contradicted"] = bool(contradicted)
    if not contradicted:
        raw.b, raw.z = b_scip, z_scip
        return raw
    return _Raw(PlanStatus.SUCCESS, np.array(check.b, float), np.array(check.z, float),
                objective=t_check, bound=None, nodes=raw.nodes,
                solver_status=f"{raw.solver_status} (contradicted by the highs surrogate)",
                solve_time=raw.solve_time, extras=raw.extras)


def _solve_highs(model: MIModel, *, time_limit: float | None, gap: float, **_: Any) -> _Raw:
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
        return _Raw(PlanStatus.SOLVER_ERROR, solver_status=str(exc),
                    solve_time=_time.perf_counter() - t0)
    elapsed = _time.perf_counter() - t0
    info = prob.solver_stats.extra_stats
    nodes = int(getattr(info, "mip_node_count", -1)) if info is not None else None
    mip_gap = float(getattr(info, "mip_gap", float("nan"))) if info is not None else float("nan")
    b, z = _values(model)
    status = _CVXPY_STATUS.get(prob.status, PlanStatus.SOLVER_ERROR)
    if prob.status == cp.OPTIMAL_INACCURATE or (prob.status == cp.USER_LIMIT):
        status = PlanStatus.TIME_LIMIT
    if b is None and status is PlanStatus.SUCCESS:
        status = PlanStatus.SOLVER_ERROR
    extras = {"surrogate": "max sum dxi b",
              "surrogate_value": prob.value if b is not None else None,
              "surrogate_gap": mip_gap if math.isfinite(mip_gap) else None}
    # No bound on T: the surrogate optimum is not a certificate for the time objective.
    return _Raw(status, b, z, objective=None, bound=None, nodes=nodes,
                solver_status=str(prob.status), solve_time=elapsed, extras=extras)


def _solve_bonmin(model: MIModel, *, time_limit: float | None, gap: float, **_: Any) -> _Raw:
    """The MINLP through CasADi + Bonmin: linear rows from :func:`linear_form`, ``c^2 <= b``."""
    import casadi as ca

    form = linear_form(model)
    core, grid = model.core, model.grid
    cb, cc, cz = form.cols(core.b), form.cols(core.c), form.cols(model.z)
    x = ca.MX.sym("x", form.n)
    c = x[cc.tolist()]
    t_expr = ca.sum1(ca.DM(2.0 * grid.dxi) / (c[:-1] + c[1:]))
    f = t_expr
    if model.w is not None:
        f = f + model.switch_cost * ca.sum1(x[form.cols(model.w).tolist()])
    rows = []
    lbg, ubg = [], []
    if form.A.shape[0]:
        rows.append(ca.mtimes(ca.DM(form.A.tocsc()), x))
        lbg.append(form.b)
        ubg.append(form.b)
    if form.G.shape[0]:
        rows.append(ca.mtimes(ca.DM(form.G.tocsc()), x))
        lbg.append(np.full(form.G.shape[0], -np.inf))
        ubg.append(form.h)
    rows.append(c * c - x[cb.tolist()])  # convex c_k^2 <= b_k (DESIGN §2(b) hypograph)
    lbg.append(np.full(len(cc), -np.inf))
    ubg.append(np.zeros(len(cc)))
    lbx = form.lb.copy()
    ubx = form.ub.copy()
    lbx[cz] = np.maximum(lbx[cz], 0.0)
    ubx[cz] = np.minimum(ubx[cz], 1.0)
    discrete = np.zeros(form.n, dtype=bool)
    discrete[cz] = True
    # Start from the relaxation (interior-ish, c > 0 where b > 0): Bonmin's NLPs need it.
    x0 = _relaxation_start(model, form)
    bonmin_opts: dict[str, Any] = {"allowable_fraction_gap": float(gap), "algorithm": "B-BB",
                                   "bb_log_level": 0, "nlp_log_level": 0, "sb": "yes",
                                   "integer_tolerance": 1e-6}
    if time_limit is not None:
        bonmin_opts["time_limit"] = float(time_limit)
    opts: dict[str, Any] = {"discrete": discrete.tolist(), "print_time": False,
                            "bonmin": bonmin_opts}
    solver = ca.nlpsol("mi_bonmin", "bonmin", {"x": x, "f": f, "g": ca.vertcat(*rows)}, opts)
    t0 = _time.perf_counter()
    try:
        with _quiet_stdout():
            sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))
    except RuntimeError as exc:
        return _Raw(PlanStatus.SOLVER_ERROR, solver_status=str(exc),
                    solve_time=_time.perf_counter() - t0)
    elapsed = _time.perf_counter() - t0
    stats = solver.stats()
    rs = str(stats.get("return_status", ""))
    xv = np.asarray(sol["x"]).ravel()
    found = stats.get("success", False) or rs in ("SUCCESS", "LIMIT_EXCEEDED")
    if rs == "SUCCESS":
        status = PlanStatus.SUCCESS
    elif rs == "INFEASIBLE":
        status = PlanStatus.INFEASIBLE
    elif "LIMIT" in rs or (time_limit is not None and elapsed >= 0.95 * time_limit):
        status = PlanStatus.TIME_LIMIT
    else:
        status = PlanStatus.SOLVER_ERROR
    if not found or not np.all(np.isfinite(xv)):
        return _Raw(status if status is not PlanStatus.SUCCESS else PlanStatus.SOLVER_ERROR,
                    solver_status=rs, solve_time=elapsed)
    zv = np.round(xv[cz])
    return _Raw(status, xv[cb], zv, objective=float(sol["f"]), bound=None, nodes=None,
                solver_status=rs, solve_time=elapsed)


@contextlib.contextmanager
def _quiet_stdout():
    """Silence stdout (Bonmin prints its node log whatever its log levels say),
    so that ``mctopp plan --json`` stays one JSON object.

    Both levels: the C file descriptor 1 and Python's ``sys.stdout`` (CasADi
    routes solver output through ``sys.stdout`` when it is not the terminal's,
    e.g. under pytest's capture).
    """
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            with contextlib.redirect_stdout(null):
                yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _relaxation_start(model: MIModel, form: LinearForm) -> np.ndarray:
    """Primal start for Bonmin: the relaxation's solution, or a crude guess."""
    relaxed = build_model(model.scenario, model.grid, switch_cost=model.switch_cost,
                          min_dwell=0.0, formulation=model.formulation, relaxed=True)
    x0 = np.zeros(form.n)
    try:
        cp.Problem(cp.Minimize(relaxed.objective), relaxed.constraints).solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return x0
    if relaxed.core.b.value is None:
        return x0
    # Same variable order: the two models are built by the same code.
    rel_vars = [relaxed.core.b, relaxed.core.a, relaxed.core.c, relaxed.z]
    mi_vars = [model.core.b, model.core.a, model.core.c, model.z]
    for rv, mv in zip(rel_vars, mi_vars, strict=True):
        if rv.value is not None and mv.id in form.offsets:
            x0[form.cols(mv)] = np.ravel(rv.value, order="F")
    for rv, mv in zip(relaxed.extra_vars, model.extra_vars, strict=True):
        if isinstance(rv, cp.Variable) and rv.value is not None and mv.id in form.offsets:
            x0[form.cols(mv)] = np.ravel(rv.value, order="F")
    return x0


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


def _solve_relax_round(model: MIModel, *, time_limit: float | None, gap: float, **_: Any) -> _Raw:
    """Certified bound by relaxation + rounding; SCIP with both bounds as cuts if not enough.

    Lower bound: the hull relaxation (Clarabel). Incumbent: the better of two
    roundings of its ``z`` (:func:`sum_up_rounding`, :func:`argmax_rounding`),
    each solved as a fixed schedule. When ``(U - L) / U <= gap`` the
    incumbent is returned as certified; otherwise SCIP solves the MISOCP for
    the remaining time and the better incumbent and the larger bound are kept
    (no cut-off is passed to SCIP, see :func:`_solve_scip`).
    """
    t0 = _time.perf_counter()
    relaxed = model  # built by solve_mi with relaxed=True, z_bounds=True
    sc, grid = relaxed.scenario, relaxed.grid
    rprob = cp.Problem(cp.Minimize(relaxed.objective), relaxed.constraints)
    try:
        rprob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return _Raw(PlanStatus.SOLVER_ERROR, solver_status=str(exc),
                    solve_time=_time.perf_counter() - t0)
    if rprob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        return _Raw(PlanStatus.INFEASIBLE, solver_status=str(rprob.status),
                    solve_time=_time.perf_counter() - t0)
    if relaxed.z.value is None:
        return _Raw(PlanStatus.SOLVER_ERROR, solver_status=str(rprob.status),
                    solve_time=_time.perf_counter() - t0)
    lower = float(rprob.value)
    zr = np.asarray(relaxed.z.value)
    # Two roundings, each solved as the fixed-schedule SOCP that remains: the
    # same compiled problem with z_lo = z_hi = rounding (dwell rows still apply).
    upper = None
    b = z = None
    tried = {}
    for rule, rounder in (("sum-up", sum_up_rounding), ("argmax", argmax_rounding)):
        g = _gap(upper, lower)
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
        value = _time_of(grid, b_r) + relaxed.switch_cost * _n_switches(relaxed.labels(rounded))
        tried[rule] = value
        if upper is None or value < upper:
            upper, b, z = value, b_r, rounded.copy()
    elapsed = _time.perf_counter() - t0
    extras = {"relaxation_bound": lower, "rounding_value": upper, "roundings": tried}
    g = _gap(upper, lower)
    if g is not None and g <= gap:
        return _Raw(PlanStatus.SUCCESS, b, z, objective=upper, bound=lower, nodes=0,
                    solver_status="certified by relaxation", solve_time=elapsed, extras=extras)
    remaining = None if time_limit is None else max(time_limit - elapsed, 0.01)
    model = build_model(sc, grid, switch_cost=relaxed.switch_cost, min_dwell=relaxed.min_dwell,
                        formulation=relaxed.formulation)
    raw = _solve_scip(model, time_limit=remaining, gap=gap)
    raw.solve_time += elapsed
    raw.extras.update(extras)
    scip_value = None
    if raw.b is not None:
        scip_value = _time_of(grid, raw.b) + model.switch_cost * _n_switches(model.labels(raw.z))
    if b is not None and (scip_value is None or upper < scip_value):
        # The rounding stays the incumbent (SCIP stopped early or found nothing better).
        status = raw.status if raw.status in (PlanStatus.TIME_LIMIT, PlanStatus.SUCCESS) \
            else PlanStatus.TIME_LIMIT
        raw = _Raw(status, b, z, objective=upper, bound=max(lower, raw.bound or lower),
                   nodes=raw.nodes, solver_status=raw.solver_status, solve_time=raw.solve_time,
                   extras=extras)
    elif raw.bound is not None:
        raw.bound = max(raw.bound, lower)
    return raw


@dataclass(frozen=True)
class SolverInfo:
    """One MI solver: how to tell whether it imports, and how to run it."""

    name: str
    description: str
    available: Callable[[], bool]
    run: Callable[..., _Raw]
    certifies: bool  # returns a proven lower bound on the objective


def _has_scip() -> bool:
    return "SCIP" in cp.installed_solvers()


def _has_highs() -> bool:
    return "HIGHS" in cp.installed_solvers()


def _has_bonmin() -> bool:
    try:
        import casadi
    except ImportError:
        return False
    return bool(casadi.has_nlpsol("bonmin"))


def _has_clarabel_scip() -> bool:
    return "CLARABEL" in cp.installed_solvers() and _has_scip()


SOLVERS: dict[str, SolverInfo] = {
    "scip": SolverInfo("scip", "MISOCP through CVXPY + SCIP", _has_scip, _solve_scip, True),
    "bonmin": SolverInfo("bonmin", "MINLP through CasADi + Bonmin (B-BB, c^2 <= b)",
                         _has_bonmin, _solve_bonmin, False),
    "highs": SolverInfo("highs", "MILP surrogate max sum b (HiGHS), exact time afterwards",
                        _has_highs, _solve_highs, False),
    "relax-round": SolverInfo("relax-round", "hull relaxation bound + rounding; SCIP fallback",
                              _has_clarabel_scip, _solve_relax_round, True),
}


def available_solvers() -> list[str]:
    """Names of the MI solvers whose imports work here."""
    return [name for name, info in SOLVERS.items() if info.available()]


def _solver(name: str) -> SolverInfo:
    if name not in SOLVERS:
        raise SolverNotFound(f"unknown MI solver {name!r}; choose from {', '.join(SOLVERS)}")
    info = SOLVERS[name]
    if not info.available():
        hint = {"scip": "pip install pyscipopt", "highs": "pip install highspy",
                "bonmin": "a CasADi build with the bonmin plugin",
                "relax-round": "pip install clarabel pyscipopt"}[name]
        raise SolverNotFound(f"MI solver {name!r} is not available ({hint})")
    return info


def _no_stance_plan(scenario: Scenario, grid: Grid, method: str, solver: str) -> Plan | None:
    _, _, empty = valid_pairs(scenario, grid)
    if empty is None:
        return None
    return Plan(scenario=scenario, method=method, status=PlanStatus.INFEASIBLE,
                failure=Failure(float(grid.mid[empty]), "no valid stance"),
                grid=grid.n_intervals, backend=solver, extras={"solver": solver, "gap": None})


# --------------------------------------------------------------------------
# public entry points
# --------------------------------------------------------------------------
def solve_mi(
    scenario: Scenario,
    grid: int | Grid = 50,
    solver: str = "scip",
    switch_cost: float = 0.0,
    min_dwell: float = 0.0,
    time_limit: float | None = None,
    *,
    formulation: str = "hull",
    gap: float = _DEFAULT_GAP,
) -> Plan:
    """Minimum-time stance selection on a grid (DESIGN §2(c)); method ``"mi"``.

    ``grid``: number of intervals (a :func:`~formulations.discretize.validity_grid`)
    or a :class:`Grid`; ``switch_cost``
    in seconds per switch; ``min_dwell`` in metres of arc length;
    ``time_limit`` in seconds; ``gap`` the relative MIP gap at which the
    solver stops. Returns a :class:`Plan` with one stance per interval and
    ``extras``: ``switch_points`` (grid nodes where the stance changes),
    ``n_switches``, ``objective`` (``T + lambda * switches``), ``lower_bound``
    and ``gap`` (proven, where the solver certifies one; ``None`` for the
    highs surrogate and Bonmin), ``nodes``, ``solver_status``. A time limit
    gives status ``time_limit`` with the incumbent, or with no samples when
    there is none.
    """
    info = _solver(solver)
    g = as_grid(scenario, grid)
    early = _no_stance_plan(scenario, g, "mi", solver)
    if early is not None:
        return early
    if time_limit is not None and not time_limit > 0:
        raise ScenarioError("time_limit", f"must be > 0 s, got {time_limit}")
    t0 = _time.perf_counter()
    # CVXPY's bound propagation evaluates 0 ** -1 for inv_pos at b = 0: harmless, silenced.
    with np.errstate(divide="ignore", invalid="ignore"):
        # relax-round starts from the relaxation and builds the MI model only if needed.
        model = build_model(scenario, g, switch_cost=switch_cost, min_dwell=min_dwell,
                            formulation=formulation, relaxed=solver == "relax-round",
                            z_bounds=solver == "relax-round")
        build = _time.perf_counter() - t0
        raw = info.run(model, time_limit=time_limit, gap=gap)
    labels = model.labels(raw.z) if raw.z is not None else None
    plan = _plan_from_raw(model, raw, "mi", solver, build, labels=labels)
    if plan.extras.get("gap") is None and raw.bound is not None and plan.duration is not None:
        plan.extras["gap"] = _gap(plan.extras["objective"], raw.bound)
    plan.extras["min_dwell"] = float(min_dwell)
    return plan


def solve_relaxation(
    scenario: Scenario,
    grid: int | Grid = 50,
    switch_cost: float = 0.0,
    min_dwell: float = 0.0,
    *,
    formulation: str = "hull",
    check: bool = True,
) -> Plan:
    """The continuous relaxation ``0 <= z <= 1`` (Clarabel): a lower bound on the MI.

    Method ``"relaxation"``. Intervals are labelled with every stance of
    relaxed ``z > 1e-6``, largest first (``"A|B"`` where fractional, one
    name where integral). The profile is feasible for the *relaxed* model;
    for a fractional interval the hull lets each stance sit at its own
    ``b``, so it may be outside the fixed-``b`` chatter set that
    :meth:`Plan.check` verifies: ``extras["check_ok"]`` says whether it is
    (``check=False`` skips that LP per interval), and nothing else is
    claimed. ``extras["fractional_intervals"]`` counts the fractional
    intervals; ``extras["objective"]`` is the relaxation's
    optimum (``T`` plus the relaxed switch cost), the lower bound.
    """
    g = as_grid(scenario, grid)
    early = _no_stance_plan(scenario, g, "relaxation", "clarabel")
    if early is not None:
        return early
    t0 = _time.perf_counter()
    model = build_model(scenario, g, switch_cost=switch_cost, min_dwell=min_dwell,
                        formulation=formulation, relaxed=True)
    build = _time.perf_counter() - t0
    prob = cp.Problem(cp.Minimize(model.objective), model.constraints)
    t1 = _time.perf_counter()
    try:
        with np.errstate(divide="ignore", invalid="ignore"):  # see solve_mi
            prob.solve(solver=cp.CLARABEL)
        status = _CVXPY_STATUS.get(prob.status, PlanStatus.SOLVER_ERROR)
    except cp.error.SolverError as exc:
        status = PlanStatus.SOLVER_ERROR
        prob_status = str(exc)
    else:
        prob_status = str(prob.status)
    elapsed = _time.perf_counter() - t1
    b, z = _values(model)
    if b is None:
        status = status if status is not PlanStatus.SUCCESS else PlanStatus.SOLVER_ERROR
    raw = _Raw(status, b, z, objective=prob.value if b is not None else None,
               bound=float(prob.value) if b is not None else None,
               solver_status=prob_status, solve_time=elapsed)
    plan = _plan_from_raw(model, raw, "relaxation", "clarabel", build)
    if plan.duration is not None and z is not None:
        labels = plan.stance
        # The relaxation's own objective is the bound; the labelled-switch count is not.
        plan.extras["objective"] = float(prob.value)
        plan.extras["gap"] = None
        plan.extras["fractional_intervals"] = sum(CHATTER_SEPARATOR in lab for lab in labels)
        plan.extras["switch_points"] = _switch_points(g, labels)
        if check:
            _flag_chatter_check(plan)
    return plan


def _flag_chatter_check(plan: Plan) -> None:
    """``extras["check_ok"]``: does Plan.check certify the fractional labels?"""
    # Clarabel's feasibility tolerance (1e-8 relative) on force rows scaled by
    # the total force limit; a larger residual means the hull point lies
    # outside the fixed-b chatter set that Plan.check verifies.
    tol = 1e-6 * sum(c.max_force for c in plan.scenario.contacts)
    try:
        report = plan.check()
    except MctoppError as exc:  # the checker's own LP failed: say so, claim nothing
        plan.extras["check_residual"] = None
        plan.extras["check_ok"] = False
        plan.extras["check_error"] = str(exc)
        return
    plan.extras["check_residual"] = report.dynamics_residual
    plan.extras["check_ok"] = report.ok(force_tol=max(tol, 1e-9), speed_tol=1e-9)
