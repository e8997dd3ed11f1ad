"""The comparison harness behind ``mctopp compare`` (docs/design.md, "Comparison harness").

On every scenario it runs each planning method on a sequence of grids, then
checks the bound chain of the continuous problem

    T_relax  <=  T_automaton  <=  T_MI(switching cost >= 0)  <=  T_SOCP(sigma),
                                                                  T_toppra(sigma), T_copp(sigma)

and the pointwise speed bound ``s_automaton(xi) >= s_other(xi)``.

The harness is split by its parts: :mod:`comparisons.runs` (run specifications
and sweep settings), :mod:`comparisons.runner` (executing runs, isolated),
:mod:`comparisons.analysis` (tolerances and bound checks, with their reasons),
:mod:`comparisons.report` (CSV and Markdown); this module holds the sweep
(:func:`compare`) and the command's entry point (:func:`main`), and re-exports
the names other code uses.

Every run is isolated (a failing, crashing or hanging method becomes a
``solver_error`` or ``time_limit`` row and the sweep goes on): see
:mod:`comparisons.runner`.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import defaultdict
from pathlib import Path as FilePath
from typing import Any

# Re-exported: the names other modules and the tests import from comparisons.harness.
from comparisons.analysis import (
    EXACT_MI,
    MI_REL_TOL,
    P_FORMAL,
    P_MIN,
    SOLVER_REL_TOL,
    SPEED_B_TOL,
    analyse,
)
from comparisons.report import (
    CSV_COLUMNS,
    SGM_TIME_SHIFT,
    harness_versions,
    shifted_geometric_mean,
    write_csv,
    write_markdown,
)
from comparisons.runner import _load, execute, run_all
from comparisons.runs import (
    METHOD_ORDER,
    Check,
    RunResult,
    RunSpec,
    Settings,
    _covers_path,
    full_settings,
    gate_settings,
    plan_runs,
    quick_settings,
    random_settings,
)


def settings_for(args: argparse.Namespace, random: bool = False) -> Settings:
    if random:
        return random_settings(args.grid)
    return quick_settings(args.grid) if args.quick else full_settings(args.grid)


def compare(sources: list[str | dict], settings: Settings, jobs: int = 1,
            progress: bool = True, *, dask: Any = None,
            isolate: bool = True) -> tuple[list[RunResult], list[Check], float]:
    """Plan, execute and analyse every run; returns results, checks and wall time.

    ``sources``: built-in names, TOML file paths (sent to the workers as their
    contents) or scenario dicts; ``dask`` and ``isolate`` as in :func:`run_all`.
    """
    from comparisons.execution import portable_source

    start = time.perf_counter()
    tasks: list[tuple[str | dict, RunSpec]] = []
    caps: dict[str, float] = {}
    for source in sources:
        scenario = _load(source)
        caps[scenario.name] = scenario.b_cap
        portable = portable_source(source)
        tasks += [(portable, spec) for spec in plan_runs(scenario, settings)]
    results = run_all(tasks, jobs=jobs, progress=progress, timeout=settings.run_timeout,
                      dask=dask, isolate=isolate)
    checks: list[Check] = []
    by_scen: dict[str, list[RunResult]] = defaultdict(list)
    for r in results:
        by_scen[r.scenario].append(r)
    for scen in sorted(by_scen):
        checks += analyse(by_scen[scen], caps.get(scen, 1.0))
    return results, checks, time.perf_counter() - start


def main(args: argparse.Namespace) -> int:
    """``mctopp compare``: writes ``OUT/comparison.{csv,md}`` (``comparison_random`` for
    ``--random``). Returns 0 when no bound check fails (unverified ones, whose partner
    run failed, are reported but not counted), 1 otherwise."""
    from formulations.scenario_io import builtin_names

    from .execution import dask_client
    from .random_terrain import corpus_dicts

    out = FilePath(args.out)
    out.mkdir(parents=True, exist_ok=True)
    versions = harness_versions()
    jobs = max(1, int(getattr(args, "jobs", 1) or 1))
    command = "mctopp compare " + " ".join(_argv_of(args))
    runs_wanted = []
    if args.scenarios or not args.random:
        runs_wanted.append(("comparison", list(args.scenarios or builtin_names()), False))
    if args.random:
        runs_wanted.append(("comparison_random",
                            corpus_dicts(int(args.random), int(args.seed),
                                         corpus=getattr(args, "corpus", "terrain")), True))
    dask = getattr(args, "dask", None)
    if dask:  # one Dask client (and LocalCluster) for every sweep of this command
        with dask_client(dask, jobs) as client:
            return _sweeps(args, out, versions, jobs, command, runs_wanted, client)
    return _sweeps(args, out, versions, jobs, command, runs_wanted, None)


def _sweeps(args: argparse.Namespace, out: FilePath, versions: dict[str, str], jobs: int,
            command: str, runs_wanted: list, client: Any) -> int:
    status = 0
    for stem, sources, is_random in runs_wanted:
        settings = settings_for(args, random=is_random)
        results, checks, elapsed = compare(sources, settings, jobs=jobs, dask=client)
        extra = []
        if is_random:
            extra.append(f"Random scenarios: {args.random} drawn with seed {args.seed} "
                         f"(corpus {getattr(args, 'corpus', 'terrain')}, "
                         "comparisons/random_terrain.py); per-scenario tables are omitted "
                         "above 30 scenarios (see the CSV).")
            extra += _random_summary(results)
        write_csv(out / f"{stem}.csv", results, versions)
        write_markdown(out / f"{stem}.md", results, checks, settings, versions, elapsed,
                       command, jobs, extra)
        failed = [c for c in checks if c.holds is False]
        unverified = sum(c.holds is None for c in checks)
        print(f"mctopp compare: {len(results)} runs on {len({r.scenario for r in results})} "
              f"scenarios in {elapsed:.1f} s; {len(checks)} bound checks, {len(failed)} fail, "
              f"{unverified} unverified; "
              f"wrote {out / stem}.csv and .md", file=sys.stderr)
        for c in failed[:10]:
            print(f"  FAIL {c.scenario}: {c.name} {c.lhs} vs {c.rhs} (N={c.grid}) {c.message}",
                  file=sys.stderr)
        if failed:
            status = 1
    return status


def _random_summary(results: list[RunResult]) -> list[str]:
    verdict: dict[str, str] = {}
    for r in results:
        if r.spec.method == "automaton" and r.spec.backend == "faces":
            verdict[r.scenario] = r.status
    counts: dict[str, int] = defaultdict(int)
    for v in verdict.values():
        counts[v] += 1
    return ["Automaton verdicts on the random scenarios: "
            + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) + "."]


def _argv_of(args: argparse.Namespace) -> list[str]:
    parts = list(args.scenarios or [])
    if args.grid:
        parts += ["--grid", *map(str, args.grid)]
    if args.quick:
        parts.append("--quick")
    if getattr(args, "jobs", 1) and args.jobs > 1:
        parts += ["--jobs", str(args.jobs)]
    if args.random:
        parts += ["--random", str(args.random), "--seed", str(args.seed),
                  "--corpus", getattr(args, "corpus", "terrain")]
    dask = getattr(args, "dask", None)
    if dask:
        parts += ["--dask"] + ([] if dask is True else [str(dask)])
    return parts


__all__ = [
    "CSV_COLUMNS", "EXACT_MI", "METHOD_ORDER", "MI_REL_TOL", "P_FORMAL", "P_MIN",
    "SGM_TIME_SHIFT", "SOLVER_REL_TOL", "SPEED_B_TOL", "Check", "RunResult", "RunSpec",
    "Settings", "_covers_path", "_load", "analyse", "compare", "execute", "full_settings",
    "gate_settings", "harness_versions", "main", "plan_runs", "quick_settings",
    "random_settings", "run_all", "settings_for", "shifted_geometric_mean", "write_csv",
    "write_markdown",
]
