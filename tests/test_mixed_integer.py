"""Mixed-integer stance selection (formulations/mixed_integer.py, docs/design.md "Methods").

Tolerances (relative, on durations in s unless stated):

* ``RTOL_MI = 1e-5``: SCIP's feasibility tolerance is 1e-6 on rows scaled to
  O(1) and its run is asked for a 1e-7 gap; Bonmin's NLPs use IPOPT's 1e-8;
  Clarabel (the SOCPs) 1e-10. The observed spread between them on these
  instances is <= 2e-7; 1e-5 leaves a factor 50 and is still far below any
  difference between two schedules (>= 1e-3 here).
* ``RTOL_ORDER = 1e-6``: for inequalities between an optimum and a feasible
  point of the same model, only solver feasibility slack can invert them.
* ``FORCE_TOL``: Plan.check re-derives forces by LP; SCIP's 1e-6 feasibility
  tolerance times force multipliers of up to ~1000 N gives <= 1e-3 N.
"""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest

from formulations.discretize import uniform_grid
from formulations.errors import ScenarioError, ScheduleError, SolverNotFound
from formulations.mixed_integer import (
    SOLVERS,
    available_solvers,
    build_model,
    solve_mi,
    solve_relaxation,
    sum_up_rounding,
)
from formulations.plan import PlanStatus
from formulations.scenario_io import builtin_names, load_scenario, parse_scenario
from formulations.socp import solve_socp

RTOL_MI = 1e-5
RTOL_ORDER = 1e-6
FORCE_TOL = 1e-3  # N
TIGHT_GAP = 1e-7

# Three overlapping two-contact stances along a hump: "back" and "front" cover
# only part of the path, "mid" all of it, so schedules differ and the MI has
# real choices (and a zero-switch schedule exists).
THREE_STEP = """
name = "three_step"
mass = 30.0
gravity = [0.0, -9.81]
max_speed = 2.0
start_speed = 0.5
end_speed = 0.5

[path]
points = [[0.0, 0.75], [0.4, 0.85], [0.8, 0.85], [1.2, 0.75]]

[[contacts]]
name = "p0"
position = [0.0, 0.0]
normal = [0.0, 1.0]
friction = 0.5
max_force = 300.0
[[contacts]]
name = "p1"
position = [0.4, 0.0]
normal = [0.0, 1.0]
friction = 0.5
max_force = 300.0
[[contacts]]
name = "p2"
position = [0.8, 0.0]
normal = [0.0, 1.0]
friction = 0.5
max_force = 300.0
[[contacts]]
name = "p3"
position = [1.2, 0.0]
normal = [0.0, 1.0]
friction = 0.5
max_force = 300.0

[[stances]]
name = "back"
contacts = ["p0", "p1"]
valid = [[0.0, 0.8]]
[[stances]]
name = "mid"
contacts = ["p1", "p2"]
[[stances]]
name = "front"
contacts = ["p2", "p3"]
valid = [[0.45, 2.0]]
"""


@pytest.fixture(autouse=True)
def _quiet():
    # CVXPY warns about inaccurate solutions on purpose-built infeasible cases.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


@pytest.fixture(scope="module")
def three_step():
    return parse_scenario(THREE_STEP)


def _brute_force(scenario, n):
    """Minimum over every schedule (stances valid at the midpoints) of the SOCP."""
    grid = uniform_grid(scenario, n)
    valid = scenario.valid_mask(grid.mid).T
    options = [[s.name for s, ok in zip(scenario.stances, row, strict=True) if ok] for row in valid]
    best, count = math.inf, 0
    for schedule in itertools.product(*options):
        plan = solve_socp(scenario, schedule=list(schedule), grid=n, presolve=False)
        count += 1
        if plan.status is PlanStatus.SUCCESS:
            best = min(best, plan.duration)
    return best, count


def _rel(a, b):
    return abs(a - b) / abs(b)


# -- small instances: SCIP == Bonmin == enumeration ------------------------------------------
@pytest.mark.parametrize("name,n", [("three_step", 4), ("three_step", 5), ("gap_hop", 8)])
def test_small_instances_agree_with_enumeration(name, n, three_step):
    sc = three_step if name == "three_step" else load_scenario(name)
    best, count = _brute_force(sc, n)
    assert count >= 8 and math.isfinite(best), f"{name}: {count} schedules, none feasible"
    scip = solve_mi(sc, grid=n, solver="scip", gap=TIGHT_GAP)
    bonmin = solve_mi(sc, grid=n, solver="bonmin", gap=TIGHT_GAP)
    for plan in (scip, bonmin):
        assert plan.status is PlanStatus.SUCCESS, plan.extras
        assert _rel(plan.duration, best) < RTOL_MI, \
            f"{name} N={n} {plan.backend}: {plan.duration} vs enumeration {best} ({count})"
        # The plan's own schedule, re-solved as an SOCP, gives the same time.
        again = solve_socp(sc, schedule=plan.stance, grid=n, presolve=False)
        assert _rel(again.duration, best) < RTOL_MI
        report = plan.check()
        assert report.ok(FORCE_TOL), f"{name} {plan.backend}: {report}"
    # SCIP's proven bound is a valid lower bound on the enumerated optimum.
    assert scip.extras["lower_bound"] <= best * (1 + RTOL_MI)


def test_formulations_agree(three_step):
    """Hull and scaled-force forms are both exact for binary z; the hull relaxes tighter."""
    hull = solve_mi(three_step, grid=12, formulation="hull", gap=TIGHT_GAP)
    scaled = solve_mi(three_step, grid=12, formulation="scaled", gap=TIGHT_GAP)
    assert _rel(hull.duration, scaled.duration) < RTOL_MI
    r_hull = solve_relaxation(three_step, grid=12, formulation="hull")
    r_scaled = solve_relaxation(three_step, grid=12, formulation="scaled")
    assert r_scaled.extras["objective"] <= r_hull.extras["objective"] * (1 + RTOL_ORDER)


# -- ordering on every built-in ----------------------------------------------------------
def _single_schedules(scenario, n):
    out = {}
    for stance in scenario.stances:
        try:
            out[stance.name] = solve_socp(scenario, schedule=f"single:{stance.name}", grid=n,
                                          presolve=False)
        except ScheduleError:
            continue  # not valid on the whole path: not a schedule
    return out


@pytest.mark.parametrize("name", builtin_names())
def test_ordering_on_builtins(name):
    sc = load_scenario(name)
    n = 24
    mi = solve_mi(sc, grid=n, solver="scip", gap=TIGHT_GAP)
    assert mi.status is PlanStatus.SUCCESS, mi.extras
    assert mi.check().ok(FORCE_TOL)
    relax = solve_relaxation(sc, grid=n)
    assert relax.status is PlanStatus.SUCCESS
    assert relax.extras["objective"] <= mi.duration * (1 + RTOL_ORDER), name
    for stance, plan in _single_schedules(sc, n).items():
        if plan.status is PlanStatus.SUCCESS:
            assert mi.duration <= plan.duration * (1 + RTOL_ORDER), f"{name}: single:{stance}"
    # The automaton-derived schedule is one more fixed schedule on the same grid.
    auto = _auto_socp(sc, n)
    if auto is not None and auto.status is PlanStatus.SUCCESS:
        assert mi.duration <= auto.duration * (1 + RTOL_ORDER), f"{name}: auto"
    # A switching cost or a minimum dwell can only lengthen the traversal.
    costly = solve_mi(sc, grid=n, solver="scip", switch_cost=0.05, gap=TIGHT_GAP)
    dwell = solve_mi(sc, grid=n, solver="scip", min_dwell=0.3, gap=TIGHT_GAP)
    for plan in (costly, dwell):
        if plan.status is PlanStatus.SUCCESS:
            assert plan.duration >= mi.duration * (1 - RTOL_ORDER), f"{name}: {plan.extras}"
        else:
            assert plan.status is PlanStatus.INFEASIBLE
    # The HiGHS surrogate (max sum b) is feasible, so never better than the optimum;
    # on every built-in it matches the minimum time (what the issue asked to find out).
    highs = solve_mi(sc, grid=n, solver="highs", gap=TIGHT_GAP)
    assert highs.status is PlanStatus.SUCCESS
    assert highs.duration >= mi.duration * (1 - RTOL_ORDER)
    assert _rel(highs.duration, mi.duration) < RTOL_MI, f"{name}: surrogate {highs.duration}"


def _auto_socp(sc, n):
    """The automaton-derived schedule's SOCP, or None when the automaton gives no plan.

    The automaton is developed concurrently; where it fails, resolve_schedule
    raises ScheduleError, and that failure is the automaton's test to report.
    """
    from comparisons.methods import resolve_schedule

    try:
        sched = resolve_schedule(sc, "auto", n)
    except ScheduleError:
        return None
    return solve_socp(sc, schedule=sched, grid=n, presolve=False)


# -- switching cost and dwell ----------------------------------------------------------------
def test_large_switch_cost_minimises_switches(three_step):
    """With lambda far above any time saving, the optimum is the best one-switch schedule.

    No single stance is feasible on three_step (back and front do not cover
    the path, mid alone cannot), so one switch is the minimum; enumerate
    every one-switch schedule with the SOCP.
    """
    n = 10
    mid = solve_socp(three_step, schedule="single:mid", grid=n, presolve=False)
    assert mid.status is PlanStatus.INFEASIBLE
    names = [s.name for s in three_step.stances]
    best = math.inf
    for first, second in itertools.permutations(names, 2):
        for k in range(1, n):
            try:
                plan = solve_socp(three_step, schedule=[first] * k + [second] * (n - k), grid=n,
                                  presolve=False)
            except ScheduleError:
                continue  # a stance used outside its validity
            if plan.status is PlanStatus.SUCCESS:
                best = min(best, plan.duration)
    costly = solve_mi(three_step, grid=n, switch_cost=10.0, gap=TIGHT_GAP)
    assert costly.extras["n_switches"] == 1
    assert _rel(costly.duration, best) < RTOL_MI
    assert costly.extras["objective"] == pytest.approx(costly.duration + 10.0, rel=1e-12)
    free = solve_mi(three_step, grid=n, gap=TIGHT_GAP)
    assert free.duration <= best * (1 + RTOL_ORDER)


@pytest.mark.parametrize("solver", ["scip", "bonmin"])
def test_switch_cost_objective(three_step, solver):
    plan = solve_mi(three_step, grid=8, solver=solver, switch_cost=0.01, gap=TIGHT_GAP)
    assert plan.status is PlanStatus.SUCCESS
    ex = plan.extras
    assert ex["objective"] == pytest.approx(plan.duration + 0.01 * ex["n_switches"], rel=1e-12)
    assert len(ex["switch_points"]) == ex["n_switches"]


def test_min_dwell_runs(three_step):
    """Every stance run, except one cut by the path end, spans at least D."""
    n, dwell = 30, 0.35
    plan = solve_mi(three_step, grid=n, min_dwell=dwell, gap=TIGHT_GAP)
    assert plan.status is PlanStatus.SUCCESS
    xi = plan.xi
    starts = [0] + [k for k in range(1, n) if plan.stance[k] != plan.stance[k - 1]]
    ends = starts[1:] + [n]
    for s, e in zip(starts, ends, strict=True):
        if e < n:
            assert xi[e] - xi[s] >= dwell - 1e-9, f"run {plan.stance[s]} [{xi[s]}, {xi[e]}]"
    # Relaxation with the same dwell rows is still a lower bound.
    relax = solve_relaxation(three_step, grid=n, min_dwell=dwell)
    assert relax.extras["objective"] <= plan.duration * (1 + RTOL_ORDER)


@pytest.mark.parametrize("name,n,gap", [("gap_hop", 40, 0.01),
                                        # complex N=50 at 1e-4 goes through the SCIP
                                        # fallback (a cut-off there once gave a bad bound)
                                        ("complex", 50, 1e-4)])
def test_relax_round_certificate(name, n, gap):
    """relax-round returns a proven gap: bound <= SCIP's optimum <= its incumbent."""
    sc = load_scenario(name)
    rr = solve_mi(sc, grid=n, solver="relax-round", gap=gap)
    exact = solve_mi(sc, grid=n, solver="scip", gap=TIGHT_GAP)
    assert rr.status is PlanStatus.SUCCESS and rr.extras["gap"] <= gap
    assert rr.extras["lower_bound"] <= exact.duration * (1 + RTOL_ORDER)
    assert rr.duration >= exact.duration * (1 - RTOL_ORDER)
    assert rr.check().ok(FORCE_TOL)


def test_sum_up_rounding_is_integral_and_valid(three_step):
    model = build_model(three_step, uniform_grid(three_step, 10), relaxed=True)
    rng = np.random.default_rng(5)
    z = rng.random(len(model.pair_k))
    rounded = sum_up_rounding(model, z)
    assert set(np.unique(rounded)) <= {0.0, 1.0}
    counts = np.bincount(model.pair_k, weights=rounded, minlength=10)
    assert np.all(counts == 1.0)


# -- statuses, errors, registry ---------------------------------------------------------------
def test_no_valid_stance_is_infeasible_before_solving():
    text = THREE_STEP.replace('valid = [[0.0, 0.8]]', 'valid = [[0.0, 0.3]]').replace(
        '[[stances]]\nname = "mid"\ncontacts = ["p1", "p2"]\n', '')
    sc = parse_scenario(text)
    for plan in (solve_mi(sc, grid=10), solve_relaxation(sc, grid=10)):
        assert plan.status is PlanStatus.INFEASIBLE
        assert plan.failure.reason == "no valid stance"
        assert 0.3 < plan.failure.xi < 0.45
        assert plan.solve_time == 0.0 and len(plan.xi) == 0


def test_time_limit_status():
    sc = load_scenario("complex")
    plan = solve_mi(sc, grid=200, solver="scip", time_limit=0.05, gap=0.0)
    assert plan.status is PlanStatus.TIME_LIMIT
    if len(plan.xi):
        gap = plan.extras["gap"]
        assert gap is None or (math.isfinite(gap) and gap >= 0.0)
        assert plan.duration is not None and math.isfinite(plan.duration)
    else:
        assert plan.duration is None and plan.stance == []
    assert "nan" not in plan.to_json().lower()


def test_registry_and_errors(three_step):
    assert set(available_solvers()) <= set(SOLVERS)
    assert {"scip", "highs", "bonmin"} <= set(available_solvers())
    with pytest.raises(SolverNotFound, match="unknown MI solver"):
        solve_mi(three_step, grid=4, solver="gurobi")
    with pytest.raises(ScenarioError, match="switch_cost"):
        solve_mi(three_step, grid=4, switch_cost=-1.0)
    with pytest.raises(ScenarioError, match="min_dwell"):
        solve_mi(three_step, grid=4, min_dwell=float("nan"))
    with pytest.raises(ScenarioError, match="switch_cost"):
        solve_mi(three_step, grid=4, solver="highs", switch_cost=0.1)
    with pytest.raises(ScenarioError, match="formulation"):
        solve_mi(three_step, grid=4, formulation="bigm")


def test_relaxation_labels(three_step):
    plan = solve_relaxation(load_scenario("complex"), grid=30)
    assert plan.status is PlanStatus.SUCCESS and plan.method == "relaxation"
    frac = sum("|" in lab for lab in plan.stance)
    assert frac == plan.extras["fractional_intervals"]
    assert isinstance(plan.extras["check_ok"], bool)


# -- against the automaton (the continuous-time answer) ---------------------------------------
# Every built-in, tripod_3d included (its MI at N = 48 / 96 takes ~10 s / ~30 s here).
AUTOMATON_SCENARIOS = builtin_names()


@pytest.fixture(scope="module")
def automaton_plans():
    from automaton import plan_automaton

    return {}, plan_automaton


def _automaton(cache, name):
    plans, plan_automaton = cache
    if name not in plans:
        plans[name] = plan_automaton(load_scenario(name))
    return plans[name]


@pytest.mark.slow
@pytest.mark.parametrize("name", AUTOMATON_SCENARIOS)
def test_mi_not_below_automaton(name, automaton_plans):
    """T_MI(N) >= T_automaton - tol, tol from the method's own refinement.

    The Lipp-Boyd midpoint discretisation converges at first order here, so
    ``T_auto - T(N) ~ 2 (T(2N) - T(N))``; the tolerance is 3 |T(2N) - T(N)|
    plus 1e-6 relative for the automaton's root finding / integration.
    """
    sc = load_scenario(name)
    auto = _automaton(automaton_plans, name)
    assert auto.status is PlanStatus.SUCCESS, auto.failure
    # N = 48 / 96: on complex coarser grids are not yet asymptotic (validity ends
    # falling on either side of a midpoint make T(N) non-monotone below N ~ 40).
    # MIP gap 1e-5 (~1e-5 s) is negligible against tolerances of ~1e-2 s.
    t_n = solve_mi(sc, grid=48, gap=1e-5).duration
    t_2n = solve_mi(sc, grid=96, gap=1e-5).duration
    tol = 3.0 * abs(t_2n - t_n) + 1e-6 * auto.duration
    for t in (t_n, t_2n):
        assert t >= auto.duration - tol, f"{name}: MI {t} vs automaton {auto.duration} (tol {tol})"


@pytest.mark.slow
def test_mi_converges_to_automaton_on_complex(automaton_plans):
    """Without switching cost, alternating stances approximate chatter: the gap shrinks."""
    sc = load_scenario("complex")
    auto = _automaton(automaton_plans, "complex").duration
    # MIP gap 1e-6 (~2e-6 s) is far below the gaps compared (~1e-2 s).
    gaps = {n: abs(solve_mi(sc, grid=n, gap=1e-6).duration - auto) for n in (25, 100)}
    assert gaps[100] < 0.5 * gaps[25], gaps


@pytest.mark.parametrize("extra", [
    ["--method", "mi", "--solver", "bonmin"],
    ["--method", "mi", "--switch-cost", "0.01", "--min-dwell", "0.2"],
    ["--method", "relaxation"],
])
def test_cli_plan_json(extra, capsys):
    """``mctopp plan --json`` prints exactly one JSON object (Bonmin's log is silenced)."""
    import json

    from conftest import run_cli

    code, stdout, _ = run_cli(capsys, "plan", "gap_hop", "--grid", "10", "--json", *extra)
    assert code == 0
    out = json.loads(stdout)
    assert out["status"] == "success" and len(out["stance"]) == 10
    assert out["method"] == ("relaxation" if "relaxation" in extra else "mi")
