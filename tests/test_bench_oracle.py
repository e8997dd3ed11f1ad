"""Smoke test of the oracle benchmark script (correctness of its output, not timing)."""

from __future__ import annotations

import pandas as pd

from comparisons.bench_oracle import BACKENDS, main


def test_bench_oracle_writes_long_format(tmp_path, capsys):
    assert main(["-n", "10", "--scenario", "double_integrator", "gap_hop",
                 "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    df = pd.read_csv(tmp_path / "bench_oracle.csv")
    assert list(df.columns) == ["scenario", "backend", "query", "n_queries", "total_s",
                                "per_query_us", "versions", "cpu"]
    assert set(df.scenario) == {"double_integrator", "gap_hop"}
    assert set(df.backend) == set(BACKENDS)
    timed = df[df["query"].isin(["u_range", "b_range", "polygon"])]
    # every (scenario, backend, query) measured once, faces-vec has no polygon
    assert len(timed) == 2 * (3 * 3 + 2)
    assert (timed.n_queries > 0).all() and (timed.total_s >= 0).all()
    gap = timed[timed.scenario == "gap_hop"]
    # n queries per stance sweep (3 stances), fewer for lp-cold (n // 5, at least 10)
    assert gap[(gap.backend == "lp-warm") & (gap["query"] == "u_range")].n_queries.item() == 30
    md = (tmp_path / "bench_oracle.md").read_text()
    assert "lp-cold / lp-warm" in md and "CPU:" in md and "highspy=" in md
