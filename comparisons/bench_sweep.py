"""Benchmark: one 200-run sweep on every executor of the harness, and the scheduler's rate.

``python -m comparisons.bench_sweep [--scenarios 100] [--seed 0] [--grid 50] [--out results]``

The sweep: ``--scenarios`` seeded random scenarios (comparisons/random_scenarios.py),
each with two runs, the automaton (faces oracle) and the relaxation at N = ``--grid``,
i.e. 200 runs of tens of milliseconds. It is executed, through
:func:`comparisons.harness.run_all`, by

* ``in-process``    one run after another in this process (``isolate=False``, no isolation),
* ``local-1``       one isolated worker process (``--jobs 1``),
* ``local-2``       two isolated worker processes (``--jobs 2``),
* ``dask-1``        a LocalCluster of one one-thread worker (``--dask --jobs 1``),
* ``dask-2``        a LocalCluster of two (``--dask --jobs 2``),

each from cold workers (their interpreter start-up and imports count; the in-process
run is warmed up first, so it is the floor). The LocalCluster's start-up is timed
apart. Per configuration: wall time, runs per second and the overhead per run,
``(k * wall - sum of the runs' own wall times) / runs`` with ``k`` workers: the time
a worker slot spends on anything but executing a run (start-up, imports, messages,
scheduling, idling at the end). Every configuration's statuses and durations are
compared with the in-process ones (they must be the same).

The scheduler's rate at zero task size: ``--trivial`` Dask tasks that return at once
(one ``client.map``), and the same number of trivial *runs* (``fault:raise``: the
worker loads the scenario and the method raises, so a row comes back with no planning)
through the local and the Dask executors. Writes ``results/bench_sweep.csv`` and
``results/bench_sweep.md`` (date, CPU, versions, tables, the cluster estimate).
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

from comparisons.environment import cpu_model, package_versions

CONFIGS = (("in-process", None, 1), ("local-1", "local", 1), ("local-2", "local", 2),
           ("dask-1", "dask", 1), ("dask-2", "dask", 2))


def versions() -> dict[str, str]:
    return package_versions(("numpy", "highspy", "dask", "distributed", "tornado",
                             "cloudpickle"))


def sweep_tasks(scenarios: int, seed: int, grid: int) -> list[tuple[dict, Any]]:
    from comparisons.harness import RunSpec
    from comparisons.random_scenarios import random_scenario_dicts

    tasks = []
    for source in random_scenario_dicts(scenarios, seed):
        tasks += [(source, RunSpec("automaton", backend="faces")),
                  (source, RunSpec("relaxation", grid=grid))]
    return tasks


def _noop(i: int) -> int:
    """The trivial Dask task (importable on the workers from the installed package)."""
    return i


def _summary(results) -> tuple[tuple, ...]:
    return tuple((r.status, r.duration) for r in results)


def run(scenarios: int = 100, seed: int = 0, grid: int = 50, trivial: int = 1000,
        log=print) -> tuple[list[dict], list[dict]]:
    """Rows of the sweep table and of the trivial-task table."""
    from comparisons.execution import dask_client
    from comparisons.harness import RunSpec, execute, run_all

    tasks = sweep_tasks(scenarios, seed, grid)
    for source, spec in tasks[:2]:  # imports of the in-process floor, outside its timing
        execute(source, spec)
    sweep_rows, reference = [], None
    for name, kind, workers in CONFIGS:
        startup = 0.0
        if kind == "dask":
            t0 = time.perf_counter()
            with dask_client(True, workers) as client:
                startup = time.perf_counter() - t0
                t0 = time.perf_counter()
                results = run_all(tasks, progress=False, dask=client)
                wall = time.perf_counter() - t0
        else:
            t0 = time.perf_counter()
            results = run_all(tasks, jobs=workers, progress=False, isolate=kind is not None)
            wall = time.perf_counter() - t0
        if reference is None:
            reference = _summary(results)
        inside = sum(r.wall_time for r in results)
        row = {
            "config": name, "workers": workers, "runs": len(results), "wall_s": wall,
            "startup_s": startup, "runs_sum_s": inside, "runs_per_s": len(results) / wall,
            "overhead_per_run_ms": 1e3 * (workers * wall - inside) / len(results),
            "success": sum(r.status == "success" for r in results),
            "infeasible": sum(r.status == "infeasible" for r in results),
            "other": sum(r.status not in ("success", "infeasible") for r in results),
            "same_as_in_process": _summary(results) == reference,
        }
        sweep_rows.append(row)
        log(f"{name:<10} {wall:7.2f} s wall ({startup:.2f} s start-up), "
            f"{row['overhead_per_run_ms']:.1f} ms overhead/run, same {row['same_as_in_process']}")

    trivial_rows = []
    runs = [("double_integrator", RunSpec("fault:raise"))] * trivial
    t0 = time.perf_counter()
    run_all(runs[:1], jobs=1, progress=False)  # start, one trivial run, stop
    wall = time.perf_counter() - t0
    trivial_rows.append({"what": "one worker's life: start, one trivial run, stop",
                         "executor": "local", "workers": 1, "tasks": 1, "wall_s": wall,
                         "tasks_per_s": 1 / wall})
    for workers in (1, 2):
        with dask_client(True, workers) as client:
            client.gather(client.map(_noop, range(50), pure=False))  # warm the workers
            t0 = time.perf_counter()
            client.gather(client.map(_noop, range(trivial), pure=False))
            wall = time.perf_counter() - t0
            trivial_rows.append({"what": "dask task (returns at once)", "executor": "dask",
                                 "workers": workers, "tasks": trivial, "wall_s": wall,
                                 "tasks_per_s": trivial / wall})
            run_all(runs[:50], progress=False, dask=client)  # start the isolation workers
            t0 = time.perf_counter()
            run_all(runs, progress=False, dask=client)
            wall = time.perf_counter() - t0
            trivial_rows.append({"what": "trivial run (fault:raise)", "executor": "dask",
                                 "workers": workers, "tasks": trivial, "wall_s": wall,
                                 "tasks_per_s": trivial / wall})
        t0 = time.perf_counter()
        run_all(runs, jobs=workers, progress=False)
        wall = time.perf_counter() - t0
        trivial_rows.append({"what": "trivial run (fault:raise), cold workers",
                             "executor": "local", "workers": workers, "tasks": trivial,
                             "wall_s": wall, "tasks_per_s": trivial / wall})
    for r in trivial_rows:
        log(f"{r['what']:<40} {r['executor']:<5} x{r['workers']}: {r['tasks_per_s']:.0f} /s")
    return sweep_rows, trivial_rows


def markdown(sweep: list[dict], trivial: list[dict], args: argparse.Namespace,
             command: str, total: float, load: tuple[float, float]) -> str:
    vers = versions()
    by = {r["config"]: r for r in sweep}
    run_mean = by["in-process"]["runs_sum_s"] / by["in-process"]["runs"]
    rate = {(r["what"], r["executor"], r["workers"]): r["tasks_per_s"] for r in trivial}
    bare = max(v for (w, e, _), v in rate.items() if w.startswith("dask task"))
    lines = [
        "# Sweeps on every executor: local worker processes and Dask",
        "",
        f"- date: {dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- CPU: {cpu_model()} ({os.cpu_count()} logical cores, shared with other work)",
        "- versions: " + ", ".join(f"{k} {v}" for k, v in vers.items()),
        f"- command: `{command}` ({total:.0f} s in all)",
        f"- load average (1 min) of the machine: {load[0]:.1f} before, {load[1]:.1f} after "
        f"(on {os.cpu_count()} cores: above that, other work competes with the workers and "
        "two workers cannot run twice as fast as one)",
        f"- sweep: {args.scenarios} random scenarios (seed {args.seed}) x (automaton/faces, "
        f"relaxation N = {args.grid}) = {by['in-process']['runs']} runs; mean run "
        f"{1e3 * run_mean:.1f} ms in-process",
        "- Dask: LocalCluster of one-thread worker processes, allowed-failures 0, "
        "worker-saturation 1.0 (comparisons/execution.py); each Dask task runs its run in "
        "the Dask worker's isolated worker process.",
        "",
        "## The 200-run sweep",
        "",
        "Wall time of `run_all` from cold workers (the LocalCluster's start-up apart); "
        "overhead per run = (workers x wall - sum of the runs' own wall times) / runs.",
        "",
        "| executor | workers | wall (s) | start-up (s) | runs/s | overhead/run (ms) | "
        "speed-up vs in-process | success | infeasible | other | rows as in-process |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    base = by["in-process"]["wall_s"]
    for r in sweep:
        lines.append(
            f"| {r['config']} | {r['workers']} | {r['wall_s']:.2f} | {r['startup_s']:.2f} | "
            f"{r['runs_per_s']:.1f} | {r['overhead_per_run_ms']:.1f} | "
            f"{base / r['wall_s']:.2f} | {r['success']} | {r['infeasible']} | {r['other']} | "
            f"{'same' if r['same_as_in_process'] else 'DIFFERENT'} |")
    lines += [
        "",
        "## Rate at zero task size",
        "",
        "| what | executor | workers | tasks | wall (s) | tasks/s |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for r in trivial:
        if r["tasks"] == 1:
            continue  # the worker's life: in the reading below
        lines.append(f"| {r['what']} | {r['executor']} | {r['workers']} | {r['tasks']} | "
                     f"{r['wall_s']:.2f} | {r['tasks_per_s']:.0f} |")
    d1 = by["dask-1"]["overhead_per_run_ms"] - by["local-1"]["overhead_per_run_ms"]
    per_run_dask = 1e3 / rate[("trivial run (fault:raise)", "dask", 1)]
    life = next(r["wall_s"] for r in trivial if r["what"].startswith("one worker's life"))
    full_run = 6 * 60 * 2 / 500  # s: a full comparison, ~500 runs in ~6 min on 2 cores
    lines += [
        "",
        "## Reading and the estimate for a cluster",
        "",
        f"- Isolation costs a worker start-up per worker ({life:.2f} s for a fresh "
        "interpreter, the harness' imports and one trivial run; the planners' own imports "
        "come on top at their first run) and one message round trip per run: local-1's "
        f"overhead is {by['local-1']['overhead_per_run_ms']:.1f} ms per run over the "
        f"in-process floor's {by['in-process']['overhead_per_run_ms']:.1f} ms, start-up "
        "included.",
        f"- Dask adds the scheduler: dask-1 vs local-1 is {d1:+.1f} ms per run; a trivial "
        f"run through one Dask worker takes {per_run_dask:.1f} ms end to end (scheduler "
        "round trip, the task's pickled scenario, the isolated worker's message and "
        "scenario parse). With worker-saturation 1.0 a worker waits one scheduler round trip "
        "between runs (the price of charging a dead worker to exactly one run).",
        f"- The scheduler (here in the client process, sharing the 2 cores with the workers) "
        f"sustains about {bare:.0f} trivial tasks/s. A cluster of W workers running runs of "
        "mean length t asks it for W / t runs per second, so it keeps them busy while W / t "
        "stays below that rate: at this sweep's "
        f"t = {1e3 * run_mean:.0f} ms, W ~ {bare * run_mean:.0f} workers; at a full "
        f"comparison's ~{full_run:.1f} s per run (about 500 runs in ~6 min on 2 cores) "
        f"W ~ {bare * full_run:.0f}, and more for an MI-heavy fuzz. Below that, a sweep on "
        "W workers takes about (sum of run times) / W plus one worker start-up and the "
        "longest single run (MI runs go up to their 60 s limit), i.e. it scales with W "
        "until the number of runs per worker gets small.",
        "- A dedicated scheduler process on its own core should do better than this one "
        "sharing 2 cores with its workers; distributed's documentation quotes about 1 ms of "
        "overhead per task. Across a network each run also pays the latency of its round "
        "trips (scenario out, row back: a few kB each).",
        "- Timings share the machine with other work; ratios within one run are meaningful, "
        "absolute numbers less so.",
        "",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m comparisons.bench_sweep",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--grid", type=int, default=50)
    parser.add_argument("--trivial", type=int, default=1000)
    parser.add_argument("--out", default="results")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    load_before = os.getloadavg()[0]
    sweep, trivial = run(args.scenarios, args.seed, args.grid, args.trivial)
    total = time.perf_counter() - t0
    load = (load_before, os.getloadavg()[0])
    os.makedirs(args.out, exist_ok=True)
    vers = versions()
    with open(os.path.join(args.out, "bench_sweep.csv"), "w", newline="",
              encoding="utf-8") as fh:
        fields = ["table", "config", "what", "executor", "workers", "runs", "tasks", "wall_s",
                  "startup_s", "runs_sum_s", "runs_per_s", "tasks_per_s",
                  "overhead_per_run_ms", "success", "infeasible", "other",
                  "same_as_in_process"] + [f"v_{k}" for k in vers]
        writer = csv.DictWriter(fh, fieldnames=fields, restval="")
        writer.writeheader()
        for table, rows in (("sweep", sweep), ("trivial", trivial)):
            for r in rows:
                writer.writerow({"table": table, **r, **{f"v_{k}": v for k, v in vers.items()}})
    command = "python -m comparisons.bench_sweep " + " ".join(
        argv if argv is not None else sys.argv[1:])
    with open(os.path.join(args.out, "bench_sweep.md"), "w", encoding="utf-8") as fh:
        fh.write(markdown(sweep, trivial, args, command.strip(), total, load))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
