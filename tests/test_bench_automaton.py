"""Smoke test of the automaton benchmark (``--quick``): its output, never its timings."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from comparisons.bench_automaton import main


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    assert main(["--quick", "--out", str(out)]) == 0
    df = pd.read_csv(out / "bench_automaton.csv")
    return df, (out / "bench_automaton.md").read_text(encoding="utf-8")


def _section(df, name):
    return df[df.section == name]


def test_backend_tables(report, capsys):
    df, md = report
    df = _section(df, "backends")
    auto = df[df.method == "automaton"]
    durations = auto[auto.metric == "duration_s"]
    assert set(durations.scenario) == {"double_integrator"}  # --quick's scenario
    assert set(durations.backend) == {"faces", "lp-warm", "lp-cold"}
    # every backend plans the known answer 2 sqrt(L / a) = sqrt(2) s (solver tolerance 1e-6)
    assert (abs(durations.value - math.sqrt(2.0)) <= 1e-6 * math.sqrt(2.0)).all()
    # toppra and COPP were refined until they are within the accuracy (1e-4) of the
    # automaton, and timed with and without building their constraints
    for peer in ("toppra", "copp"):
        mine = df[df.method == peer].set_index("metric").value
        assert df[(df.method == peer) & (df.metric == "rel_error")].value.iloc[-1] <= 1e-4
        assert 0 < mine["solve_time_at_accuracy_s"] < mine["time_at_accuracy_s"]
    # and so was the automaton's own rtol for the matched-accuracy row
    matched = auto.set_index("metric").value
    assert matched["matched_rel_error"] <= 1e-4 and matched["matched_rtol"] >= 1e-7
    for section in ("At matched accuracy", "Where the time goes", "TOPP-RA peers", "toppra=",
                    "copp-py=", "numba=", "CPU:", "--quick"):
        assert section in md


def _value(df, scenario, metric):
    sel = df[(df.scenario.fillna("") == scenario) & (df.metric == metric)]
    assert len(sel) == 1, (scenario, metric, sel)
    return float(sel.value.iloc[0])


def test_compile_cost(report):
    df, md = report
    df = _section(df, "compile")
    for metric in ("python_start_s", "import_automaton_s", "import_mctopp_s",
                   "library_floor_s"):
        assert _value(df, "", metric) > 0
    # the floor process starts an interpreter and imports numpy among other things
    assert _value(df, "", "library_floor_s") > _value(df, "", "python_start_s")
    assert set(df[df.metric == "import_package_s"].scenario) >= {"numpy", "numba"}
    name = "double_integrator"  # --quick's scenario (the full run adds gap_hop)
    for metric in ("cold_first_s", "warm_cache_first_s", "warm_inprocess_s"):
        assert _value(df, name, metric) > 0
    # the cold process compiled into the benchmark's own (empty) cache directory
    assert _value(df, name, "cache_index_files") >= 1
    assert _value(df, name, "cache_data_files") >= 1
    cli = df[df.metric == "cli_command"]
    assert list(cli.text) == [f"mctopp plan {name}"]
    assert _value(df, name, "cli_wall_s") > 0
    # overhead = CLI wall - the same work in-process (medians of one run each here)
    assert _value(df, name, "cli_overhead_s") == pytest.approx(
        _value(df, name, "cli_wall_s") - _value(df, name, "cli_work_inprocess_s"), rel=1e-12)
    for heading in ("## Compile cost", "`import automaton`", f"| {name} |",
                    f"`mctopp plan {name}`", "well under 1000 ms", "floor on this machine"):
        assert heading in md


def test_workers_reuse_the_cache(report):
    df, md = report
    df = _section(df, "workers")
    runs = df[df.metric.isin(["worker_cold_solve_s", "worker_warm_solve_s"])]
    assert len(runs) == 4 and set(runs.text) == {"success"}
    cold = _value(df, "", "cache_index_files_after_cold")
    assert cold >= 1
    # the second batch's new workers compiled nothing: they loaded the first batch's cache
    assert _value(df, "", "cache_index_files_after_warm") == cold
    assert _value(df, "", "cache_data_files_after_warm") == _value(
        df, "", "cache_data_files_after_cold")
    assert "## Compiled-code cache in worker processes" in md and "(unchanged" in md


def test_scaling_3d_and_queries(report):
    from automaton import plan_automaton
    from formulations import load_scenario

    df, md = report
    scale = _section(df, "scaling")
    ok = scale[scale.metric.isin(["length_ok", "stances_ok"])]
    assert len(ok) == 4 and (ok.value == 1).all()
    # 1x / 1 stance are the built-ins themselves: the same plan
    for base, metric in (("biped_rough", "length_duration_s"),
                         ("hill_single", "stances_duration_s")):
        got = scale[(scale.metric == metric) & (scale["size"].astype(str) == "1")].value
        assert float(got.iloc[0]) == plan_automaton(load_scenario(base), verify=False).duration
    length = scale[scale.metric == "length_length_m"].sort_values("size").value.to_numpy()
    # two copies: twice the path, up to the spline's change near the join (measured 0.05 %)
    assert abs(length[1] / (2 * length[0]) - 1.0) <= 0.01
    stances = scale[scale.metric == "stances_stances"].sort_values("size").value.to_numpy()
    assert list(stances) == [1, 2]
    three = _section(df, "3d")
    # a prebuilt oracle changes nothing but the time: the same duration, exactly
    assert _value(three, "tripod_terrain_3d", "same_duration") == 1
    query = _section(df, "queries")
    # per scenario and backend: the oracle's two queries and the engine's; and the compiled
    # query where there is a compiled engine (planar and 3-D alike, faces only)
    compiled = query[query.metric == "compiled_query_us"]
    assert list(compiled.scenario) == ["gap_hop", "tripod_terrain_3d"]
    assert list(compiled["size"]) == ["faces", "faces"]
    assert len(query) == 2 * 2 * 3 + 2 and np.isfinite(query.value).all() \
        and (query.value > 0).all()
    for heading in ("## Scaling", "ms per m", "ms per stance", "## 3-D", "prebuilt oracle",
                    "## Per-query time", "engine lp-warm", "compiled faces"):
        assert heading in md


def test_targets_are_read_from_the_run_and_a_miss_names_its_blocker(report):
    """The Targets section: met / not met per target from the rows, and for a missed
    plan-time target the budget against the stages outside compiled kernels."""
    from comparisons.bench_automaton import BREAKDOWN, PYTHON_STAGES, targets_markdown

    def row(metric, value, method="automaton", backend="faces", grid="", sc="lipm"):
        return {"section": "backends", "scenario": sc, "method": method, "backend": backend,
                "grid": grid, "metric": metric, "value": value}

    shares = {k: 0.0 for k in BREAKDOWN}
    shares.update({"build": 0.2e-3, "other": 0.3e-3, "assembly": 0.1e-3, "arcs": 0.4e-3})
    rows = [row("time_s", 1e-3), row("time_s", 0.5, backend="lp-cold"),
            row("instrumented_time_s", 1e-3),
            *(row(f"share_{k.replace(' ', '_')}_s", v) for k, v in shares.items()),
            row("time_at_accuracy_s", 10e-3, method="toppra", backend="seidel", grid=50),
            row("time_at_accuracy_s", 0.5e-3, method="copp", backend="topp2_ra", grid=50)]
    text = "\n".join(targets_markdown(rows))
    assert "| lipm: toppra / faces at accuracy | >= 5x | 10.00x | met |" in text
    assert "| lipm: COPP / faces at accuracy | > 1x | 0.50x | **not met** |" in text
    assert "| lipm: lp-cold / faces | >= 300x | 500x | met |" in text
    # budget: COPP's 0.5 ms; the stages outside kernels take 0.6 of the 1 ms plan
    assert set(PYTHON_STAGES) == {"build", "other", "assembly"}
    assert "- lipm: budget 0.500 ms (COPP / faces), plan 1.000 ms" in text
    assert "0.600 ms, of which build 0.200 ms; the breakdown's shares of the plan time) " \
           "alone exceed the budget." in text
    # a missed lp-cold target has its budget too, the tightest one named
    rows[1]["value"] = 0.15  # lp-cold 150x: budget 0.5 ms, as COPP's
    rows[-1]["value"] = 0.9e-3  # COPP at 0.9x: budget 0.9 ms, lp-cold's is tighter
    text = "\n".join(targets_markdown(rows))
    assert "| lipm: lp-cold / faces | >= 300x | 150x | **not met** |" in text
    assert "- lipm: budget 0.500 ms (lp-cold / faces), plan 1.000 ms" in text
    assert "leave" not in text
    # the quick run's report has the section, from its own rows
    _, md = report
    assert "## Targets" in md and "| double_integrator: toppra / faces at accuracy |" in md
    assert "| `mctopp plan double_integrator`, warm cache: overhead (wall) " \
           "| well under 1000 ms (<= 500) |" in md
    assert "| plan time / k at k copies of the path (k = 2) | <= 2 (linear) |" in md
