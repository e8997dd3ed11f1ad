"""Benchmark of the mixed-integer stance selection (``python -m comparisons.bench_mi``).

Writes ``results/bench_mi.csv`` (long format, one row per run) and
``results/bench_mi.md``. Three parts, all on the ``complex`` built-in:

1. **Sweep**: solve time and node count vs grid size N (25 ... 400) for every
   MI solver, without and with a switching cost. Each run has a time limit;
   once a solver hits it, its larger grids are recorded as ``skipped``.
2. **Time to a certified 1% gap** at N = 200: SCIP on the default (hull)
   MISOCP with ``limits/gap = 0.01`` against the alternatives (SCIP on the
   scaled-force form, relax-round, and the HiGHS surrogate, whose answer is
   certified only by the relaxation bound computed next to it).
3. **Relaxation gap** vs N: ``(T_MI - T_relax) / T_MI`` with the best
   certified MI value of the sweep.

Options: ``--quick`` (N up to 100, short limits) for a smoke run,
``--limit S`` the per-run time limit (default 60 s).
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import multiprocessing as mp
import platform
import time
import warnings
from pathlib import Path

from comparisons.environment import cpu_model, package_versions
from formulations.mixed_integer import SOLVERS, available_solvers, solve_mi, solve_relaxation
from formulations.scenario_io import load_scenario

GRIDS = (25, 50, 100, 200, 400)
SWITCH_COSTS = (0.0, 0.02)
SCENARIO = "complex"
TARGET_GAP = 0.01
# Bonmin checks its time limit only between B&B nodes: on complex at N = 100 a
# 60 s limit returned after 231 s (measured), so its sweep stops at N = 50.
MAX_GRID = {"bonmin": 50}
REPEATS = 3  # runs per cell of the target comparison (median wall time reported)
FIELDS = ["part", "scenario", "solver", "formulation", "grid", "switch_cost", "gap_target",
          "status", "duration", "objective", "lower_bound", "gap", "nodes", "n_switches",
          "build_time", "solve_time", "wall_time", "solver_status"]


def _versions() -> dict[str, str]:
    out = package_versions(("numpy", "scipy", "cvxpy", "clarabel", "pyscipopt", "highspy",
                            "casadi"))
    try:
        import pyscipopt

        out["SCIP"] = str(pyscipopt.Model().version())
    except ImportError:
        out["SCIP"] = "missing"
    return out


def _row(part: str, scenario: str, solver: str, formulation: str, grid: int, switch_cost: float,
         gap_target: float | None, plan=None, wall: float = 0.0, status: str | None = None,
         note: str = "") -> dict:
    row = dict.fromkeys(FIELDS, "")
    row.update(part=part, scenario=scenario, solver=solver, formulation=formulation, grid=grid,
               switch_cost=switch_cost, gap_target="" if gap_target is None else gap_target)
    if plan is None:
        row.update(status=status or "skipped", solver_status=note)
        return row
    if isinstance(plan, _CellFailed):
        row.update(status=plan.status_text, solver_status=plan.note, wall_time=f"{wall:.4f}")
        return row
    ex = plan.extras
    row.update(status=plan.status.value, duration=_fmt(plan.duration),
               objective=_fmt(ex.get("objective")), lower_bound=_fmt(ex.get("lower_bound")),
               gap=_fmt(ex.get("gap")), nodes="" if ex.get("nodes") is None else ex["nodes"],
               n_switches=ex.get("n_switches", ""), build_time=f"{plan.build_time:.4f}",
               solve_time=f"{plan.solve_time:.4f}", wall_time=f"{wall:.4f}",
               solver_status=str(ex.get("solver_status", ""))[:60])
    return row


def _fmt(value) -> str:
    return "" if value is None else f"{float(value):.9g}"


class _CellFailed:
    """Stand-in for a plan when the child process died or had to be killed."""

    def __init__(self, status: str, note: str):
        self.status_text = status
        self.note = note


def _child(conn, fn, kwargs) -> None:
    warnings.simplefilter("ignore")
    try:
        # Warm-up on a tiny grid (imports, solver libraries, CVXPY caches) so the
        # timed run measures solving, not first-call overhead -- equally for all.
        kwargs = dict(kwargs, scenario=load_scenario(kwargs["scenario"]))
        small = dict(kwargs, grid=8)
        small.pop("time_limit", None)
        fn(**small)
        t0 = time.perf_counter()
        plan = fn(**kwargs)
        wall = time.perf_counter() - t0
        plan.scenario = None  # the scenario need not travel back
        conn.send((plan, wall))
    except Exception as exc:  # reported as a row, never an aborted benchmark
        conn.send((_CellFailed("error", f"{type(exc).__name__}: {exc}"[:60]), 0.0))
    finally:
        conn.close()


def _isolated(fn, hard_limit: float, **kwargs):
    """Run one cell in a fresh (spawned) process with a hard wall-clock limit.

    Isolation because (a) Bonmin overruns its own time limit (it is checked
    between nodes only) and (b) a native crash (SCIP aborts with heap
    corruption on complex at N = 400 with a switching cost, reproducibly)
    must cost one row, not the benchmark. Spawned, not forked: a child forked
    after HiGHS has started its thread pool deadlocks.
    """
    ctx = mp.get_context("spawn")
    kwargs = dict(kwargs, scenario=kwargs["scenario"].name)  # a built-in: reload in the child
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, fn, kwargs))
    proc.start()
    child.close()
    if parent.poll(hard_limit):
        try:
            plan, wall = parent.recv()
        except EOFError:
            plan, wall = _CellFailed("crashed", f"exit code {proc.exitcode}"), 0.0
    else:
        proc.kill()
        plan, wall = _CellFailed("killed", f"no answer within {hard_limit:g} s"), hard_limit
    proc.join(5)
    if proc.is_alive():
        proc.kill()
    return plan, wall


def _timed_mi(scenario, hard_limit: float, **kw):
    return _isolated(solve_mi, hard_limit, scenario=scenario, **kw)


def sweep(scenario, grids, limit: float, rows: list) -> None:
    """Part 1: each solver over N, with and without switching cost."""
    for solver in sorted(available_solvers()):
        for cost in SWITCH_COSTS:
            stopped = ""
            for n in grids:
                if solver == "highs" and cost > 0:
                    rows.append(_row("sweep", SCENARIO, solver, "hull", n, cost, None,
                                     status="unsupported", note="surrogate has no time units"))
                    continue
                if not stopped and n > MAX_GRID.get(solver, n):
                    stopped = f"capped at N = {MAX_GRID[solver]} (time limit not enforced)"
                if stopped:
                    rows.append(_row("sweep", SCENARIO, solver, "hull", n, cost, None,
                                     status="skipped", note=stopped))
                    continue
                gap = 1e-4  # SCIP's default relative gap, for every solver
                plan, wall = _timed_mi(scenario, 2.0 * limit + 30.0, grid=n, solver=solver,
                                       switch_cost=cost, time_limit=limit, gap=gap)
                row = _row("sweep", SCENARIO, solver, "hull", n, cost, gap, plan, wall)
                rows.append(row)
                print(f"sweep {solver:11s} cost={cost:<5} N={n:<4} {row['status']:11s} "
                      f"T={row['duration']} gap={row['gap']} wall={wall:.2f}s", flush=True)
                if row["status"] != "success" or wall > limit:
                    stopped = f"previous grid hit the {limit:g} s limit"


def target(scenario, n: int, limit: float, rows: list) -> dict:
    """Part 2: wall time to a certified 1% gap at N = n."""
    out = {}
    cases = [("scip", "hull"), ("scip", "scaled"), ("relax-round", "hull"),
             ("relax-round", "scaled"), ("highs", "hull")]
    for solver, form in cases:
        if solver not in available_solvers():
            continue
        # Three runs each (fresh child process every time); the median wall time counts.
        runs = [_timed_mi(scenario, 2.0 * limit + 30.0, grid=n, solver=solver,
                          formulation=form, time_limit=limit,
                          gap=TARGET_GAP if solver != "highs" else 1e-4) for _ in range(REPEATS)]
        runs.sort(key=lambda pw: pw[1])
        plan, wall = runs[len(runs) // 2]
        if isinstance(plan, _CellFailed):
            rows.append(_row("target", SCENARIO, solver, form, n, 0.0, TARGET_GAP, plan, wall))
            continue
        if solver == "highs" and plan.duration is not None:
            # The surrogate certifies nothing itself; pair it with the hull relaxation.
            relax, r_wall = _isolated(solve_relaxation, 2.0 * limit, scenario=scenario, grid=n,
                                      formulation=form, check=False)
            wall += r_wall
            lb = None if isinstance(relax, _CellFailed) else relax.extras.get("objective")
            plan.extras["lower_bound"] = lb
            plan.extras["gap"] = (plan.duration - lb) / plan.duration if lb is not None else None
        rows.append(_row("target", SCENARIO, solver, form, n, 0.0, TARGET_GAP, plan, wall))
        out[(solver, form)] = (plan, wall)
        print(f"target {solver:11s} {form:6s} {plan.status.value} T={plan.duration} "
              f"gap={plan.extras.get('gap')} wall={wall:.2f}s", flush=True)
    return out


def relaxation_gaps(scenario, grids, rows: list) -> list:
    """Part 3: relaxation value and its gap to the best certified MI value per N."""
    out = []
    for n in grids:
        relax, wall = _isolated(solve_relaxation, 120.0, scenario=scenario, grid=n, check=False)
        rows.append(_row("relaxation", SCENARIO, "clarabel", "hull", n, 0.0, None, relax, wall))
        best = None
        for r in rows:
            if (r["part"] == "sweep" and r["grid"] == n and r["switch_cost"] == 0.0
                    and r["status"] == "success" and r["gap"] != ""
                    and SOLVERS[r["solver"]].certifies):
                ub = float(r["duration"])
                best = ub if best is None else min(best, ub)
        failed = isinstance(relax, _CellFailed)
        lb = None if failed else relax.extras.get("objective")
        out.append((n, lb, best, None if best is None or lb is None else (best - lb) / best,
                    None if failed else relax.extras.get("fractional_intervals"), wall))
    return out


def _md_table(rows: list, cols: list[str]) -> list[str]:
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        lines.append("| " + " | ".join(str(r[c]) for c in cols) + " |")
    return lines


def write_report(rows: list, tgt: dict, relax: list, settings: dict, out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "bench_mi.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    v = _versions()
    md = ["# Mixed-integer stance selection benchmark", "",
          f"- date: {_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}",
          f"- CPU: {cpu_model()} ({platform.machine()}); wall-clock seconds (model build + solve)",
          "- versions: " + ", ".join(f"{k} {val}" for k, val in v.items()),
          "- settings: " + ", ".join(f"{k} = {val}" for k, val in settings.items()),
          "- command: `python -m comparisons.bench_mi`", ""]
    md += ["## 1. Sweep on `complex`: time and nodes vs N", "",
           "Relative MIP gap 1e-4 (SCIP's default). `skipped` = an earlier grid hit the "
           "time limit; `unsupported` = the HiGHS surrogate cannot price switches. "
           "Bonmin and HiGHS report no proven bound on T (gap empty).", ""]
    md += _md_table([r for r in rows if r["part"] == "sweep"],
                    ["solver", "switch_cost", "grid", "status", "duration", "objective", "gap",
                     "nodes", "n_switches", "wall_time"])
    md += ["", f"## 2. Time to a certified {TARGET_GAP:.0%} gap at N = {settings['target N']}",
           "", f"Median wall time of {REPEATS} runs (each in a fresh process, model build "
           "included). The HiGHS row adds the hull relaxation's time, its only certificate.", ""]
    md += _md_table([r for r in rows if r["part"] == "target"],
                    ["solver", "formulation", "status", "duration", "lower_bound", "gap", "nodes",
                     "wall_time"])
    base = tgt.get(("scip", "hull"))
    if base is not None:
        md += ["", "Speed-up over SCIP on the hull MISOCP (same run, wall time):", ""]
        for (solver, form), (plan, wall) in sorted(tgt.items()):
            gap = plan.extras.get("gap")
            certified = gap is not None and gap <= TARGET_GAP
            md.append(f"- {solver} / {form}: {base[1] / wall:.1f}x"
                      f"{'' if certified else ' (not certified within 1%)'}")
    md += ["", "## 3. Relaxation gap vs N (hull relaxation, Clarabel)", "",
           "| grid | relaxation | best certified MI | gap | fractional intervals | wall |",
           "|---|---|---|---|---|---|"]
    for n, lb, ub, gap, frac, wall in relax:
        md.append(f"| {n} | {_fmt(lb)} | {_fmt(ub)} | {_fmt(gap)} | {frac} | {wall:.3f} |")
    md += ["", "## Known limitations", "",
           "- Sweep: one run per cell; target: median of 3. Every cell runs in a fresh "
           "process after a warm-up solve at N = 8; times include CVXPY compilation. "
           "The machine is shared, so ratios carry maybe +-30 % noise.",
           "- `crashed`: SCIP 10.0 (pyscipopt 6.3) aborts with heap corruption inside "
           "`Model.optimize` on `complex`, N = 400, switching cost 0.02; reproducible "
           "outside the benchmark (CVXPY's SCIP interface, same data). relax-round falls "
           "back to SCIP there and crashes with it. A hung crash shows as `killed`.",
           "- relax-round with the default gap 1e-4 is SCIP plus a relaxation: the "
           "relaxation gap (section 3) is 0.05-0.4 %, so only looser targets are "
           "certified without branching.",
           "- Bonmin: no proven bound is reported, and its time limit is only checked "
           "between nodes (sweep capped at N = 50).",
           "- HiGHS surrogate (max sum b): its duration is exact (time formula), but its "
           "optimality for T is not certified by HiGHS; it matched SCIP's minimum time on "
           "every built-in at N = 24 (tests) and at N <= 100 here.", ""]
    (out_dir / "bench_mi.md").write_text("\n".join(md))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N <= 100, 10 s limits")
    parser.add_argument("--limit", type=float, default=60.0, help="per-run time limit (s)")
    parser.add_argument("--out", default="results", help="output directory")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    grids = GRIDS[:3] if args.quick else GRIDS
    limit = 10.0 if args.quick else args.limit
    target_n = 100 if args.quick else 200
    scenario = load_scenario(SCENARIO)
    rows: list = []
    t0 = time.perf_counter()
    sweep(scenario, grids, limit, rows)
    tgt = target(scenario, target_n, limit, rows)
    relax = relaxation_gaps(scenario, grids, rows)
    settings = {"scenario": SCENARIO, "grids": list(grids), "switch costs (s)": list(SWITCH_COSTS),
                "time limit per run (s)": limit, "target N": target_n,
                "total wall (s)": round(time.perf_counter() - t0, 1)}
    write_report(rows, tgt, relax, settings, Path(args.out))
    print(f"wrote {args.out}/bench_mi.csv and .md in {settings['total wall (s)']} s")


if __name__ == "__main__":
    main()
