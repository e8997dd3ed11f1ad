"""Sensitivity of the minimum time to the CoM path: ``dT/dtheta`` on a fixed stance schedule.

``theta`` are the path's control points (the ``[path] points`` of the scenario,
``n x d`` metres); the path is the natural cubic spline through them,
re-parameterised by arc length (:class:`~formulations.model.Path`). ``T(theta)``
is the optimal value of the Lipp-Boyd SOCP (:mod:`formulations.socp`) on a
**fixed** schedule.

**What is held fixed when the path moves** (the definition of the
parametrised problem; docs/design.md, "Path optimisation"):

* the grid and the schedule in *normalised* arc length ``s = xi / L``: node
  ``k`` sits at ``xi_k(theta) = s_k L(theta)`` and interval ``k`` keeps its
  stance (:class:`NormalisedSchedule`);
* the contacts (fixed points in the world with fixed cones) and, for
  explicit stances, the validity windows in ``xi / L``: a window
  ``[lo, hi]`` of a path of length ``L0`` becomes ``[lo, hi] L / L0``
  (:func:`moved_scenario`). Why ``xi / L`` and not ``xi``: the windows of
  the built-ins describe where along the path a stance is usable ("over the
  gap", "after the crest"); a path that gets shorter or longer stretches
  those stretches with it, and a validity end stays on the same grid node,
  so the schedule stays valid and ``T`` stays differentiable in ``theta``.
  Windows held in absolute ``xi`` would slide over the nodes and make ``T``
  jump whenever an end crossed one;
* for terrain scenarios the stances are *derived* from the path
  (:mod:`formulations.terrain`), so the true windows move with it. The
  sensitivity still holds the contacts and the schedule fixed (a small move
  does not change which footholds are used where), and the optimiser
  (:mod:`comparisons.optimize`) re-runs the derivation
  (:func:`rederived_scenario`) and the automaton every few iterations, keeping
  the schedule where the re-derived stances still carry it.

**The envelope theorem.** Write the SOCP as ``min_z f(z; theta)`` subject to
``E(theta) z = r``, ``z`` in a cone ``K`` independent of ``theta``. With the
optimal primal ``z*`` and equality multipliers ``y*`` (Lagrangian
``f + y^T (E z - r)``), where the optimum is unique and the multipliers are
(locally) unique, ``dT/dtheta = d/dtheta [f(z*; theta) + y*^T E(theta) z*]``
at fixed ``(z*, y*)``. The ``theta``-dependent data are, on interval ``k``
with length ``dxi_k = (s_k+1 - s_k) L`` and midpoint ``xi_m,k = s_m,k L``:

* the objective ``sum_k 2 dxi_k / (c_k + c_k+1)`` and the kinematics
  ``b_k+1 - b_k - 2 dxi_k a_k = 0`` (through ``L``);
* (5): ``m x'(xi_m,k) a_k + m x''(xi_m,k) b_m,k - B phi_k = m g``;
* (4): ``sum_j ((p_j - x(xi_m,k)) x b_j) phi_kj = 0``.

The cones (1), (2), the speed bounds and ``c_k^2 <= b_k`` do not depend on
``theta``. So::

    dT/dtheta = d/dtheta [ sum_k 2 dxi_k / (c_k + c_k+1) - sum_k y_kin,k 2 dxi_k a_k
                           + sum_k y_5,k . (m x'_k a_k + m x''_k b_m,k)
                           + sum_k y_4,k . (arm_k(theta) phi_k) ]

The bracket (:func:`lagrangian_path_terms`) is evaluated with the model's own
coefficients (:func:`formulations.dynamics.stance_rows`, the one statement of
the dynamics) and differentiated by central differences in ``theta`` with
step ``1e-6`` m: the bracket is a smooth function of ``theta`` (spline
coefficients, Gauss-Legendre arc length and the Hermite inverse ``t(xi)``
with fixed sample parameters), so the difference has truncation error
``O(h^2)`` (~1e-12) and rounding error ``~1e-16 |L| / h`` (~1e-10), both far
below the SOCP's own accuracy (1e-9). It needs no further solve: one SOCP per
gradient.

The multipliers come from either SOCP backend (:data:`formulations.socp.SOCP_BACKENDS`):
``cvxpy`` (Clarabel's conic duals, read back by CVXPY) or ``casadi`` (IPOPT's
multipliers of the smooth NLP with exact second derivatives). Both are checked
against central differences of the SOCP value itself and of the automaton's
``T`` (tests/test_path_optimization.py).

**Where ``T`` is not differentiable.** When the optimum or the multipliers are
not unique (a degenerate vertex, e.g. a speed profile that touches the speed cap
at one node only), when the schedule changes (a stance switch moving over a
node) and when the active set of the continuous problem changes (a critical
point of the automaton changing kind, a tangency with the MVC appearing or
vanishing), ``T(theta)`` has a kink; the envelope formula then gives one
element of the (Clarke) subdifferential, and finite differences of either
``T`` do not converge to it.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .discretize import Grid, interval_dynamics
from .errors import ScenarioError
from .model import Path, Scenario, Stance
from .plan import PlanStatus
from .schedules import Schedule, validate_schedule

# Central-difference step (m) of the Lagrangian's path terms (module docstring).
GEOMETRY_STEP = 1e-6


# ---------------------------------------------------------------------------
# the parametrised problem
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class NormalisedSchedule:
    """A schedule on a grid given in normalised arc length ``s = xi / L`` (0 .. 1)."""

    fractions: np.ndarray    # (N + 1,) node positions s_k, 0 = s_0 < ... < s_N = 1
    stances: tuple[str, ...]  # one stance name per interval

    @classmethod
    def of(cls, schedule: Schedule) -> NormalisedSchedule:
        """The schedule's grid divided by its path length (its last node)."""
        xi = np.asarray(schedule.grid.xi, float)
        return cls(xi / xi[-1], tuple(schedule.stances))

    def grid(self, length: float) -> Grid:
        """The grid on a path of length ``length`` (m)."""
        xi = self.fractions * float(length)
        xi[0], xi[-1] = 0.0, float(length)
        return Grid(xi)

    def on(self, scenario: Scenario) -> Schedule:
        """The :class:`~formulations.schedules.Schedule` on ``scenario``'s path (validated)."""
        return validate_schedule(scenario, Schedule(self.grid(scenario.length), self.stances,
                                                    source="fixed (xi / L)"))


def _scaled_stances(stances: Sequence[Stance], ratio: float) -> tuple[Stance, ...]:
    return tuple(dataclasses.replace(st, valid=tuple((lo * ratio, hi * ratio)
                                                     for lo, hi in st.valid))
                 for st in stances)


def _points_array(scenario: Scenario, points: np.ndarray) -> np.ndarray:
    pts = np.asarray(points, float)
    if pts.shape != scenario.path.points.shape:
        raise ScenarioError("path.points", f"expected shape {scenario.path.points.shape}, "
                            f"got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ScenarioError("path.points", "must be finite")
    if np.any(np.linalg.norm(np.diff(pts, axis=0), axis=1) < 1e-9):
        raise ScenarioError("path.points", "two consecutive points coincide")
    return pts


def moved_scenario(scenario: Scenario, points: np.ndarray) -> Scenario:
    """``scenario`` with the path through ``points``; contacts kept, windows fixed in ``xi / L``.

    The stance validity windows are scaled by ``L_new / L_old`` (module
    docstring). The ``source`` table follows: its path points are replaced and,
    for an explicit scenario, its windows scaled the same way, so that the
    scenario can be written back (:func:`scenario_source`).
    """
    pts = _points_array(scenario, points)
    path = Path(pts)
    ratio = path.length / scenario.length
    source = dict(scenario.source)
    if source:
        source["path"] = {**dict(source.get("path", {})), "points": pts.tolist()}
        if "stances" in source:
            source["stances"] = [
                {**dict(tab), **({"valid": [[lo * ratio, hi * ratio] for lo, hi in st.valid]}
                                 if "valid" in tab else {})}
                for tab, st in zip(source["stances"], scenario.stances, strict=True)]
    return dataclasses.replace(scenario, path=path,
                               stances=_scaled_stances(scenario.stances, ratio), source=source)


def rederived_scenario(scenario: Scenario, points: np.ndarray) -> Scenario:
    """The scenario on the path through ``points`` by the file's own rules.

    A terrain scenario is loaded again from its source table with the new
    points (the stances are re-derived from the terrain); an explicit one is
    :func:`moved_scenario` (windows fixed in ``xi / L``).
    """
    if scenario.terrain is None:
        return moved_scenario(scenario, points)
    from .scenario_io import scenario_from_dict

    pts = _points_array(scenario, points)
    source = dict(scenario.source)
    source["path"] = {**dict(source.get("path", {})), "points": pts.tolist()}
    return scenario_from_dict(source, scenario.name)


def scenario_source(scenario: Scenario) -> dict[str, Any]:
    """The scenario's TOML table (its ``source`` with the current path), for writing."""
    out = dict(scenario.source)
    out["name"] = scenario.name
    out["path"] = {**dict(out.get("path", {})), "points": scenario.path.points.tolist()}
    return out


# ---------------------------------------------------------------------------
# the SOCP with its multipliers
# ---------------------------------------------------------------------------
@dataclass
class StanceBlock:
    """Primal ``phi`` and the multipliers of (5), (4) of one stance's intervals."""

    name: str
    intervals: np.ndarray  # (K,) interval indices
    phi: np.ndarray        # (K, n_generators)
    y5: np.ndarray         # (K, d) multipliers of (5)
    y4: np.ndarray         # (K, nm) multipliers of (4) (nm = 0 without generators)


@dataclass
class SocpSolution:
    """Optimal value, primal and multipliers of the SOCP on a fixed schedule.

    Multipliers follow the Lagrangian ``f + y^T (E z - r)`` of the module docstring
    (each equality row written as in :func:`formulations.socp.build_linear_layout`).
    """

    status: PlanStatus
    solver_status: str
    value: float | None
    b: np.ndarray | None = None
    c: np.ndarray | None = None
    a: np.ndarray | None = None
    y_kin: np.ndarray | None = None
    blocks: list[StanceBlock] = dataclasses.field(default_factory=list)
    solve_time: float = 0.0


def solve_with_multipliers(scenario: Scenario, schedule: Schedule,
                           backend: str = "cvxpy") -> SocpSolution:
    """The SOCP of :mod:`formulations.socp` on ``schedule``, keeping its multipliers.

    ``cvxpy``: the CVXPY model of :func:`formulations.socp.build_cvxpy_problem`
    (same core and stance constraints) solved by Clarabel at the module's
    tolerances (re-solved at 10x, 100x looser while Clarabel answers
    AlmostSolved); ``casadi``: the NLP of :mod:`formulations.socp` on the same
    sparse layout, solved by IPOPT (exact Hessian). A non-success is a status.
    """
    if backend == "cvxpy":
        return _solve_cvxpy(scenario, schedule)
    if backend == "casadi":
        return _solve_casadi(scenario, schedule)
    from .socp import SOCP_BACKENDS

    SOCP_BACKENDS.require(backend)  # raises SolverNotFound naming the choices
    raise AssertionError("unreachable")  # pragma: no cover


def _solve_cvxpy(scenario: Scenario, schedule: Schedule) -> SocpSolution:
    import cvxpy as cp

    from .socp import CLARABEL_DEFAULTS, CLARABEL_RETRY, build_cvxpy_model

    core, model_blocks = build_cvxpy_model(scenario, schedule)
    constraints = list(core.constraints)
    parts: list[tuple[str, np.ndarray, Any, list[Any], list[Any]]] = []
    d = scenario.dim
    for blk in model_blocks:
        dyn, cons = blk.dynamics, blk.constraints
        nm = dyn.arm.shape[1] if dyn.n_generators else 0
        parts.append((blk.name, blk.intervals, blk.phi, cons[:d], cons[d:d + nm]))
        constraints += cons
    problem = cp.Problem(cp.Minimize(core.time), constraints)
    t0 = time.perf_counter()
    status = "not solved"
    for factor in CLARABEL_RETRY:
        opts = {k: (v * factor if k.startswith("tol") else v)
                for k, v in CLARABEL_DEFAULTS.items()}
        try:
            with warnings.catch_warnings():  # an inaccurate solve is a status here
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=cp.CLARABEL, **opts)
        except cp.error.SolverError as exc:
            status = f"solver error: {exc}"
            break
        status = str(problem.status)
        if status != cp.OPTIMAL_INACCURATE:
            break
    elapsed = time.perf_counter() - t0
    if status != cp.OPTIMAL:
        plan_status = (PlanStatus.INFEASIBLE if status in (cp.INFEASIBLE,
                                                          cp.INFEASIBLE_INACCURATE)
                       else PlanStatus.SOLVER_ERROR)
        return SocpSolution(plan_status, status, None, solve_time=elapsed)
    blocks = []
    for name, idx, phi, eq5, eq4 in parts:
        K = len(idx)
        blocks.append(StanceBlock(
            name=name, intervals=idx,
            phi=np.asarray(phi.value, float) if phi is not None else np.zeros((K, 0)),
            # CVXPY's multiplier of ``lhs == rhs`` enters its Lagrangian as
            # ``+ y (lhs - rhs)``, the convention of the module docstring (checked
            # against finite differences of the value in tests/test_path_optimization.py).
            y5=np.column_stack([np.asarray(c.dual_value, float) for c in eq5]),
            y4=(np.column_stack([np.asarray(c.dual_value, float) for c in eq4]) if eq4
                else np.zeros((K, 0)))))
    return SocpSolution(PlanStatus.SUCCESS, status, float(problem.value),
                        b=np.asarray(core.b.value, float), c=np.asarray(core.c.value, float),
                        a=np.asarray(core.a.value, float),
                        y_kin=np.asarray(core.constraints[0].dual_value, float),
                        blocks=blocks, solve_time=elapsed)


def _solve_casadi(scenario: Scenario, schedule: Schedule) -> SocpSolution:
    import casadi as ca

    from .socp import IPOPT_DEFAULTS, IPOPT_STATUS, build_linear_layout, initial_guess

    lay = build_linear_layout(scenario, schedule)
    g = schedule.grid
    n = lay.n_nodes
    x = ca.MX.sym("x", lay.A.shape[1])
    b, c = x[:n], x[n:2 * n]
    T = ca.sum1(2.0 * ca.DM(g.dxi) / (c[:-1] + c[1:]))
    csc = lay.A.tocsc()
    A = ca.DM(ca.Sparsity(csc.shape[0], csc.shape[1], csc.indptr.tolist(),
                          csc.indices.tolist()), csc.data)
    gexpr = ca.vertcat(ca.mtimes(A, x), c[1:-1] * c[1:-1] - b[1:-1])
    lbg = np.concatenate([lay.lbg, np.full(n - 2, -np.inf)])
    ubg = np.concatenate([lay.ubg, np.zeros(n - 2)])
    nlp: dict[str, Any] = {"x": x, "f": T, "g": gexpr}
    options: dict[str, Any] = {"ipopt": dict(IPOPT_DEFAULTS), "print_time": False,
                               "expand": True}
    solver = ca.nlpsol("socp_sensitivity", "ipopt", nlp, options)
    t0 = time.perf_counter()
    sol = solver(x0=initial_guess(scenario, schedule, lay), lbx=lay.lbx, ubx=lay.ubx,
                 lbg=lbg, ubg=ubg)
    elapsed = time.perf_counter() - t0
    raw = str(solver.stats().get("return_status", "unknown"))
    status = IPOPT_STATUS.get(raw, PlanStatus.SOLVER_ERROR)
    if status is not PlanStatus.SUCCESS:
        return SocpSolution(status, raw, None, solve_time=elapsed)
    xs = np.asarray(sol["x"]).ravel()
    lam = np.asarray(sol["lam_g"]).ravel()  # CasADi: Lagrangian f + lam_g^T g
    ni = g.n_intervals
    blocks = []
    row = ni  # the kinematics rows come first
    col = 3 * n - 1
    for name in schedule.names:  # the row and column order of build_linear_layout
        idx = schedule.intervals_of(name)
        K = len(idx)
        dyn = interval_dynamics(scenario, scenario.stance(name), g.mid[idx])
        ng = dyn.n_generators
        d = dyn.B.shape[0]
        y5 = lam[row:row + d * K].reshape(d, K).T
        row += d * K
        nm = dyn.arm.shape[1] if ng else 0
        y4 = lam[row:row + nm * K].reshape(nm, K).T
        row += nm * K + (dyn.incidence.shape[0] * K if ng else 0)
        phi = xs[col:col + K * ng].reshape(K, ng)
        col += K * ng
        blocks.append(StanceBlock(name, idx, phi, y5, y4))
    return SocpSolution(PlanStatus.SUCCESS, raw, float(sol["f"]), b=xs[:n], c=xs[n:2 * n],
                        a=xs[2 * n:3 * n - 1], y_kin=lam[:ni], blocks=blocks,
                        solve_time=elapsed)


# ---------------------------------------------------------------------------
# the envelope gradient
# ---------------------------------------------------------------------------
def lagrangian_path_terms(scenario: Scenario, nsched: NormalisedSchedule, sol: SocpSolution,
                          points: np.ndarray) -> float:
    """The ``theta``-dependent part of the Lagrangian at fixed ``(z*, y*)`` (module docstring).

    Evaluated on ``moved_scenario(scenario, points)`` with the model's coefficients.
    """
    assert sol.b is not None and sol.c is not None and sol.a is not None
    assert sol.y_kin is not None
    sc = moved_scenario(scenario, points)
    g = nsched.grid(sc.length)
    dxi = g.dxi
    total = float(np.sum(2.0 * dxi / (sol.c[:-1] + sol.c[1:])))
    total -= float(np.sum(sol.y_kin * 2.0 * dxi * sol.a))
    b_mid = 0.5 * (sol.b[:-1] + sol.b[1:])
    for blk in sol.blocks:
        dyn = interval_dynamics(sc, sc.stance(blk.name), g.mid[blk.intervals])
        a, bm = sol.a[blk.intervals], b_mid[blk.intervals]
        inertia = dyn.tangent * a[:, None] + dyn.normal * bm[:, None]   # (K, d)
        total += float(np.sum(blk.y5 * inertia))
        if dyn.n_generators:
            moments = np.einsum("kjn,kn->kj", dyn.arm, blk.phi)         # (K, nm)
            total += float(np.sum(blk.y4 * moments))
    return total


@dataclass
class Sensitivity:
    """``T`` (s) and ``dT/dtheta`` (s/m, shape of the path points) on a fixed schedule."""

    status: PlanStatus
    value: float | None
    gradient: np.ndarray | None
    backend: str
    solver_status: str = ""
    solve_time: float = 0.0


def free_mask(n_points: int, dim: int, fix_ends: bool) -> np.ndarray:
    """Boolean ``(n_points, dim)``: which coordinates of the control points may move."""
    mask = np.ones((n_points, dim), dtype=bool)
    if fix_ends:
        mask[0] = mask[-1] = False
    return mask


def socp_sensitivity(scenario: Scenario, nsched: NormalisedSchedule, backend: str = "cvxpy",
                     *, fix_ends: bool = False, step: float = GEOMETRY_STEP) -> Sensitivity:
    """``T`` and ``dT/dtheta`` of the SOCP on the fixed schedule ``nsched`` (module docstring).

    The gradient has the shape of ``scenario.path.points``; with ``fix_ends`` the
    rows of the first and last point are zero (they are not variables). A solve
    that does not succeed gives that status and no gradient.
    """
    sol = solve_with_multipliers(scenario, nsched.on(scenario), backend)
    if sol.status is not PlanStatus.SUCCESS:
        return Sensitivity(sol.status, None, None, backend, sol.solver_status, sol.solve_time)
    theta = np.asarray(scenario.path.points, float)
    grad = np.zeros_like(theta)
    mask = free_mask(theta.shape[0], theta.shape[1], fix_ends)
    for i, j in zip(*np.nonzero(mask), strict=True):
        plus, minus = theta.copy(), theta.copy()
        plus[i, j] += step
        minus[i, j] -= step
        grad[i, j] = (lagrangian_path_terms(scenario, nsched, sol, plus)
                      - lagrangian_path_terms(scenario, nsched, sol, minus)) / (2.0 * step)
    return Sensitivity(PlanStatus.SUCCESS, sol.value, grad, backend, sol.solver_status,
                       sol.solve_time)


def socp_value(scenario: Scenario, nsched: NormalisedSchedule, points: np.ndarray,
               backend: str = "cvxpy") -> float | None:
    """The SOCP's ``T`` (s) on the fixed schedule with the path through ``points``
    (None when the solve does not succeed); for finite differences."""
    sc = moved_scenario(scenario, points)
    return solve_with_multipliers(sc, nsched.on(sc), backend).value


def restrict_to_schedule(scenario: Scenario, schedule: Schedule) -> Scenario:
    """The scenario whose stances are valid only where ``schedule`` uses them.

    Each stance's validity becomes the union of its scheduled runs
    (:meth:`Schedule.runs`); unscheduled stances are dropped. A planner that
    chooses stances itself (the automaton) then follows the schedule, switching
    at the schedule's switch nodes (where both stances are valid), so its ``T``
    is the continuous minimum time on the same fixed schedule.
    """
    runs: dict[str, list[tuple[float, float]]] = {}
    for name, lo, hi in schedule.runs():
        runs.setdefault(name, []).append((lo, hi))
    stances = tuple(dataclasses.replace(st, valid=tuple(runs[st.name]))
                    for st in scenario.stances if st.name in runs)
    return dataclasses.replace(scenario, stances=stances)


__all__ = ["GEOMETRY_STEP", "NormalisedSchedule", "Sensitivity", "SocpSolution", "StanceBlock",
           "free_mask", "lagrangian_path_terms", "moved_scenario", "rederived_scenario",
           "restrict_to_schedule", "scenario_source", "socp_sensitivity", "socp_value",
           "solve_with_multipliers"]
