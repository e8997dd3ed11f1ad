"""The default grid of the discretised formulations: a node on every stance validity end.

``formulations.discretize.validity_grid`` (used by solve_socp, solve_toppra,
solve_mi and solve_relaxation when ``grid`` is an int). On a uniform grid the
midpoint rule lets an interval that straddles a validity end use the stance on
up to half an interval where it is not valid; with the ends on nodes a stance
valid at a midpoint is valid on the whole interval, and a stretch where no
strong stance is valid can no longer be skipped.

Tolerances: grid positions are compared exactly (the ends are copied, not
computed) or to 1e-12 m (``linspace`` rounding); the failure location of a
discretised method is compared with the automaton's to the width of the
uncovered stretch (0.02 m here), the resolution of a midpoint-located failure.
"""

from __future__ import annotations

import numpy as np
import pytest

from formulations.discretize import uniform_grid, validity_ends, validity_grid
from formulations.errors import ScenarioError, ScheduleError
from formulations.mixed_integer import solve_mi, solve_relaxation
from formulations.plan import PlanStatus
from formulations.scenario_io import builtin_names, load_scenario, parse_scenario
from formulations.schedules import make_schedule, schedule_from_entries
from formulations.socp import solve_socp
from formulations.toppra_adapter import solve_toppra

# A horizontal walk at 1 m height handed from a back double support to a front
# one. The windows leave the stretch 0.49 .. 0.51 m uncovered (or, with FLIGHT,
# covered only by a contact-free stance, whose polygon is empty on a horizontal
# path under gravity): the path cannot be traversed. On the uniform grid with
# N = 20 (nodes 0.45, 0.50, 0.55) no midpoint falls in that stretch, so the
# midpoint rule would skip it.
RELAY = """
name = "relay"
mass = 30.0
gravity = [0.0, -9.81]
max_speed = 2.0
start_speed = 0.0
end_speed = 0.0
[path]
points = [[0.0, 1.0], [1.0, 1.0]]
[[contacts]]
name = "b0"
position = [-0.2, 0.0]
normal = [0.0, 1.0]
friction = 0.6
max_force = 600.0
[[contacts]]
name = "b1"
position = [0.6, 0.0]
normal = [0.0, 1.0]
friction = 0.6
max_force = 600.0
[[contacts]]
name = "f0"
position = [0.4, 0.0]
normal = [0.0, 1.0]
friction = 0.6
max_force = 600.0
[[contacts]]
name = "f1"
position = [1.2, 0.0]
normal = [0.0, 1.0]
friction = 0.6
max_force = 600.0
[[stances]]
name = "back"
contacts = ["b0", "b1"]
valid = [[0.0, 0.49]]
[[stances]]
name = "front"
contacts = ["f0", "f1"]
valid = [[0.51, 1.0]]
"""
FLIGHT = """
[[stances]]
name = "flight"
contacts = []
valid = [[0.45, 0.55]]
"""
GAP = (0.49, 0.51)  # m, the stretch no usable stance covers
N_RELAY = 20


def _multi_stance_builtins():
    return [load_scenario(n) for n in builtin_names() if len(load_scenario(n).stances) > 1]


def _assert_grid_ok(sc, g, n, slack=0.0):
    """``slack`` (m): validity is checked at ``xi_k + slack`` and ``xi_k+1 - slack``
    (for ends that validity_ends merged, which may be that far off a node)."""
    ends = validity_ends(sc)
    assert g.n_intervals == n
    assert g.xi[0] == 0.0 and g.xi[-1] == sc.length
    assert np.all(np.diff(g.xi) > 0.0), f"{sc.name}, N={n}: not strictly increasing"
    missing = ends[~np.isin(ends, g.xi)]
    assert not missing.size, f"{sc.name}, N={n}: validity ends {missing} are not nodes"
    # valid at the midpoint => valid at both nodes (on the whole closed interval)
    mid = sc.valid_mask(g.mid)
    left, right = sc.valid_mask(g.xi[:-1] + slack), sc.valid_mask(g.xi[1:] - slack)
    bad = np.argwhere(mid & ~(left & right))
    assert not bad.size, f"{sc.name}, N={n}: stance/interval {bad[:3].tolist()} partly invalid"


@pytest.mark.parametrize("n", [7, 50, 101])
def test_validity_grid_builtins(n):
    for sc in _multi_stance_builtins():
        if len(validity_ends(sc)) > n - 1:  # too few intervals for a node on every end
            with pytest.raises(ScenarioError, match=r"^grid: \d+ stance validity ends"):
                validity_grid(sc, n)
            continue
        _assert_grid_ok(sc, validity_grid(sc, n), n)


def test_validity_grid_random_scenarios():
    from comparisons.random_scenarios import random_scenarios

    for sc in random_scenarios(40, seed=0):
        # the smallest admissible N (one more interval than interior ends) and two more
        for n in (len(validity_ends(sc)) + 1, 50, 200):
            _assert_grid_ok(sc, validity_grid(sc, n), n)


def test_validity_grid_is_uniform_without_interior_ends():
    sc = load_scenario("arc_single")
    assert validity_ends(sc).size == 0
    assert np.array_equal(validity_grid(sc, 37).xi, uniform_grid(sc, 37).xi)


def test_validity_grid_moves_the_nearest_node():
    # complex: ends 0.9 .. 2.9 m, at least 0.05 m apart; at N = 50 (h = 0.065 m) no two share
    # a nearest node, so each end sits on node round(e / h) and every other node is uniform.
    sc = load_scenario("complex")
    n = 50
    h = sc.length / n
    ends = validity_ends(sc)
    nearest = np.rint(ends / h).astype(int)
    assert len(set(nearest)) == len(ends)
    g = validity_grid(sc, n)
    u = uniform_grid(sc, n)
    assert np.array_equal(g.xi[nearest], ends)
    free = np.setdiff1d(np.arange(n + 1), nearest)
    assert np.array_equal(g.xi[free], u.xi[free])
    assert np.max(np.abs(g.xi - u.xi)) <= h / 2 + 1e-12
    assert 0.5 * h - 1e-12 <= g.dxi.min() and g.dxi.max() <= 1.5 * h + 1e-12


def test_close_ends_get_neighbouring_nodes_and_noise_merges():
    sc = parse_scenario(RELAY)
    g = validity_grid(sc, N_RELAY)
    k = np.flatnonzero(np.isin(g.xi, GAP))
    assert len(k) == 2 and k[1] == k[0] + 1, "0.49 and 0.51 (closer than h = 0.05) on one node"
    # ends 1e-12 m apart are one point (validity_ends merges within the validity
    # rule's slack, 1e-9 max(1, L)), and by the same rule 'front' is valid at that
    # node: the merged grid is consistent with the stances' validity as it stands
    text = RELAY.replace("valid = [[0.51, 1.0]]", "valid = [[0.490000000001, 1.0]]")
    sc2 = parse_scenario(text)
    assert validity_ends(sc2).tolist() == [0.49]
    assert sc2.is_valid("front", 0.49) and not sc2.stance("front").is_valid(0.49)
    g2 = validity_grid(sc2, N_RELAY)
    _assert_grid_ok(sc2, g2, N_RELAY)
    # ends further apart than the slack stay two nodes
    text = RELAY.replace("valid = [[0.51, 1.0]]", "valid = [[0.490000003, 1.0]]")
    assert len(validity_ends(parse_scenario(text))) == 2


def test_validity_grid_needs_a_node_per_end():
    sc = load_scenario("complex")  # six interior ends
    with pytest.raises(ScenarioError, match="grid"):
        validity_grid(sc, 6)
    _assert_grid_ok(sc, validity_grid(sc, 7), 7)
    with pytest.raises(ScenarioError, match="grid"):
        validity_grid(sc, 0)


def test_int_grid_means_validity_grid():
    sc = parse_scenario(RELAY + FLIGHT)
    g = validity_grid(sc, N_RELAY)
    entries = [{"stance": "back", "until": 0.49}, {"stance": "flight", "until": 0.51},
               {"stance": "front"}]
    for plan in (solve_relaxation(sc, N_RELAY), solve_mi(sc, N_RELAY, solver="highs"),
                 solve_socp(sc, schedule_from_entries(sc, g, entries), N_RELAY)):
        assert plan.grid == N_RELAY
        if len(plan.xi):
            assert np.array_equal(plan.xi, g.xi)


@pytest.mark.parametrize("variant", ["gap", "flight"])
def test_midpoint_rule_no_longer_skips_an_uncovered_stretch(variant):
    """Automaton: infeasible at 0.49 .. 0.51 m. Uniform grid: the MI and its relaxation
    pretend to pass (precondition: the test scenario exposes the midpoint rule). Default
    grid: both infeasible, located in the uncovered stretch like the automaton."""
    from automaton import plan_automaton

    sc = parse_scenario(RELAY + (FLIGHT if variant == "flight" else ""))
    auto = plan_automaton(sc)
    assert auto.status is PlanStatus.INFEASIBLE
    assert GAP[0] - 1e-9 <= auto.failure.xi <= GAP[1] + 1e-9

    old = uniform_grid(sc, N_RELAY)
    assert not np.any((old.mid > GAP[0]) & (old.mid < GAP[1]))
    assert solve_mi(sc, old, solver="highs").status is PlanStatus.SUCCESS
    assert solve_relaxation(sc, old).status is PlanStatus.SUCCESS

    for n in (N_RELAY, 2 * N_RELAY):
        for plan in (solve_mi(sc, n, solver="highs"), solve_relaxation(sc, n)):
            assert plan.status is PlanStatus.INFEASIBLE, f"{plan.method} at N={n}"
            if variant == "gap":  # located by the missing stance, at the stretch's midpoint
                assert abs(plan.failure.xi - auto.failure.xi) <= GAP[1] - GAP[0]


def test_fixed_schedule_through_a_flight_stretch():
    """SOCP and toppra on 'back until 0.49, flight until 0.51, front': infeasible on the
    default grid at the flight stretch; on the uniform grid flight gets no interval."""
    sc = parse_scenario(RELAY + FLIGHT)
    entries = [{"stance": "back", "until": 0.49}, {"stance": "flight", "until": 0.51},
               {"stance": "front"}]
    old = uniform_grid(sc, N_RELAY)
    assert "flight" not in schedule_from_entries(sc, old, entries).stances
    assert solve_socp(sc, schedule_from_entries(sc, old, entries), old).status \
        is PlanStatus.SUCCESS
    g = validity_grid(sc, N_RELAY)
    sched = schedule_from_entries(sc, g, entries)
    assert sched.stances.count("flight") == 1
    for plan in (solve_socp(sc, sched, g), solve_toppra(sc, sched, g)):
        assert plan.status is PlanStatus.INFEASIBLE, plan.method
        assert GAP[0] - 1e-12 <= plan.failure.xi <= GAP[1] + 1e-12
        assert "'flight'" in plan.failure.reason
    # without the flight entry the schedule must use 'front' where it is not valid
    with pytest.raises(ScheduleError, match="'front' is not valid"):
        schedule_from_entries(sc, g, [entries[0], entries[2]])


def test_random_s0_175_mi_agrees_with_automaton():
    """The harness case: only the weak stance s1 (empty polygon) is valid on
    0.5390 .. 0.5466 m; the HiGHS MI at N = 50 on the uniform grid skipped it."""
    from conftest import random_v1_tables

    from automaton import plan_automaton
    from formulations.scenario_io import scenario_from_dict

    d = random_v1_tables([175])[175]  # the first generator's draw (tests/data/random_v1)
    sc = scenario_from_dict(d, d["name"])
    auto = plan_automaton(sc)
    assert auto.status is PlanStatus.INFEASIBLE
    assert solve_mi(sc, uniform_grid(sc, 50), solver="highs").status is PlanStatus.SUCCESS
    for n in (50, 100):
        assert solve_mi(sc, n, solver="highs").status is PlanStatus.INFEASIBLE


@pytest.mark.parametrize("name", ["gap_hop", "complex"])
@pytest.mark.parametrize("variant", ["auto", "auto-after", "auto-before"])
def test_auto_schedules_valid_on_whole_intervals(name, variant):
    from conftest import automaton_plan

    sc = load_scenario(name)
    g = validity_grid(sc, 60)
    sched = make_schedule(sc, variant, g, plan=automaton_plan(name))
    for k, stance in enumerate(sched.stances):
        ok = sc.stance(stance).is_valid(g.xi[k:k + 2])
        assert ok.all(), f"{variant}: {stance!r} on [{g.xi[k]:.4f}, {g.xi[k + 1]:.4f}]"


def _fake(length, ends):
    """Just what validity_grid reads: ``length`` and stances' ``valid`` windows."""
    from types import SimpleNamespace

    stances = [SimpleNamespace(valid=((0.0, float(e)),)) for e in ends]
    return SimpleNamespace(length=length, stances=stances)


def test_validity_grid_clusters_against_brute_force():
    """Clustered ends (several per step): strictly increasing, ends on nodes, and the
    assignment of ends to nodes has the least total displacement (all subsets tried)."""
    import itertools

    rng = np.random.default_rng(7)
    for _ in range(200):
        n = int(rng.integers(3, 12))
        m = int(rng.integers(1, n))
        centre = rng.uniform(0.1, 0.9)
        ends = np.sort(np.clip(centre + rng.normal(0.0, 0.6 / n, m), 0.01, 0.99))
        ends = np.unique(ends)
        sc = _fake(1.0, ends)
        g = validity_grid(sc, n)
        assert g.n_intervals == n and np.all(np.diff(g.xi) > 0)
        u = uniform_grid(sc, n).xi
        moved = np.flatnonzero(g.xi != u)
        assert np.all(np.isin(ends, g.xi)) and len(moved) <= len(ends)
        cost = np.sum(np.abs(u[np.searchsorted(g.xi, ends)] - ends))
        best = min(np.sum(np.abs(u[list(js)] - ends))
                   for js in itertools.combinations(range(1, n), len(ends)))
        assert cost <= best + 1e-12, (n, ends.tolist())


def test_a_schedule_brings_its_own_grid():
    """An int grid with a Schedule of that many intervals means the schedule's grid
    (e.g. uniform, passed explicitly); another N is still a mismatch."""
    sc = parse_scenario(RELAY + FLIGHT)
    old = uniform_grid(sc, N_RELAY)
    sched = schedule_from_entries(sc, old, [{"stance": "back", "until": 0.49},
                                            {"stance": "front"}])
    for solve in (solve_socp, solve_toppra):
        plan = solve(sc, sched, N_RELAY)
        assert plan.status is PlanStatus.SUCCESS and np.array_equal(plan.xi, old.xi)
        with pytest.raises(ScheduleError, match="different grid"):
            solve(sc, sched, N_RELAY + 1)


def test_highs_mi_then_plan_check_in_a_fresh_process():
    """HiGHS sizes one task scheduler per process at its first run: the MI surrogate
    (and SCIP's cross-check, which runs it) must not leave it sized so that
    Plan.check's one-thread residual LP fails ("Not Set")."""
    import subprocess
    import sys

    code = ("from formulations import load_scenario\n"
            "from formulations.mixed_integer import solve_mi\n"
            "p = solve_mi(load_scenario('gap_hop'), 20, solver='highs')\n"
            "assert p.check().ok(1e-3), p.check()\n"
            "print('ok')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-2000:]
