"""Gaps, tolerances and bound checks of the comparison harness.

Tolerances are taken from each method itself, never from a loose constant:

* discretisation: a method run on grids ``N < M`` changes by
  ``d = |T(N) - T(M)|``. With two grids, first-order Richardson (the Lipp-Boyd
  midpoint rule and toppra's collocation are O(dxi)) gives the error at ``N``
  as ``d M / (M - N)`` (``2 d`` for ``M = 2N``), and the same value is used at
  ``M``. With three or more grids the order ``p`` observed on the nearest
  triple (clipped to [0.5, 1]) replaces 1: ``err(N) = d / (1 - (N/M)^p)`` and,
  at the finest grid, ``err(M) = d (N/M)^p / (1 - (N/M)^p)``. This matters:
  near stance-validity edges the discretisations converge sub-linearly on
  coarse grids (observed p ~ 0.7 on random scenarios at N = 50..200). For
  speeds, ``d`` is the largest difference of the two profiles over the union
  of their nodes (``b`` linear between nodes), with the same factor. With
  three or more grids the duration tolerance is at least the first-order
  envelope ``C / N``, ``C`` the steepest ``|dT / d(1/N)|`` between any two
  grids of the series: convergence can stall on one pair (tripod_3d: T(100)
  ~ T(200), then T(400) moves by 2e-3 s towards the automaton).
* solver: :data:`SOLVER_REL_TOL` relative on durations (interior-point and
  simplex optimality tolerances are <= 1e-8 on the objective; 1e-6 leaves a
  margin for the sqrt in the time objective), :data:`MI_REL_TOL` for
  branch-and-bound (HiGHS' default relative MIP gap, 1e-4; a proven gap
  reported by the solver is used when larger), and
  ``SPEED_B_TOL * b_cap`` on ``b = s^2`` for pointwise checks (interior-point
  feasibility ~1e-8 in ``b`` is ``sqrt(1e-8) s_max = 1e-4 s_max`` in speed at
  ``b = 0``).
* the automaton: the spread of its durations over the oracle backends plus
  :data:`SOLVER_REL_TOL`.

Checks on one grid (relaxation <= MI <= SOCP on the same grid) are exact
discrete inequalities and carry only solver tolerances.

"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence

import numpy as np

from comparisons.runs import Check, RunResult
from formulations.plan import PlanStatus

# -- tolerances (see module docstring for the reasons) -------------------------
SOLVER_REL_TOL = 1e-6
MI_REL_TOL = 1e-4
SPEED_B_TOL = 1e-8


def _b_interp(xi_ref: np.ndarray, speed_ref: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """Speed of a profile at ``xi``: ``b`` is linear between samples (constant u)."""
    return np.sqrt(np.maximum(np.interp(xi, xi_ref, speed_ref**2), 0.0))


def _solver_tol(r: RunResult) -> float:
    rel = MI_REL_TOL if r.spec.method == "mi" else SOLVER_REL_TOL
    if r.mip_gap is not None:
        rel = max(rel, r.mip_gap)
    return rel * abs(r.duration or 0.0)


# Orders of convergence allowed when estimated from three grids: at most the
# formal order 1 of the O(dxi) discretisations (no credit for super-convergence),
# at least 0.5 (an observed order below that, or no decrease, is noise or a
# pre-asymptotic grid: 0.5 gives the generous factor 1 / (1 - 2^-0.5) = 3.4).
P_FORMAL, P_MIN = 1.0, 0.5


def _observed_order(t: Sequence[float], g: Sequence[int]) -> float:
    """Order ``p`` from three grids ``g0 < g1 < g2`` (``T = T* + C N^-p``), clipped."""
    d1, d2 = abs(t[0] - t[1]), abs(t[1] - t[2])
    if d1 <= 0.0 or d2 <= 0.0:
        return P_FORMAL if d2 <= d1 else P_MIN
    p = math.log(d1 / d2) / math.log(g[1] / g[0])
    return min(P_FORMAL, max(P_MIN, p))


def max_speed_difference(a: RunResult, b: RunResult) -> float | None:
    """Largest ``|s_a(xi) - s_b(xi)|`` (m/s) of two runs' speed profiles along the path.

    Both profiles are evaluated at the union of their sample abscissae, each with
    ``b = s^2`` linear between its own samples (constant ``u`` per interval, as the
    gridded formulations assume), so a difference at any sample of either run is
    seen. ``None`` if either run has no profile (a failed run).
    """
    if a.xi is None or b.xi is None:
        return None
    nodes = np.union1d(a.xi, b.xi)
    return float(np.max(np.abs(_b_interp(a.xi, a.speed, nodes)
                               - _b_interp(b.xi, b.speed, nodes))))


def _discretisation_tolerances(results: list[RunResult], b_cap: float) -> None:
    """Fill ``tolerance`` and ``speed_tolerance`` of every gridded run (module docstring).

    Series of two grids: first-order Richardson, ``d M / (M - N)`` at both.
    Series of three or more: the observed order ``p`` of the nearest triple
    (clipped to [P_MIN, P_FORMAL]) gives ``err(N) = d / (1 - (N/M)^p)`` for a grid
    with a finer partner ``M`` and ``err(M) = d (N/M)^p / (1 - (N/M)^p)`` at the
    finest grid (Richardson with the observed order, as in Roache's grid
    convergence index without its safety factor). With three or more grids the
    tolerance is the larger of that and the first-order envelope ``C / N``,
    ``C = max |T(N_a) - T(N_b)| / |1/N_a - 1/N_b|`` over all pairs of the series.
    """
    series: dict[tuple, list[RunResult]] = defaultdict(list)
    for r in results:
        if r.spec.grid is not None and r.ok:
            series[r.spec.series].append(r)
    speed_floor = math.sqrt(SPEED_B_TOL * b_cap)
    for runs in series.values():
        runs.sort(key=lambda r: r.spec.grid)
        if len(runs) < 2:
            continue  # no partner grid: the tolerance stays unknown (None)
        t = [r.duration for r in runs]
        g = [r.spec.grid for r in runs]
        last = len(runs) - 1
        envelope_c = max(abs(t[a] - t[b]) / (1.0 / g[a] - 1.0 / g[b])
                         for a in range(len(runs)) for b in range(a + 1, len(runs)))
        for i, r in enumerate(runs):
            j = i + 1 if i < last else i - 1          # partner
            lo, hi = min(i, j), max(i, j)
            d = abs(t[lo] - t[hi])
            if len(runs) < 3:
                factor = g[hi] / (g[hi] - g[lo])      # order 1, used at both grids
            else:
                k = min(max(lo - (1 if hi == last and lo > 0 else 0), 0), last - 2)
                p = _observed_order(t[k:k + 3], g[k:k + 3])
                q = (g[lo] / g[hi]) ** p
                factor = 1.0 / (1.0 - q) if i == lo else q / (1.0 - q)
            # first-order envelope: |T(N) - T*| <= C / N with C the steepest observed
            # |dT / d(1/N)| over all pairs; catches a stalled pair (T(N) ~ T(2N) but
            # T(4N) moves, seen on tripod_3d at N = 100, 200, 400)
            envelope = envelope_c / r.spec.grid if len(runs) >= 3 else 0.0
            r.tolerance = max(d * factor, envelope) + _solver_tol(r)
            sd = max_speed_difference(runs[lo], runs[hi])
            if sd is not None:
                r.speed_tolerance = sd * factor + speed_floor


def _automaton_reference(results: list[RunResult]) -> tuple[RunResult | None, float]:
    """The automaton run used as reference (faces first) and its tolerance."""
    auto = [r for r in results if r.spec.method == "automaton"]
    ok = [r for r in auto if r.ok]
    if not ok:
        verdict = [r for r in auto if r.status == PlanStatus.INFEASIBLE]
        return (verdict[0] if verdict else None), 0.0
    ref = next((r for r in ok if r.spec.backend == "faces"), ok[0])
    spread = max(abs(r.duration - ref.duration) for r in ok)
    tol = spread + SOLVER_REL_TOL * ref.duration
    for r in ok:
        r.tolerance = tol
    return ref, tol


# MI solvers that minimise time exactly (the highs variant maximises sum b and
# only then evaluates the time: its plan is feasible, not minimum-time).
EXACT_MI = ("scip", "bonmin", "relax-round")


def analyse(results: list[RunResult], b_cap: float) -> list[Check]:
    """Gaps, tolerances and the bound checks of one scenario (mutates ``results``)."""
    if not results:
        return []
    scen = results[0].scenario
    checks: list[Check] = []
    _discretisation_tolerances(results, b_cap)

    def add(name, lhs, rhs, grid, lv, rv, tol, holds, msg=""):
        checks.append(Check(scen, name, lhs, rhs, grid, lv, rv, tol,
                            None if holds is None else bool(holds), msg))

    others = [r for r in results if r.spec.method != "automaton"]
    by_grid: dict[int, list[RunResult]] = defaultdict(list)
    for r in others:
        by_grid[r.spec.grid].append(r)

    # same grid, no automaton needed: relax <= MI(0) <= SOCP(sigma), MI(0) <= MI(lambda)
    for n, runs in sorted(by_grid.items(), key=lambda kv: kv[0] or 0):
        relax = [r for r in runs if r.spec.method == "relaxation" and r.ok]
        mi_ok = [r for r in runs if r.spec.method == "mi" and r.ok]
        mi0 = [r for r in mi_ok if not r.spec.switch_cost and r.spec.backend in EXACT_MI]
        for lo in relax:
            for hi in (r for r in mi_ok if not r.spec.switch_cost):
                tol = _solver_tol(lo) + _solver_tol(hi)
                add("relax_le_mi", lo.spec.label, hi.spec.label, n, lo.duration, hi.duration, tol,
                    lo.duration <= hi.duration + tol)
        for lo in mi0:
            for hi in runs:
                if hi.spec.method == "socp" and hi.ok:
                    tol = _solver_tol(lo) + _solver_tol(hi)
                    add("mi_le_socp", lo.spec.label, hi.spec.label, n, lo.duration, hi.duration,
                        tol, lo.duration <= hi.duration + tol)
                elif hi.spec.method in ("toppra", "copp") and hi.ok:
                    # both TOPP-RA: O(dxi) collocation, so the discretisation tolerances
                    name = "mi_le_" + hi.spec.method
                    if lo.tolerance is None or hi.tolerance is None:
                        add(name, lo.spec.label, hi.spec.label, n, lo.duration,
                            hi.duration, None, None, "no tolerance: a partner grid failed")
                        continue
                    tol = lo.tolerance + hi.tolerance
                    add(name, lo.spec.label, hi.spec.label, n, lo.duration,
                        hi.duration, tol, lo.duration <= hi.duration + tol)
            for hi in mi_ok:
                if hi.spec.switch_cost and hi.spec.backend == lo.spec.backend:
                    tol = _solver_tol(lo) + _solver_tol(hi)
                    add("mi_le_mi_switch_cost", lo.spec.label, hi.spec.label, n, lo.duration,
                        hi.duration, tol, lo.duration <= hi.duration + tol)

    ref, auto_tol = _automaton_reference(results)
    auto_runs = [r for r in results if r.spec.method == "automaton"]
    if ref is None:
        add("automaton_available", "automaton", "", None, None, None, None, False,
            "no automaton verdict: " + "; ".join(f"{r.spec.backend}: {r.status} {r.notes}"
                                                 for r in auto_runs)[:300])
        _row_verdicts(results, checks)
        return checks
    verdicts = {r.status for r in auto_runs}
    if len(verdicts) > 1:
        add("automaton_backends_agree", "automaton", "automaton", None, None, None, None, False,
            "; ".join(f"{r.spec.backend}: {r.status}" for r in auto_runs))

    if ref.status == PlanStatus.INFEASIBLE:
        # untraversable: every feasible method must say so. A schedule cannot be
        # derived from an infeasible automaton plan, so those runs are not counted.
        # The relaxation is exempt: it takes (u, b) in the convex hull of the
        # stances' polygons, across b too, so it can bridge speed ranges that no
        # stance (nor chatter at fixed b) admits.
        for r in others:
            if (r.spec.schedule or "").startswith("auto") and r.status == PlanStatus.SOLVER_ERROR \
                    and "ScheduleError" in r.notes:
                continue
            if r.spec.method == "relaxation":
                continue
            holds = r.status == PlanStatus.INFEASIBLE
            add("infeasible_consistent", "automaton", r.spec.label, r.spec.grid, None, None, None,
                holds, "" if holds else f"automaton infeasible but {r.spec.label}: {r.status} "
                f"{r.notes}")
        _row_verdicts(results, checks)
        return checks

    T = ref.duration
    for r in results:
        if r.ok:
            r.gap = r.duration - T
            r.gap_rel = r.gap / T if T > 0 else None

    # T_relax <= T_automaton;  T_automaton <= T_MI, T_SOCP, T_toppra, T_copp
    for r in others:
        if r.spec.method == "relaxation" and r.ok:
            name, lv, rv = "relax_le_automaton", r.duration, T
            lhs, rhs = r.spec.label, "automaton"
        elif r.spec.method in ("mi", "socp", "toppra", "copp") and r.duration is not None and \
                r.status in (PlanStatus.SUCCESS, PlanStatus.TIME_LIMIT):
            name, lv, rv = "automaton_le_" + r.spec.method, T, r.duration
            lhs, rhs = "automaton", r.spec.label
        else:
            continue
        tol_r = r.tolerance
        if tol_r is None and r.status == PlanStatus.TIME_LIMIT:
            # an incumbent is an upper bound on T_MI(N); borrow the largest tolerance of
            # its series (coarser grids carry larger errors); none: not checkable
            mates = [m.tolerance for m in others if m.spec.series == r.spec.series
                     and m.tolerance is not None]
            if not mates:
                continue
            tol_r = max(mates)
        if tol_r is None:
            add(name, lhs, rhs, r.spec.grid, lv, rv, None, None,
                "no tolerance: the partner grid of this series failed")
            continue
        tol = tol_r + auto_tol
        add(name, lhs, rhs, r.spec.grid, lv, rv, tol, lv <= rv + tol)

    # pointwise s_automaton(xi) >= s_other(xi) for every *feasible* method. Not for
    # the relaxation: with z in [0, 1] it mixes stances at different (u, b), i.e. it
    # convexifies in b too, which the automaton's chatter (convex in u at fixed b,
    # docs/design.md, "Methods") does not; only its duration is a bound (T_relax <= T_automaton).
    if ref.xi is not None:
        for r in others:
            if not r.ok or r.xi is None or r.spec.method == "relaxation":
                continue
            excess = r.speed - _b_interp(ref.xi, ref.speed, r.xi)
            k = int(np.argmax(excess))
            where = f"s_other - s_automaton = {excess[k]:.3g} m/s at xi = {r.xi[k]:.4g} m"
            if r.speed_tolerance is None:
                add("speed_pointwise", r.spec.label, "automaton", r.spec.grid, float(excess[k]),
                    0.0, None, None, "no tolerance: the partner grid failed; " + where)
                continue
            holds = excess[k] <= r.speed_tolerance
            add("speed_pointwise", r.spec.label, "automaton", r.spec.grid, float(excess[k]), 0.0,
                r.speed_tolerance, holds, "" if holds else where)

    # T_MI(N) -> T_automaton without switching cost: the gap must not grow
    series: dict[tuple, list[RunResult]] = defaultdict(list)
    for r in others:
        if r.spec.method == "mi" and not r.spec.switch_cost and r.ok \
                and r.spec.backend in EXACT_MI:
            series[r.spec.series].append(r)
    for runs in series.values():
        runs.sort(key=lambda r: r.spec.grid)
        if len(runs) < 2:
            continue
        coarse, fine = runs[0], runs[-1]
        tol = _solver_tol(coarse) + _solver_tol(fine) + auto_tol
        gaps = ", ".join(f"N={r.spec.grid}: {r.gap:+.3e} s" for r in runs)
        add("mi_converges", coarse.spec.label, fine.spec.label, fine.spec.grid, abs(fine.gap),
            abs(coarse.gap), tol, abs(fine.gap) <= abs(coarse.gap) + tol, gaps)

    _row_verdicts(results, checks)
    return checks


def _row_verdicts(results: list[RunResult], checks: list[Check]) -> None:
    """``bound_holds`` of a row: all checks naming it hold (None if none does)."""
    for r in results:
        mine = [c.holds for c in checks if r.spec.label in (c.lhs, c.rhs)
                and (c.grid == r.spec.grid or r.spec.grid is None)]
        if r.spec.method == "automaton":
            mine = [c.holds for c in checks
                    if c.name in ("automaton_backends_agree", "automaton_available")]
        mine = [m for m in mine if m is not None]
        r.bound_holds = all(mine) if mine else None


__all__ = ["EXACT_MI", "MI_REL_TOL", "P_FORMAL", "P_MIN", "SOLVER_REL_TOL", "SPEED_B_TOL",
           "analyse", "max_speed_difference"]
