"""Benchmark of the automaton: ``python -m comparisons.bench_automaton``.

End-to-end planning time (building the oracle included) of
:func:`automaton.plan_automaton` per built-in scenario and oracle backend,
measured side by side in one run with two TOPP-RA implementations at equal
accuracy: toppra (its seidel solver, through
:func:`formulations.toppra_adapter.solve_toppra`, gridpoint rule) and COPP
(compiled Rust, through :func:`formulations.copp_adapter.solve_copp`, midpoint
rule, ``2N + 1`` stations). On the single-stance scenarios each one's grid is
doubled from 50 intervals until its duration is within ``--accuracy``
(default 1e-4) relative of the automaton's (itself accurate to ~1e-6, see
``tests/test_automaton.py``); both are timed with their constraint building
(the faces oracle's polygon rows per gridpoint, the solver's data) and without
it (the solver call alone, ``Plan.solve_time``). Multi-stance scenarios have
no TOPP-RA counterpart here (it needs a fixed schedule; the automaton chooses
the stances), so they report the backend comparison only.

Times are process CPU times (``time.process_time``, single-threaded BLAS) so
that other load on the machine does not inflate them; each faces / lp-warm /
toppra / COPP time is the best of ``--repeat`` runs (faces, toppra and COPP at
accuracy: of two such series, one per pass over the scenarios), lp-cold runs
once. Solver-only times are the adapters' ``solve_time`` (``perf_counter``
around the solver call: wall clock, best of the same runs).

The same command also measures (``--sections`` picks, ``--quick`` makes every
part small for a smoke run): the compile cost in fresh processes and the
compiled-code cache's reuse by the harness' workers
(:mod:`comparisons.bench_compile`), plan time against path length and stance
count, the 3-D oracle build and what a prebuilt oracle saves, and the faces vs
lp-warm per-query times (:mod:`comparisons.bench_scaling`). Writes
``results/bench_automaton.csv`` (long format, a ``section`` column per part) and
``results/bench_automaton.md``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path as FilePath

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from comparisons.environment import (  # noqa: E402
    best_cpu_time,
    cpu_model,
    format_versions,
    package_versions,
)

# RK45 tolerances tried, loosest first, for the automaton at toppra's accuracy.
MATCHED_RTOLS = (1e-4, 1e-5, 1e-6, 1e-7)
SINGLE_STANCE = ("double_integrator", "double_integrator_capped", "arc_single", "hill_single",
                 "lipm")


def versions() -> str:
    return format_versions(package_versions(("numpy", "scipy", "highspy", "numba", "toppra",
                                             "copp-py")))


_cpu_time = best_cpu_time


def _plan_times(fn, repeat: int):
    """Best CPU seconds of ``fn()`` (a plan), best ``plan.solve_time``, the last plan."""
    best, best_solve, plan = np.inf, np.inf, None
    for _ in range(repeat):
        t0 = time.process_time()
        plan = fn()
        best = min(best, time.process_time() - t0)
        best_solve = min(best_solve, plan.solve_time)
    return best, best_solve, plan


# The TOPP-RA peers: method -> (backend label, adapter module, adapter function).
PEERS = {"toppra": ("seidel", "formulations.toppra_adapter", "solve_toppra"),
         "copp": ("topp2_ra", "formulations.copp_adapter", "solve_copp")}


# Categories of the time breakdown, in report order, with what each counts.
BREAKDOWN = {
    "build": "Oracle and slice-engine construction (faces: qhull of each stance's wrench set)",
    "arcs": "AF/DB arcs by the compiled RK45 (automaton.compiled.solve: the runs, their "
            "events, the defect control and, in the same kernel call, the arc's output "
            "samples)",
    "arcs scipy": "arcs handed to scipy's solve_ivp (equality rows, stiff stretches, a "
                  "reference the kernels cannot read)",
    "sampling": "after each arc: dense-output sampling, grading near rest, chord refinement "
                "(of a scipy arc; a compiled arc's samples come with its runs)",
    "scans": "FF and SA scans along the MVC, compiled (kernels.scan_mvc_2d: grid and Brent)",
    "fill": "the scans' samples into plan pieces: labels, holders, points on the curve "
            "(kernels.curve_fill_2d)",
    "duration": "time integral T = int dxi / sqrt(b) over the samples (dense output at "
                "Gauss nodes)",
    "assembly": "the profile pieces into one sample sequence (automaton.assembly.assemble)",
    "other": "the rest: automaton logic and handlers (Python), sliding modes, splicing, "
             "reference packing, segments and the Plan",
}


class _Breakdown:
    """``time.process_time`` counters around the automaton's stages (one plan at a time).

    Wraps module attributes of :mod:`automaton` (the names its modules look up at
    call time) while active; each category is reported exclusive of the others
    (they do not nest: the compiled scans do not call the fill, an arc's sampling
    follows its solve). Each counter costs two clock reads (~0.5 us), so the
    instrumented total is a little larger than a plain run; the shares are what
    the report uses. Also counts the compiled arcs and the scipy ones.
    """

    # (module, attribute, category); a class attribute where the module is a class.
    TARGETS = (("planner", "Oracle", "build"), ("planner", "make_engine", "build"),
               ("compiled", "solve", "arcs"), ("extremal", "solve", "arcs scipy"),
               ("extremal", "arc_samples", "sampling"), ("kernels", "scan_mvc_2d", "scans"),
               ("scans.Scans", "_fill", "fill"), ("planner", "duration", "duration"),
               ("planner", "assemble", "assembly"))

    @classmethod
    def _owner(cls, path: str):
        import importlib

        mod, _, attr = path.partition(".")
        owner = importlib.import_module(f"automaton.{mod}")
        return getattr(owner, attr) if attr else owner

    @classmethod
    def available(cls) -> bool:
        """Whether the automaton still has every stage this wraps."""
        return all(hasattr(cls._owner(path), name) for path, name, _ in cls.TARGETS)

    def __init__(self):
        self.t = dict.fromkeys(list(BREAKDOWN) + ["total"], 0.0)
        self.n = dict.fromkeys(("compiled_arcs", "scipy_arcs"), 0)

    def timed(self, key, fn, count: str | None = None):
        t, n = self.t, self.n
        clock = time.process_time

        def wrapped(*args, **kwargs):
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                t[key] += clock() - t0
                if count:
                    n[count] += 1

        return wrapped

    def __enter__(self):
        self.saved = []
        counts = {"arcs": "compiled_arcs", "arcs scipy": "scipy_arcs"}
        for path, name, key in self.TARGETS:
            owner = self._owner(path)
            fn = getattr(owner, name)
            self.saved.append((owner, name, fn))
            setattr(owner, name, self.timed(key, fn, counts.get(key)))
        return self

    def __exit__(self, *exc):
        for owner, name, fn in self.saved:
            setattr(owner, name, fn)

    def shares(self) -> dict[str, float]:
        """Exclusive seconds per :data:`BREAKDOWN` category (sums to ``total``)."""
        out = {key: self.t[key] for key in BREAKDOWN if key != "other"}
        out["other"] = self.t["total"] - sum(out.values())
        return out


def breakdown(scenario, backend: str = "faces", repeat: int = 3):
    """Where one plan's CPU time goes.

    Returns ``(seconds per category, instrumented total, counts)``; the run with
    the smallest instrumented total of ``repeat`` is kept. ``None`` when the automaton
    no longer has the stages the instrumentation wraps (:attr:`_Breakdown.TARGETS`),
    so that the rest of the benchmark still runs.
    """
    from automaton import plan_automaton

    if not _Breakdown.available():
        return None
    best = None
    for _ in range(repeat):
        with _Breakdown() as bd:
            t0 = time.process_time()
            plan_automaton(scenario, backend=backend, verify=False)
            bd.t["total"] = time.process_time() - t0
        if best is None or bd.t["total"] < best.t["total"]:
            best = bd
    return best.shares(), best.t["total"], dict(best.n)


def run(scenarios: Sequence[str] | None = None, repeat: int = 3, accuracy: float = 1e-4,
        max_grid: int = 51200, log=print) -> list[dict]:
    from automaton import plan_automaton
    from formulations.oracle import available_backends
    from formulations.scenario_io import builtin_names, load_scenario

    def time_peer(method: str, sc, grid: int, reps: int):
        """CPU seconds, best solver-only seconds and plan of a TOPP-RA peer on the single
        stance at ``grid`` intervals (imported lazily: the adapters pull in CVXPY)."""
        import importlib

        _, module, func = PEERS[method]
        solve = getattr(importlib.import_module(module), func)
        return _plan_times(lambda: solve(sc, schedule=f"single:{sc.stances[0].name}",
                                         grid=grid), reps)

    def time_automaton(sc, reps: int, **options):
        """CPU seconds and plan of the automaton with ``options``."""
        # verify=False: the planner alone (Plan.check() is one LP per interval)
        return _cpu_time(lambda: plan_automaton(sc, verify=False, **options), reps)

    names = list(scenarios or builtin_names())
    rows: list[dict] = []
    cpu, vers = cpu_model(), versions()
    # Untimed: a process' first plan loads (or compiles) the automaton's compiled
    # kernels; that cost is measured on its own (comparisons.bench_compile).
    plan_automaton(load_scenario(names[0]), verify=False)

    def add(scenario, method, backend, grid, metric, value):
        rows.append({"scenario": scenario, "method": method, "backend": backend, "grid": grid,
                     "metric": metric, "value": float(value), "cpu": cpu, "versions": vers})

    for name in names:
        sc = load_scenario(name)
        ref = None
        for backend in available_backends():
            reps = 1 if backend == "lp-cold" else repeat
            t, plan = time_automaton(sc, reps, backend=backend)
            add(name, "automaton", backend, "", "time_s", t)
            add(name, "automaton", backend, "", "duration_s",
                plan.duration if plan.duration is not None else np.nan)
            add(name, "automaton", backend, "", "oracle_evaluations",
                plan.extras.get("oracle_evaluations", np.nan))
            log(f"{name:26s} automaton {backend:8s} {t * 1e3:9.2f} ms  "
                f"T = {plan.duration}  ({plan.status.value})")
            if backend == "faces":
                ref = plan
        # Separate pass (instrumented, so not the timed runs above).
        found = breakdown(sc, "faces", repeat)
        if found is not None:
            shares, total, counts = found
            for key, value in shares.items():
                add(name, "automaton", "faces", "", f"share_{key.replace(' ', '_')}_s", value)
            add(name, "automaton", "faces", "", "instrumented_time_s", total)
            for key, value in counts.items():
                add(name, "automaton", "faces", "", key, value)
            log(f"{name:26s} breakdown "
                + "  ".join(f"{k} {v * 1e3:.2f}" for k, v in shares.items()))
        if name not in SINGLE_STANCE or ref is None or not ref.ok:
            continue
        for method, (label, _, _) in PEERS.items():
            grid = 50
            while grid <= max_grid:
                try:
                    t, t_solve, tp = time_peer(method, sc, grid, 1)
                except Exception as exc:  # noqa: BLE001 - report and go on with the others
                    log(f"{name:26s} {method:9s} N = {grid:6d}: error {exc!r}")
                    add(name, method, label, grid, "status_ok", 0)
                    break
                if not tp.ok:
                    log(f"{name:26s} {method:9s} N = {grid:6d}: {tp.status.value}")
                    add(name, method, label, grid, "status_ok", 0)
                    break
                err = abs(tp.duration - ref.duration) / ref.duration
                log(f"{name:26s} {method:9s} N = {grid:6d} {t * 1e3:9.2f} ms  "
                    f"(solver {t_solve * 1e3:.3f} ms)  rel. error {err:.2e}")
                add(name, method, label, grid, "time_s", t)
                add(name, method, label, grid, "rel_error", err)
                if err <= accuracy:
                    t_best, t_solve_best, _ = time_peer(method, sc, grid, repeat)
                    add(name, method, label, grid, "time_at_accuracy_s", min(t, t_best))
                    add(name, method, label, grid, "solve_time_at_accuracy_s",
                        min(t_solve, t_solve_best))
                    add(name, method, label, grid, "stations", len(tp.xi))
                    break
                grid *= 2
        # The automaton at the same accuracy: the loosest RK45 rtol whose duration is
        # within `accuracy` of the default run's (rtol 1e-8, itself ~1e-8 accurate),
        # as toppra's grid is refined until it is.
        for rtol in MATCHED_RTOLS:
            t, plan = time_automaton(sc, repeat, rtol=rtol)
            err = abs(plan.duration - ref.duration) / ref.duration if plan.ok else np.inf
            log(f"{name:26s} automaton rtol {rtol:.0e} {t * 1e3:9.2f} ms  rel. error {err:.2e}")
            if err <= accuracy:
                add(name, "automaton", "faces", "", "matched_rtol", rtol)
                add(name, "automaton", "faces", "", "matched_rel_error", err)
                add(name, "automaton", "faces", "", "matched_time_s", t)
                break
    # Second pass over the scenarios for the two times the targets compare (faces and
    # toppra at accuracy): the machine's load comes in bursts longer than one series
    # of repeats, so each keeps the best of both passes.
    for name in names:
        sc = load_scenario(name)
        # The breakdown again too: the pass with the smaller instrumented total is kept.
        found = breakdown(sc, "faces", repeat)
        shares, total, counts = found if found is not None else ({}, np.inf, {})
        mine = {r["metric"]: r for r in rows if r["scenario"] == name
                and r["method"] == "automaton" and r["backend"] == "faces"}
        if "instrumented_time_s" in mine and total < mine["instrumented_time_s"]["value"]:
            mine["instrumented_time_s"]["value"] = total
            for key, value in shares.items():
                mine[f"share_{key.replace(' ', '_')}_s"]["value"] = value
            for key, value in counts.items():
                mine[key]["value"] = value
        for r in rows:
            if r["scenario"] != name:
                continue
            if r["method"] == "automaton" and r["backend"] == "faces" and r["metric"] == "time_s":
                t, _ = time_automaton(sc, repeat, backend="faces")
                r["value"] = min(r["value"], t)
            elif r["metric"] == "matched_time_s":
                rtol = _value(rows, name, "automaton", "faces", "matched_rtol")
                t, _ = time_automaton(sc, repeat, rtol=rtol)
                r["value"] = min(r["value"], t)
            elif r["metric"] == "time_at_accuracy_s":
                t, t_solve, _ = time_peer(r["method"], sc, r["grid"], repeat)
                r["value"] = min(r["value"], t)
                for q in rows:
                    if q["scenario"] == name and q["method"] == r["method"] \
                            and q["metric"] == "solve_time_at_accuracy_s":
                        q["value"] = min(q["value"], t_solve)
    return rows


def _value(rows, scenario, method, backend, metric):
    vals = [r["value"] for r in rows if r["scenario"] == scenario and r["method"] == method
            and r["backend"] == backend and r["metric"] == metric]
    return vals[-1] if vals else None


def _at_accuracy(rows: list[dict], scenario: str, method: str) -> dict[str, float] | None:
    """A TOPP-RA peer's grid, stations, end-to-end and solver-only seconds at accuracy."""
    label = PEERS[method][0]
    total = [r for r in rows if r["scenario"] == scenario and r["method"] == method
             and r["metric"] == "time_at_accuracy_s"]
    if not total:
        return None
    return {"grid": total[-1]["grid"], "time": total[-1]["value"],
            "solve": _value(rows, scenario, method, label, "solve_time_at_accuracy_s"),
            "stations": _value(rows, scenario, method, label, "stations")}


def markdown(rows: list[dict], command: str, accuracy: float, cpu: str | None = None,
             versions: str | None = None) -> str:
    """The report's header and backend tables (``rows`` of :func:`run`; may be empty)."""
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    backends = list(dict.fromkeys(r["backend"] for r in rows if r["method"] == "automaton"))
    header = [
        "# Automaton benchmark",
        "",
        f"- date: {_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- CPU: {cpu or rows[0]['cpu']}",
        f"- versions: {versions or rows[0]['versions']}",
        f"- command: `{command}` (everything: `python -m comparisons.bench_automaton`; a "
        "smoke run: `--quick`)",
        "- sections: the backends and the TOPP-RA peers at accuracy (below), where the time "
        "goes, compile cost, the compiled-code cache in worker processes, scaling, 3-D, "
        "per-query times (`comparisons.bench_compile`, `comparisons.bench_scaling`).",
    ]
    if not rows:
        return "\n".join(header) + "\n"
    lines = [
        *header,
        "- times: process CPU time of one end-to-end plan (oracle build included; toppra and",
        "  COPP: constraint building included), best of repeats (faces, toppra and COPP at",
        "  accuracy: best of two series of repeats, in two passes over the scenarios); lp-cold",
        "  runs once. Solver-only times (toppra's / COPP's solver call alone, without building",
        "  the constraints): the adapters' wall-clock `solve_time`, best of the same runs.",
        "- toppra (seidel, gridpoint rule, N + 1 gridpoints) and COPP (topp2_ra, midpoint rule,",
        f"  2N + 1 stations): grid N doubled from 50 until the duration is within {accuracy:g}",
        "  relative of the automaton's (single-stance scenarios only).",
        "",
        "| scenario | " + " | ".join(f"{b} (ms)" for b in backends)
        + " | lp-cold / faces | toppra N | toppra (ms) | toppra / faces | COPP N | COPP (ms) "
        "| COPP / faces |",
        "|---|" + "---:|" * (len(backends) + 7),
    ]
    for sc in scenarios:
        times = {b: _value(rows, sc, "automaton", b, "time_s") for b in backends}
        cells = [f"{times[b] * 1e3:.2f}" if times[b] is not None else "" for b in backends]
        faces = times.get("faces")
        cold = times.get("lp-cold")
        ratio_cold = f"{cold / faces:.0f}x" if cold and faces else ""
        tail = []
        for method in PEERS:
            acc = _at_accuracy(rows, sc, method)
            if acc:
                tail += [str(acc["grid"]), f"{acc['time'] * 1e3:.2f}",
                         f"{acc['time'] / faces:.2f}x" if faces else ""]
            elif sc in SINGLE_STANCE:
                tail += ["not reached", "", ""]
            else:
                tail += ["-", "", ""]
        lines.append(f"| {sc} | " + " | ".join(cells) + f" | {ratio_cold} | " + " | ".join(tail)
                     + " |")
    peered = [sc for sc in scenarios if any(_at_accuracy(rows, sc, m) for m in PEERS)]
    if peered:
        lines += [
            "", f"TOPP-RA peers at accuracy {accuracy:g}, with and without building their "
            "constraints (faces: the automaton end to end, oracle build included):", "",
            "| scenario | faces (ms) | toppra N | toppra (ms) | toppra solver (ms) "
            "| toppra / faces | toppra solver / faces | COPP N (stations) | COPP (ms) "
            "| COPP solver (ms) | COPP / faces | COPP solver / faces | toppra / COPP "
            "| toppra solver / COPP solver |",
            "|---|" + "---:|" * 13,
        ]
        for sc in peered:
            faces = _value(rows, sc, "automaton", "faces", "time_s")
            cells = [f"{faces * 1e3:.2f}"]
            acc = {m: _at_accuracy(rows, sc, m) for m in PEERS}
            for method, a in acc.items():
                if a is None:
                    cells += ["not reached", "", "", "", ""]
                    continue
                n = str(a["grid"]) if method == "toppra" else f"{a['grid']} ({a['stations']:.0f})"
                cells += [n, f"{a['time'] * 1e3:.2f}", f"{a['solve'] * 1e3:.3f}",
                          f"{a['time'] / faces:.2f}x", f"{a['solve'] / faces:.3f}x"]
            tp, cp = acc["toppra"], acc["copp"]
            cells += [f"{tp['time'] / cp['time']:.2f}x", f"{tp['solve'] / cp['solve']:.2f}x"] \
                if tp and cp else ["", ""]
            lines.append(f"| {sc} | " + " | ".join(cells) + " |")
    matched = [sc for sc in scenarios
               if _value(rows, sc, "automaton", "faces", "matched_time_s") is not None]
    if matched:
        lines += [
            "", "At matched accuracy: the automaton (faces) at the loosest RK45 rtol of "
            + ", ".join(f"{r:g}" for r in MATCHED_RTOLS) + f" whose duration is within "
            f"{accuracy:g} of its default run's (rtol 1e-8), as the TOPP-RA grids are refined "
            "to that accuracy:", "",
            "| scenario | rtol | faces (ms) | rel. error | toppra (ms) | toppra / faces "
            "| COPP (ms) | COPP / faces |",
            "|---|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for sc in matched:
            t = _value(rows, sc, "automaton", "faces", "matched_time_s")
            cells = []
            for method in PEERS:
                a = _at_accuracy(rows, sc, method)
                cells += [f"{a['time'] * 1e3:.2f}", f"{a['time'] / t:.2f}x"] if a else ["", ""]
            lines.append(
                f"| {sc} | {_value(rows, sc, 'automaton', 'faces', 'matched_rtol'):g} | "
                f"{t * 1e3:.2f} | "
                f"{_value(rows, sc, 'automaton', 'faces', 'matched_rel_error'):.1e} | "
                + " | ".join(cells) + " |")
    lines += ["", "Durations (s) by backend (agreement check):", "",
              "| scenario | " + " | ".join(backends) + " |", "|---|" + "---:|" * len(backends)]
    for sc in scenarios:
        vals = [_value(rows, sc, "automaton", b, "duration_s") for b in backends]
        lines.append(f"| {sc} | " + " | ".join(f"{v:.9f}" if v is not None else "" for v in vals)
                     + " |")
    lines += _breakdown_markdown(rows, scenarios)
    return "\n".join(lines) + "\n"


def _breakdown_markdown(rows: list[dict], scenarios: list[str]) -> list[str]:
    """The "where the time goes" section (faces backend) and the bounds it implies."""
    keys = list(BREAKDOWN)
    have = [sc for sc in scenarios
            if _value(rows, sc, "automaton", "faces", "instrumented_time_s") is not None]
    if not have:
        return ["", "## Where the time goes (faces backend)", "",
                "Not measured: the automaton no longer has the stages this instrumentation "
                "wraps (" + ", ".join(f"`{p}.{n}`" for p, n, _ in _Breakdown.TARGETS) + ")."]
    out = [
        "", "## Where the time goes (faces backend)", "",
        "Separate instrumented runs (`time.process_time` counters around each stage,",
        "exclusive; the run with the smallest instrumented total of two series of repeats):",
        "ms and share of the instrumented total; arcs counted compiled / by scipy.", "",
        "| scenario | total (ms) | " + " | ".join(keys) + " | arcs compiled / scipy |",
        "|---|" + "---:|" * (len(keys) + 2),
    ]
    for sc in have:
        total = _value(rows, sc, "automaton", "faces", "instrumented_time_s")
        cells = []
        for key in keys:
            v = _value(rows, sc, "automaton", "faces", f"share_{key.replace(' ', '_')}_s") or 0.0
            cells.append(f"{v * 1e3:.2f} ({100 * v / total:.0f}%)")
        n_c = _value(rows, sc, "automaton", "faces", "compiled_arcs") or 0
        n_s = _value(rows, sc, "automaton", "faces", "scipy_arcs") or 0
        out.append(f"| {sc} | {total * 1e3:.2f} | " + " | ".join(cells)
                   + f" | {n_c:.0f} / {n_s:.0f} |")
    out += ["", "Categories:", ""]
    out += [f"- {key}: {text}" for key, text in BREAKDOWN.items()]
    return out


# The speed targets the report is read against (each evaluated from this run's rows).
TOPPRA_TARGET = 5.0  # toppra / faces at accuracy, every single-stance built-in
COPP_TARGET = 1.0  # COPP / faces at accuracy (faster than COPP)
LP_COLD_TARGET = 300.0  # lp-cold / faces, every built-in
QUERY_TARGET = 100.0  # lp-warm engine query / compiled faces query, 2-D and 3-D
# warm-cache `mctopp plan gap_hop` overhead, wall: "well under 1 s", read as at most
# half of it (an overhead just under 1 s is under, not well under)
CLI_TARGET_S = 0.5
LINEAR_TARGET = 2.0  # plan time / k at k copies of the path (quadratic growth reads k)
# The stages of the breakdown that run outside compiled kernels: what a plan costs
# even if every kernel took no time.
PYTHON_STAGES = ("build", "other", "assembly")


def targets_markdown(rows: Sequence[dict]) -> list[str]:
    """The "Targets" section: each speed target, this run's value, met or not, and for
    a missed plan-time target what stands in the way, from the same run's breakdown.

    ``rows``: every section's rows (each with its ``section``). A target whose section
    was not measured is left out."""
    from comparisons.bench_scaling import _get  # the sections' own row lookup

    backends = [r for r in rows if r.get("section") == "backends"]
    compile_rows = [r for r in rows if r.get("section") == "compile"]
    query_rows = [r for r in rows if r.get("section") == "queries"]
    scale_rows = [r for r in rows if r.get("section") == "scaling"]
    table: list[str] = []

    def verdict(ok: bool) -> str:
        return "met" if ok else "**not met**"

    budgets: dict[str, list[tuple[float, str]]] = {}  # scenario -> missed (budget s, target)
    for sc in [s for s in SINGLE_STANCE if _value(backends, s, "automaton", "faces", "time_s")]:
        faces = _value(backends, sc, "automaton", "faces", "time_s")
        for method, target, label in (("toppra", TOPPRA_TARGET, "toppra / faces"),
                                      ("copp", COPP_TARGET, "COPP / faces")):
            acc = _at_accuracy(backends, sc, method)
            if acc is None:
                table.append(f"| {sc}: {label} at accuracy | >= {target:g}x | not reached | - |")
                continue
            ratio = acc["time"] / faces
            op = ">=" if method == "toppra" else ">"
            ok = ratio >= target if method == "toppra" else ratio > target
            table.append(f"| {sc}: {label} at accuracy | {op} {target:g}x | {ratio:.2f}x "
                         f"| {verdict(ok)} |")
            if not ok:
                budgets.setdefault(sc, []).append((acc["time"] / target, label))
    for sc in dict.fromkeys(r["scenario"] for r in backends):
        cold = _value(backends, sc, "automaton", "lp-cold", "time_s")
        faces = _value(backends, sc, "automaton", "faces", "time_s")
        if cold and faces:
            ok = cold / faces >= LP_COLD_TARGET
            table.append(f"| {sc}: lp-cold / faces | >= {LP_COLD_TARGET:g}x "
                         f"| {cold / faces:.0f}x | {verdict(ok)} |")
            if not ok:
                budgets.setdefault(sc, []).append((cold / LP_COLD_TARGET, "lp-cold / faces"))
    blockers: list[str] = []
    for sc, missed in budgets.items():
        faces = _value(backends, sc, "automaton", "faces", "time_s")
        total = _value(backends, sc, "automaton", "faces", "instrumented_time_s")
        if not total:
            continue
        budget, label = min(missed)
        shares = {k: (_value(backends, sc, "automaton", "faces",
                             f"share_{k.replace(' ', '_')}_s") or 0.0) / total
                  for k in BREAKDOWN}
        python = sum(shares[k] for k in PYTHON_STAGES) * faces
        blockers.append(
            f"- {sc}: budget {budget * 1e3:.3f} ms ({label}), plan {faces * 1e3:.3f} ms; "
            f"its stages outside compiled kernels ({', '.join(PYTHON_STAGES)}: "
            f"{python * 1e3:.3f} ms, of which build {shares['build'] * faces * 1e3:.3f} ms; "
            "the breakdown's shares of the plan time) "
            + ("alone exceed the budget." if python > budget else
               f"leave {(budget - python) * 1e3:.3f} ms for everything else (now "
               f"{(faces - python) * 1e3:.3f} ms)."))
    for sc in dict.fromkeys(r["scenario"] for r in query_rows):
        lp = _get(query_rows, sc, "engine_query_us", "lp-warm")
        comp = _get(query_rows, sc, "compiled_query_us", "faces")
        if lp and comp:
            table.append(f"| {sc}: lp-warm engine query / compiled faces query "
                         f"| >= {QUERY_TARGET:g}x | {lp / comp:.0f}x "
                         f"| {verdict(lp / comp >= QUERY_TARGET)} |")
    cli = _get(compile_rows, None, "cli_overhead_s")
    command = next((r.get("text") for r in compile_rows if r["metric"] == "cli_command"), None)
    if cli is not None and command:
        table.append(f"| `{command}`, warm cache: overhead (wall) "
                     f"| well under 1000 ms (<= {CLI_TARGET_S * 1e3:.0f}) | {cli * 1e3:.0f} ms "
                     f"| {verdict(cli <= CLI_TARGET_S)} |")
        floor = _get(compile_rows, None, "library_floor_s")
        if cli > CLI_TARGET_S and floor is not None:
            blockers.append(
                f"- `{command}`: overhead {cli * 1e3:.0f} ms, of which the libraries' own "
                f"floor {floor * 1e3:.0f} ms (a process importing numpy, scipy.interpolate "
                "and numba and making numba's first call; see Compile cost): "
                + ("the floor alone exceeds the target." if floor > CLI_TARGET_S else
                   f"{(cli - floor) * 1e3:.0f} ms above it."))
    sizes = sorted({r["size"] for r in scale_rows if r["metric"] == "length_time_s"})
    if len(sizes) > 1:
        base = _get(scale_rows, None, "length_time_s", sizes[0])
        worst = max(_get(scale_rows, None, "length_time_s", k) / base / k
                    for k in sizes[1:])
        table.append(f"| plan time / k at k copies of the path (k = "
                     f"{', '.join(str(k) for k in sizes[1:])}) | <= {LINEAR_TARGET:g} (linear) "
                     f"| {worst:.2f} (worst) | {verdict(worst <= LINEAR_TARGET)} |")
    if not table:
        return []
    out = ["", "## Targets", "",
           "Each speed target against this run's numbers (the tables below). toppra / "
           "faces and COPP / faces: the peer's end-to-end time at the accuracy above over "
           "the automaton's (faces, oracle build included).", "",
           "| target | wanted | measured | |", "|---|---|---:|---|", *table]
    if blockers:
        out += ["", "What stands in the way of the missed targets (a plan's budget is its "
                "tightest missed target's time: the other side's time over the wanted "
                "ratio):", "", *blockers]
    return out


SECTIONS = ("backends", "compile", "workers", "scaling", "3d", "queries")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*",
                        help="built-in names for the backend tables (default: all; "
                             "--quick: double_integrator)")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--accuracy", type=float, default=1e-4)
    parser.add_argument("--runs", type=int, default=3,
                        help="fresh processes per compile-cost measurement (median)")
    parser.add_argument("--jobs", type=int, default=2, help="harness workers (cache reuse)")
    parser.add_argument("--sections", nargs="+", choices=SECTIONS, default=list(SECTIONS),
                        help="what to measure (default: everything)")
    parser.add_argument("--quick", action="store_true",
                        help="smoke run: one repeat, one run per compile measurement, "
                             "small scaling series, one 3-D scenario, short query sweeps")
    parser.add_argument("--out", default="results", help="output directory")
    args = parser.parse_args(argv)
    from comparisons import bench_compile, bench_scaling

    quick = args.quick
    repeat = 1 if quick else args.repeat
    runs = 1 if quick else args.runs
    names = args.scenarios or (["double_integrator"] if quick else None)
    want = set(args.sections)
    rows = run(names, repeat=repeat, accuracy=args.accuracy) if "backends" in want else []
    # --quick: the cheapest scenarios (compiling dominates; the CLI check is
    # on gap_hop, which the full run uses)
    compile_rows = bench_compile.run(
        ("double_integrator",) if quick else ("double_integrator", "gap_hop"), runs=runs,
        cli_scenario="double_integrator" if quick else "gap_hop",
        warm_repeats=1 if quick else 3, prime=not quick) if "compile" in want else []
    worker_rows = bench_compile.worker_runs(
        ("double_integrator", "double_integrator_capped") if quick
        else ("double_integrator", "gap_hop", "hill_single", "arc_single"),
        jobs=1 if quick else args.jobs) if "workers" in want else []
    scale_rows = bench_scaling.scaling((1, 2) if quick else (1, 4, 16),
                                       (1, 2) if quick else (1, 2, 4, 8, 16),
                                       repeat=repeat) if "scaling" in want else []
    three_rows = bench_scaling.three_d(("tripod_terrain_3d",) if quick else bench_scaling.THREE_D,
                                       repeat=repeat) if "3d" in want else []
    query_rows = bench_scaling.queries(("gap_hop", "tripod_terrain_3d") if quick
                                       else bench_scaling.QUERY_SCENARIOS,
                                       n=30 if quick else 300) if "queries" in want else []
    out = FilePath(args.out)
    out.mkdir(parents=True, exist_ok=True)
    import csv

    cpu, vers = cpu_model(), versions()
    everything = [dict(r, section="backends") for r in rows]
    for section, extra in (("compile", compile_rows), ("workers", worker_rows),
                           ("scaling", scale_rows), ("3d", three_rows),
                           ("queries", query_rows)):
        everything += [dict(r, section=section, cpu=cpu, versions=vers) for r in extra]
    fields = list(dict.fromkeys(k for r in everything for k in r))
    with open(out / "bench_automaton.csv", "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        writer.writerows(everything)
    command = "python -m comparisons.bench_automaton " + " ".join(sys.argv[1:] if argv is None
                                                                  else argv)
    text = markdown(rows, command.strip(), args.accuracy, cpu=cpu, versions=vers)
    text += "\n".join(targets_markdown(everything)) + "\n"
    extra = bench_compile.markdown(compile_rows, worker_rows, runs) \
        + bench_scaling.markdown(scale_rows, three_rows, query_rows)
    (out / "bench_automaton.md").write_text(text + "\n".join(extra) + "\n" if extra else text,
                                            encoding="utf-8")
    print(f"wrote {out / 'bench_automaton.csv'} and {out / 'bench_automaton.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
