"""Automaton regressions: four seeded random terrains that once looped, stalled or
returned an infeasible "success", and the revisit rule that makes any cycle an
immediate ``solver_error``.

Each reproducer (``tests/regressions/*.toml``) is feasible; the reference durations
are the limits the discretised methods converge to (the HiGHS MI and the
relaxation at N = 100 ... 800, bracketing the optimum from above and below).
What failed, and what must hold now:

* ``automaton_1029``: FF -> AF "forced deceleration" where a stance ends on the
  speed cap and ``u_max < 0`` for ~2 mm; AF started on its own event surface and
  its first RK45 step jumped the dip (an FF <-> AF cycle at one xi);
* ``automaton_1048``: DB restarted just above a stance's ``b_max`` (inside the
  engine's tolerance band), where the stance-top event could never fire (an
  SA <-> DB cycle); its first fix left a 3 N residual at the critical point (the
  forward run restarted 1e-6 above the DB's start);
* ``automaton_1114``: the forward reference (one cubic Hermite through all
  spliced samples) overshot the cap at a splice, so a DB meeting the forward run
  on the cap was not recognised (an SA <-> DB cycle);
* ``automaton_1142``: a stall at a critical point on lp-warm (the sliding mode's
  outer side kept its own stance), and a 1.4 N residual on a sliding interval
  sampled only at the scan step.

Tolerances: the duration agrees with the reference to the digits it is known
to (see ``REFERENCE``); every success passes ``Plan.check()`` with the standard
tolerances (:func:`formulations.plan.check_tolerances`).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from automaton import plan_automaton
from automaton import planner as planner_module
from formulations.plan import PlanStatus
from formulations.scenario_io import load_scenario

HERE = Path(__file__).parent / "regressions"

# name -> (limit of the discretised methods, s; absolute tolerance, s): half a unit
# of the last digit the limit is known to, and for 1142 the spread of its
# extrapolation (HiGHS MI 1.2627 s at N = 100, 1.2694 s at N = 200, converging
# from below: the midpoint rule is optimistic at O(dxi)).
REFERENCE = {
    "automaton_1029": (1.3973, 5e-5),
    "automaton_1048": (1.0083, 5e-5),
    "automaton_1114": (0.64055, 5e-6),
    "automaton_1142": (1.2796, 2e-4),
}


@pytest.mark.parametrize("backend", ["faces", "lp-warm"])
@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_reproducer_succeeds_and_passes_the_check(name: str, backend: str) -> None:
    sc = load_scenario(str(HERE / f"{name}.toml"))
    plan = plan_automaton(sc, backend=backend)
    assert plan.status is PlanStatus.SUCCESS, plan.failure
    limit, tol = REFERENCE[name]
    assert plan.duration == pytest.approx(limit, abs=tol)
    report = plan.check()
    assert report.passes(sc), report


def test_a_revisit_is_a_solver_error_at_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """Force the FF <-> AF cycle of regression 1029 and check that the revisit rule,
    not the transition cap, ends it, within milliseconds."""

    def follow(self, x0):  # FF always forced to decelerate where it starts
        return planner_module._Piece("FF"), "decel", x0, self.mvc(x0, self.window(x0, 1))

    def extremal(self, x0, b0, sigma, state, ref=None):  # AF back on the MVC at once
        return [], "mvc", x0, b0

    monkeypatch.setattr(planner_module._Automaton, "follow", follow)
    monkeypatch.setattr(planner_module._Automaton, "extremal", extremal)
    sc = load_scenario("double_integrator_capped")
    t0 = time.perf_counter()
    plan = plan_automaton(sc)
    elapsed = time.perf_counter() - t0
    assert plan.status is PlanStatus.SOLVER_ERROR
    assert "cycle" in plan.failure.reason, plan.failure
    assert len(plan.events) < 10
    assert elapsed < 1.0
