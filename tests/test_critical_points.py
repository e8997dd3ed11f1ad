"""Critical points of every kind are passed, not looped on (paper §IV).

At a critical point the maximum velocity curve (MVC) cannot be followed: SA
locates it, DB integrates backwards from it until it meets the earlier profile,
and the plan then goes *through* the critical point and continues with AF or FF.
The kinds (classified here from the MVC itself, independently of the planner):

``smooth``         the MVC has a smooth minimum (one-sided slopes equal);
``kink``           a V-kink: the one-sided slopes differ (a polygon vertex
                   changes its active half-planes, or the spline's curvature has
                   a kink at a knot), so one admissible ``u`` lies on the curve;
``stance_change``  the stance achieving the MVC differs on the two sides;
``cap``            the critical point lies on the speed cap ``s_max^2``.

Cases, 2-D and 3-D: ``critical_smooth_2d`` / ``_3d`` (a Gaussian crest whose
spline knots are symmetric about its top, so the curvature has a smooth maximum
between knots), ``hill_single`` (the same crest with a knot at the top: a kink),
``critical_change_2d`` (two points where the best stance changes and the MVC drops),
``gap_hop`` (on the cap), ``critical_cap_change_2d`` (on the cap with a stance
change), ``tripod_3d`` (3-D kinks and a point on the cap) and ``critical_change_3d``
(a ceiling-hold stance takes over at the crest, the MVC jumps up there).

What must hold for each: the plan succeeds and passes ``Plan.check()``; the
expected kind is among the critical points it located; after each, DB meets the
earlier profile and the forward run continues from the critical point (its next
event lies at or beyond it), so the plan goes through it at the speed DB started
from (relative 1e-6: DB starts ``_CP_OFFSET`` = 1e-6 below the point) or below,
where a later DB reaches back over it (critical_cap_change_2d: the final DB from
the path's end); and the mixed-integer program's convex relaxation on the
Lipp-Boyd grid converges to the automaton's duration from below (its midpoint
collocation is optimistic by O(dxi) on these paths): below it at every grid (to
1e-6 relative, the solvers' tolerance), with a gap that shrinks with N and is
under 1 % at N = 200 (the largest measured is 0.7 %, critical_change_2d).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from automaton import plan_automaton
from formulations.mixed_integer import solve_relaxation
from formulations.oracle import Oracle
from formulations.plan import PlanStatus
from formulations.scenario_io import load_scenario

HERE = Path(__file__).parent / "regressions"

# scenario -> (dimension, kinds that must occur among its critical points)
CASES = {
    "critical_smooth_2d": (2, {"smooth"}),
    "hill_single": (2, {"kink"}),
    "critical_change_2d": (2, {"stance_change"}),
    "gap_hop": (2, {"cap"}),
    "critical_cap_change_2d": (2, {"cap", "stance_change"}),
    "critical_smooth_3d": (3, {"smooth"}),
    "tripod_3d": (3, {"kink", "cap"}),
    "critical_change_3d": (3, {"stance_change"}),
}


def _load(name: str):
    path = HERE / f"{name}.toml"
    return load_scenario(str(path) if path.exists() else name)


def _mvc(oracle: Oracle, sc, xi: float) -> tuple[float, str | None]:
    """MVC ``min(s_max^2, max_k b_max,k)`` over the stances valid at ``xi``, and its stance."""
    best, arg = -np.inf, None
    for k, stance in enumerate(sc.stances):
        if stance.is_valid(xi):
            lo, hi = oracle.stances[k].b_range(np.array([xi]))
            if lo[0] <= hi[0] and hi[0] > best:
                best, arg = float(hi[0]), stance.name
    return min(best, sc.b_cap), arg


def classify(oracle: Oracle, sc, xi: float) -> set[str]:
    """Kinds of the MVC at ``xi`` from one-sided differences over ``h = 1e-5 L``.

    A kink is a jump of the slope by more than 1 % of the slopes' size (+1): at a
    smooth minimum the one-sided slopes are ``-/+ h b''/2``, ~4e-4 here.
    """
    h = 1e-5 * max(1.0, sc.length)
    b0, s0 = _mvc(oracle, sc, xi)
    b_left, s_left = _mvc(oracle, sc, xi - h)
    b_right, s_right = _mvc(oracle, sc, xi + h)
    slope_left, slope_right = (b0 - b_left) / h, (b_right - b0) / h
    kinds = set()
    if b0 >= sc.b_cap * (1 - 1e-9):
        kinds.add("cap")
    if s_left != s_right:
        kinds.add("stance_change")
    if abs(slope_left - slope_right) > 1e-2 * (1 + abs(slope_left) + abs(slope_right)):
        kinds.add("kink")
    return kinds or {"smooth"}


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request):
    sc = _load(request.param)
    return request.param, sc, plan_automaton(sc)


def test_plan_succeeds_and_passes_the_check(case):
    name, sc, plan = case
    assert sc.dim == CASES[name][0]
    assert plan.status is PlanStatus.SUCCESS, plan.failure
    report = plan.check()
    assert report.passes(sc), report


def test_critical_points_of_the_expected_kind_are_passed(case):
    name, sc, plan = case
    oracle = Oracle(sc, backend="faces")
    critical = [e for e in plan.events if e.reason == "critical point located"]
    assert critical, [(e.source, e.target, e.reason) for e in plan.events]
    seen: set[str] = set()
    binding: set[float] = set()
    for e in critical:
        seen |= classify(oracle, sc, e.xi)
        # the plan goes through the critical point at the speed DB started from,
        # or below it where a later DB (from a later critical point or the path's
        # end) reaches back over it
        speed = float(np.interp(e.xi, plan.xi, plan.speed))
        assert speed <= e.speed * (1 + 1e-6), (e.xi, speed, e.speed)
        if speed >= e.speed * (1 - 1e-6):
            binding.add(e.xi)
        # DB meets the earlier profile, then the forward run continues from the
        # critical point (its next event is at or beyond xi_c), and the plan goes on
        after = plan.events[plan.events.index(e) + 1:]
        assert after[0].source == "DB" and after[0].target in ("AF", "FF"), after[:1]
        assert after[0].reason == "intersection found", after[0]
        assert after[1].xi >= e.xi - 1e-9 * sc.length, (e, after[1])
        assert any(f.xi > e.xi and f.source in ("AF", "FF") for f in after), e
    assert CASES[name][1] <= seen, seen
    # critical_cap_change_2d: the final DB from the path's end reaches back below
    # its one critical point (1.30 m/s there against 2.30 on the cap)
    if name != "critical_cap_change_2d":
        assert binding, "no critical point on the final profile"


def test_relaxation_converges_to_the_automaton_from_below(case):
    name, sc, plan = case
    gaps = []
    for grid in (50, 100, 200):
        relax = solve_relaxation(sc, grid=grid)
        assert relax.status is PlanStatus.SUCCESS, relax.failure
        assert relax.duration <= plan.duration * (1 + 1e-6), (grid, relax.duration)
        gaps.append((plan.duration - relax.duration) / plan.duration)
    assert gaps[0] > gaps[1] > gaps[2], gaps
    assert gaps[2] < 1e-2, gaps
