"""Lipp-Boyd minimum-time SOCP on a fixed stance schedule (docs/design.md, "Methods").

Grid ``xi_0 = 0 < ... < xi_N = L`` (m). Variables: ``b_k >= 0`` (m^2/s^2) and
``c_k`` (m/s) on nodes, ``a_k`` (m/s^2) and the scheduled stance's force
multipliers ``phi_k`` on intervals. Constraints::

    b_{k+1} - b_k = 2 a_k dxi_k                           (kinematics)
    eqs. (4), (5) at xi_m,k with u = a_k, b = (b_k + b_{k+1}) / 2
    phi_k >= 0, per-contact sum(phi_k) <= 1               (1), (2)
    0 <= b_k <= s_max^2,  b_0 = s_start^2,  b_N = s_end^2
    0 <= c_k,  c_k^2 <= b_k   (i.e. c_k <= sqrt(b_k))

and the objective ``T = sum_k 2 dxi_k / (c_k + c_{k+1})`` (s), convex and
decreasing in ``c`` so that ``c_k = sqrt(b_k)`` at the optimum. Two backends
solve the same model:

``cvxpy``   :mod:`formulations.lipp_boyd` (CVXPY) compiled once to conic form
            and solved by Clarabel (SOCP; ``inv_pos`` and ``sqrt`` are cones);
``casadi``  the smooth NLP above (``c_k^2 <= b_k`` as a nonlinear inequality,
            every other constraint one sparse linear map) solved by IPOPT
            (the MX graph is expanded to SX: with MX the Hessian made IPOPT
            ~100x slower at N = 2000).

Default tolerances (chosen so that both backends agree to 1e-6 relative in
duration on every built-in scenario, see tests/test_socp.py): Clarabel
``tol_gap_abs = tol_gap_rel = tol_feas = 1e-9`` (re-solved at 1e-8, then 1e-7
while it answers AlmostSolved; the tolerance used is in
``extras["tolerance"]``); IPOPT ``tol = 1e-10``,
``constr_viol_tol = 1e-9`` (N), ``bound_relax_factor = 1e-11``,
``acceptable_*`` disabled (an acceptable point is reported as
``solver_error``, not success).

The returned :class:`~formulations.plan.Plan` samples the grid nodes with
``speed = sqrt(b)`` (``b`` clipped to ``[0, s_max^2]``; the clip moves ``b``
by at most the solver's feasibility tolerance) and the duration recomputed
from those speeds by the same formula. Solver statuses map to
:class:`~formulations.plan.PlanStatus`; the solver's own status is kept in
``plan.extras["solver_status"]``. Successful plans pass
``Plan.check().ok(1e-6)`` (N, N m and per-contact ``sum(phi) - 1``): the
solvers' feasibility tolerances are 1e-9 relative on O(1e3) N data.

CVXPY parameters (DPP) are not used: nothing in the toolkit re-solves one
(grid, schedule) with changed numbers, and any new grid or schedule changes
the problem's sparsity, so a parametrised build would only add the cost of
canonicalising parameter-affine data. The model is built once per call and
vectorised (one constraint block per stance and equation row).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp

from .dynamics import SparseRows, sparse_rows, stack_sparse
from .model import Scenario
from .oracle import EXACT_BACKEND, make_stance_oracle
from .plan import Failure, Plan, PlanStatus
from .registry import Entry, Registry

if TYPE_CHECKING:  # the grids and schedules are imported where a problem is built:
    # the command line imports this module for SOCP_BACKENDS' names only
    from .discretize import Grid
    from .schedules import Schedule

log = logging.getLogger(__name__)

# 1e-9: the tightest that Clarabel reaches on every grid we tried (at 1e-10
# the primal residual stalls near 1e-10 and Clarabel stops with AlmostSolved,
# e.g. double_integrator at N = 400, 800, 2000).
CLARABEL_DEFAULTS = {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9,
                     "max_iter": 500}
# Tolerance multipliers tried in turn while Clarabel answers AlmostSolved
# (only without user solver_opts, which are taken as given).
CLARABEL_RETRY = (1.0, 10.0, 100.0)
# bound_relax_factor: IPOPT relaxes phi >= 0 and sum(phi) <= 1 by 1e-8 by
# default, which with 600 N generators shows up as 2e-6 N in Plan.check().
IPOPT_DEFAULTS = {"tol": 1e-10, "constr_viol_tol": 1e-9, "acceptable_iter": 0,
                  "bound_relax_factor": 1e-11, "max_iter": 3000, "print_level": 0,
                  "sb": "yes"}

# Clarabel's raw statuses -> plan status (cf. cvxpy's clarabel_conif STATUS_MAP).
_CLARABEL_STATUS = {
    "Solved": PlanStatus.SUCCESS,
    "PrimalInfeasible": PlanStatus.INFEASIBLE,
    "AlmostPrimalInfeasible": PlanStatus.INFEASIBLE,
    "MaxTime": PlanStatus.TIME_LIMIT,
}
# IPOPT return_status -> plan status; anything else (acceptable level, max
# iterations, restoration failure, ...) is a solver error.
IPOPT_STATUS = {
    "Solve_Succeeded": PlanStatus.SUCCESS,
    "Infeasible_Problem_Detected": PlanStatus.INFEASIBLE,
    "Maximum_CpuTime_Exceeded": PlanStatus.TIME_LIMIT,
    "Maximum_WallTime_Exceeded": PlanStatus.TIME_LIMIT,
}


@dataclass
class _Solved:
    """What a backend hands back: node values of ``b`` and bookkeeping."""

    status: PlanStatus
    solver_status: str
    b: np.ndarray | None
    objective: float | None
    build_time: float
    solve_time: float
    extras: dict


def empty_polygon_interval(scenario: Scenario, schedule: Schedule) -> tuple[int, str] | None:
    """First interval whose scheduled polygon at the midpoint admits no speed, or None.

    Uses the exact oracle's ``b_range`` (eq. (7), :data:`~formulations.oracle.EXACT_BACKEND`);
    an interval is dead when ``P_S(xi_m)`` is empty or ``b_min,S > s_max^2``.
    """
    mid = schedule.grid.mid
    first: tuple[int, str] | None = None
    for name in schedule.names:
        idx = schedule.intervals_of(name)
        oracle = make_stance_oracle(scenario, scenario.stance(name), EXACT_BACKEND)
        lo, hi = oracle.b_range(mid[idx])
        dead = idx[(lo > hi) | (lo > scenario.b_cap)]
        if dead.size and (first is None or dead[0] < first[0]):
            first = (int(dead[0]), name)
    return first


def solve_socp(scenario: Scenario, schedule: str | Schedule | list[str], grid: int | Grid = 200,
               backend: str = "cvxpy", *, presolve: bool = True, time_limit: float | None = None,
               solver_opts: dict | None = None) -> Plan:
    """Minimum-time speed profile on a fixed stance schedule (module docstring).

    ``schedule``: a resolved :class:`~formulations.schedules.Schedule`, or any
    source of :func:`~formulations.schedules.make_schedule` that needs no
    automaton (``single:NAME``, a TOML file, one stance name per interval;
    ``auto*`` only for a single-stance scenario: the ``auto*`` schedules of
    several stances are resolved above, by :func:`comparisons.methods.resolve_schedule`);
    ``grid``: number of intervals (a :func:`~formulations.discretize.validity_grid`,
    or the grid of a :class:`Schedule` with that many intervals) or a :class:`Grid`;
    ``backend``: a name of :data:`SOCP_BACKENDS`. ``presolve`` reports ``infeasible``
    without calling the solver when a scheduled polygon is empty at a
    midpoint (exact check with the faces oracle). ``time_limit`` in seconds;
    ``solver_opts`` override the defaults above.
    """
    from .schedules import grid_for, make_schedule

    runner = SOCP_BACKENDS.require(backend).target
    g = grid_for(scenario, grid, schedule)
    method = "socp"
    sched = make_schedule(scenario, schedule, g)
    if presolve:
        dead = empty_polygon_interval(scenario, sched)
        if dead is not None:
            k, name = dead
            return _infeasible(scenario, sched, method, backend, "presolve: empty polygon",
                               Failure(float(g.mid[k]), f"stance {name!r} admits no speed "
                                       f"at xi = {g.mid[k]:.6g} m (empty polygon)"), 0.0, 0.0)
    out = runner(scenario, sched, time_limit, solver_opts or {})
    if out.status is PlanStatus.INFEASIBLE:
        return _infeasible(scenario, sched, method, backend, out.solver_status,
                           Failure(0.0, "no speed profile satisfies the schedule's "
                                   f"constraints ({backend}: {out.solver_status})"),
                           out.build_time, out.solve_time)
    extras = {"solver_status": out.solver_status, "objective": out.objective,
              "schedule": sched.source, "schedule_notes": list(sched.notes), **out.extras}
    if out.status is not PlanStatus.SUCCESS or out.b is None:
        status = out.status if out.status is not PlanStatus.SUCCESS else PlanStatus.SOLVER_ERROR
        return Plan(scenario, method, status, xi=g.xi, speed=np.zeros(0),
                    stance=list(sched.stances), duration=None, build_time=out.build_time,
                    solve_time=out.solve_time,
                    grid=g.n_intervals, backend=backend, extras=extras)
    b = np.clip(out.b, 0.0, scenario.b_cap)
    b[0], b[-1] = scenario.start_speed**2, scenario.end_speed**2
    return Plan(scenario, method, PlanStatus.SUCCESS, xi=g.xi, speed=np.sqrt(b),
                stance=list(sched.stances), build_time=out.build_time, solve_time=out.solve_time,
                grid=g.n_intervals, backend=backend, extras=extras)


def _infeasible(scenario: Scenario, sched: Schedule, method: str, backend: str, status: str,
                failure: Failure, build_time: float, solve_time: float) -> Plan:
    return Plan(scenario, method, PlanStatus.INFEASIBLE, xi=sched.grid.xi, speed=np.zeros(0),
                stance=list(sched.stances), duration=None, failure=failure,
                build_time=build_time, solve_time=solve_time, grid=sched.grid.n_intervals,
                backend=backend, extras={"solver_status": status, "schedule": sched.source})


# -- CVXPY + Clarabel ---------------------------------------------------------
@dataclass
class CvxpyStanceBlock:
    """One stance's part of the CVXPY model: its intervals, the rows (1)-(5) there, its
    generator weights ``phi`` (``None`` without contacts) and its constraints, (5)
    first (``dim`` rows), then (4) (one per moment row), then the cone rows."""

    name: str
    intervals: np.ndarray
    dynamics: Any
    phi: Any
    constraints: list[Any]


def build_cvxpy_model(scenario: Scenario,
                      schedule: Schedule) -> tuple[Any, list[CvxpyStanceBlock]]:
    """The Lipp-Boyd core (:func:`formulations.lipp_boyd.lipp_boyd_core`) and one
    vectorised block per scheduled stance (:class:`CvxpyStanceBlock`)."""
    import cvxpy as cp

    from .discretize import interval_dynamics
    from .lipp_boyd import lipp_boyd_core, stance_dynamics_constraints

    g = schedule.grid
    core = lipp_boyd_core(scenario, g)
    blocks = []
    for name in schedule.names:
        idx = schedule.intervals_of(name)
        dyn = interval_dynamics(scenario, scenario.stance(name), g.mid[idx])
        phi = (cp.Variable((len(idx), dyn.n_generators), name=f"phi_{name}")
               if dyn.n_generators else None)
        blocks.append(CvxpyStanceBlock(name, idx, dyn, phi, stance_dynamics_constraints(
            dyn, phi, core.a[idx], core.b_mid[idx])))
    return core, blocks


def build_cvxpy_problem(scenario: Scenario, schedule: Schedule) -> tuple[Any, Any]:
    """The CVXPY problem and its ``b`` variable (one vectorised block per stance)."""
    import cvxpy as cp

    core, blocks = build_cvxpy_model(scenario, schedule)
    constraints = list(core.constraints)
    for block in blocks:
        constraints += block.constraints
    return cp.Problem(cp.Minimize(core.time), constraints), core.b


def _solve_cvxpy(scenario: Scenario, schedule: Schedule, time_limit: float | None,
                 opts: dict) -> _Solved:
    import cvxpy as cp

    t0 = time.perf_counter()
    problem, b = build_cvxpy_problem(scenario, schedule)
    data, chain, inverse = problem.get_problem_data(cp.CLARABEL)
    build = time.perf_counter() - t0
    settings = {**CLARABEL_DEFAULTS, **opts}
    if time_limit is not None:
        settings["time_limit"] = float(time_limit)
    t1 = time.perf_counter()
    history = []
    # AlmostSolved = only Clarabel's reduced tolerances met. Re-solve at 10x and
    # 100x looser tolerances (stated in extras["tolerance"]) before giving up:
    # large grids (e.g. arc_single at N = 2000) hit Clarabel's precision floor
    # near 1e-9 with a last-step jump of the primal residual.
    ladder = (1.0,) if opts else CLARABEL_RETRY
    for factor in ladder:
        trial = dict(settings)
        for key in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
            trial[key] = settings[key] * factor
        raw = chain.solver.solve_via_data(data, warm_start=False, verbose=False,
                                          solver_opts=trial)
        history.append(f"{raw.status} at {trial['tol_feas']:.0e}")
        if str(raw.status) != "AlmostSolved":
            break
    inverse[-1].solver_options = trial  # read back by the chain's invert()
    solve = time.perf_counter() - t1
    raw_status = str(raw.status)
    status = _CLARABEL_STATUS.get(raw_status, PlanStatus.SOLVER_ERROR)
    values = None
    objective = None
    if status is PlanStatus.SUCCESS:
        problem.unpack_results(raw, chain, inverse)
        values = np.asarray(b.value, float)
        objective = float(problem.value)
    return _Solved(status, raw_status, values, objective, build, solve,
                   {"iterations": int(raw.iterations), "solver": "clarabel",
                    "tolerance": trial["tol_feas"], "attempts": history})


# -- CasADi + IPOPT -------------------------------------------------------------
@dataclass
class LinearLayout:
    """The model's linear part ``lbg <= A x <= ubg`` with ``x = [b, c, a, phi...]``."""

    A: sp.csr_matrix
    lbg: np.ndarray
    ubg: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    n_nodes: int


def build_linear_layout(scenario: Scenario, schedule: Schedule) -> LinearLayout:
    """Assemble the kinematics, (1), (2), (4), (5) and bounds as one sparse system.

    The stance rows are :func:`formulations.dynamics.sparse_rows` of the one
    statement at the midpoints, with ``u = a_k`` and ``b = (b_k + b_k+1) / 2``
    (the same rows as the CVXPY model's :func:`~formulations.dynamics.cvxpy_constraints`).
    """
    from .discretize import interval_dynamics

    g = schedule.grid
    n = g.n_intervals
    nb, nc = n + 1, n + 1
    ib, ic, ia = 0, nb, nb + nc
    col = ia + n
    # b_{k+1} - b_k - 2 dxi_k a_k = 0
    k = np.arange(n)
    blocks = [SparseRows(rows=np.concatenate([k, k, k]),
                         cols=np.concatenate([ib + k + 1, ib + k, ia + k]),
                         vals=np.concatenate([np.ones(n), -np.ones(n), -2.0 * g.dxi]),
                         lower=np.zeros(n), upper=np.zeros(n), n_equalities=n)]
    for name in schedule.names:
        idx = schedule.intervals_of(name)
        K = len(idx)
        dyn = interval_dynamics(scenario, scenario.stance(name), g.mid[idx])
        ng = dyn.n_generators
        phi_col = col + np.arange(K)[:, None] * ng + np.arange(ng)[None, :]  # (K, ng)
        col += K * ng
        blocks.append(sparse_rows(dyn, u=[(ia + idx, 1.0)],
                                  b=[(ib + idx, 0.5), (ib + idx + 1, 0.5)], phi_cols=phi_col))
    A, lbg, ubg = stack_sparse(blocks, col)
    lbx = np.zeros(col)
    ubx = np.full(col, np.inf)
    ubx[ib:ib + nb] = scenario.b_cap
    lbx[ib], ubx[ib] = scenario.start_speed**2, scenario.start_speed**2
    lbx[ib + n], ubx[ib + n] = scenario.end_speed**2, scenario.end_speed**2
    ubx[ic:ic + nc] = scenario.max_speed
    lbx[ic], ubx[ic] = scenario.start_speed, scenario.start_speed
    lbx[ic + n], ubx[ic + n] = scenario.end_speed, scenario.end_speed
    lbx[ia:ia + n], ubx[ia:ia + n] = -np.inf, np.inf
    return LinearLayout(A, lbg, ubg, lbx, ubx, nb)


def initial_guess(scenario: Scenario, schedule: Schedule, lay: LinearLayout) -> np.ndarray:
    """Half of the scheduled speed limit ``min(s_max^2, b_max,S)`` at each node.

    IPOPT converges from infeasible points; a guess inside the speed limits
    keeps it away from the singular ``c_k + c_k+1 = 0`` of the objective.
    """
    g = schedule.grid
    bmax = np.full(g.n_intervals, scenario.b_cap)
    for name in schedule.names:
        idx = schedule.intervals_of(name)
        oracle = make_stance_oracle(scenario, scenario.stance(name), EXACT_BACKEND)
        _, hi = oracle.b_range(g.mid[idx])
        bmax[idx] = np.minimum(bmax[idx], np.where(np.isfinite(hi), hi, scenario.b_cap))
    node = np.concatenate([[bmax[0]], np.minimum(bmax[:-1], bmax[1:]), [bmax[-1]]])
    b = np.clip(0.5 * np.maximum(node, 0.0), lay.lbx[:lay.n_nodes], lay.ubx[:lay.n_nodes])
    x0 = np.zeros(lay.A.shape[1])
    n = lay.n_nodes
    x0[:n] = b
    x0[n:2 * n] = 0.99 * np.sqrt(b)
    x0[n], x0[2 * n - 1] = scenario.start_speed, scenario.end_speed
    x0[2 * n:3 * n - 1] = np.diff(b) / (2.0 * g.dxi)
    x0[3 * n - 1:] = 1e-3  # interior of phi >= 0
    return x0


def _solve_casadi(scenario: Scenario, schedule: Schedule, time_limit: float | None,
                  opts: dict) -> _Solved:
    import casadi as ca

    t0 = time.perf_counter()
    lay = build_linear_layout(scenario, schedule)
    n = lay.n_nodes
    nx = lay.A.shape[1]
    x = ca.MX.sym("x", nx)
    b, c = x[:n], x[n:2 * n]
    dxi = ca.DM(schedule.grid.dxi)
    T = ca.sum1(2.0 * dxi / (c[:-1] + c[1:]))
    csc = lay.A.tocsc()
    A = ca.DM(ca.Sparsity(csc.shape[0], csc.shape[1], csc.indptr.tolist(), csc.indices.tolist()),
              csc.data)
    # c_k^2 <= b_k on interior nodes; c_0, c_N are fixed by bounds (as in lipp_boyd_core:
    # the constraint at b = 0 would have a zero gradient and break LICQ).
    gexpr = ca.vertcat(ca.mtimes(A, x), c[1:-1] * c[1:-1] - b[1:-1])
    lbg = np.concatenate([lay.lbg, np.full(n - 2, -np.inf)])
    ubg = np.concatenate([lay.ubg, np.zeros(n - 2)])
    ipopt = {**IPOPT_DEFAULTS, **opts}
    if time_limit is not None:
        ipopt["max_wall_time"] = float(time_limit)
    solver = ca.nlpsol("socp", "ipopt", {"x": x, "f": T, "g": gexpr},
                       {"ipopt": ipopt, "print_time": False, "expand": True})
    x0 = initial_guess(scenario, schedule, lay)
    build = time.perf_counter() - t0
    t1 = time.perf_counter()
    sol = solver(x0=x0, lbx=lay.lbx, ubx=lay.ubx, lbg=lbg, ubg=ubg)
    solve = time.perf_counter() - t1
    stats = solver.stats()
    raw = str(stats.get("return_status", "unknown"))
    status = IPOPT_STATUS.get(raw, PlanStatus.SOLVER_ERROR)
    xs = np.asarray(sol["x"]).ravel()
    values = xs[:n] if status is PlanStatus.SUCCESS else None
    objective = float(sol["f"]) if status is PlanStatus.SUCCESS else None
    return _Solved(status, raw, values, objective, build, solve,
                   {"iterations": int(stats.get("iter_count", -1)), "solver": "ipopt"})


def _has_ipopt() -> bool:
    import casadi

    return bool(casadi.has_nlpsol("ipopt"))


# The two modelling backends of the same SOCP (module docstring).
SOCP_BACKENDS = Registry("SOCP backend", [
    Entry("cvxpy", "CVXPY compiled to conic form, solved by Clarabel", ("cvxpy", "clarabel"),
          "pip install cvxpy clarabel", target=_solve_cvxpy),
    Entry("casadi", "the smooth NLP (c_k^2 <= b_k) solved by IPOPT through CasADi",
          ("casadi",), "pip install casadi", _has_ipopt, target=_solve_casadi),
])
BACKENDS = tuple(SOCP_BACKENDS)  # the names, for callers of the former tuple
