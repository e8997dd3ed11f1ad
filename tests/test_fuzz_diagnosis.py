"""The fuzz's "which side is wrong" refinement (comparisons/fuzz_diagnosis.py).

Verdict logic on synthetic run results (known answers), and the whole pipeline on
hill_single with a deliberately failed bound: its HiGHS MI converges to the
automaton from below (0.9927, 0.9970, 0.9988 s at N = 50, 100, 200 against
1.000247 s), so refining N = 25 to 50 and 100 shrinks the gap and the automaton at
8x finer steps stays within 1e-6: "automaton right (converging)".
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from comparisons.fuzz_diagnosis import Diagnosis, _verdict, diagnose, diagnosis_markdown
from comparisons.harness import Check, RunResult, RunSpec, run_all

SCENARIOS = Path(__file__).parents[1] / "formulations" / "scenarios"


def _auto(duration, status="success"):
    return RunResult("s", RunSpec("automaton", backend="faces"), status,
                     duration=duration if status == "success" else None)


def _mi(grid, duration, status="success"):
    return RunResult("s", RunSpec("mi", backend="highs", grid=grid), status,
                     duration=duration if status == "success" else None)


def test_a_shrinking_gap_with_a_steady_automaton_is_the_discretisation():
    runs = [_auto(1.0), _mi(100, 0.97), _mi(200, 0.985), _mi(400, 0.993)]
    d = _verdict("s", "automaton_le_mi", 1, runs, ("success", 1.0 + 1e-8))
    assert d.verdict == "automaton right (converging)"


def test_an_automaton_that_moves_with_its_steps_is_suspect():
    runs = [_auto(1.0), _mi(100, 0.97), _mi(200, 0.985), _mi(400, 0.993)]
    assert _verdict("s", "automaton_le_mi", 1, runs,
                    ("success", 1.0 + 1e-5)).verdict == "automaton moves"
    assert _verdict("s", "automaton_le_mi", 1, runs,
                    ("infeasible", None)).verdict == "automaton moves"


def test_a_gap_that_does_not_shrink_is_unresolved():
    runs = [_auto(1.0), _mi(100, 0.97), _mi(200, 0.96), _mi(400, 0.99)]
    assert _verdict("s", "automaton_le_mi", 1, runs,
                    ("success", 1.0)).verdict == "unresolved"
    timed_out = [_auto(1.0), _mi(100, 0.97), _mi(200, 0.985), _mi(400, None, "time_limit")]
    assert _verdict("s", "automaton_le_mi", 1, timed_out,
                    ("success", 1.0)).verdict == "unresolved"


def test_infeasibility_confirmed_by_the_refined_grids():
    coarse_feasible = [_auto(None, "infeasible"), _mi(100, 1.2), _mi(200, None, "infeasible"),
                       _mi(400, None, "infeasible")]
    d = _verdict("s", "infeasible_consistent", 1, coarse_feasible, ("infeasible", None))
    assert d.verdict == "automaton right (converging)"
    still_feasible = coarse_feasible[:3] + [_mi(400, 1.25)]
    d = _verdict("s", "infeasible_consistent", 1, still_feasible, ("infeasible", None))
    assert d.verdict == "unresolved"


def test_speed_pointwise_uses_the_speed_difference():
    xi = np.linspace(0.0, 1.0, 11)
    auto = _auto(1.0)
    auto.xi, auto.speed = xi, np.ones(11)
    runs = [auto]
    for grid, excess in ((100, 0.04), (200, 0.02), (400, 0.01)):
        r = _mi(grid, 0.99)
        r.xi, r.speed = xi, np.ones(11) + excess * (xi == 0.5)
        runs.append(r)
    assert _verdict("s", "speed_pointwise", 1, runs,
                    ("success", 1.0)).verdict == "automaton right (converging)"


def test_pipeline_on_a_deliberately_failed_bound():
    source = tomllib.loads((SCENARIOS / "hill_single.toml").read_text(encoding="utf-8"))
    specs = [RunSpec("automaton", backend="faces"), RunSpec("mi", backend="highs", grid=25)]
    results = run_all([(source, s) for s in specs], jobs=1, progress=False, timeout=120.0)
    auto, mi = results
    assert auto.ok and mi.ok and mi.duration < auto.duration
    failed = Check("hill_single", "automaton_le_mi", "automaton", "mi/highs/N=25", 25,
                   auto.duration, mi.duration, 0.0, False)
    rows = diagnose(results, [failed], [source])
    assert rows == [Diagnosis("hill_single", "automaton_le_mi", 1,
                              "automaton right (converging)", rows[0].automaton, rows[0].series)]
    assert "N=50" in rows[0].series and "N=100" in rows[0].series
    text = "\n".join(diagnosis_markdown(rows))
    assert "| automaton_le_mi | 1 | 1 | 0 | 0 |" in text
