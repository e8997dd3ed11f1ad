"""The fuzz corpus (comparisons/fuzz.py) on a fast slice, and its scenario generators.

The slice is scenarios 0..29 of seed 0 of the default ``terrain`` corpus
(comparisons/random_terrain.py; the first 30 of ``mctopp fuzz --seed 0``; 30, not the
gait corpus' 60, because a terrain scenario costs about 1.7 times as much: the
derivation of its stances, and more stances per scenario):
the automaton on ``faces`` and, for a seeded quarter of them, on ``lp-warm``, with
``Plan.check()`` on every success; on a seeded 30 %, the relaxation and the HiGHS MI
on the sweep's grids (25, 50, 100: three, so that the harness' tolerances use the
observed order and the first-order envelope). It runs once per module (about 40 s
of CPU, scenario drawing included).
"""

from __future__ import annotations

import csv

import numpy as np
import pytest
from conftest import run_cli

from comparisons.fuzz import (
    BACKEND_REL_TOL,
    FUZZ_COLUMNS,
    FuzzSettings,
    fuzz,
    fuzz_specs,
    scenario_sources,
)
from comparisons.random_scenarios import (
    U_MARGIN,
    end_holdability,
    random_scenario_dicts,
    scenario_kind,
)
from comparisons.random_terrain import (
    COVERAGE_SAMPLES,
    corpus_dicts,
    random_terrain_dict,
    random_terrain_dicts,
)
from formulations.oracle import Oracle
from formulations.scenario_io import DEFAULT_MAX_STANCES, parse_scenario, scenario_from_dict

SLICE_SEED, SLICE_N = 0, 30
SLICE_SETTINGS = FuzzSettings(backends=["faces", "lp-warm"], run_timeout=20.0,
                              fractions={"lp-warm": 0.25, "relaxation": 0.3, "mi": 0.3})


def _describe(checks) -> str:
    return "\n".join(f"  {c.scenario}: {c.name}: {c.lhs} vs {c.rhs} (N={c.grid}): "
                     f"lhs {c.lhs_value}, rhs {c.rhs_value}, tol {c.tol}. {c.message}"
                     for c in checks)


@pytest.fixture(scope="module")
def sources():
    return scenario_sources(SLICE_N, SLICE_SEED)


@pytest.fixture(scope="module")
def run(sources):
    return fuzz(sources, SLICE_SETTINGS, seed=SLICE_SEED, progress=False)


def _automaton(run, backend=None):
    return [r for r in run.results if r.spec.method == "automaton"
            and (backend is None or r.spec.backend == backend)]


def test_slice_runs_everything_without_an_exception(run):
    expected = sum(len(fuzz_specs(SLICE_SETTINGS, SLICE_SEED, i)) for i in range(SLICE_N))
    assert len(run.results) == expected
    assert len({r.scenario for r in run.results}) == SLICE_N
    # lp-warm ran on a seeded subset of about a quarter, the cross-checks on about a
    # third (binomial: outside 1..17 and 2..19 of 30 is beyond 4 sigma)
    assert 1 <= len(_automaton(run, "lp-warm")) <= 17
    assert 2 <= len({r.scenario for r in run.results if r.spec.method == "mi"}) <= 19
    raised = [f"{r.scenario} {r.spec.label}: {r.notes}" for r in run.results if r.exception]
    assert not raised, "\n".join(raised)


def test_automaton_never_ends_in_solver_error_or_time_limit(run):
    bad = [f"{r.scenario} ({run.kinds[r.scenario]}) {r.spec.backend}: {r.status} at xi = "
           f"{r.failure_xi}: {r.failure_reason or r.notes} ({r.wall_time:.2f} s)"
           for r in _automaton(run) if r.status not in ("success", "infeasible")]
    assert not bad, "\n".join(bad)


def test_every_automaton_success_passes_plan_check(run, sources):
    """Plan.check() re-derives forces by LP at interval midpoints; the bar is
    FeasibilityReport.passes (1e-3 m|g| on forces: an exact profile sampled at L/512
    leaves O(m h^2 b'') residuals measured <= 8e-4 m|g| on the built-ins)."""
    checked = [r for r in _automaton(run) if r.status == "success"]
    assert checked and all(r.check is not None for r in checked)
    bad = [f"{r.scenario}: {r.check}" for r in checked if not r.check["ok"]]
    assert not bad, "\n".join(bad)
    # the dict is FeasibilityReport.to_dict: ok agrees with passes() on a recomputation
    from automaton import plan_automaton

    first = next(r for r in checked if r.spec.backend == "faces")
    sc = scenario_from_dict(next(s for s in sources if s["name"] == first.scenario))
    report = plan_automaton(sc, backend="faces").check()
    assert report.passes(sc) is first.check["ok"]
    assert report.dynamics_residual == pytest.approx(first.check["dynamics_residual"],
                                                     rel=1e-6, abs=1e-9)


def test_oracle_backends_agree_on_status_and_duration(run):
    """Same verdict, and durations within BACKEND_REL_TOL = 1e-6 relative: the backends
    answer the same polygon queries to ~1e-9 and the automaton integrates at rtol 1e-8,
    so equal decisions give durations within ~1e-8; 1e-6 is the automaton's own
    backend test on the built-ins. A larger difference means different decisions."""
    faces = {r.scenario: r for r in _automaton(run, "faces")}
    warm = _automaton(run, "lp-warm")
    assert warm
    bad = []
    for r in warm:
        f = faces[r.scenario]
        if r.status != f.status:
            bad.append(f"{r.scenario}: faces {f.status}, lp-warm {r.status} {r.notes}")
        elif r.ok and abs(r.duration - f.duration) > BACKEND_REL_TOL * f.duration:
            bad.append(f"{r.scenario}: T faces {f.duration!r}, lp-warm {r.duration!r}")
    assert not bad, "\n".join(bad)
    failed = [c for c in run.checks if c.name in ("automaton_backends_agree",
                                                  "automaton_backends_duration") and not c.holds]
    assert not failed, _describe(failed)


def test_feasibility_and_bounds_agree_with_relaxation_and_mi(run):
    """Automaton infeasible <=> the HiGHS MI infeasible on every grid (the relaxation may
    bridge speed ranges no stance admits, so it only counts the other way: automaton
    success => relaxation feasible), and the harness' bounds T_relax <= T_auto <= T_MI
    (+ its Richardson tolerances from the 25/50/100 series), same-grid relax <= MI and the
    pointwise speed bound all hold."""
    names = {"feasible_consistent", "infeasible_consistent", "relax_le_automaton",
             "automaton_le_mi", "relax_le_mi", "speed_pointwise", "automaton_available"}
    failed = [c for c in run.checks if c.name in names and c.holds is False]
    assert not failed, _describe(failed)
    # the checks are really there: each cross-checked feasible scenario has both bounds
    crossed = {r.scenario for r in run.results if r.spec.method == "mi"}
    feasible = {r.scenario for r in _automaton(run, "faces") if r.ok} & crossed
    assert feasible
    for name in ("relax_le_automaton", "automaton_le_mi"):
        assert {c.scenario for c in run.checks if c.name == name} == feasible, name


def test_at_least_80_percent_of_the_slice_is_feasible(run):
    faces = _automaton(run, "faces")
    feasible = sum(r.status == "success" for r in faces)
    assert feasible >= 0.8 * len(faces), f"{feasible} of {len(faces)} feasible"


def test_coverage_gaps_fail_inside_their_gap(run, sources):
    """Known answer: the automaton stops where no stance is valid."""
    gaps = [s for s in sources if scenario_kind(s["description"]) == "coverage_gap"]
    assert gaps  # the slice draws some (5 % of kinds)
    faces = {r.scenario: r for r in _automaton(run, "faces")}
    for s in gaps:
        r = faces[s["name"]]
        assert r.status == "infeasible", (s["name"], r.notes)
        sc = scenario_from_dict(s)
        assert r.failure_xi is not None
        assert not sc.valid_mask(np.array([r.failure_xi])).any(), (s["name"], r.failure_xi)
    # and every other method agrees: the uncovered stretch (>= 35 cm) holds grid nodes
    for r in run.results:
        if r.scenario in {s["name"] for s in gaps}:
            assert r.status == "infeasible", (r.scenario, r.spec.label, r.status)


def test_slice_mixes_robots_features_and_stance_counts(sources):
    """The slice is the terrain corpus: derived stances, 2-5 limbs, the features."""
    limbs = {len(s["robot"]["limbs"]) for s in sources}
    assert {2, 3, 4} <= limbs
    text = " ".join(s["description"] for s in sources)
    for feature in ("steps", "gap", "hill", "ceiling", "wall"):
        assert feature in text, feature
    counts = {len(scenario_from_dict(s).stances) for s in sources[:20]}
    assert len(counts) >= 4 and max(counts) <= DEFAULT_MAX_STANCES


# -- the terrain generator (the default corpus) ------------------------------------------
@pytest.fixture(scope="module")
def terrain_tables():
    """Scenarios 0..5 of seed 1 plus one of each kind drawn explicitly."""
    tables = random_terrain_dicts(6, seed=1)
    for k, kind in enumerate(("traversable", "coverage_gap", "weak")):
        tables.append(random_terrain_dict(np.random.default_rng([1, 1000 + k]),
                                          f"kind_{kind}", kind=kind))
    return tables


def test_terrain_generator_is_seeded_per_scenario(terrain_tables):
    assert random_terrain_dicts(3, seed=1, start=2) == terrain_tables[2:5]  # only (seed, i)
    assert random_terrain_dicts(1, seed=2) != terrain_tables[:1]
    assert corpus_dicts(2, seed=1) == terrain_tables[:2]  # the default corpus
    assert corpus_dicts(1, seed=1, corpus="gait") == random_scenario_dicts(1, seed=1)
    with pytest.raises(ValueError, match="corpus"):
        corpus_dicts(1, corpus="nope")


def test_terrain_tables_derive_their_stances_under_the_cap(terrain_tables):
    for t in terrain_tables:
        assert "robot" in t and "terrain" in t and "stances" not in t, t["name"]
        sc = scenario_from_dict(t)  # validated like a file
        assert sc.terrain is not None and sc.terrain.collision is None, t["name"]
        assert 1 <= len(sc.stances) <= DEFAULT_MAX_STANCES, t["name"]
        assert f"; {len(sc.stances)} stances" in t["description"], t["name"]
        assert 2 <= len(t["robot"]["limbs"]) <= 6, t["name"]  # weak: 2-4 + two arms


def test_terrain_kinds_are_labelled_and_behave(terrain_tables):
    """traversable: a stance at every xi; coverage_gap: an uncovered stretch of >= 35 cm
    (the pit is wider than every hip's reach); weak: two arms of 15 % of the weight."""
    kinds = {t["name"]: scenario_kind(t["description"]) for t in terrain_tables}
    assert {"kind_traversable": "traversable", "kind_coverage_gap": "coverage_gap",
            "kind_weak": "weak"}.items() <= kinds.items()
    assert "unholdable" not in kinds.values()
    for t in terrain_tables:
        sc = scenario_from_dict(t)
        xi = np.linspace(0.0, sc.length, COVERAGE_SAMPLES)
        covered = sc.valid_mask(xi).any(axis=0)
        if kinds[t["name"]] == "traversable":
            assert covered.all(), t["name"]
        if kinds[t["name"]] == "coverage_gap":
            gap = xi[~covered]
            assert gap.size and gap.max() - gap.min() >= 0.35 - 2 * sc.length / COVERAGE_SAMPLES
    weak = next(t for t in terrain_tables if t["name"] == "kind_weak")
    arms = [limb for limb in weak["robot"]["limbs"] if limb["name"] in ("arm0", "arm1")]
    assert len(arms) == 2
    assert all(a["max_force"] == pytest.approx(0.15 * weak["mass"] * 9.81) for a in arms)


def test_terrain_ends_are_holdable_by_an_independent_backend(terrain_tables):
    """The generator checks the ends with faces; the LP backend confirms them."""
    for t in terrain_tables:
        assert end_holdability(scenario_from_dict(t), backend="lp-cold") == (True, True), \
            t["name"]


def test_a_terrain_failure_dump_reloads_and_plans(terrain_tables, tmp_path, capsys):
    """--failures writes the terrain table itself: it reloads to the same derived stances
    and ``mctopp plan FILE`` plans it like the table."""
    import json

    from comparisons.fuzz import source_toml

    t = terrain_tables[0]
    text = source_toml(t)
    assert "[robot]" in text and "[[terrain]]" in text and "[[stances]]" not in text
    a, b = scenario_from_dict(t), parse_scenario(text)
    assert [(s.name, s.valid) for s in a.stances] == [(s.name, s.valid) for s in b.stances]
    path = tmp_path / f"{t['name']}.toml"
    path.write_text(text, encoding="utf-8")
    code, out, err = run_cli(capsys, "plan", str(path), "--json")
    assert code == 0, err
    from comparisons.methods import run_method

    plan = json.loads(out)
    expected = run_method(a, "automaton")  # what `mctopp plan` runs by default
    assert plan["status"] == expected.status.value
    if expected.duration is not None:
        # the same scenario and engine: equal to round-off
        assert plan["duration"] == pytest.approx(expected.duration, rel=1e-9)


# -- the gait generator (corpus gait, the committed results' corpus) -------------------------
def test_generator_is_seeded_per_scenario():
    a = random_scenario_dicts(8, seed=5)
    assert random_scenario_dicts(8, seed=5) == a
    assert random_scenario_dicts(3, seed=5, start=4) == a[4:7]  # only (seed, i) matters
    assert random_scenario_dicts(8, seed=6) != a


def test_traversable_ends_are_holdable_by_an_independent_backend():
    """At xi = 0 some valid stance admits b = v0^2 with u >= 0 (u >= U_MARGIN from rest);
    at xi = L some admits v1^2 with u <= 0 (<= -U_MARGIN to stop). The generator checks
    it with the faces backend while drawing; here the LP backend (HiGHS on the force
    LP, no shared code with the faces half-spaces) confirms it, on every kind (the
    broken ones fail in the middle, not at the ends)."""
    tables = random_scenario_dicts(100, seed=11)
    kinds = [scenario_kind(t["description"]) for t in tables]
    assert "unholdable" not in kinds
    assert kinds.count("traversable") >= 0.8 * len(tables)
    for t in tables:
        sc = scenario_from_dict(t)
        assert end_holdability(sc, backend="lp-cold") == (True, True), t["name"]
        # and by hand at the start, on the LP polygon of every valid stance
        oracle = Oracle(sc, "lp-cold")
        b0 = sc.start_speed**2
        ok = False
        for k, so in enumerate(oracle.stances):
            if not sc.stances[k].is_valid(0.0):
                continue
            lo, hi = so.u_range(0.0, b0)
            b_lo, b_hi = so.b_range(0.0)
            need = U_MARGIN if sc.start_speed == 0.0 else 0.0
            ok |= bool(b_lo[0] <= b0 <= b_hi[0] and lo[0] <= hi[0] and hi[0] >= need)
        assert ok, t["name"]


def test_generator_labels_kinds_and_features():
    tables = random_scenario_dicts(150, seed=2)
    kinds = {scenario_kind(t["description"]) for t in tables}
    assert kinds == {"traversable", "coverage_gap", "weak"}
    text = " ".join(t["description"] for t in tables)
    for feature in ("steps", "gap", "hill", "ceiling", "narrow_overlap", "kink_change", "wall"):
        assert feature in text, feature
    for t in tables:
        sc = scenario_from_dict(t)
        covered = sc.valid_mask(np.linspace(0.0, sc.length, 4001)).any(axis=0)
        if scenario_kind(t["description"]) == "coverage_gap":
            assert not covered.all(), t["name"]
        else:
            assert covered.all(), t["name"]


# -- the command line ------------------------------------------------------------------
def test_fuzz_cli_writes_csv_and_markdown(capsys, tmp_path):
    code, _, err = run_cli(capsys, "fuzz", "--n", "2", "--seed", "0", "--grid", "25", "50",
                           "--lp-cold-fraction", "0", "--out", str(tmp_path),
                           "--failures", str(tmp_path / "failures"))
    assert "mctopp fuzz: " in err
    with open(tmp_path / "fuzz.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and list(rows[0]) == FUZZ_COLUMNS
    assert {r["scenario"] for r in rows} == {"terrain_s0_000", "terrain_s0_001"}
    methods = {(r["method"], r["backend"], r["grid"]) for r in rows}
    assert {("automaton", "faces", ""), ("automaton", "lp-warm", ""), ("relaxation", "", "25"),
            ("relaxation", "", "50"), ("mi", "highs", "25"), ("mi", "highs", "50")} == methods
    for r in (r for r in rows if r["method"] == "automaton"):
        assert r["kind"] in ("traversable", "coverage_gap", "weak")
        if r["status"] == "success":  # the checked plan carries the check fields
            assert r["check_ok"] in ("true", "false") and float(r["dynamics_residual"]) >= 0
        else:
            assert r["failure_xi"] and r["failure_reason"]
    md = (tmp_path / "fuzz.md").read_text(encoding="utf-8")
    assert "- scenarios: corpus terrain v1" in md and "--corpus terrain" in md
    for heading in ("# mctopp fuzz", "- date: ", "- machine: ", "- packages: ",
                    "## Statuses by method", "## Automaton failures", "## Timings"):
        assert heading in md, heading
    assert (tmp_path / "failures" / "INDEX.txt").read_text().startswith("# mctopp fuzz")
    # exit status 1 exactly when a check failed ("... N checks, K fail; wrote ...")
    n_fail = int(err.split(" checks, ")[1].split(" fail")[0])
    assert code == (1 if n_fail else 0)


def test_a_refined_automaton_run_is_named_in_the_report():
    """terrain_s23_082 fails the check at the default steps and passes at 4x finer
    ones (see tests/test_automaton.py): the harness' row says so and fuzz.md lists
    it, so the fuzz keeps seeing what the retry absorbs."""
    from pathlib import Path

    from comparisons.fuzz import _failure_lists
    from comparisons.runner import execute
    from comparisons.runs import RunSpec

    path = Path(__file__).parent / "regressions" / "fuzz_terrain_s23_082.toml"
    result = execute(str(path), RunSpec("automaton", backend="faces", check=True))
    assert result.status == "success"
    assert "planned at 4x finer steps" in result.notes
    lines = _failure_lists([result], [], {})
    assert any(line.startswith("- terrain_s23_082 / faces: success; planned at 4x")
               for line in lines)
