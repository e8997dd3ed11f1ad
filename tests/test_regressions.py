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

Scenarios of the fuzz corpora (seed 0) where the oracle backends disagreed or
a plan failed its check:

* ``fuzz_s0_518``: a stance's polygon ends inside its validity window (empty
  for ``xi`` < 0.659606); DB reached that edge, lp-warm's degenerate answer
  there (``b_min = b_max = 2.38``) sent it sliding along a ``b_min`` curve that
  ends, and its plan failed the check by 2.6e5 N;
* ``fuzz_s0_175``: a DB that left a stance's ``b_max`` outward re-entered its
  range and met it again on the speed cap within one RK45 step; the event's two
  sign changes cancelled and faces missed the better stance (2e-5 s slower
  than lp-warm).

* ``fuzz_s0_647``: lp-warm's live LP of one stance, its coefficients edited in
  place over many queries, came back "Unknown" from HiGHS even after the
  unscaled and primal-simplex retries, while the same LP built afresh is
  infeasible: the oracle now rebuilds the live model (an oracle failure ended
  the plan as solver_error before).

* ``fuzz_terrain_s0_066`` (terrain corpus): DB from a critical point on the cap
  started a sliding mode 0.4 um from where a stance's ``b_max`` (slope 22.6)
  meets the cap; the central difference across that kink read its slope as
  ~11, which the other stance could follow, and the plan left its polygons by
  77 N (rejected as solver_error on both backends). The sliding decisions now
  take the slope on the travel side at a kink.

* ``fuzz_terrain_s0_149`` (terrain corpus, lp-warm): AF's stance polygon ends
  1e-9 m ahead, its best-stance event fires there (its own slice turns
  empty), and the stance it hands over to keeps seeing the ending one as
  better: modes swapped at one point until the revisit rule stopped them. A
  stance whose polygon ends just ahead now takes no part in the best-stance
  event and is not chosen as the next mode.

* ``fuzz_terrain_s0_073`` (terrain corpus): untraversable (the maximal profile
  from a critical point reaches zero speed at xi = 0.69565 m; the HiGHS MI gets
  through only by one interval whose u is admissible at its midpoint alone).
  On lp-warm FF's "forced deceleration" at the critical point and AF's "MVC
  reached at once" there alternated until the revisit rule stopped them; AF
  now leaves the curve inward when FF found it unfollowable at that point.
  Both backends: infeasible at the same xi.

* ``fuzz_terrain_s11_089`` (terrain corpus, seed 11): AF slid along a stance's
  ``b_max`` through a kink of it, past which the inner side no longer pushed into
  the curve (its margin negative for 0.8 mm, inside one scan step of 7.7 mm, then
  positive again): the scan read the margins at its grid only, the plan rode the
  curve through the dip and failed the check by 0.58 N on both backends (against
  0.52 N). The sliding piece is now cut where its margins fail at its samples
  (:meth:`automaton.scans.Scans.dip`), and the profile leaves the curve inward.
* ``fuzz_terrain_s12_034`` (seed 12): FF on the speed cap through 7.4 mm where no
  stance reaches ``u >= 0`` on the cap (the stance that did leaves the cap, the
  next one gets there later), inside one 10 mm scan step; the plan rode the cap
  and failed the check by 0.24 N (against 0.23 N) on both backends. FF's piece
  is cut the same way and the plan decelerates there.
* ``fuzz_terrain_s14_058`` (seed 14): one SA grid step held three roots of its
  margin (the end of a forced acceleration at the bottom of a V of the MVC, a
  forced acceleration again on the cap, its end 14 mm on); brentq converged to
  the last, the DB from it met the MVC before the forward profile, and the
  search found the same point again: a cycle, stopped by the revisit rule as
  solver_error on both backends. A scan's root is now the first of its step
  (:meth:`automaton.scans.Scans.first_bracket`; the HiGHS MI at N = 100:
  0.99400 s, the automaton 0.99746 s).
* ``fuzz_terrain_s15_139`` and ``fuzz_terrain_s15_198`` (seed 15): at a critical
  point three to six stances' ``b_max`` curves cross within 1e-8 in ``b``. The
  DB from it ran 5.6e-8 m in one RK45 step across a stiff band next to a
  stance's own curve, a step too short for the defect test then (1e-6 L), and
  ended 4e-8 m^2/s^2 off in ``b``: a chord 0.36 m/s^2 outside its stance, 13 N
  (2.8 N on 198), rejected as solver_error. Steps down to 1e-9 L are now tested
  (``DEFECT_FLOOR``). lp-warm and lp-cold stopped earlier: a fixed-``b`` LP
  2.7e-7 above the stance's ``b_max`` stayed "Unknown" through every retry; an
  undecided fixed-``b`` LP outside the stance's ``b`` range is now infeasible.
* ``fuzz_terrain_s19_014`` (seed 19): after FF on the cap, SA passed a valley of
  the MVC 18 mm wide, between two grid points 14.6 mm apart that both read
  forced acceleration; the valley's rising wall, which ends it, lay between
  them. The DB from the next critical point met that wall, and the search found
  the same point again: a cycle, solver_error on every backend. SA now reads its
  margins at ``sample_step`` inside every grid step (``Scans.scan``'s
  ``sub_sample``); the critical point is at the valley's bottom (xi = 0.93342 m).
  ``fuzz_terrain_s19_178`` was the same cycle at xi = 0.69855 m.
* ``fuzz_terrain_s22_166`` (seed 22): AF slid along a stance's ``b_max`` until it
  met the speed cap. The slide's cap margin ``s_max^2 - beta`` of the clipped
  curve is zero from that kink on, and brentq stopped at a zero 9 um past it; the
  last chord cut the corner, 10 N outside its stances (solver_error on both
  backends). A scan's root is now the first point of such a zero stretch
  (``Scans._first_zero``).
* ``fuzz_terrain_s23_082`` and ``fuzz_terrain_s23_188`` (seed 23): FF on the cap
  rode through a V-shaped dip of its stance's margin 2.5 mm wide (082), inside
  one 3.6 mm sample interval and between scan points; the check at that
  interval's midpoint found it, 0.82 N (188: 1.39 N), solver_error on both
  backends. A verified plan that fails is now planned again with 4x (then 16x)
  finer steps (``plan_automaton``'s refinement): both pass at 4x.
* ``fuzz_terrain_s19_043`` (seed 19, lp-warm and lp-cold): after FF's forced
  deceleration at a V of the MVC, AF took a stance 5.5e-7 above its ``b_max``:
  its fixed-``b`` LP is feasible there within HiGHS' tolerance (a polygon's tip),
  where faces and the LP's own ``b_ranges`` read it empty. The arc ran outside the
  polygon and its curve event fired 1.7e-6 off the curve: 9 N in the check, at every
  refinement. The LP engine's ``u_ranges`` now answers only inside each stance's
  own ``b`` range, as the faces engines do.
* ``fuzz_terrain_s21_088`` (seed 21, lp-warm): a stance's polygon vanishes at
  xi = 1.5872278 m, where the LP sees, for 0.8 um before the edge, a sliver
  ``b_min = b_max`` (the speed cap). DB's ``b_min`` event fired on that jump,
  read as a curve crossing (the sliver is not "empty" ahead), and the slide along
  that ``b_min`` started at b = 0 from b = 3.57: the check rejected it by 3.8e12 N
  (T 2.17 s against 1.27 s). A range of zero width a probe ahead now counts as the
  polygon ending (``Context.ends_ahead``), and the mode is handed over.
* ``fuzz_terrain_s41_068`` (seed 41, lp-warm): an AF ran 4.9 mm above its stance's
  ``b_max`` (a V of that curve) inside one 6.7 mm RK45 step, whose two ends both
  read below it: the event was never seen, at any step size, and the check failed
  by 5 N (6.5 N at 16x). The arcs' defect control now also reads their events at
  its probes inside every step and redoes a step that crosses and returns.

For these the answer is backend agreement: every backend succeeds, passes the
check, and the durations agree within ``BACKEND_REL_TOL`` (1e-6: the backends
answer the same polygon queries to ~1e-9 and the integration is at rtol 1e-8;
see :mod:`comparisons.fuzz`).

Tolerances: the duration agrees with the reference to the digits it is known
to (see ``REFERENCE``); every success passes ``Plan.check()`` with the standard
tolerances (:func:`formulations.plan.check_tolerances`).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from automaton import plan_automaton
from automaton.extremal import Extremal
from automaton.follow import FollowSearch
from automaton.states import Outcome, Piece, State
from comparisons.fuzz import BACKEND_REL_TOL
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


@pytest.mark.parametrize("name", ["fuzz_s0_175", "fuzz_s0_518", "fuzz_s0_647",
                                  "fuzz_terrain_s0_066", "fuzz_terrain_s0_149",
                                  "fuzz_terrain_s11_089", "fuzz_terrain_s12_034",
                                  "fuzz_terrain_s14_058", "fuzz_terrain_s15_139",
                                  "fuzz_terrain_s15_198", "fuzz_terrain_s19_014",
                                  "fuzz_terrain_s19_178", "fuzz_terrain_s22_166",
                                  "fuzz_terrain_s23_082", "fuzz_terrain_s23_188",
                                  "fuzz_terrain_s19_043", "fuzz_terrain_s21_088",
                                  "fuzz_terrain_s41_068"])
def test_fuzz_disagreement_backends_agree(name: str) -> None:
    sc = load_scenario(str(HERE / f"{name}.toml"))
    durations = {}
    for backend in ("faces", "lp-warm"):
        plan = plan_automaton(sc, backend=backend)
        assert plan.status is PlanStatus.SUCCESS, (backend, plan.failure)
        report = plan.check()
        assert report.passes(sc), (backend, report)
        durations[backend] = plan.duration
    assert durations["lp-warm"] == pytest.approx(durations["faces"], rel=BACKEND_REL_TOL)


def test_an_lp_slice_outside_its_stance_b_range_is_empty() -> None:
    """fuzz_terrain_s19_043's premise and rule: on the MVC at this xi (the
    ``b_max`` of ``floor0_3+floor0_4``), ``floor0_2+floor0_4``'s own ``b_max`` is
    5.5e-7 lower, yet its fixed-``b`` LP answers a slice (HiGHS' feasibility
    tolerance at the polygon's tip). The LP engine reads it empty, as faces does."""

    from automaton.engine import OracleEngine, make_engine
    from formulations.oracle import Oracle

    sc = load_scenario(str(HERE / "fuzz_terrain_s19_043.toml"))
    k = [s.name for s in sc.stances].index("floor0_2+floor0_4")
    xi = 0.245873387198
    faces = make_engine(Oracle(sc, "faces"))
    lp = make_engine(Oracle(sc, "lp-warm"))
    assert isinstance(lp, OracleEngine)
    b = float(np.max(faces.b_ranges(xi)[1]))  # the MVC there
    blo, bhi = lp.b_ranges(xi)
    assert 4e-7 < b - bhi[k] < 7e-7
    raw_lo, raw_hi = lp.oracle.stances[k].u_range(np.array([xi]), np.array([b]))
    assert raw_lo[0] <= raw_hi[0], "the LP no longer answers a slice here: premise gone"
    lo, hi = lp.u_ranges(xi, b)
    assert not lo[k] <= hi[k]
    f_lo, f_hi = faces.u_ranges(xi, b)
    assert not f_lo[k] <= f_hi[k]
    # inside the range both answer the same slice (HiGHS' 1e-7 tolerance)
    b_in = float(bhi[k]) - 1e-6
    lo, hi = lp.u_ranges(xi, b_in)
    f_lo, f_hi = faces.u_ranges(xi, b_in)
    assert lo[k] == pytest.approx(f_lo[k], abs=1e-6) and hi[k] == pytest.approx(f_hi[k], abs=1e-6)


def test_untraversable_terrain_is_infeasible_on_every_backend_at_one_xi() -> None:
    sc = load_scenario(str(HERE / "fuzz_terrain_s0_073.toml"))
    where = []
    for backend in ("faces", "lp-warm"):
        plan = plan_automaton(sc, backend=backend)
        assert plan.status is PlanStatus.INFEASIBLE, (backend, plan.failure)
        where.append(plan.failure.xi)
    # the zero-speed point of one integrated profile, located by both to rtol ~1e-8
    assert where[1] == pytest.approx(where[0], abs=1e-6)
    assert where[0] == pytest.approx(0.69565, abs=1e-4)


def test_a_polygon_ending_inside_its_window_is_handed_over() -> None:
    """fuzz_s0_518's premise: stance f3f4 is valid from 0.659554 but its polygon is
    empty until ~0.659606 (every backend), and DB crosses that edge at b ~ 0.503."""

    from formulations.oracle import Oracle

    sc = load_scenario(str(HERE / "fuzz_s0_518.toml"))
    k = [s.name for s in sc.stances].index("f3f4")
    assert sc.stances[k].valid[0][0] < 0.65958
    for backend in ("faces", "lp-warm"):
        lo, hi = Oracle(sc, backend=backend).stances[k].b_range(np.array([0.65958, 0.6597]))
        assert not lo[0] <= hi[0] and lo[1] <= 0.503 <= hi[1]
    plan = plan_automaton(sc, backend="lp-warm")
    assert plan.status is PlanStatus.SUCCESS, plan.failure
    # where f3f4 is empty the plan is in another stance (the hand-over)
    i = int(np.searchsorted(plan.xi, 0.65958)) - 1
    assert plan.xi[i] <= 0.65958 < plan.xi[i + 1]
    assert "f3f4" not in plan.stance[i].split("|"), plan.stance[i]


def test_a_revisit_is_a_solver_error_at_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """Force the FF <-> AF cycle of regression 1029 and check that the revisit rule,
    not the transition cap, ends it, within milliseconds."""

    def follow(self, x0):  # FF always forced to decelerate where it starts
        ctx = self.ctx
        return Piece(State.FF), Outcome.DECEL, x0, ctx.mvc(x0, ctx.window(x0, 1))

    def extremal(self, x0, b0, sigma, state, ref=None, first_keep=()):  # AF on the MVC at once
        return [], Outcome.MVC, x0, b0

    monkeypatch.setattr(FollowSearch, "follow", follow)
    monkeypatch.setattr(Extremal, "extremal", extremal)
    sc = load_scenario("double_integrator_capped")
    t0 = time.perf_counter()
    plan = plan_automaton(sc)
    elapsed = time.perf_counter() - t0
    assert plan.status is PlanStatus.SOLVER_ERROR
    assert "cycle" in plan.failure.reason, plan.failure
    assert len(plan.events) < 10
    assert elapsed < 1.0


def test_a_no_stance_gap_narrower_than_the_steps_is_found_at_finer_ones() -> None:
    """terrain_s26_234 (seed 26): untraversable (the relaxation and the HiGHS MI are
    infeasible too): no stance admits any speed from xi = 0.67068 m on, 1 mm past a
    point (0.66964 m) where the minimum speed curve touches the MVC. At the default
    steps faces takes that touch for a critical point and FF and AF then hand over at
    0.67068 m until the revisit rule ends them (solver_error); the verified planner's
    retry at 4x finer steps reaches the verdict, infeasible, at the touch. lp-warm
    decides at the default steps, at the gap. Both places lie on that 1 mm."""
    sc = load_scenario(str(HERE / "fuzz_terrain_s26_234.toml"))
    assert plan_automaton(sc, verify=False).status is PlanStatus.SOLVER_ERROR, \
        "decided at the default steps now: the retry is no longer exercised here"
    for backend, refinement in (("faces", 4), ("lp-warm", 1)):
        plan = plan_automaton(sc, backend=backend)
        assert plan.status is PlanStatus.INFEASIBLE, (backend, plan.failure)
        assert plan.extras["refinement"] == refinement
        assert 0.6696 <= plan.failure.xi <= 0.6708, (backend, plan.failure)


def test_a_slide_starting_off_the_profile_is_a_solver_error(monkeypatch) -> None:
    """fuzz_terrain_s21_088 on lp-warm under the two rules before its fixes (a polygon
    is "ending" only where its range is empty; the LP engine's slices are answered
    outside a stance's own b range): DB's b_min event fires on a sliver's edge and
    the slide along that b_min starts at b = 0 where the profile is at b = 3.57. The
    plan was a "success" of 2.17 s unverified (the check rejected it by 3.8e12 N);
    the slide's start is now checked against the profile, and a jump is an honest
    solver_error even without the check."""

    from automaton import context, engine
    from automaton.tolerances import PROBE

    def ends_ahead_before(self, xi, j, sigma, k):
        x_p = xi + sigma * PROBE * max(1.0, self.L)
        if not self.bps[j] <= x_p <= self.bps[j + 1]:
            return False
        blo, bhi = self.eng.b_ranges(x_p)
        return not blo[k] <= bhi[k]

    def u_ranges_before(self, xi, b):
        lo, hi = np.full(self.n, engine.EMPTY_LO), np.full(self.n, engine.EMPTY_HI)
        for k in self._valid(xi):
            lo[k], hi[k] = self._slice_of(xi, b, int(k))
        return lo, hi

    monkeypatch.setattr(context.Context, "ends_ahead", ends_ahead_before)
    monkeypatch.setattr(engine.OracleEngine, "u_ranges", u_ranges_before)
    sc = load_scenario(str(HERE / "fuzz_terrain_s21_088.toml"))
    plan = plan_automaton(sc, backend="lp-warm", verify=False)
    assert plan.status is PlanStatus.SOLVER_ERROR, (plan.status, plan.duration)
    assert "discontinuous profile" in plan.failure.reason
    assert plan.failure.xi == pytest.approx(1.5872278, abs=1e-6)


def test_an_event_crossing_and_returning_inside_one_step_is_seen_by_probing() -> None:
    """fuzz_terrain_s41_068's arc on lp-warm (the Python integration): AF in
    ``floor0_1+floor0_2`` from lp-warm's start reaches the stance's ``b_max`` (the MVC)
    at 0.41635 m and is above it until 0.4212 m, all inside one RK45 step; plain, the
    arc runs on to its window's end. With the events read at the defect probes it
    stops where faces' arc does (its steps happen to have an end inside)."""
    from automaton.engine import make_engine
    from automaton.machine import Automaton
    from formulations.oracle import Oracle

    sc = load_scenario(str(HERE / "fuzz_terrain_s41_068.toml"))
    L, k = sc.length, [s.name for s in sc.stances].index("floor0_1+floor0_2")
    x0, b0 = 0.116482807038, 0.967719681  # lp-warm's AF start
    ends = {}
    for backend, probe in (("faces", False), ("lp-warm", False), ("lp-warm", True)):
        auto = Automaton(sc, make_engine(Oracle(sc, backend)), L / 128, L / 512, 1e-8,
                         probe_events=probe)
        _, xi, b, what, _ = auto.arcs._integrate(x0, b0, auto.ctx.window(x0, 1), 1, k,
                                                 State.AF, None)
        ends[backend, probe] = (xi, what)
    assert ends["faces", False][1] is Outcome.MVC
    assert ends["lp-warm", False][1] is Outcome.WINDOW  # the miss (the premise)
    assert ends["lp-warm", False][0] > 0.5
    assert ends["lp-warm", True][1] is Outcome.MVC
    # the same point, to the backends' agreement (LP answers at HiGHS' 1e-7 tolerance)
    assert ends["lp-warm", True][0] == pytest.approx(ends["faces", False][0], abs=1e-7)


def test_the_kernels_probe_events_as_the_python_path_does() -> None:
    """terrain_s0_067 (faces): reading the events inside the steps redoes one step of
    an arc (a sample more, T 2.3e-11 s shorter); the compiled arcs and scipy's do the
    same to rounding."""
    from automaton.planner import _plan_once

    sc = load_scenario(str(HERE / "fuzz_terrain_s0_067.toml"))
    L = sc.length
    plans = {(compiled, probe): _plan_once(sc, "faces", L / 128, L / 512, 1e-8, None, None,
                                           False, compiled, probe_events=probe)[0]
             for compiled in (True, False) for probe in (False, True)}
    plain, probed = plans[True, False], plans[True, True]
    assert len(probed.xi) != len(plain.xi), "probing changes nothing here now: pick another"
    python = plans[False, True]
    assert len(python.xi) == len(probed.xi)
    assert np.max(np.abs(python.xi - probed.xi)) <= 1e-12
    assert python.duration == pytest.approx(probed.duration, rel=1e-12)
    assert plans[False, False].duration == pytest.approx(plain.duration, rel=1e-12)
