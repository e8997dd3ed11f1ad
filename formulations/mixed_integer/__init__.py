"""Mixed-integer stance selection on the Lipp-Boyd grid.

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
(a chattering interval is such a convex combination; the hull additionally
lets the stances sit at different ``b``). The scaled form's relaxation lets
the fractional stances pool their contacts at one ``(a, b)`` -- forces of
stance A may balance the moment of stance B's forces -- which is weaker
whenever the union of the contacts can do more than either stance alone
(generic in 3-D with vector moments, and already in 2-D). Its price is
size: the hull has ``2`` more continuous variables and ``dim + (1 or 3)``
more equality rows per (interval, stance); the scaled form has those rows
once per interval. Measured on ``complex``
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

Layout (one module per solver front end): :mod:`.model` (the CVXPY model,
:func:`build_model`, and its matrix form :func:`linear_form`),
:mod:`.results` (a run's raw result and its :class:`~formulations.plan.Plan`),
:mod:`.scip_`, :mod:`.bonmin_`, :mod:`.highs_`, :mod:`.relax_round_`,
:mod:`.solvers` (the registry :data:`SOLVERS`); this module holds the entry
points :func:`solve_mi` and :func:`solve_relaxation`. Every duration is the
chord rule of :mod:`formulations.timelaw` on the node values of ``b``.
"""

from __future__ import annotations

import time as _time

import cvxpy as cp
import numpy as np

from ..discretize import Grid, as_grid
from ..errors import MctoppError, ScenarioError
from ..model import Scenario
from ..plan import CHATTER_SEPARATOR, Failure, Plan, PlanStatus
from .bonmin_ import solve_bonmin
from .highs_ import solve_highs
from .model import FORMULATIONS, LinearForm, MIModel, build_model, linear_form, valid_pairs
from .relax_round_ import argmax_rounding, solve_relax_round, sum_up_rounding
from .results import CVXPY_STATUS, DEFAULT_GAP, Raw, gap_of, plan_from_raw, switch_points, values
from .scip_ import SCIP_DEFAULTS, solve_scip
from .solvers import SOLVERS, SolverInfo, available_solvers, get_solver

__all__ = ["FORMULATIONS", "SCIP_DEFAULTS", "SOLVERS", "LinearForm", "MIModel", "SolverInfo",
           "argmax_rounding", "available_solvers", "build_model", "linear_form", "solve_bonmin",
           "solve_highs", "solve_mi", "solve_relax_round", "solve_relaxation", "solve_scip",
           "sum_up_rounding", "valid_pairs"]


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
    gap: float = DEFAULT_GAP,
) -> Plan:
    """Minimum-time stance selection on a grid (module docstring); method ``"mi"``.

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
    info = get_solver(solver)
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
    plan = plan_from_raw(model, raw, "mi", solver, build, labels=labels)
    if plan.extras.get("gap") is None and raw.bound is not None and plan.duration is not None:
        plan.extras["gap"] = gap_of(plan.extras["objective"], raw.bound)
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
        status = CVXPY_STATUS.get(prob.status, PlanStatus.SOLVER_ERROR)
    except cp.error.SolverError as exc:
        status = PlanStatus.SOLVER_ERROR
        prob_status = str(exc)
    else:
        prob_status = str(prob.status)
    elapsed = _time.perf_counter() - t1
    b, z = values(model)
    if b is None:
        status = status if status is not PlanStatus.SUCCESS else PlanStatus.SOLVER_ERROR
    raw = Raw(status, b, z, objective=prob.value if b is not None else None,
               bound=float(prob.value) if b is not None else None,
               solver_status=prob_status, solve_time=elapsed)
    plan = plan_from_raw(model, raw, "relaxation", "clarabel", build)
    if plan.duration is not None and z is not None:
        labels = plan.stance
        # The relaxation's own objective is the bound; the labelled-switch count is not.
        plan.extras["objective"] = float(prob.value)
        plan.extras["gap"] = None
        plan.extras["fractional_intervals"] = sum(CHATTER_SEPARATOR in lab for lab in labels)
        plan.extras["switch_points"] = switch_points(g, labels)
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
