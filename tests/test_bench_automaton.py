"""Smoke test of the automaton benchmark script (its output, not its timings)."""

from __future__ import annotations

import math

import pandas as pd

from comparisons.bench_automaton import main


def test_bench_automaton_writes_its_tables(tmp_path, capsys):
    assert main(["double_integrator", "--repeat", "1", "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    df = pd.read_csv(tmp_path / "bench_automaton.csv")
    auto = df[df.method == "automaton"]
    durations = auto[auto.metric == "duration_s"]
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
    md = (tmp_path / "bench_automaton.md").read_text()
    for section in ("At matched accuracy", "Where the time goes", "TOPP-RA peers", "toppra=",
                    "copp-py=", "CPU:"):
        assert section in md
