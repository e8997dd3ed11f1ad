"""Path optimisation on every planar built-in: ``python -m comparisons.bench_optimize``.

Runs :func:`comparisons.optimize.optimize_path` (the command ``mctopp optimize``)
with its defaults, free ends and fixed ends, on each 2-D built-in scenario and
records the automaton's duration before and after, whether the optimised plan
passes ``Plan.check()``, the iterations, accepted steps, schedule changes, the
largest control-point shift and the wall time. Writes
``results/path_optimization.csv`` (one row per scenario and end condition) and
``results/path_optimization.md`` (date, CPU, versions, command).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import sys
import time
from collections.abc import Sequence
from pathlib import Path as FilePath

from comparisons.environment import cpu_model, format_versions, package_versions


def run(scenarios: Sequence[str] | None = None, iterations: int = 20) -> list[dict]:
    """One row per (scenario, end condition): the optimiser's report and its time."""
    from comparisons.optimize import optimize_path
    from formulations.scenario_io import builtin_names, load_scenario

    names = list(scenarios) if scenarios else [n for n in builtin_names()
                                               if load_scenario(n).dim == 2]
    rows = []
    for name in names:
        for fix_ends in (False, True):
            sc = load_scenario(name)
            t0 = time.perf_counter()
            result = optimize_path(sc, iterations=iterations, fix_ends=fix_ends)
            wall = time.perf_counter() - t0
            rep = result.report()
            rows.append({"scenario": name, "fix_ends": fix_ends,
                         "duration_before": rep["duration_before"],
                         "duration_after": rep["duration_after"],
                         "check_after": rep["check_after"],
                         "iterations": rep["iterations"],
                         "accepted_steps": rep["accepted_steps"],
                         "schedule_changes": rep["schedule_changes"],
                         "max_point_shift": rep["max_point_shift"],
                         "stop_reason": rep["stop_reason"], "wall_s": wall})
            print(f"{name:26s} fix_ends={fix_ends!s:5s} T {rep['duration_before']:.6f} -> "
                  f"{rep['duration_after']:.6f} s  check {rep['check_after']}  "
                  f"{wall:.1f} s", file=sys.stderr)
    return rows


def markdown(rows: list[dict], command: str) -> str:
    versions = format_versions(package_versions(("numpy", "scipy", "cvxpy", "clarabel",
                                                 "numba")))
    out = ["# Path optimisation (mctopp optimize) on the planar built-ins", "",
           f"- date: {_dt.datetime.now(_dt.UTC):%Y-%m-%d %H:%M} UTC",
           f"- CPU: {cpu_model()}", f"- versions: {versions}", f"- command: `{command}`",
           "- settings: the command's defaults (20 iterations, max shift 0.05 m per "
           "control point, SOCP grid 200, schedule re-derived every 3 accepted steps); "
           "T by the automaton, before and after; `check`: the optimised plan passes "
           "`Plan.check()`", "",
           "| scenario | ends | T before (s) | T after (s) | change | check | iterations "
           "| accepted | schedule changes | max shift (m) | wall (s) |",
           "|---|---|---:|---:|---:|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        before, after = r["duration_before"], r["duration_after"]
        change = f"{100 * (after - before) / before:+.2f}%" if before and after else ""
        out.append(f"| {r['scenario']} | {'fixed' if r['fix_ends'] else 'free'} "
                   f"| {before:.6f} | {after:.6f} | {change} | {r['check_after']} "
                   f"| {r['iterations']} | {r['accepted_steps']} | {r['schedule_changes']} "
                   f"| {r['max_point_shift']:.4f} | {r['wall_s']:.1f} |")
    return "\n".join(out) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", help="built-in names (default: all planar)")
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--out", default="results")
    args = parser.parse_args(argv)
    import pandas as pd

    rows = run(args.scenarios, args.iterations)
    out = FilePath(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(out / "path_optimization.csv", index=False)
    command = "python -m comparisons.bench_optimize" + (
        " " + " ".join(argv) if argv else "")
    (out / "path_optimization.md").write_text(markdown(rows, command), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
