"""TOPP-RA by COPP (the ``copp-py`` package, a Rust core) on a fixed stance schedule.

COPP's second-order time-optimal solver ``copp_py.solver.topp2_ra`` takes raw
rows per station ``s_j`` (an increasing sequence of points of the path
parameter, here arc length ``xi`` on ``[0, L]``)::

    acc_a a + acc_b b <= acc_max,     a = xi_dot^2,  b = xi_ddot

i.e. COPP's ``(a, b)`` are our ``(b, u)``. The rows are the scheduled stance's
polygon ``P_S(xi)`` in the same unit-normalised half-plane form the toppra
adapter imposes (:func:`formulations.toppra_adapter.stance_rows`: the faces
oracle's half-planes with the box ``|u| <= u_box``, ``0 <= b <= s_max^2``,
equalities as ``EQ_TOL`` bands, constant rows checked in presolve):
``acc_a = F[..., 1]``, ``acc_b = F[..., 0]``, ``acc_max = g``. Rows without
``(u, b)`` coefficients (toppra's ``0 <= 1`` padding) get ``acc_max = +inf``,
which COPP skips.

COPP discretises with ``u`` constant between consecutive stations
(``b_j+1 = b_j + 2 ds_j u_j``) and imposes station ``j``'s rows on *both*
stations-intervals that meet there, ``(u_j-1, b_j)`` and ``(u_j, b_j)``. One row
set per station cannot hold the interval before a stance switch to the old
stance and the one after it to the new one, which fixes what ``at`` can mean:

* ``at="midpoint"`` (default). Stations are the grid nodes *and* the interval
  midpoints (``2N + 1`` stations). Midpoint ``m_i`` carries interval ``i``'s
  stance polygon ``P_S(m_i)``; the nodes carry no polygon, only COPP's
  first-order bound ``0 <= b <= s_max^2``. Each half of interval ``i`` has its
  own ``u``, both held to ``P_S(m_i)`` with the midpoint's ``b``: a stance
  switch (a node) never mixes two stances, so every schedule (chatter
  included) is representable. Compared with the SOCP's midpoint rule (one
  ``u`` per interval, ``b`` the mean of the nodes) it is the relaxation that
  lets the two halves differ; first order in ``dxi`` in general, measured
  second order on the pendulum (lipm), where the gridpoint rule of toppra is
  infeasible. The plan's samples are the ``2N + 1`` stations.
* ``at="interpolation"``. Stations are the grid nodes; node ``k`` carries the
  stance of interval ``k`` (the last node: of interval ``N - 1``), so interval
  ``i`` is held to ``(u_i, b_i) in P(xi_i)`` and ``(u_i, b_i+1) in P(xi_i+1)``:
  on a single stance exactly toppra's ``at="interpolation"`` rule
  (:func:`formulations.toppra_adapter.solve_toppra`; the same rows, so the same
  answer up to toppra's safety margin). A switch node carries both stances'
  rows, so the intervals either side must accelerate admissibly for both:
  where the two stances' accelerations are disjoint (chatter, gap_hop's
  hop, tripod_3d's switch) the schedule is reported infeasible. Use it on
  single-stance schedules.

toppra's default gridpoint rule (``(u_i, b_i) in P(xi_i)`` only) has no COPP
form: it needs rows that bind one of a station's two intervals.

The duration is the Lipp-Boyd formula ``sum 2 ds_j / (v_j + v_j+1)`` on the
station speeds ``v_j``, as for toppra and the SOCP. COPP returns the profile or raises
``copp_py.CoppError`` whose message names the failing station: ``reported an
infeasibility`` -> status infeasible at that station's ``xi``; any other error
(unbounded, invalid input) -> solver_error. Never an exception or NaN.
"""

from __future__ import annotations

import math
import re
import time
from typing import Any

import numpy as np

from .discretize import Grid
from .errors import OptionError, SolverNotFound
from .model import Scenario
from .plan import Failure, Plan, PlanStatus
from .schedules import Schedule, grid_for, make_schedule
from .toppra_adapter import gridpoint_stances, stance_rows

METHOD = "copp"
AT_RULES = ("midpoint", "interpolation")
BACKEND = "topp2_ra"
# COPP's own defaults (ReachSet2Options): the 1-D LPs' feasibility tolerance and the
# absolute / relative tolerance of comparing reachable a = xi_dot^2 bounds (m^2/s^2).
DEFAULT_TOLERANCES = {"lp_feas_tol": 1e-8, "a_cmp_abs_tol": 1e-8, "a_cmp_rel_tol": 1e-8}
# Station index in COPP's infeasibility messages ("... at idx_s = 12 ...", "... at index 12").
_STATION = (re.compile(r"idx_s(?:_start|_final)? = (\d+)"), re.compile(r"index (\d+)"))


def _copp() -> Any:
    try:
        import copp_py
    except ImportError as exc:  # pragma: no cover - copp-py is a dependency
        raise SolverNotFound(f"method 'copp' needs the copp-py package: pip install copp-py "
                             f"({exc})") from exc
    return copp_py


def station_rows(scenario: Scenario, schedule: Schedule, at: str = "midpoint"
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[tuple[int, str]]]:
    """COPP's stations ``s`` and rows ``acc_a, acc_b, acc_max`` (each ``(len(s), R)``).

    Also returns the dead stations, ``(j, stance)`` pairs sorted by ``j``: a
    station is dead when one of its polygons is empty for every ``(u, b)``.
    ``at`` as in the module docstring.
    """
    if at not in AT_RULES:
        raise OptionError("at", f"must be one of {', '.join(AT_RULES)}, got {at!r}")
    grid = schedule.grid
    if at == "midpoint":
        s = np.empty(2 * grid.n_intervals + 1)
        s[0::2], s[1::2] = grid.xi, grid.mid
        names = np.asarray(schedule.stances)
        F_mid, g_mid, dead = stance_rows(scenario, names, grid.mid)
        F = np.zeros((len(s),) + F_mid.shape[1:])
        g = np.ones((len(s), F_mid.shape[1]))
        F[1::2], g[1::2] = F_mid, g_mid
        dead_at = [(2 * int(i) + 1, str(names[i])) for i in np.flatnonzero(dead)]
    else:
        s = grid.xi
        names = np.asarray(gridpoint_stances(schedule))
        F, g, dead = stance_rows(scenario, names, s)
        dead_at = [(int(k), str(names[k])) for k in np.flatnonzero(dead)]
        switch = schedule.switch_nodes
        if switch.size:  # the incoming stance's rows too
            incoming = np.asarray(schedule.stances)[switch - 1]
            F_in, g_in, dead_in = stance_rows(scenario, incoming, s[switch])
            extra_F = np.zeros((len(s),) + F_in.shape[1:])
            extra_g = np.ones((len(s), F_in.shape[1]))
            extra_F[switch], extra_g[switch] = F_in, g_in
            F, g = np.concatenate([F, extra_F], axis=1), np.concatenate([g, extra_g], axis=1)
            dead_at += [(int(k), str(name)) for k, name, d in zip(switch, incoming, dead_in,
                                                                  strict=True) if d]
    acc_max = np.where(np.any(F != 0.0, axis=2), g, np.inf)  # no (u, b) coefficient: skipped
    return (s, np.ascontiguousarray(F[:, :, 1]), np.ascontiguousarray(F[:, :, 0]),
            np.ascontiguousarray(acc_max), sorted(dead_at))


def _options(copp: Any, tolerances: dict[str, float]) -> Any:
    """COPP's ``ReachSet2Options``; a bad value is our error naming the option."""
    for name, value in tolerances.items():
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not (math.isfinite(value) and value > 0):
            raise OptionError(name, f"must be a finite number > 0, got {value!r}")
    try:
        return copp.solver.topp2_ra.Options(**tolerances)
    except (copp.CoppError, ValueError, TypeError) as exc:  # rejected by COPP itself
        raise OptionError(", ".join(tolerances), f"rejected by COPP: {exc}") from exc


def failed_station(message: str) -> int | None:
    """The station index named in a COPP error message, or None."""
    for pattern in _STATION:
        match = pattern.search(message)
        if match:
            return int(match.group(1))
    return None


def solve_copp(scenario: Scenario, schedule: str | Schedule | list[str],
               grid: int | Grid = 200, *, at: str = "midpoint",
               lp_feas_tol: float = DEFAULT_TOLERANCES["lp_feas_tol"],
               a_cmp_abs_tol: float = DEFAULT_TOLERANCES["a_cmp_abs_tol"],
               a_cmp_rel_tol: float = DEFAULT_TOLERANCES["a_cmp_rel_tol"]) -> Plan:
    """COPP's TOPP-RA (``topp2_ra``) on a fixed stance schedule (module docstring).

    ``schedule`` (a resolved :class:`~formulations.schedules.Schedule` or a
    spec that needs no automaton plan) and ``grid`` as in
    :func:`formulations.toppra_adapter.solve_toppra`; ``at`` is ``midpoint``
    (``2N + 1`` stations, any schedule) or ``interpolation`` (``N + 1``
    stations, toppra's interpolation rule; single stance); the three
    tolerances are COPP's ``ReachSet2Options`` (its defaults; ``a`` in
    m^2/s^2). A bad ``at`` or tolerance raises :class:`OptionError` naming
    it. The outcome is in ``plan.extras["solver_status"]``: ``Ok`` -> success,
    COPP's infeasibility (its message) -> infeasible at the named station,
    anything else -> solver_error. ``build_time`` covers the polygon rows and
    COPP's constraint buffer, ``solve_time`` the solver call alone.
    """
    copp = _copp()
    if at not in AT_RULES:
        raise OptionError("at", f"must be one of {', '.join(AT_RULES)}, got {at!r}")
    options = _options(copp, {"lp_feas_tol": lp_feas_tol, "a_cmp_abs_tol": a_cmp_abs_tol,
                              "a_cmp_rel_tol": a_cmp_rel_tol})
    g = grid_for(scenario, grid, schedule)
    sched = make_schedule(scenario, schedule, g)
    t0 = time.perf_counter()
    s, acc_a, acc_b, acc_max, dead = station_rows(scenario, sched, at)
    stance = [name for name in sched.stances for _ in range(2)] if at == "midpoint" \
        else list(sched.stances)
    common: dict[str, Any] = dict(xi=s, stance=stance, grid=g.n_intervals, backend=BACKEND)
    extras: dict[str, Any] = {"schedule": sched.source, "schedule_notes": list(sched.notes),
                              "at": at, "stations": len(s), "copp_version": copp.__version__}
    if dead:  # an empty polygon: no need to ask COPP (it would skip the constant rows)
        j, name = dead[0]
        return Plan(scenario, METHOD, PlanStatus.INFEASIBLE, speed=np.zeros(0),
                    failure=Failure(float(s[j]), f"stance {name!r} admits no speed at "
                                    f"xi = {s[j]:.6g} m (empty polygon)"),
                    build_time=time.perf_counter() - t0,
                    extras={**extras, "solver_status": "presolve: empty polygon"}, **common)
    n = len(s)
    try:
        constraints = copp.Constraints(acc_a.shape[1], capacity=n)
        constraints.append_s(s)
        # 0 <= b <= s_max^2 at every station (the polygons' box, and the nodes' only row
        # for at="midpoint"): COPP's first-order bound
        constraints.add_constraint_1st(np.full((n, 1), scenario.b_cap), 0)
        constraints.add_constraint_2nd(acc_a, acc_b, acc_max, 0)
        problem = copp.solver.topp2_ra.Problem(
            constraints, idx_s_interval=(0, n - 1),
            a_boundary=(scenario.start_speed**2, scenario.end_speed**2))
    except (copp.CoppError, ValueError) as exc:
        return Plan(scenario, METHOD, PlanStatus.SOLVER_ERROR, speed=np.zeros(0),
                    build_time=time.perf_counter() - t0,
                    extras={**extras, "solver_status": f"build: {exc}"}, **common)
    common.update(build_time=time.perf_counter() - t0)
    t1 = time.perf_counter()
    try:
        a = copp.solver.topp2_ra.solve(problem, options)
    except (copp.CoppError, ValueError, ArithmeticError) as exc:
        solve = time.perf_counter() - t1
        message = str(exc)
        extras["solver_status"] = message
        if isinstance(exc, copp.CoppError) and "reported an infeasibility" in message:
            station = failed_station(message)
            xi_fail = float(s[min(station, n - 1)]) if station is not None else 0.0
            where = f"xi = {xi_fail:.6g} m" if station is not None else "an unnamed station"
            return Plan(scenario, METHOD, PlanStatus.INFEASIBLE, speed=np.zeros(0),
                        failure=Failure(xi_fail, f"copp: no reachable speed at {where} for the "
                                        f"schedule ({message})"),
                        solve_time=solve, extras=extras, **common)
        return Plan(scenario, METHOD, PlanStatus.SOLVER_ERROR, speed=np.zeros(0),
                    solve_time=solve, extras=extras, **common)
    common.update(solve_time=time.perf_counter() - t1)
    a = np.asarray(a, float)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        return Plan(scenario, METHOD, PlanStatus.SOLVER_ERROR, speed=np.zeros(0),
                    extras={**extras, "solver_status": "non-finite profile"}, **common)
    extras["solver_status"] = "Ok"
    # a >= 0 and a <= s_max^2 hold up to COPP's tolerances: clip the rounding
    speed = np.minimum(np.sqrt(np.maximum(a, 0.0)), scenario.max_speed)
    speed[0], speed[-1] = scenario.start_speed, scenario.end_speed
    return Plan(scenario, METHOD, PlanStatus.SUCCESS, speed=speed, extras=extras, **common)
