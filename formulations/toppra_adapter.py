"""TOPP-RA (the ``toppra`` package) on a fixed stance schedule (docs/design.md, "Methods").

toppra solves ``max sum`` reachability over a grid ``s_0 .. s_N`` with one
canonical linear constraint per gridpoint (``toppra.constraint.LinearConstraint``)::

    a_i u + b_i x + c_i = v,   F_i v <= g_i

where ``x_i = s_dot^2`` at gridpoint ``i`` and ``u_i`` is the path
acceleration held constant on ``[s_i, s_i+1]`` (``x_i+1 = x_i + 2 dxi u_i``).
Here the path is the scalar identity ``xi -> xi`` on ``[0, L]`` (arc length
already is the path parameter), ``a = (1, 0)``, ``b = (0, 1)``, ``c = 0`` so
that ``v = (u, b)``, and ``F_i v <= g_i`` is the scheduled stance's polygon
``P_S(xi_i)`` in half-plane form from the faces oracle
(:meth:`~formulations.oracle.faces.FacesOracle.halfplanes`, which includes the
box ``|u| <= u_box``, ``0 <= b <= s_max^2``).

Choices:

* **Stance at a gridpoint.** Gridpoint ``i < N`` takes the stance of interval
  ``i`` (the one whose acceleration ``u_i`` it constrains); the last gridpoint
  takes the stance of interval ``N - 1``. At a switch node ``k`` the incoming
  stance is used. On the default grid (an int ``grid``:
  :func:`~formulations.discretize.validity_grid`, a node on every validity
  end) a stance valid at an interval's midpoint is valid on the whole
  interval, so both of its gridpoints lie inside its validity. On a grid
  passed explicitly (e.g. uniform) ``xi_k`` may lie up to half an interval
  outside it; the polygon is then still evaluated there (validity is a
  planning rule, checked at midpoints by the schedule; the polygon itself is
  defined everywhere).
* **Equalities** ``M (u, b) = r`` of a lower-dimensional polygon (faces oracle)
  become two inequalities ``|M z - r| <= EQ_TOL`` after normalising each row
  to unit norm in ``(u, b)`` (so ``EQ_TOL`` is a distance in the
  ``(u, b)`` plane, m/s^2 or m^2/s^2). Rows of norm below ``ROW_EPS`` (times the
  largest row) carry no ``(u, b)`` information: kept only as a consistency
  check of their right-hand side.
* **Rows** are normalised to unit ``(u, b)`` norm (the seidel LP is scale
  sensitive) and padded with ``0 <= 1`` to the same count at every gridpoint.

The duration is the Lipp-Boyd formula ``sum 2 dxi / (s_k + s_k+1)`` on
toppra's gridpoint speeds ``sd``, so it is directly comparable with
:func:`formulations.socp.solve_socp`. Note toppra's collocation imposes the
polygon at gridpoints with ``(u_i, x_i)`` where the SOCP imposes it at
midpoints with ``(a_k, (b_k + b_k+1) / 2)``: the two agree to ``O(dxi)``.
For the same reason ``Plan.check()`` (which reads any plan the Lipp-Boyd
way, at midpoints) reports an ``O(dxi)`` dynamics residual for a toppra plan
(measured 1.03 / 0.52 / 0.26 N on arc_single at N = 100 / 200 / 400); toppra
plans are not held to the SOCP's 1e-6 check.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from .discretize import Grid
from .errors import OptionError, SolverNotFound
from .model import Scenario
from .oracle import EXACT_BACKEND, make_stance_oracle
from .plan import Failure, Plan, PlanStatus
from .schedules import Schedule, grid_for, make_schedule

# Half-width of the band that replaces an equality row (unit-normalised, so a
# distance in the (u, b) plane). Above the faces oracle's relative 1e-9, far
# below any discretisation effect.
EQ_TOL = 1e-8
# A polygon row with (u, b) norm below this fraction of the largest row is
# treated as a constant (no information on u, b).
ROW_EPS = 1e-12
# Where the polygons are imposed (see solve_toppra).
AT_RULES = ("gridpoint", "midpoint", "interpolation")


def _toppra() -> Any:
    try:
        import toppra
        import toppra.algorithm
        import toppra.constraint
    except ImportError as exc:  # pragma: no cover - toppra is a dependency
        raise SolverNotFound(f"method 'toppra' needs the toppra package: pip install toppra "
                             f"({exc})") from exc
    return toppra


def gridpoint_stances(schedule: Schedule) -> list[str]:
    """Stance name per gridpoint (module docstring: interval ``i``, last: ``N - 1``)."""
    return list(schedule.stances) + [schedule.stances[-1]]


def stance_rows(scenario: Scenario, names: np.ndarray,
                 xi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalised half-planes of stance ``names[j]`` at ``xi[j]``: ``F (n, K, 2)``, ``g``, dead.

    Columns of ``F`` are ``(u, b)``. Shared by every TOPP-RA adapter (toppra
    here, COPP in :mod:`formulations.copp_adapter`) so that both impose the same
    rows. A point is dead when a constant row (no ``(u, b)`` dependence) is
    violated, i.e. its polygon is empty for every ``(u, b)``; constant rows are
    replaced by ``0 <= 1`` (toppra's seidel LP divides by zero on a zero row).
    """
    blocks: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    dead = np.zeros(len(xi), bool)
    for name in dict.fromkeys(names.tolist()):
        idx = np.flatnonzero(names == name)
        # halfplanes(): the exact backend's half-space form of P_S(xi) (faces oracle)
        oracle = make_stance_oracle(scenario, scenario.stance(name), EXACT_BACKEND)
        G, g, M, r = oracle.halfplanes(xi[idx])  # type: ignore[attr-defined]
        rows = [G, M, -M] if M.shape[1] else [G]
        rhs = [g, r + 0.0, -r] if M.shape[1] else [g]
        F = np.concatenate(rows, axis=1)
        h = np.concatenate(rhs, axis=1)
        norm = np.linalg.norm(F, axis=2)
        eq = np.zeros(F.shape[1], bool)
        if M.shape[1]:
            eq[G.shape[1]:] = True
        flat = norm <= ROW_EPS * np.max(norm, axis=1, keepdims=True)
        scale = np.where(flat, 1.0, norm)
        F = F / scale[:, :, None]
        h = h / scale
        h = np.where(eq[None, :] & ~flat, h + EQ_TOL, h)
        # Constant rows: 0 <= h must hold (up to the oracle's tolerance) or the set is empty.
        bad_const = flat & (h < -EQ_TOL * np.maximum(1.0, np.abs(h)))
        dead[idx] |= bad_const.any(axis=1)
        F = np.where(flat[:, :, None], 0.0, F)
        h = np.where(flat, 1.0, h)
        blocks[name] = (idx, F, h)
    K = max(F.shape[1] for _, F, _ in blocks.values())
    F_all = np.zeros((len(xi), K, 2))
    g_all = np.ones((len(xi), K))  # padding rows 0 <= 1
    for idx, F, h in blocks.values():
        F_all[idx, :F.shape[1]] = F
        g_all[idx, :h.shape[1]] = h
    return F_all, g_all, dead


def polygon_rows(scenario: Scenario, schedule: Schedule,
                 at: str = "gridpoint") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``F (N+1, K, m)``, ``g (N+1, K)`` of the constraint ``F_i v <= g_i``, dead gridpoints.

    ``gridpoint`` / ``midpoint``: ``m = 2``, ``v = (u_i, x_i)`` in gridpoint
    ``i``'s polygon evaluated at ``xi_i`` / at interval ``i``'s midpoint.
    ``interpolation``: ``m = 4``, ``v = (u_i, x_i, u_i, x_i + 2 dxi_i u_i)``
    with interval ``i``'s stance imposed at both ends ``xi_i`` and
    ``xi_i+1`` (block-diagonal ``F``; gridpoint ``N`` carries only its own
    ``(u_N, x_N)`` block).
    """
    names = np.asarray(gridpoint_stances(schedule))
    if at != "interpolation":
        F, g, dead = stance_rows(scenario, names, _evaluation_points(schedule, at))
        return F, g, np.flatnonzero(dead)
    xi = schedule.grid.xi
    left, gl, dead_l = stance_rows(scenario, names, xi)
    right, gr, dead_r = stance_rows(scenario, names[:-1], xi[1:])
    n, K = left.shape[:2]
    F = np.zeros((n, 2 * K, 4))
    g = np.ones((n, 2 * K))
    F[:, :K, :2], g[:, :K] = left, gl
    F[:-1, K:, 2:], g[:-1, K:] = right, gr
    dead = dead_l.copy()
    dead[:-1] |= dead_r
    return F, g, np.flatnonzero(dead)


def _evaluation_points(schedule: Schedule, at: str) -> np.ndarray:
    """Where gridpoint ``i``'s polygon is evaluated: ``xi_i``, or interval ``i``'s midpoint."""
    if at == "gridpoint":
        return schedule.grid.xi
    if at == "midpoint":
        mid = schedule.grid.mid
        return np.concatenate([mid, mid[-1:]])
    if at == "interpolation":
        return schedule.grid.xi
    raise OptionError("at", f"must be one of {', '.join(AT_RULES)}, got {at!r}")


def _make_constraint(F: np.ndarray, g: np.ndarray, dxi: np.ndarray | None = None) -> Any:
    """A ``toppra.constraint.LinearConstraint`` with ``F_i v <= g_i``.

    ``v = (u, x)`` (``a = [1, 0]``, ``b = [0, 1]``, ``c = 0``); with ``dxi``
    (interpolation) ``v = (u, x, u, x + 2 dxi u)``.
    """
    toppra = _toppra()

    class PolygonConstraint(toppra.constraint.LinearConstraint):  # type: ignore[name-defined]
        """Per-gridpoint polygon of the scheduled stance (``a = [1,0], b = [0,1], c = 0``)."""

        def __init__(self) -> None:
            super().__init__()
            self.identical = False

        def compute_constraint_params(self, path: Any, gridpoints: np.ndarray, *args: Any,
                                      **kwargs: Any) -> tuple:
            n = len(gridpoints)
            if dxi is None:
                a = np.tile([1.0, 0.0], (n, 1))
                b = np.tile([0.0, 1.0], (n, 1))
            else:
                step = np.concatenate([dxi, [0.0]])
                a = np.column_stack([np.ones(n), np.zeros(n), np.ones(n), 2.0 * step])
                b = np.tile([0.0, 1.0, 0.0, 1.0], (n, 1))
            c = np.zeros_like(a)
            return a, b, c, F, g, None, None

    return PolygonConstraint()


def solve_toppra(scenario: Scenario, schedule: str | Schedule | list[str],
                 grid: int | Grid = 200, *, at: str = "gridpoint") -> Plan:
    """TOPP-RA (seidel solver) on a fixed stance schedule (module docstring).

    ``schedule`` and ``grid`` as in :func:`formulations.socp.solve_socp`. The
    toppra return code is kept in ``plan.extras["solver_status"]``:
    ``Ok`` -> success, ``FailUncontrollable`` -> infeasible (with the
    gridpoint where the backward controllable sets became empty),
    anything else (e.g. ``ErrUnknown``) -> solver_error.

    ``at="midpoint"`` (an option beyond the standard collocation) evaluates
    gridpoint ``i``'s polygon at the midpoint of interval ``i`` (the last
    gridpoint: at the last midpoint), so that ``u_i`` obeys the same
    dynamics as the SOCP's ``a_i``, with ``x_i`` in place of
    ``(b_i + b_i+1) / 2``; measured 100x closer to the SOCP than the gridpoint
    rule on arc_single at N = 100 (8e-6 vs 8e-4 s). On the pendulum (lipm),
    where ``u`` is fixed by ``xi``, the gridpoint rule's left Riemann sum
    misses the conserved energy by ``O(dxi)`` and the end speed is
    unreachable (infeasible); the midpoint rule integrates it exactly, but
    toppra's seidel LP then works inside the ``EQ_TOL``-thin band of the
    equality and returns NaN speeds (``ErrUnknown`` -> solver_error) at
    ``EQ_TOL = 1e-8``: a known limitation.

    ``at="interpolation"`` (toppra's second discretisation scheme, built
    here per interval so that a switch node never mixes two stances in one
    interval) imposes interval ``i``'s stance at both ends with the same
    ``u_i``: ``(u_i, x_i) in P_S(xi_i)`` and ``(u_i, x_i + 2 dxi u_i) in
    P_S(xi_i+1)``. Conservative in practice (measured above the automaton
    on every built-in at N = 100..400, where the gridpoint rule is up to
    8e-3 s below it on tripod_3d at N = 100), still first order.
    """
    if at not in AT_RULES:
        raise OptionError("at", f"must be one of {', '.join(AT_RULES)}, got {at!r}")
    toppra = _toppra()
    g = grid_for(scenario, grid, schedule)
    sched = make_schedule(scenario, schedule, g)
    t0 = time.perf_counter()
    F, h, dead = polygon_rows(scenario, sched, at)
    common: dict[str, Any] = dict(xi=g.xi, stance=list(sched.stances), grid=g.n_intervals,
                                  backend="seidel")
    extras = {"schedule": sched.source, "schedule_notes": list(sched.notes), "at": at}
    if dead.size:  # an empty polygon: no need to ask toppra (and its LP cannot take it)
        k = int(dead[0])
        name = gridpoint_stances(sched)[k]
        where = float(_evaluation_points(sched, at)[k])
        return Plan(scenario, "toppra", PlanStatus.INFEASIBLE, speed=np.zeros(0),
                    failure=Failure(where, f"stance {name!r} admits no speed at "
                                    f"xi = {where:.6g} m (empty polygon)"),
                    build_time=time.perf_counter() - t0,
                    extras={**extras, "solver_status": "presolve: empty polygon"}, **common)
    constraint = _make_constraint(F, h, g.dxi if at == "interpolation" else None)
    path = toppra.SplineInterpolator([0.0, scenario.length], [[0.0], [scenario.length]])
    instance = toppra.algorithm.TOPPRA([constraint], path, gridpoints=g.xi,
                                       solver_wrapper="seidel")
    build = time.perf_counter() - t0
    common.update(build_time=build)
    t1 = time.perf_counter()
    try:
        result = instance.compute_parameterization(scenario.start_speed, scenario.end_speed,
                                                   return_data=True)
    except (ArithmeticError, ValueError) as exc:  # seidel LP on degenerate data
        return Plan(scenario, "toppra", PlanStatus.SOLVER_ERROR, speed=np.zeros(0),
                    solve_time=time.perf_counter() - t1,
                    extras={**extras, "solver_status": f"exception: {exc!r}"}, **common)
    solve = time.perf_counter() - t1
    common.update(solve_time=solve)
    data = instance.problem_data
    code = getattr(data.return_code, "name", str(data.return_code))
    extras["solver_status"] = code
    sd = result[1]
    if code == "Ok" and sd is not None and np.all(np.isfinite(sd)):
        speed = np.minimum(np.asarray(sd, float), scenario.max_speed)
        speed[0], speed[-1] = scenario.start_speed, scenario.end_speed
        return Plan(scenario, "toppra", PlanStatus.SUCCESS, speed=speed, extras=extras, **common)
    if code == "FailUncontrollable":
        K = data.K
        xi_fail = 0.0
        if K is not None:
            dead = np.flatnonzero(np.isnan(K).any(axis=1) | (K[:, 0] > K[:, 1]))
            if dead.size:
                xi_fail = float(g.xi[dead.max()])
        reason = (f"toppra: no controllable speed at xi = {xi_fail:.6g} m for the schedule "
                  f"({code})")
        return Plan(scenario, "toppra", PlanStatus.INFEASIBLE, speed=np.zeros(0),
                    failure=Failure(xi_fail, reason), extras=extras, **common)
    return Plan(scenario, "toppra", PlanStatus.SOLVER_ERROR, speed=np.zeros(0), extras=extras,
                **common)
