"""The hybrid bang-bang automaton (paper §IV, Fig. 7): known answers and agreement.

Tolerances and why:
* durations of the known answers to 1e-6 relative: the automaton integrates with
  RK45 at rtol 1e-8 and locates events by Brent's method; the double integrator
  has constant u so its profile is exact up to rounding;
* the LIPM invariant to 1e-6 (absolute, m^2/s^2): the same integration accuracy;
* agreement with toppra better than 2e-3 relative at the finest grid (the issue's
  bound), with the toppra error shrinking as its grid is refined (its O(dxi) error);
* the feasibility check: forces re-derived by LP at interval midpoints with the
  interval's mean acceleration (chord). Inside a smooth piece the chord's mean u
  differs from the exact u by O(h^2 u''), well below 1e-3 N; an interval next to
  an event (a critical point where u jumps from u_min to u_max, a chatter partner
  changing at a validity end) carries O(h |du|) m, up to ~0.2 N with the default
  sampling. The tolerance is 1e-3 of the weight m |g| (0.29 N for 30 kg), i.e.
  relative to the forces of O(m g) that the check re-derives.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from automaton import plan_automaton
from automaton.planner import REFINE, RTOL
from formulations.oracle import Oracle, available_backends
from formulations.plan import PlanStatus
from formulations.scenario_io import builtin_names, load_scenario, parse_scenario

FORCE_REL = 1e-3  # of m |g| (see module docstring)
HERE = Path(__file__).parent


@pytest.fixture(scope="module")
def plans():
    """One faces plan per built-in scenario (shared by several tests)."""
    return {name: plan_automaton(load_scenario(name)) for name in builtin_names()}


def test_double_integrator_known_answer():
    plan = plan_automaton(load_scenario("double_integrator"))
    assert plan.status is PlanStatus.SUCCESS
    # T = 2 sqrt(L / a) with L = 1 m, a = 2 m/s^2.
    assert plan.duration == pytest.approx(2.0 * math.sqrt(1.0 / 2.0), rel=1e-6)
    assert plan.times()[-1] == pytest.approx(math.sqrt(2.0), rel=1e-6)
    reasons = [(e.source, e.target, e.reason) for e in plan.events]
    assert reasons[-1] == ("DB", "S", "final intersection")
    assert plan.events[-1].xi == pytest.approx(0.5, rel=1e-9)  # the switching point
    # The trace: AF from rest, s = sqrt(2 a xi), and DB back from the end,
    # s = sqrt(2 a (L - xi)), each over the whole path (rtol: the RK45's 1e-8;
    # atol: DB's xi = L - eta rounds by an ulp of L next to the end, where
    # sqrt(2 a eps) = 2.1e-8 m/s).
    (af, db) = plan.extras["trace"]
    assert (af.state, db.state) == ("AF", "DB")
    for run, dist in ((af, af.xi), (db, 1.0 - db.xi)):
        assert run.xi.dtype == float and len(run.stance) == len(run.xi) - 1
        np.testing.assert_allclose(run.speed, np.sqrt(2.0 * 2.0 * dist), rtol=1e-7, atol=3e-8)


def test_double_integrator_capped_trapezoid():
    plan = plan_automaton(load_scenario("double_integrator_capped"))
    assert plan.status is PlanStatus.SUCCESS
    # Trapezoid: T = L / s + s / a = 1 / 1 + 1 / 2.
    assert plan.duration == pytest.approx(1.5, rel=1e-6)
    trans = [(e.source, e.target) for e in plan.events]
    assert ("AF", "FF") in trans and ("DB", "S") in trans
    assert np.max(plan.speed) <= 1.0 + 1e-12


def test_lipm_orbital_energy_is_conserved():
    sc = load_scenario("lipm")
    plan = plan_automaton(sc)
    assert plan.status is PlanStatus.SUCCESS
    g_over_h = 9.81 / 1.0
    # Foot at x = 0; xi - 0.3 is the horizontal offset of the CoM from the foot.
    energy = plan.b - g_over_h * (plan.xi - 0.3) ** 2
    assert np.ptp(energy) <= 1e-6
    assert energy[0] == pytest.approx(1.2**2 - g_over_h * 0.3**2, abs=1e-9)


def test_complex_transition_log(plans):
    plan = plans["complex"]
    assert plan.status is PlanStatus.SUCCESS
    trans = {(e.source, e.target) for e in plan.events}
    for edge in [("AF", "FF"), ("FF", "AF"), ("AF", "SA"), ("SA", "DB")]:
        assert edge in trans, edge
    assert ("DB", "FF") in trans or ("DB", "SA") in trans
    reasons = {e.reason for e in plan.events}
    assert {"followable max speed", "forced deceleration", "non-followable max speed",
            "critical point located", "intersection found"} <= reasons
    # A chatter segment (two stances switching at infinite frequency).
    assert any("|" in s.stance for s in plan.segments)
    assert any("|" in label for label in plan.stance)
    # The final DB from the end point, of positive length, meets the forward profile.
    assert plan.events[-2].target == "DB" and plan.events[-2].reason == "end of path reached"
    assert plan.events[-2].xi == pytest.approx(plan.scenario.length)
    final = plan.events[-1]
    assert (final.source, final.target, final.reason) == ("DB", "S", "final intersection")
    assert final.xi < plan.scenario.length - 1e-3
    assert plan.segments[-1].state == "DB"


@pytest.mark.parametrize("name", ["arc_single", "hill_single"])
def test_single_stance_agrees_with_toppra(name):
    from formulations.toppra_adapter import solve_toppra

    sc = load_scenario(name)
    auto = plan_automaton(sc)
    assert auto.status is PlanStatus.SUCCESS
    errors = []
    for grid in (50, 200, 800):
        ref = solve_toppra(sc, schedule=f"single:{sc.stances[0].name}", grid=grid)
        assert ref.status is PlanStatus.SUCCESS
        errors.append(abs(ref.duration - auto.duration) / auto.duration)
    assert errors[0] > errors[1] > errors[2], errors
    assert errors[-1] < 2e-3


@pytest.mark.slow
def test_every_builtin_below_mvc_positive_and_feasible(plans):
    for name, plan in plans.items():
        sc = plan.scenario
        assert plan.status is PlanStatus.SUCCESS, name
        mvc = Oracle(sc).mvc(plan.xi)
        # Never above the MVC (relative 1e-8: the DB starts 1e-6 below critical
        # points, integration error is ~1e-8 relative).
        assert np.all(plan.b <= mvc * (1 + 1e-8) + 1e-12), name
        inside = (plan.xi > 1e-9) & (plan.xi < sc.length - 1e-9)
        assert np.all(plan.speed[inside] > 0), name
        assert plan.xi[0] == 0.0 and plan.xi[-1] == pytest.approx(sc.length)
        assert plan.speed[0] == pytest.approx(sc.start_speed, abs=1e-9)
        assert plan.speed[-1] == pytest.approx(sc.end_speed, abs=1e-6)
        assert len(plan.stance) == len(plan.xi) - 1 and all(plan.stance)
        report = plan.check()
        force_tol = FORCE_REL * sc.mass * max(float(np.linalg.norm(sc.gravity)), 1.0)
        assert report.ok(force_tol, speed_tol=1e-9), (name, report)


def _with_stances(base: str, stances: str) -> str:
    return base.split("[[stances]]")[0] + stances


def test_no_valid_stance_is_infeasible_inside_the_gap():
    sc = load_scenario("double_integrator")
    text = _with_stances(
        (_builtin_text("double_integrator")),
        '[[stances]]\nname = "a"\ncontacts = ["pusher", "puller"]\nvalid = [[0.0, 0.4]]\n'
        '[[stances]]\nname = "b"\ncontacts = ["pusher", "puller"]\nvalid = [[0.6, 1.0]]\n')
    sc = parse_scenario(text)
    plan = plan_automaton(sc)
    assert plan.status is PlanStatus.INFEASIBLE
    assert 0.4 <= plan.failure.xi <= 0.6
    assert plan.events[-1].target == "F"
    assert plan.duration is None


CEILING = """
name = "ceiling_arc"
mass = 30.0
gravity = [0.0, -9.81]
max_speed = {vmax}
[path]
points = [[0.0, 0.5], [0.5, 0.6], [1.0, 0.5]]
[[contacts]]
name = "floor"
position = [0.0, 0.0]
normal = [0.0, 1.0]
friction = 0.6
max_force = 600.0
[[contacts]]
name = "ceiling"
position = [0.5, 1.0]
normal = [0.0, -1.0]
friction = 0.6
max_force = 2000.0
[[stances]]
name = "floor"
contacts = ["floor"]
valid = [[0.0, 0.3]]
[[stances]]
name = "ceiling"
contacts = ["ceiling"]
valid = [[0.3, 2.0]]
"""


@pytest.mark.parametrize("vmax", [2.0, 6.0])
def test_speed_based_infeasibility(vmax):
    # Under the crest only a ceiling contact (pushing down) is valid: the path's
    # downward curvature kappa must supply the whole of gravity, b >= g / kappa
    # (~12 m^2/s^2). With s_max = 2 no admissible speed exists there (MVC below the
    # minimum speed); with s_max = 6 the speed exists but the short floor run-up
    # cannot reach it.
    sc = parse_scenario(CEILING.format(vmax=vmax))
    plan = plan_automaton(sc)
    assert plan.status is PlanStatus.INFEASIBLE
    start = sc.stance("ceiling").valid[0][0]
    assert start - 1e-9 <= plan.failure.xi <= sc.length
    assert "speed" in plan.failure.reason or "stance" in plan.failure.reason


@pytest.mark.parametrize("name", ["double_integrator", "lipm", "double_integrator_capped"])
def test_backends_agree(name):
    sc = load_scenario(name)
    durations = {}
    for backend in available_backends():
        if backend == "lp-cold" and name != "lipm":
            continue  # lp-cold is slow; the cheapest scenario covers it
        plan = plan_automaton(sc, backend=backend)
        assert plan.status is PlanStatus.SUCCESS, backend
        assert plan.backend == backend
        durations[backend] = plan.duration
    ref = durations["faces"]
    for backend, value in durations.items():
        assert value == pytest.approx(ref, rel=1e-6), backend


def test_nonzero_start_and_end_speed():
    base = _builtin_text("double_integrator").replace("max_speed = 3.0",
                                                      "max_speed = 3.0\nstart_speed = 0.5\n"
                                                      "end_speed = 1.0")
    plan = plan_automaton(parse_scenario(base))
    assert plan.status is PlanStatus.SUCCESS
    # Constant |u| = a = 2: b rises from 0.25 and falls to 1.0 and they meet where
    # 0.25 + 4 x = 1 + 4 (1 - x), i.e. x* = 0.59375, b* = 2.625.
    a, b0, b1 = 2.0, 0.25, 1.0
    x_star = (b1 + 2 * a - b0) / (4 * a)
    s_star = math.sqrt(b0 + 2 * a * x_star)
    expected = (s_star - 0.5) / a + (s_star - 1.0) / a
    assert plan.duration == pytest.approx(expected, rel=1e-6)
    assert plan.speed[0] == pytest.approx(0.5) and plan.speed[-1] == pytest.approx(1.0)


def test_json_matches_design():
    plan = plan_automaton(load_scenario("double_integrator_capped"))
    d = plan.to_dict()
    assert d["method"] == "automaton" and d["status"] == "success"
    assert set(d) >= {"scenario", "method", "status", "duration", "xi", "speed", "stance",
                      "failure", "events", "solve_time", "grid"}
    assert len(d["stance"]) == len(d["xi"]) - 1
    assert set(d["events"][0]) == {"xi", "speed", "from", "to", "reason"}


def _builtin_text(name: str) -> str:
    from pathlib import Path

    import formulations

    return (Path(formulations.__file__).parent / "scenarios" / f"{name}.toml").read_text()


class _TwoBoxes:
    """Analytic slice engine: 'fast' u in [-1, 2] for b in [0, 1], 'slow' u in
    [-1, -0.5] for b in [0, 4] (cap 4), the same at every xi."""

    oracle = None

    def __init__(self):
        self.evaluations = 0

    def b_ranges(self, xi):
        return np.array([0.0, 0.0]), np.array([1.0, 4.0])

    def u_extended(self, xi, b):
        return np.array([-1.0, -1.0]), np.array([2.0, -0.5])

    def u_ranges(self, xi, b):
        lo, hi = self.u_extended(xi, b)
        blo, bhi = self.b_ranges(xi)
        inside = (b >= blo - 1e-9) & (b <= bhi + 1e-9)
        return np.where(inside, lo, np.inf), np.where(inside, hi, -np.inf)


def _two_stance_line(first: str, second: str):
    """A 2 m straight path (s_max = 2 m/s) with two named stances; the hand-written
    polygons of the test engine, not these contacts, decide what each admits."""
    text = _builtin_text("double_integrator").split("[[stances]]")[0]
    text = text.replace("max_speed = 3.0", "max_speed = 2.0")
    text = text.replace("[[0.0, 0.0], [1.0, 0.0]]", "[[0.0, 0.0], [2.0, 0.0]]")
    for name in (first, second):
        text += f'[[stances]]\nname = "{name}"\ncontacts = ["pusher", "puller"]\n'
    return parse_scenario(text)


def test_af_slides_along_a_stance_speed_limit():
    # 'fast' accelerates up to its own limit b = 1 where only 'slow' (which can
    # only decelerate) admits higher speeds: the maximal profile slides along
    # b_max,fast = 1 (a Filippov sliding mode, chatter fast|slow) inside AF, well
    # below the MVC (4), until the final braking at u = -1. Known answer on
    # L = 2 m: accelerate 0.25 m at 2 (0.5 s), hold speed 1 for 1.25 m (1.25 s),
    # brake 0.5 m at 1 (1 s): T = 2.75 s.
    plan = plan_automaton(_two_stance_line("fast", "slow"), engine=_TwoBoxes())
    assert plan.status is PlanStatus.SUCCESS
    assert plan.duration == pytest.approx(2.75, rel=1e-6)
    sliding = [s for s in plan.segments if s.state == "AF" and s.stance == "fast|slow"]
    assert len(sliding) == 1
    assert sliding[0].xi_start == pytest.approx(0.25, abs=1e-9)
    assert sliding[0].xi_end == pytest.approx(1.5, abs=1e-9)
    # No MVC following: the slide is internal to AF.
    assert not any(e.target == "FF" for e in plan.events)


class _BrakeCoast(_TwoBoxes):
    """'brake' u in [-2, 1] for b in [0, 1], 'coast' u in [0.5, 1] for b in [0, 4]."""

    def u_extended(self, xi, b):
        return np.array([-2.0, 0.5]), np.array([1.0, 1.0])


def test_db_slides_along_a_stance_speed_limit():
    # Mirror image: only 'brake' can decelerate, and only up to b = 1; above it
    # 'coast' pushes forward. The final DB brakes at 2 up to b = 1, then slides
    # back along b_max,brake = 1 (chatter brake|coast) until it meets the forward
    # AF (u = 1) at xi = 0.5. T = 1 s (accelerate 0.5 m) + 1.25 s (hold speed 1)
    # + 0.5 s (brake 0.25 m) = 2.75 s.
    plan = plan_automaton(_two_stance_line("brake", "coast"), engine=_BrakeCoast())
    assert plan.status is PlanStatus.SUCCESS
    assert plan.duration == pytest.approx(2.75, rel=1e-6)
    sliding = [s for s in plan.segments if s.state == "DB" and s.stance == "brake|coast"]
    assert len(sliding) == 1
    assert sliding[0].xi_start == pytest.approx(0.5, abs=1e-9)
    assert sliding[0].xi_end == pytest.approx(1.75, abs=1e-9)
    assert plan.events[-1].reason == "final intersection"


@pytest.mark.parametrize("name", ["complex", "gap_hop", "double_integrator_capped"])
def test_fast_faces_path_matches_generic(name):
    """The compiled engine vs the numpy FacesEngine, both under solve_ivp.

    Same maths and tolerances; the adaptive steps react to rounding-level
    differences only, so the durations agree far below the rtol 1e-8 of the
    integration (1e-7 relative asserted).
    """
    from automaton.engine import CompiledFacesEngine, FacesEngine, make_engine

    sc = load_scenario(name)
    oracle = Oracle(sc, "faces")
    fast = make_engine(oracle)
    assert isinstance(fast, CompiledFacesEngine)
    a = plan_automaton(sc, engine=fast)
    b = plan_automaton(sc, engine=FacesEngine(oracle))
    assert a.status == b.status == PlanStatus.SUCCESS
    assert abs(a.duration / b.duration - 1) < 1e-7
    assert [(e.source, e.target) for e in a.events] == [(e.source, e.target) for e in b.events]


# -- robustness on the seeded random scenarios (comparisons.random_scenarios) --------
# Each index below once ended in status solver_error (or an exception); the kinds are
# named after the old failure. Whether a case is traversable is decided independently
# by the grid relaxation of the mixed-integer formulation (every stance schedule at
# once): infeasible at N = 100 and 200 for the untraversable ones.


@pytest.fixture(scope="module")
def random_dicts():
    from conftest import random_v1_tables

    return random_v1_tables([16, 47, 50, 72, 101, 126, 151, 177])


@pytest.mark.parametrize("index", [50, 101, 126])
def test_sa_to_the_end_then_final_db_is_planned(random_dicts, index):
    """SA reaches the path end (forced acceleration up to L): the end point is the
    final critical point, the forward trajectory stops short of L, and the final DB
    must meet it (was: "forward trajectory did not reach the end").

    Bounds: the relaxation's duration at N and 2N rises towards the automaton's
    (its O(1/N) discretisation error; a lower bound of the sampled problem) and the
    automaton's profile passes the independent feasibility check (so it is an
    admissible, hence upper-bound, profile). The relaxation gap at 2N is below
    2e-3 relative and at most 0.75 of the gap at N (about first order: measured
    0.06-0.68).
    """
    from formulations.mixed_integer import solve_relaxation
    from formulations.scenario_io import scenario_from_dict

    sc = scenario_from_dict(random_dicts[index])
    plan = plan_automaton(sc)
    assert plan.status is PlanStatus.SUCCESS, plan.failure
    reasons = [e.reason for e in plan.events]
    assert ("SA", "DB", "end of path reached") in [(e.source, e.target, e.reason)
                                                   for e in plan.events]
    assert reasons[-1] == "final intersection"
    assert plan.xi[-1] == pytest.approx(sc.length)
    assert plan.speed[-1] == pytest.approx(sc.end_speed, abs=1e-6)
    report = plan.check()
    force_tol = FORCE_REL * sc.mass * max(float(np.linalg.norm(sc.gravity)), 1.0)
    assert report.ok(force_tol, speed_tol=1e-9), report
    gaps = []
    for grid in (100, 200):
        relax = solve_relaxation(sc, grid=grid)
        assert relax.status is PlanStatus.SUCCESS
        # 1e-9: a lower bound, up to the conic solver's accuracy.
        assert relax.duration <= plan.duration * (1 + 1e-9)
        gaps.append(plan.duration - relax.duration)
    assert gaps[1] <= 0.75 * gaps[0], gaps
    assert gaps[1] < 2e-3 * plan.duration, gaps
    assert plan.extras["trace"] and plan.extras["trace"][-1].state == "DB"


@pytest.mark.parametrize(("index", "kind"), [
    (16, "end"),  # u_min > 0 at L: even full braking accelerates, cannot stop at L
    (72, "end"),  # was "stalled": AF entered a stance's range across its b_max curve
    (47, "empty"),  # was NaN in brentq: the only valid polygon empties mid-window
    (177, "empty"),
    (151, "gap"),  # was "too many transitions": SA looping on a tangent critical point
])
def test_untraversable_random_scenarios_are_infeasible(random_dicts, index, kind):
    from formulations.mixed_integer import solve_relaxation
    from formulations.scenario_io import scenario_from_dict

    sc = scenario_from_dict(random_dicts[index])
    plan = plan_automaton(sc)
    assert plan.status is PlanStatus.INFEASIBLE, plan.failure
    assert plan.duration is None and plan.events[-1].target == "F"
    assert isinstance(plan.extras["trace"], list)
    # Independent check: no stance schedule is feasible on the relaxation's grid.
    assert solve_relaxation(sc, grid=100).status is PlanStatus.INFEASIBLE
    oracle = Oracle(sc)
    x = plan.failure.xi
    if kind == "end":
        # The final DB from (L, end speed) reaches zero speed before meeting the
        # forward run: the failure lies near the end, and at L the slowest
        # admissible acceleration is positive at every admissible speed.
        assert sc.length - 0.05 * sc.length <= x <= sc.length
        b = np.linspace(0.0, float(oracle.mvc(np.array([sc.length]))[0]), 7)
        u_lo, _ = oracle.u_min(np.full(b.shape, sc.length), b)
        assert np.all(u_lo > 0)
    elif kind == "empty":
        # The polygon of every valid stance empties just past the failure xi
        # (MVC -inf there, finite just before): located by root finding to ~1e-9 m.
        mvc = oracle.mvc(np.array([x - 1e-6, x + 1e-6]))
        assert np.isfinite(mvc[0]) and mvc[1] == -np.inf
    else:
        # Inside a stretch covered by no stance's validity interval.
        assert not sc.valid_mask(np.array([x])).any()
        ends = sorted(v for s in sc.stances for iv in s.valid for v in iv)
        a = max(v for v in ends if v <= x)
        c = min(v for v in ends if v >= x)
        assert not sc.valid_mask(np.linspace(a, c, 9)[1:-1]).any()
        assert plan.failure.reason.startswith("no valid stance")


@pytest.mark.parametrize("name", ["complex", "gap_hop"])
def test_chatter_labels_only_where_no_single_stance_holds(name, plans):
    """An interval labelled ``A|B`` (chatter) must need both stances: neither admits
    the interval's acceleration alone at both of its ends (oracle slices just below
    each node's b). Regression: a change of the preferred stance on the MVC inside
    one scan step (complex at xi = 0.975-1.0, where `crest` already holds) was
    labelled ``crest|start``. 1e-6 m/s^2 is far below the slices' spread."""
    plan = plans[name]
    sc = plan.scenario
    oracle = Oracle(sc)
    names = [st.name for st in sc.stances]
    u = plan.accelerations()
    chatter = [k for k, label in enumerate(plan.stance) if "|" in label]
    assert chatter  # both scenarios have real chatter
    for k in chatter:
        for name_s in plan.stance[k].split("|"):
            so = oracle.stances[names.index(name_s)]
            admits = []
            for node in (k, k + 1):
                lo, hi = so.u_range(plan.xi[node], plan.b[node] * (1 - 1e-9))
                admits.append(lo[0] - 1e-6 <= u[k] <= hi[0] + 1e-6)
            assert not all(admits), (k, plan.stance[k], name_s, plan.xi[k], plan.xi[k + 1])


@pytest.mark.parametrize("seed", range(4))
def test_curve_hermite_is_scipys_cubic_hermite_bitwise(seed):
    """The reference's curve interpolant (built without scipy's input checks) has
    scipy's coefficients and values to the bit, on random samples."""
    from scipy.interpolate import CubicHermiteSpline

    from automaton.machine import curve_hermite

    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 300))
    x = np.cumsum(rng.uniform(1e-6, 0.05, n)) + rng.uniform(-1, 1)
    b = rng.uniform(0, 9, n)
    db = rng.normal(0, 20, n)
    ours, theirs = curve_hermite(x, b, db), CubicHermiteSpline(x, b, db)
    assert ours.c.tobytes() == theirs.c.tobytes() and ours.x.tobytes() == theirs.x.tobytes()
    z = np.linspace(x[0] - 0.1, x[-1] + 0.1, 997)
    assert ours(z).tobytes() == theirs(z).tobytes()
    with pytest.raises(ValueError):  # bad samples still meet scipy's checks
        curve_hermite(x, np.where(np.arange(n) == n // 2, np.nan, b), db)


def test_point_foot_line_answers_as_the_numpy_path():
    """A point foot's polygon is a line ``mu u + mb b = r`` (a rank-1 equality row): the
    one-stance answer formed for that row alone is the numpy path's, bitwise."""
    from automaton.engine import FacesEngine, make_engine

    sc = load_scenario("lipm")
    oracle = Oracle(sc, "faces")
    fast = make_engine(oracle)
    for x in np.linspace(0.0, sc.length, 41).tolist():
        reference = FacesEngine(oracle)  # a fresh engine: nothing cached
        for b in (0.0, 0.3, 1.7, 5.0):
            lo, hi = reference.u_extended(x, b)
            for eng in (fast, FacesEngine(oracle)):
                assert eng.u_extended_one(x, b, 0) == (float(lo[0]), float(hi[0]))
        assert reference._equality_line(x, 0) is not None  # the line case was taken


@pytest.mark.parametrize("runs", [1, 2])
@pytest.mark.parametrize("compiled", [True, False])
def test_an_arc_out_of_defect_runs_still_reaches_its_end(monkeypatch, compiled, runs):
    """With one or two defect runs allowed, hill_single's redone RK45 steps (six
    with the default 200) exhaust them: the arc keeps its last run as it stands and
    goes on, untested, to its event or window end. Before, with two, it ended where
    the redone stretch ended and was taken to have reached the window's end (in
    the Python path hill_single came out "infeasible", complex with a 0.27 m hole
    in its profile); in the compiled path, with one, the run was appended twice (a
    ZeroDivisionError)."""
    import automaton.extremal as extremal
    import automaton.integration as integration

    monkeypatch.setattr(extremal, "DEFECT_RUNS", runs)
    monkeypatch.setattr(integration, "DEFECT_RUNS", runs)
    sc = load_scenario("hill_single")
    plan = plan_automaton(sc, verify=False, compiled=compiled)
    assert plan.status is PlanStatus.SUCCESS, plan.failure
    assert plan.xi[0] == 0.0 and plan.xi[-1] == pytest.approx(sc.length, abs=1e-12)
    # no interval longer than the output's sample_step (L / 512), to rounding
    assert np.max(np.diff(plan.xi)) <= sc.length / 512 * (1 + 1e-9)
    reference = plan_automaton(sc, verify=False, compiled=compiled)  # the default runs
    # the untested steps lose at most the defect control's accuracy, not the profile
    assert plan.duration == pytest.approx(reference.duration, rel=1e-6)


def test_a_plan_failing_its_check_is_planned_again_finer():
    """terrain_s23_082: at the default steps FF on the cap rides through a dip of its
    stance's margin inside one sample interval, and the check rejects the plan; the
    verified planner tries 4x finer steps, where the dip is resolved. Unverified,
    one attempt at the steps given."""
    sc = load_scenario(str(HERE / "regressions" / "fuzz_terrain_s23_082.toml"))
    once = plan_automaton(sc, verify=False)
    assert once.extras["refinement"] == 1
    assert not once.check().passes(sc), "passes at the default steps now: pick another"
    plan = plan_automaton(sc)
    assert plan.status is PlanStatus.SUCCESS, plan.failure
    assert plan.extras["refinement"] == 4
    assert plan.check().passes(sc)
    assert len(plan.xi) > 2 * len(once.xi)  # sampled at the finer step
    assert plan_automaton(load_scenario("double_integrator")).extras["refinement"] == 1


def test_a_loose_rtol_failing_the_check_is_planned_again_at_the_default():
    """hill_single at rtol 1e-6: the arcs are sampled only as finely as that rtol
    resolves them, and the check rejects the chords at every step size; the retry
    runs at the default rtol and passes, within the default plan's duration to its
    own accuracy (rtol 1e-8 integration, ~1e-6 relative duration: the assembly's
    quadrature at the default steps vs 4x finer)."""
    sc = load_scenario("hill_single")
    loose = plan_automaton(sc, rtol=1e-6, verify=False)
    assert not loose.check().passes(sc), "passes at rtol 1e-6 now: pick a looser rtol"
    plan = plan_automaton(sc, rtol=1e-6)
    assert plan.status is PlanStatus.SUCCESS, plan.failure
    assert plan.extras["rtol"] == RTOL and plan.extras["refinement"] == REFINE
    assert plan.check().passes(sc)
    default = plan_automaton(sc)
    assert default.extras["rtol"] == RTOL and default.extras["refinement"] == 1
    assert plan.duration == pytest.approx(default.duration, rel=1e-6)
