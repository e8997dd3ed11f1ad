"""Benchmark: build and solve times of the fixed-schedule formulations vs grid size.

``python -m comparisons.bench_socp [--grids 50 100 ...] [--repeats R] [--out results]``

For each scenario (default: gap_hop with its automaton-derived ``auto``
schedule, and the single-stance arc_single) and each grid size N, runs

* ``socp/cvxpy``  -- CVXPY model + compilation (build), Clarabel (solve),
* ``socp/casadi`` -- sparse layout + CasADi/IPOPT function (build), IPOPT (solve),
* ``toppra``      -- per-gridpoint polygons + toppra instance (build), seidel (solve),

all side by side in one process, the schedule derived once per (scenario, N)
outside the timings. Writes ``results/bench_socp.csv`` (long format: one row per
scenario, method, backend, grid and repeat) and ``results/bench_socp.md`` with
the header (date, CPU, versions), tables and the fitted scaling exponent: the
least-squares slope of ``log(time)`` against ``log(N)`` over ``N >= 200`` (the
small grids are dominated by fixed overheads). Times are wall-clock seconds,
the minimum over repeats in the tables.
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import os
import sys
import time
from collections.abc import Sequence

import numpy as np

from comparisons.environment import cpu_model, package_versions

DEFAULT_GRIDS = (50, 100, 200, 500, 1000, 2000)
DEFAULT_SCENARIOS = ("gap_hop", "arc_single")
METHODS = (("socp", "cvxpy"), ("socp", "casadi"), ("toppra", "seidel"))
FIT_FROM = 200  # smallest N in the scaling fit


def versions() -> dict[str, str]:
    return package_versions(("numpy", "cvxpy", "clarabel", "casadi", "toppra"))


def run(grids: Sequence[int] = DEFAULT_GRIDS, scenarios: Sequence[str] = DEFAULT_SCENARIOS,
        repeats: int = 1, log=print) -> list[dict]:
    """All measurements as a list of row dicts (a failed run is a row with its status)."""
    from automaton import plan_automaton
    from formulations import load_scenario
    from formulations.discretize import uniform_grid
    from formulations.schedules import make_schedule
    from formulations.socp import solve_socp
    from formulations.toppra_adapter import solve_toppra

    # Warm-up: first imports and JIT-like caches (CVXPY, CasADi plugins) outside the timings.
    warm = load_scenario("double_integrator")
    for backend in ("cvxpy", "casadi"):
        solve_socp(warm, "auto", 20, backend)
    solve_toppra(warm, "auto", 20)
    rows = []
    for name in sorted(scenarios):
        sc = load_scenario(name)
        auto = plan_automaton(sc) if len(sc.stances) > 1 else None
        for n in grids:
            grid = uniform_grid(sc, n)
            sched = make_schedule(sc, "auto", grid, plan=auto)
            for method, backend in METHODS:
                for rep in range(repeats):
                    t0 = time.perf_counter()
                    if method == "socp":
                        plan = solve_socp(sc, sched, grid, backend)
                    else:
                        plan = solve_toppra(sc, sched, grid)
                    wall = time.perf_counter() - t0
                    rows.append({
                        "scenario": name, "method": method, "backend": backend, "grid": n,
                        "repeat": rep, "status": plan.status.value,
                        "solver_status": plan.extras.get("solver_status", ""),
                        "duration": plan.duration if plan.duration is not None else "",
                        "build_time": plan.build_time, "solve_time": plan.solve_time,
                        "wall_time": wall, "iterations": plan.extras.get("iterations", ""),
                        "tolerance": plan.extras.get("tolerance", ""),
                    })
                    log(f"{name:<12} {method}/{backend:<7} N={n:<5} {plan.status.value:<12} "
                        f"T={plan.duration if plan.duration is not None else float('nan'):.6f} "
                        f"build {plan.build_time:8.4f} s  solve {plan.solve_time:8.4f} s")
    return rows


def scaling_exponent(grids: np.ndarray, times: np.ndarray) -> float:
    """Least-squares slope of ``log t`` vs ``log N`` (``t ~ N^p``) over ``N >= FIT_FROM``."""
    keep = (grids >= FIT_FROM) & (times > 0)
    if keep.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(grids[keep]), np.log(times[keep]), 1)[0])


def _best(rows, scenario, method, backend, n, key):
    """Minimum over repeats (failed runs included: their time was spent too)."""
    vals = [r[key] for r in rows if (r["scenario"], r["method"], r["backend"], r["grid"])
            == (scenario, method, backend, n)]
    return min(vals) if vals else float("nan")


def markdown(rows: list[dict], grids: Sequence[int], repeats: int, command: str) -> str:
    vers = versions()
    lines = [
        "# Fixed-schedule formulations: build and solve time vs grid size",
        "",
        f"- date: {dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- CPU: {cpu_model()} ({os.cpu_count()} logical cores)",
        "- versions: " + ", ".join(f"{k} {v}" for k, v in vers.items()),
        f"- command: `{command}`",
        f"- settings: schedule `auto` (gap_hop: from the automaton, chatter alternated), "
        f"uniform grids, {repeats} repeat(s), minimum over repeats; solver tolerances as in "
        "formulations/socp.py (Clarabel 1e-9, re-solved at 1e-8 / 1e-7 on AlmostSolved; "
        "IPOPT 1e-10); wall-clock seconds.",
        f"- scaling exponent p: least-squares slope of log(time) vs log(N) over N >= {FIT_FROM}.",
        "",
    ]
    for scenario in sorted({r["scenario"] for r in rows}):
        lines += [f"## {scenario}", "",
                  "| method | N | status | solver status | duration (s) | build (s) | solve (s) "
                  "| total (s) |",
                  "|---|---:|---|---|---:|---:|---:|---:|"]
        for method, backend in METHODS:
            for n in grids:
                sel = [r for r in rows if (r["scenario"], r["method"], r["backend"], r["grid"])
                       == (scenario, method, backend, n)]
                if not sel:
                    continue
                status = sel[0]["status"]
                dur = sel[0]["duration"]
                b = _best(rows, scenario, method, backend, n, "build_time")
                s = _best(rows, scenario, method, backend, n, "solve_time")
                w = _best(rows, scenario, method, backend, n, "wall_time")
                dur_s = f"{dur:.6f}" if dur != "" else "-"
                solver = sel[0]["solver_status"]
                if sel[0]["tolerance"] != "":
                    solver += f" ({sel[0]['tolerance']:.0e})"
                lines.append(f"| {method}/{backend} | {n} | {status} | {solver} | {dur_s} | "
                             f"{b:.4f} | "
                             f"{s:.4f} | {w:.4f} |")
        lines += ["", "| method | p (build) | p (solve) | p (total) |", "|---|---:|---:|---:|"]
        for method, backend in METHODS:
            g = np.array(grids, float)
            p = [scaling_exponent(g, np.array([_best(rows, scenario, method, backend, n, key)
                                               for n in grids]))
                 for key in ("build_time", "solve_time", "wall_time")]
            lines.append(f"| {method}/{backend} | {p[0]:.2f} | {p[1]:.2f} | {p[2]:.2f} |")
        lines.append("")
    lines += [
        "## Notes",
        "",
        "- cvxpy build = model construction + `get_problem_data` (canonicalisation to conic "
        "form); solve = Clarabel only. casadi build = sparse layout + `nlpsol` (SX expansion); "
        "solve = IPOPT. toppra build = polygons from the faces oracle + instance; solve = "
        "`compute_parameterization` (seidel LPs, pure sweeps).",
        "- total = wall-clock of the whole call: build + solve + schedule validation, the "
        "empty-polygon presolve and the Plan assembly.",
        "- Durations differ between the SOCP and toppra by the gridpoint-vs-midpoint "
        "discretisation difference, O(dxi).",
        "- Timings share the machine with whatever else runs; ratios within one run are "
        "meaningful, absolute numbers less so.",
        "",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m comparisons.bench_socp",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--grids", type=int, nargs="+", default=list(DEFAULT_GRIDS))
    parser.add_argument("--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS))
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--out", default="results")
    args = parser.parse_args(argv)
    rows = run(args.grids, args.scenarios, args.repeats)
    os.makedirs(args.out, exist_ok=True)
    vers = versions()
    with open(os.path.join(args.out, "bench_socp.csv"), "w", newline="", encoding="utf-8") as fh:
        fields = list(rows[0]) + [f"v_{k}" for k in vers]
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        for r in rows:
            writer.writerow({**r, **{f"v_{k}": v for k, v in vers.items()}})
    command = "python -m comparisons.bench_socp " + " ".join(argv if argv is not None
                                                              else sys.argv[1:])
    with open(os.path.join(args.out, "bench_socp.md"), "w", encoding="utf-8") as fh:
        fh.write(markdown(rows, args.grids, args.repeats, command.strip()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
