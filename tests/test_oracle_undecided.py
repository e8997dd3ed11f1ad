"""Regression: an LP that HiGHS' default simplex leaves undecided ("Unknown").

On gap_hop the ``end`` stance's polygon is on the verge of emptiness near
xi = 0.5838 m; there HiGHS with default scaling stalls on "min b" and
reports Unknown. The LP oracle re-solves it with other simplex options
(LPStanceOracle._retry_undecided) instead of failing, and the lp-warm
automaton then plans gap_hop like the face form does.
"""

import pytest

from automaton import plan_automaton
from formulations import load_scenario
from formulations.oracle import make_stance_oracle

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
