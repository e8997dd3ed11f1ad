"""CI gates on the optimality gaps (docs/design.md, "Comparison harness").

On every built-in scenario (harness.gate_settings: the quick chain with one
backend per method) and on a fixed seeded set of random scenarios, every bound check of the
harness must hold:

    T_relax <= T_automaton <= T_MI <= T_SOCP(sigma), T_toppra(sigma),
    s_automaton(xi) >= s_other(xi),

with the tolerances the harness derives from each method's own N vs 2N change
(see comparisons/harness.py). A missing or broken method is not a pass: the
gate requires its rows to succeed and its checks to be present.
"""

from __future__ import annotations

import pytest
from conftest import random_v1_tables

from comparisons import harness
from formulations import builtin_names, load_scenario

# the checks each method contributes on a traversable scenario; missing => fail
REQUIRED_CHECKS = {
    "relaxation": "relax_le_automaton",
    "mi": "automaton_le_mi",
    "socp": "automaton_le_socp",
    "toppra": "automaton_le_toppra",
}
RANDOM_COUNT = 10  # scenarios random_s0_000 .. 009 of tests/data/random_v1
# Known, explained verdicts of an upper-bound method on a traversable scenario.
# An infeasible upper-bound method is consistent with the chain (T = +inf), so
# these are asserted to stay infeasible rather than skipped: if the method
# starts to succeed, the gate must be tightened again.
EXPECTED_INFEASIBLE = {
    # The LIPM admits exactly one profile (u is fixed by xi); toppra's gridpoint
    # collocation is forward Euler in b, which ends off the required end speed.
    ("lipm", "toppra"): "gridpoint collocation cannot reach the LIPM's exact end speed",
}


def _describe(checks) -> str:
    return "\n".join(f"  {c.scenario}: {c.name}: {c.lhs} vs {c.rhs} (N={c.grid}): "
                     f"lhs {c.lhs_value}, rhs {c.rhs_value}, tol {c.tol}. {c.message}"
                     for c in checks)


def _gate(results, checks, required=REQUIRED_CHECKS) -> None:
    # unverified checks (holds None: a partner run failed) fail the gate too
    failed = [c for c in checks if not c.holds]
    assert not failed, "bound checks fail:\n" + _describe(failed)
    by_scen: dict[str, list] = {}
    for r in results:
        by_scen.setdefault(r.scenario, []).append(r)
    for scen, rows in by_scen.items():
        auto = [r for r in rows if r.spec.method == "automaton"]
        assert auto and all(r.status in ("success", "infeasible") for r in auto), \
            f"{scen}: automaton: " + "; ".join(f"{r.status} {r.notes}" for r in auto)
        if auto[0].status != "success":
            continue
        names = {c.name for c in checks if c.scenario == scen}
        for method, check in required.items():
            if (scen, method) in EXPECTED_INFEASIBLE:
                runs = [r for r in rows if r.spec.method == method]
                assert runs and all(r.status == "infeasible" for r in runs), (
                    f"{scen}: {method} was expected infeasible "
                    f"({EXPECTED_INFEASIBLE[scen, method]}): "
                    + "; ".join(f"{r.spec.label}: {r.status}" for r in runs))
                continue
            ok = [r for r in rows if r.spec.method == method and r.ok]
            assert ok, f"{scen}: no successful {method} run: " + "; ".join(
                f"{r.spec.label}: {r.status} {r.notes}" for r in rows if r.spec.method == method)
            assert check in names, f"{scen}: check {check} missing"
        assert "speed_pointwise" in names, f"{scen}: no pointwise speed check"


@pytest.mark.slow
@pytest.mark.parametrize("name", builtin_names())
def test_bound_chain_on_builtin(name):
    results, checks, _ = harness.compare([name], harness.gate_settings(), progress=False)
    _gate(results, checks)
    sc = load_scenario(name)
    # the single-stance schedules are part of the chain where a stance covers the path
    singles = [s for s in sc.stances if harness._covers_path(s, sc.length)]
    if singles:
        assert any(r.spec.schedule == f"single:{singles[0].name}" and r.ok for r in results), \
            f"{name}: the single-stance SOCP on {singles[0].name} did not succeed"


@pytest.mark.slow
def test_bound_chain_on_random_scenarios():
    # the first generator's scenarios 0..9 (tests/data/random_v1); the current one's are
    # exercised by tests/test_fuzz.py
    sources = list(random_v1_tables(range(RANDOM_COUNT)).values())
    results, checks, _ = harness.compare(sources, harness.random_settings(), progress=False)
    _gate(results, checks, {k: v for k, v in REQUIRED_CHECKS.items() if k != "mi"})
    verdicts = {r.scenario: r.status for r in results if r.spec.method == "automaton"}
    # the fixed set contains both traversable and untraversable cases, and every
    # untraversable one was checked for consistency (infeasible_consistent)
    assert "success" in verdicts.values() and "infeasible" in verdicts.values(), verdicts
    for scen, status in verdicts.items():
        if status == "infeasible":
            assert any(c.scenario == scen and c.name == "infeasible_consistent" for c in checks)
