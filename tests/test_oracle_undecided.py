"""Regression: an LP that HiGHS' default simplex leaves undecided ("Unknown").

On gap_hop the ``end`` stance's polygon is on the verge of emptiness near
xi = 0.5838 m; there HiGHS with default scaling stalls on "min b" and
reports Unknown. The LP oracle re-solves it with other simplex options
(LPStanceOracle._retry_undecided) instead of failing, and the lp-warm
automaton then plans gap_hop like the face form does.
"""

import math
from pathlib import Path

import pytest

from automaton import plan_automaton
from formulations import load_scenario
from formulations.errors import SolverError
from formulations.oracle import make_stance_oracle
from formulations.plan import PlanStatus

XI_UNDECIDED = 0.5837922720361254  # found by the lp-warm automaton on gap_hop


@pytest.mark.parametrize("backend", ["lp-cold", "lp-warm"])
def test_undecided_lp_is_retried_to_a_definite_answer(backend):
    sc = load_scenario("gap_hop")
    oracle = make_stance_oracle(sc, sc.stance("end"), backend)
    z = oracle.solve(XI_UNDECIDED, 0.0, 1.0)  # min b; raised SolverError before the retry
    assert oracle.undecided_retries >= 1, "the LP no longer stalls here: update XI_UNDECIDED"
    assert z is None or 0.0 <= z[oracle.model.col_b] <= sc.b_cap


def test_lp_warm_automaton_plans_gap_hop_like_faces():
    sc = load_scenario("gap_hop")
    warm = plan_automaton(sc, backend="lp-warm")
    faces = plan_automaton(sc, backend="faces")
    assert warm.ok, f"lp-warm automaton: {warm.status} {warm.failure}"
    # 1e-6 relative: the automaton's own backend-agreement tolerance (events
    # are located to ~1e-9 in b; LP answers carry HiGHS' 1e-7 feasibility tol).
    assert abs(warm.duration - faces.duration) <= 1e-6 * faces.duration


# terrain seed 15, scenario 139: where six stances' b_max curves cross, a
# fixed-b LP of ``floor0_3+floor0_5`` 2.7e-7 above its b_max (about HiGHS'
# feasibility tolerance) stays "Unknown" through every retry, warm or cold.
S15_139 = Path(__file__).parent / "regressions" / "fuzz_terrain_s15_139.toml"
XI_ABOVE, B_ABOVE = 0.18511020608038242, 0.8273556392362806


@pytest.mark.parametrize("backend", ["lp-cold", "lp-warm"])
def test_undecided_lp_above_the_b_range_is_empty(backend):
    """The b-range LPs decide it: "min u" at a b above b_max is infeasible.

    "max u" there is decided, optimal within HiGHS' feasibility tolerance, at the
    polygon's apex; so the slice is that one point (or empty), inside faces' slice at
    ``b_max`` (1.0e-3 m/s^2 wide there: the two edges meet at 1.8e7 (m/s^2) per
    m^2/s^2 of b).
    """
    sc = load_scenario(str(S15_139))
    stance = sc.stance("floor0_3+floor0_5")
    faces = make_stance_oracle(sc, stance, "faces")
    b_max = faces.b_range(XI_ABOVE)[1][0]
    assert b_max < B_ABOVE  # above the stance's range
    apex_lo, apex_hi = faces.u_range(XI_ABOVE, b_max)
    oracle = make_stance_oracle(sc, stance, backend)
    lo, hi = oracle.u_range(XI_ABOVE, B_ABOVE)  # raised SolverError before
    assert oracle.undecided_retries >= 1, "the LP no longer stalls here: update XI_ABOVE"
    assert oracle.b_range(XI_ABOVE)[1][0] < B_ABOVE
    if math.isfinite(lo[0]):  # a point slice: the apex
        assert hi[0] == lo[0]
        assert apex_lo[0] - 1e-6 <= lo[0] <= apex_hi[0] + 1e-6
    else:
        assert hi[0] == -math.inf


REGRESSIONS = Path(__file__).parent / "regressions"


def _vanishing(name: str, stance_name: str, xi: float, backend: str):
    """``(scenario, faces oracle, backend's oracle)`` of a regression where the stance's
    polygon has vanished at ``xi``: the premise, the face form reads it empty there."""
    sc = load_scenario(str(REGRESSIONS / f"{name}.toml"))
    stance = sc.stance(stance_name)
    faces = make_stance_oracle(sc, stance, "faces")
    assert faces.b_range(xi)[1][0] == -math.inf  # empty on the face form
    return sc, faces, make_stance_oracle(sc, stance, backend)


@pytest.mark.parametrize("backend", ["lp-cold", "lp-warm"])
def test_max_b_where_a_polygon_vanishes_is_decided_by_presolve(backend):
    """terrain_s15_051: ``floor0_1+floor0_4``'s polygon vanishes at this xi, inside its
    validity window; "max b" stays Unknown through both simplex retries, and the
    third (presolve) decides it. The face form reads the stance as empty there."""
    xi = 0.06453524442641725
    _, faces, oracle = _vanishing("fuzz_terrain_s15_051", "floor0_1+floor0_4", xi, backend)
    z = oracle.solve(xi, 0.0, -1.0)  # max b: raised SolverError before
    assert oracle.undecided_retries >= 3, "the LP no longer stalls here: update xi"
    b_before = faces.b_range(xi - 1e-6)[1][0]  # the polygon's top just before
    assert z is None or abs(z[oracle.model.col_b] - b_before) <= 1e-3 * b_before


def test_an_undecided_min_b_of_a_sliver_is_its_top():
    """terrain_s15_189: on lp-warm, the one-contact stance ``floor0_2``'s "max b" is
    decided at xi = 0.66144 m (its live model carries the earlier queries) and its
    "min b" stays Unknown through every retry; the b range is then the top point
    alone (inside the true range), not a SolverError, and the automaton reaches the
    face form's verdict: infeasible, at the same point."""
    sc = load_scenario(str(REGRESSIONS / "fuzz_terrain_s15_189.toml"))
    warm = plan_automaton(sc, backend="lp-warm")  # solver_error before
    faces = plan_automaton(sc, backend="faces")
    assert faces.status is PlanStatus.INFEASIBLE
    assert warm.status is PlanStatus.INFEASIBLE, warm.failure
    assert warm.failure.xi == pytest.approx(faces.failure.xi, abs=1e-6)


@pytest.mark.parametrize("backend", ["lp-cold", "lp-warm"])
def test_max_b_undecided_by_each_retry_alone_is_decided_by_both_simplex_changes(backend):
    """terrain_s22_068 (untraversable): ``floor0_3``'s polygon vanishes here (the face
    form: b_max 4.0672 at 0.6038 m, empty from 0.60381718 m); "max b" stays Unknown
    with unscaled simplex, with primal simplex and with presolve, and unscaled primal
    simplex decides it, within HiGHS' feasibility tolerance of the face form's top
    just before. Every backend then reaches the face form's verdict at one xi."""
    xi = 0.6038171882459578  # found by the lp-warm automaton
    sc, faces, oracle = _vanishing("fuzz_terrain_s22_068", "floor0_3", xi, backend)
    z = oracle.solve(xi, 0.0, -1.0)  # max b: raised SolverError before
    assert oracle.undecided_retries >= 4, "the LP no longer stalls here: update xi"
    b_before = faces.b_range(0.6038)[1][0]
    assert z is None or abs(z[oracle.model.col_b] - b_before) <= 1e-3 * b_before
    plans = {be: plan_automaton(sc, backend=be) for be in ("faces", backend)}
    for be, plan in plans.items():
        assert plan.status is PlanStatus.INFEASIBLE, (be, plan.failure)
    # the zero-speed point, located by both to the integration's ~1e-8
    assert plans[backend].failure.xi == pytest.approx(plans["faces"].failure.xi, abs=1e-6)


@pytest.mark.parametrize("backend", ["lp-cold", "lp-warm"])
def test_max_b_undecided_through_every_retry_reads_as_empty(backend):
    """terrain_s37_175: ``floor0_3+wall_0``'s polygon vanishes between 1.22017 m (the
    face form: b_max 4.2166) and this xi (empty); "max b" here stays Unknown through
    every retry (only HiGHS' PDLP answers, at a tolerance that also answers slices
    outside polygons: terrain_s15_139's above). The b range reads empty, as the face
    form's, and the backends plan the scenario as faces does."""
    xi = 1.220172809495866  # found by the lp-warm automaton
    sc, _, oracle = _vanishing("fuzz_terrain_s37_175", "floor0_3+wall_0", xi, backend)
    with pytest.raises(SolverError):
        oracle.solve(xi, 0.0, -1.0)  # max b alone: undecided (the premise)
    lo, hi = oracle.b_range(xi)  # raised SolverError before
    assert lo[0] == math.inf and hi[0] == -math.inf
    plans = {be: plan_automaton(sc, backend=be) for be in ("faces", backend)}
    for be, plan in plans.items():
        assert plan.status is PlanStatus.SUCCESS, (be, plan.failure)
        assert plan.extras["refinement"] == 1
    assert plans[backend].duration == pytest.approx(plans["faces"].duration, rel=1e-6)
