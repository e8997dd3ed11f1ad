"""The comparison harness: end to end in quick mode, failure isolation, the
tolerance arithmetic on known numbers, and the random scenario generator."""

from __future__ import annotations

import argparse
import csv
import dataclasses

import numpy as np
import pytest

from comparisons import harness
from comparisons.harness import CSV_COLUMNS, RunResult, RunSpec, analyse
from comparisons.random_scenarios import (
    random_scenario_dicts,
    random_scenarios,
    scenario_kind,
)
from formulations.scenario_io import scenario_from_dict


def _args(out, scenarios, **kw) -> argparse.Namespace:
    base = dict(scenarios=scenarios, grid=None, quick=True, jobs=1, random=0, seed=0, out=str(out))
    base.update(kw)
    return argparse.Namespace(**base)


@pytest.mark.slow
def test_quick_comparison_end_to_end(tmp_path):
    code = harness.main(_args(tmp_path, ["double_integrator", "lipm"]))
    csv_path, md_path = tmp_path / "comparison.csv", tmp_path / "comparison.md"
    assert csv_path.is_file() and md_path.is_file()
    with open(csv_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0].keys()) == CSV_COLUMNS
    assert {r["scenario"] for r in rows} == {"double_integrator", "lipm"}
    methods = {r["method"] for r in rows}
    assert methods == {"automaton", "relaxation", "mi", "socp", "toppra", "copp"}
    text = md_path.read_text()
    for section in ("## Bound checks", "## double_integrator", "## lipm", "## Known limitations",
                    "shift 0.01 s", "- packages:", "- machine:"):
        assert section in text, section
    failed = text.split("Failures:")[1].split("\n## ")[0] if "Failures:" in text else ""
    assert code == 0 and not failed, "bound checks fail:" + failed
    # the double integrator's known answer T = 2 sqrt(L / a) = sqrt(2) s; the automaton
    # is exact up to its root finding (1e-6 relative, cf. harness.SOLVER_REL_TOL)
    auto = [float(r["duration"]) for r in rows
            if r["scenario"] == "double_integrator" and r["method"] == "automaton"]
    assert auto and np.allclose(auto, np.sqrt(2.0), rtol=1e-6)


def test_a_failing_method_is_a_row_not_an_abort(monkeypatch, tmp_path):
    from comparisons import methods

    def broken(*_, **__):
        raise RuntimeError("deliberately broken")

    monkeypatch.setitem(methods.METHODS, "toppra",
                        dataclasses.replace(methods.METHODS["toppra"], target=broken))
    settings = harness.random_settings([10, 20])
    settings.relaxation = False
    # in this process (isolate=False): the patch does not reach worker processes
    results, checks, _ = harness.compare(["double_integrator"], settings, progress=False,
                                         isolate=False)
    toppra = [r for r in results if r.spec.method == "toppra"]
    assert toppra and all(r.status == "solver_error" for r in toppra)
    assert all("deliberately broken" in r.notes for r in toppra)
    # the other methods still ran
    assert any(r.spec.method == "socp" for r in results)


def _run(method, duration, grid=None, backend=None, schedule=None, xi=None, speed=None):
    return RunResult("toy", RunSpec(method, backend=backend, schedule=schedule, grid=grid),
                     "success", duration=duration, xi=xi, speed=speed)


def test_richardson_tolerances_and_a_violation_named():
    # automaton T = 1.0; SOCP T(25) = 1.10, T(50) = 1.05: first-order Richardson
    # error 2 * 0.05 = 0.10, used at N = 25 and at N = 50 (plus 1e-6 relative).
    xi = np.linspace(0.0, 1.0, 3)
    results = [
        _run("automaton", 1.0, backend="faces", xi=xi, speed=np.array([0.0, 1.0, 0.0])),
        _run("socp", 1.10, grid=25, backend="cvxpy", schedule="auto"),
        _run("socp", 1.05, grid=50, backend="cvxpy", schedule="auto"),
        # a "relaxation" that beats the automaton by far more than its own N vs 2N change
        _run("relaxation", 0.80, grid=25),
        _run("relaxation", 0.81, grid=50),
    ]
    checks = analyse(results, b_cap=1.0)
    socp25 = results[1]
    assert socp25.tolerance == pytest.approx(0.10 + 1.10e-6, rel=1e-9)
    assert results[2].tolerance == pytest.approx(0.10 + 1.05e-6, rel=1e-9)
    assert socp25.gap == pytest.approx(0.10)
    by = {(c.name, c.grid): c for c in checks}
    assert by[("automaton_le_socp", 25)].holds and by[("automaton_le_socp", 50)].holds
    assert by[("relax_le_automaton", 25)].holds  # 0.80 <= 1.0 + tol: a lower bound may be low
    # now an SOCP "faster" than the automaton beyond its tolerance must fail, by name
    bad = [results[0], _run("socp", 0.90, grid=25, backend="casadi", schedule="single:A"),
           _run("socp", 0.91, grid=50, backend="casadi", schedule="single:A")]
    checks = analyse(bad, b_cap=1.0)
    failing = [c for c in checks if not c.holds and c.name == "automaton_le_socp"]
    assert {c.grid for c in failing} == {25, 50}
    assert all(c.scenario == "toy" and "casadi" in c.rhs and "single:A" in c.rhs for c in failing)
    assert bad[1].bound_holds is False


def test_infeasible_automaton_requires_infeasible_others():
    results = [
        RunResult("toy", RunSpec("automaton", backend="faces"), "infeasible"),
        RunResult("toy", RunSpec("mi", backend="scip", grid=10), "infeasible"),
        RunResult("toy", RunSpec("socp", backend="cvxpy", schedule="single:A", grid=10),
                  "success", duration=2.0),
        # a relaxation may bridge speed ranges no stance admits: not checked
        RunResult("toy", RunSpec("relaxation", grid=10), "success", duration=1.0),
    ]
    checks = analyse(results, b_cap=1.0)
    verdict = {c.rhs: c.holds for c in checks if c.name == "infeasible_consistent"}
    assert verdict == {"mi/scip/N=10": True, "socp/cvxpy/single:A/N=10": False}


def test_random_generator_is_seeded_and_valid():
    a, b = random_scenario_dicts(40, seed=3), random_scenario_dicts(40, seed=3)
    assert a == b
    # scenario i does not depend on how many are drawn
    assert random_scenario_dicts(5, seed=3) == a[:5]
    assert random_scenario_dicts(5, seed=4) != a[:5]
    kinds = set()
    for table in a:
        sc = scenario_from_dict(table, table["name"])  # validated like a file
        kinds.add(scenario_kind(sc.description))
        xi = np.linspace(0.0, sc.length, 2001)
        covered = sc.valid_mask(xi).any(axis=0)
        if scenario_kind(sc.description) == "coverage_gap":
            assert not covered.all(), f"{sc.name}: no uncovered stretch"
        else:
            assert covered.all(), f"{sc.name}: a stretch without a valid stance"
            # consecutive strides' windows overlap (a transition is possible)
            ends = [s.valid[0] for s in sc.stances if "h0" not in s.name]
            assert all(lo2 < hi1 for (_, hi1), (lo2, _) in zip(ends, ends[1:], strict=False))
    assert {"traversable", "coverage_gap", "weak"} <= kinds
    assert len(random_scenarios(3, seed=0)) == 3


@pytest.mark.slow
def test_jobs_gives_the_same_rows_as_serial():
    settings = harness.random_settings([10, 20])
    serial, _, _ = harness.compare(["double_integrator", "lipm"], settings, progress=False)
    parallel, _, _ = harness.compare(["double_integrator", "lipm"], settings, jobs=2,
                                     progress=False)
    key = lambda r: (r.scenario, r.spec.label)  # noqa: E731
    s = {key(r): (r.status, r.duration) for r in serial}
    p = {key(r): (r.status, r.duration) for r in parallel}
    assert s.keys() == p.keys()
    for k in s:
        assert s[k][0] == p[k][0], k
        if s[k][1] is not None:
            # same deterministic solvers on the same data: equal to round-off
            assert p[k][1] == pytest.approx(s[k][1], rel=1e-9), k


def test_observed_order_from_three_grids():
    # T(N) = 2 - N^-0.75: observed order 0.75, so the error at N = 50 is
    # d / (1 - 2^-0.75) with d = T(100) - T(50), exactly 50^-0.75
    t = {n: 2.0 - n ** -0.75 for n in (50, 100, 200)}
    results = [_run("automaton", 2.0, backend="faces")]
    results += [_run("relaxation", t[n], grid=n) for n in (50, 100, 200)]
    analyse(results, b_cap=1.0)
    for r in results[1:]:
        exact = r.spec.grid ** -0.75
        # Richardson with the exact order is exact up to the 1e-6 solver tolerance
        assert r.tolerance == pytest.approx(exact + 1e-6 * r.duration, rel=1e-9), r.spec.grid
    # an observed order above the formal order 1 is not credited: p = 2 -> factor of p = 1
    t2 = {n: 2.0 - 100.0 * n ** -2.0 for n in (50, 100, 200)}
    results = [_run("relaxation", t2[n], grid=n) for n in (50, 100, 200)]
    analyse(results, b_cap=1.0)
    assert results[0].tolerance == pytest.approx(2 * (t2[100] - t2[50]) + 1e-6 * t2[50])


def test_stalled_pair_is_caught_by_the_envelope():
    # tripod_3d's SOCP (auto schedule): T(100) ~ T(200), then T(400) moves 2.2e-3 s
    # towards the automaton (1.46079 s); Richardson on (100, 200) alone would give a
    # tolerance of 1e-4 s. The envelope C / N with C = 2.19e-3 / (1/200 - 1/400) covers it.
    t = {100: 1.45792, 200: 1.45786, 400: 1.46005}
    results = [_run("automaton", 1.46079, backend="faces")]
    results += [_run("socp", t[n], grid=n, backend="cvxpy", schedule="auto") for n in t]
    checks = analyse(results, b_cap=1.0)
    c = (t[400] - t[200]) / (1 / 200 - 1 / 400)
    assert results[1].tolerance == pytest.approx(c / 100 + 1e-6 * t[100], rel=1e-9)
    assert all(ch.holds for ch in checks if ch.name == "automaton_le_socp")
