"""Benchmark of the oracle backends: ``python -m comparisons.bench_oracle``.

For every built-in scenario, every stance and every backend, time a sweep of
neighbouring queries along the stance's validity window (the access pattern
of the automaton and of the paper's warm-start trick):

* ``u_range`` at ``b = MVC_S(xi) / 2`` (``MVC_S = min(s_max^2, b_max,S)``),
  the automaton's hot query,
* ``b_range`` (eq. (7)),
* ``polygon`` (full ``(u, b)`` polygon).

Backends: ``lp-cold`` (fresh HiGHS model per query), ``lp-warm`` (one model
per stance modified in place), ``faces`` (one scalar call per query) and
``faces-vec`` (one vectorised call on the whole ``xi`` array, its design;
``polygon`` has no vectorised form). ``lp-cold`` and the LP polygons are slow,
so they run fewer queries (the ``n_queries`` column); every comparison uses the
per-query time. Times are process CPU times (``time.process_time``; every
backend runs on one thread), so that other load on the machine does not
inflate them. Writes ``results/bench_oracle.csv`` (long format) and
``results/bench_oracle.md`` (header, tables, ratios).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path as FilePath

# Single-threaded BLAS, set before numpy loads (when run as a script): the
# batched products are small, and on a loaded machine BLAS worker threads
# spin and double the measured CPU time of the face form.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from comparisons.environment import cpu_model, format_versions, package_versions  # noqa: E402

BACKENDS = ("lp-cold", "lp-warm", "faces", "faces-vec")
QUERIES = ("u_range", "b_range", "polygon")


def versions() -> str:
    return format_versions(package_versions(("numpy", "scipy", "highspy")))


def query_counts(n: int) -> dict[tuple[str, str], int]:
    """Queries per stance sweep for each (backend, query); slow ones run fewer."""
    counts = {(b, q): n for b in BACKENDS for q in QUERIES}
    counts[("lp-cold", "u_range")] = counts[("lp-cold", "b_range")] = max(10, n // 5)
    counts[("lp-cold", "polygon")] = max(5, n // 20)
    counts[("lp-warm", "polygon")] = max(10, n // 5)
    counts[("faces", "polygon")] = max(10, n // 2)
    return counts


def _sweep(stance, count: int) -> np.ndarray:
    """``count`` neighbouring xi values along the stance's validity intervals."""
    lengths = np.array([hi - lo for lo, hi in stance.valid])
    if lengths.sum() <= 0.0:
        return np.full(count, stance.valid[0][0])
    share = np.maximum(1, np.round(count * lengths / lengths.sum()).astype(int))
    share[-1] = max(1, count - share[:-1].sum())
    return np.concatenate([np.linspace(lo, hi, k) for (lo, hi), k in zip(stance.valid, share,
                                                                           strict=True)])[:count]


def time_stance(scenario, stance, backend: str, query: str, count: int) -> dict:
    """One sweep: ``n`` queries, ``seconds`` for them, ``build`` seconds of the
    oracle's construction (excluded from ``seconds``: ``faces`` builds its
    wrench faces once per stance, ``lp-warm`` its model on the first query,
    ``lp-cold`` rebuilds per query, which is counted), and for the LP backends
    ``lp_count`` / ``run_s``: LPs solved and the time inside HiGHS ``run()``."""
    from formulations.oracle import make_stance_oracle

    xi = _sweep(stance, count)
    ref = make_stance_oracle(scenario, stance, "faces")
    b_half = 0.5 * np.minimum(scenario.b_cap, np.maximum(ref.b_range(xi)[1], 0.0))
    start = time.process_time()
    oracle = make_stance_oracle(scenario, stance, "faces" if backend == "faces-vec" else backend)
    # Warm-up query (untimed): builds lp-warm's model, fills lazy caches.
    oracle.u_range(xi[0], b_half[0])
    build = time.process_time() - start
    lp0, run0 = getattr(oracle, "lp_count", 0), getattr(oracle, "run_seconds", 0.0)
    start = time.process_time()
    if backend == "faces-vec":
        if query == "u_range":
            oracle.u_range(xi, b_half)
        elif query == "b_range":
            oracle.b_range(xi)
        else:
            raise ValueError("polygon has no vectorised form")
    elif query == "u_range":
        for x, b in zip(xi, b_half, strict=True):
            oracle.u_range(x, b)
    elif query == "b_range":
        for x in xi:
            oracle.b_range(x)
    else:
        for x in xi:
            oracle.polygon(x)
    seconds = time.process_time() - start
    return {"n": len(xi), "seconds": seconds, "build": build,
            "lp_count": getattr(oracle, "lp_count", 0) - lp0,
            "run_s": getattr(oracle, "run_seconds", 0.0) - run0}


def highs_floor(scenario, stance, repeats: int = 300) -> float:
    """Seconds of one HiGHS ``run()`` on a live model that is already optimal
    (nothing changed since the last solve): the fixed cost of a warm LP that
    no Python-side saving can remove."""
    from formulations.oracle import make_stance_oracle

    oracle = make_stance_oracle(scenario, stance, "lp-warm")
    lo, hi = stance.valid[0]
    oracle.u_range(0.5 * (lo + hi), 0.0)
    models = list(oracle._models.values())
    if not models:
        return float("nan")
    highs = models[0][0]
    start = time.process_time()
    for _ in range(repeats):
        highs.run()
    return (time.process_time() - start) / repeats


def run(n: int = 1000, scenarios: Sequence[str] | None = None, log=print) -> list[dict]:
    """All measurements as long-format rows."""
    from formulations import builtin_names, load_scenario

    counts = query_counts(n)
    cpu, vers = cpu_model(), versions()
    rows = []

    def add(name, backend, query, n_queries, total_s):
        rows.append({
            "scenario": name, "backend": backend, "query": query, "n_queries": n_queries,
            "total_s": total_s, "per_query_us": 1e6 * total_s / max(n_queries, 1),
            "versions": vers, "cpu": cpu,
        })
        log(f"{name:<26} {backend:<9} {query:<12} {n_queries:>6} "
            f"{1e6 * total_s / max(n_queries, 1):>10.1f} us each")

    for name in scenarios or builtin_names():
        sc = load_scenario(name)
        for backend in BACKENDS:
            builds, lp_n, lp_s = [], 0, 0.0
            for query in QUERIES:
                if backend == "faces-vec" and query == "polygon":
                    continue
                parts = [time_stance(sc, st, backend, query, counts[(backend, query)])
                         for st in sc.stances]
                add(name, backend, query, sum(p["n"] for p in parts),
                    sum(p["seconds"] for p in parts))
                builds += [p["build"] for p in parts]
                lp_n += sum(p["lp_count"] for p in parts)
                lp_s += sum(p["run_s"] for p in parts)
            if backend != "faces-vec":
                # one-time construction per stance (median over the query sweeps)
                add(name, backend, "build", len(sc.stances),
                    len(sc.stances) * float(np.median(builds)))
            if lp_n:
                add(name, backend, "lp_run", lp_n, lp_s)  # HiGHS run() per LP
        floors = [highs_floor(sc, st) for st in sc.stances if st.contacts]
        if floors:
            add(name, "lp-warm", "run_floor", len(floors), float(np.sum(floors)))
    return rows


def _per_query(rows, backend, query, scenario=None) -> float:
    sel = [r for r in rows if r["backend"] == backend and r["query"] == query
           and (scenario is None or r["scenario"] == scenario)]
    if not sel:
        return float("nan")
    return 1e6 * sum(r["total_s"] for r in sel) / sum(r["n_queries"] for r in sel)


def markdown(rows: list[dict], n: int, command: str) -> str:
    """The report: header, per-query times, ratios against the targets."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    lines = [
        "# Oracle backend benchmark",
        "",
        f"- date: {_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- CPU: {rows[0]['cpu']}",
        f"- versions: {rows[0]['versions']}",
        f"- command: `{command}`",
        "",
        f"Sweeps of neighbouring `xi` along each stance's validity window, {n} queries per "
        "stance (fewer for `lp-cold` and the LP/faces polygons: see `n_queries` in the CSV; "
        "all numbers are per query). `u_range` is queried at b = MVC_S(xi)/2. `faces` = one "
        "scalar call per query, `faces-vec` = one vectorised call on the whole sweep. Times "
        "are process CPU times (all backends single-threaded).",
        "",
        "## Time per query (us), all scenarios pooled",
        "",
        "| query | " + " | ".join(BACKENDS) + " |",
        "|---|" + "---:|" * len(BACKENDS),
    ]
    for q in QUERIES:
        vals = [_per_query(rows, b, q) for b in BACKENDS]
        lines.append(f"| {q} | " + " | ".join("-" if np.isnan(v) else f"{v:.1f}" for v in vals)
                     + " |")
    lines += [
        "",
        "## Ratios (pooled; targets: lp-cold/lp-warm >= 20, lp-warm/faces >= 100)",
        "",
        "| query | lp-cold / lp-warm | lp-warm / faces-vec | lp-warm / faces (scalar) |",
        "|---|---:|---:|---:|",
    ]
    for q in QUERIES:
        cold, warm = _per_query(rows, "lp-cold", q), _per_query(rows, "lp-warm", q)
        vec, scal = _per_query(rows, "faces-vec", q), _per_query(rows, "faces", q)
        lines.append(f"| {q} | {cold / warm:.1f} | "
                     + ("-" if np.isnan(vec) else f"{warm / vec:.1f}") + f" | {warm / scal:.1f} |")
    cold_run = _per_query(rows, "lp-cold", "lp_run")
    warm_run = _per_query(rows, "lp-warm", "lp_run")
    floor = _per_query(rows, "lp-warm", "run_floor")
    lines += [
        "",
        "## Diagnostics",
        "",
        f"- time inside HiGHS `run()` per LP: lp-cold {cold_run:.1f} us, lp-warm "
        f"{warm_run:.1f} us (ratio {cold_run / warm_run:.1f}); the rest of an LP query is "
        "Python: building the model (cold), evaluating the path and updating the xi-dependent "
        "coefficients (warm).",
        f"- HiGHS' floor: `run()` on a live model that is already optimal (nothing to do) "
        f"takes {floor:.1f} us. A non-empty `u_range` or `b_range` query solves two LPs, "
        "so even with no Python overhead and no simplex pivot at all, lp-cold / lp-warm "
        "could not exceed about "
        + ", ".join(f"{q} {_per_query(rows, 'lp-cold', q) / (2 * floor):.1f}"
                    for q in ("u_range", "b_range"))
        + " with these lp-cold times; and since lp-cold / faces = (lp-cold / lp-warm) x "
        "(lp-warm / faces), both targets together need faces at "
        + ", ".join(f"{q} <= {_per_query(rows, 'lp-cold', q) / 2000:.2f} us"
                    for q in ("u_range", "b_range"))
        + " per query.",
        "- one-time construction per stance (us, pooled): "
        + ", ".join(f"{b} {_per_query(rows, b, 'build'):.0f}" for b in ("lp-warm", "faces"))
        + " (faces: Minkowski sum and qhull of the contact wrench polytope; excluded from "
        "the per-query times).",
    ]
    lines += [
        "",
        "## Per scenario (us per query)",
        "",
        "| scenario | query | lp-cold | lp-warm | faces | faces-vec | cold/warm | warm/vec |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name in scenarios:
        for q in QUERIES:
            v = {b: _per_query(rows, b, q, name) for b in BACKENDS}
            ratio_vec = "-" if np.isnan(v["faces-vec"]) else f"{v['lp-warm'] / v['faces-vec']:.0f}"
            vec = "-" if np.isnan(v["faces-vec"]) else f"{v['faces-vec']:.1f}"
            lines.append(
                f"| {name} | {q} | {v['lp-cold']:.0f} | {v['lp-warm']:.0f} | {v['faces']:.0f} | "
                f"{vec} | {v['lp-cold'] / v['lp-warm']:.1f} | {ratio_vec} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m comparisons.bench_oracle",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("-n", type=int, default=1000, help="queries per stance sweep")
    parser.add_argument("--scenario", nargs="*", default=None, help="subset of built-ins")
    parser.add_argument("--out", default="results", help="output folder")
    args = parser.parse_args(argv)
    rows = run(args.n, args.scenario)
    import pandas as pd

    out = FilePath(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(out / "bench_oracle.csv", index=False)
    command = "python -m comparisons.bench_oracle" + (
        " " + " ".join(argv) if argv else " " + " ".join(sys.argv[1:]) if sys.argv[1:] else "")
    (out / "bench_oracle.md").write_text(markdown(rows, args.n, command.strip()))
    print((out / "bench_oracle.md").read_text())
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
