"""Benchmark of the automaton: ``python -m comparisons.bench_automaton``.

End-to-end planning time (building the oracle included) of
:func:`automaton.plan_automaton` per built-in scenario and oracle backend,
measured side by side in one run with TOPP-RA (toppra's seidel solver through
:func:`formulations.toppra_adapter.solve_toppra`, building its constraints
included) at equal accuracy: on the single-stance scenarios, toppra's grid is
doubled from 50 intervals until its duration is within ``--accuracy``
(default 1e-4) relative of the automaton's (itself accurate to ~1e-6, see
``tests/test_automaton.py``). Multi-stance scenarios have no toppra
counterpart here (toppra needs a fixed schedule; the automaton chooses the
stances), so they report the backend comparison only.

Times are process CPU times (``time.process_time``, single-threaded BLAS) so
that other load on the machine does not inflate them; each faces / lp-warm /
toppra time is the best of ``--repeat`` runs, lp-cold runs once. Writes
``results/bench_automaton.csv`` (long format) and ``results/bench_automaton.md``.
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

from comparisons.environment import cpu_model, format_versions, package_versions  # noqa: E402

SINGLE_STANCE = ("double_integrator", "double_integrator_capped", "arc_single", "hill_single",
                 "lipm")


def versions() -> str:
    return format_versions(package_versions(("numpy", "scipy", "highspy", "toppra")))


def _cpu_time(fn, repeat: int):
    best, result = np.inf, None
    for _ in range(repeat):
        t0 = time.process_time()
        result = fn()
        best = min(best, time.process_time() - t0)
    return best, result


def run(scenarios: Sequence[str] | None = None, repeat: int = 3, accuracy: float = 1e-4,
        max_grid: int = 51200, log=print) -> list[dict]:
    from automaton import plan_automaton
    from formulations.oracle import available_backends
    from formulations.scenario_io import builtin_names, load_scenario

    def solve_toppra(*args, **kwargs):  # imported lazily: the adapter pulls in CVXPY
        from formulations.toppra_adapter import solve_toppra as _solve

        return _solve(*args, **kwargs)

    names = list(scenarios or builtin_names())
    rows: list[dict] = []
    cpu, vers = cpu_model(), versions()

    def add(scenario, method, backend, grid, metric, value):
        rows.append({"scenario": scenario, "method": method, "backend": backend, "grid": grid,
                     "metric": metric, "value": float(value), "cpu": cpu, "versions": vers})

    for name in names:
        sc = load_scenario(name)
        ref = None
        for backend in available_backends():
            reps = 1 if backend == "lp-cold" else repeat
            t, plan = _cpu_time(lambda b=backend, sc=sc: plan_automaton(sc, backend=b), reps)
            add(name, "automaton", backend, "", "time_s", t)
            add(name, "automaton", backend, "", "duration_s",
                plan.duration if plan.duration is not None else np.nan)
            add(name, "automaton", backend, "", "oracle_evaluations",
                plan.extras.get("oracle_evaluations", np.nan))
            log(f"{name:26s} automaton {backend:8s} {t * 1e3:9.2f} ms  "
                f"T = {plan.duration}  ({plan.status.value})")
            if backend == "faces":
                ref = plan
        if name not in SINGLE_STANCE or ref is None or not ref.ok:
            continue
        stance = sc.stances[0].name
        grid = 50
        while grid <= max_grid:
            try:
                t, tp = _cpu_time(lambda g=grid, sc=sc, st=stance: solve_toppra(
                    sc, schedule=f"single:{st}", grid=g), 1)
            except Exception as exc:  # noqa: BLE001 - report and go on with the others
                log(f"{name:26s} toppra    N = {grid:6d}: error {exc!r}")
                add(name, "toppra", "seidel", grid, "status_ok", 0)
                break
            if not tp.ok:
                log(f"{name:26s} toppra    N = {grid:6d}: {tp.status.value}")
                add(name, "toppra", "seidel", grid, "status_ok", 0)
                break
            err = abs(tp.duration - ref.duration) / ref.duration
            log(f"{name:26s} toppra    N = {grid:6d} {t * 1e3:9.2f} ms  rel. error {err:.2e}")
            add(name, "toppra", "seidel", grid, "time_s", t)
            add(name, "toppra", "seidel", grid, "rel_error", err)
            if err <= accuracy:
                t_best, _ = _cpu_time(lambda g=grid, sc=sc, st=stance: solve_toppra(
                    sc, schedule=f"single:{st}", grid=g), repeat)
                add(name, "toppra", "seidel", grid, "time_at_accuracy_s", min(t, t_best))
                break
            grid *= 2
    return rows


def _value(rows, scenario, method, backend, metric):
    vals = [r["value"] for r in rows if r["scenario"] == scenario and r["method"] == method
            and r["backend"] == backend and r["metric"] == metric]
    return vals[-1] if vals else None


def markdown(rows: list[dict], command: str, accuracy: float) -> str:
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    backends = list(dict.fromkeys(r["backend"] for r in rows if r["method"] == "automaton"))
    lines = [
        "# Automaton benchmark",
        "",
        f"- date: {_dt.datetime.now(_dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}",
        f"- CPU: {rows[0]['cpu']}",
        f"- versions: {rows[0]['versions']}",
        f"- command: `{command}`",
        "- times: process CPU time of one end-to-end plan (oracle build included; toppra:",
        "  constraint building included), best of repeats; lp-cold runs once.",
        f"- toppra: seidel, grid doubled from 50 until its duration is within {accuracy:g}",
        "  relative of the automaton's (single-stance scenarios only).",
        "",
        "| scenario | " + " | ".join(f"{b} (ms)" for b in backends)
        + " | lp-cold / faces | toppra N | toppra (ms) | toppra / faces |",
        "|---|" + "---:|" * (len(backends) + 4),
    ]
    for sc in scenarios:
        times = {b: _value(rows, sc, "automaton", b, "time_s") for b in backends}
        cells = [f"{times[b] * 1e3:.2f}" if times[b] is not None else "" for b in backends]
        faces = times.get("faces")
        cold = times.get("lp-cold")
        ratio_cold = f"{cold / faces:.0f}x" if cold and faces else ""
        t_acc = [r for r in rows if r["scenario"] == sc and r["metric"] == "time_at_accuracy_s"]
        if t_acc:
            n, tt = t_acc[-1]["grid"], t_acc[-1]["value"]
            tail = [str(n), f"{tt * 1e3:.2f}", f"{tt / faces:.2f}x" if faces else ""]
        elif sc in SINGLE_STANCE:
            tail = ["not reached", "", ""]
        else:
            tail = ["-", "", ""]
        lines.append(f"| {sc} | " + " | ".join(cells) + f" | {ratio_cold} | " + " | ".join(tail)
                     + " |")
    lines += ["", "Durations (s) by backend (agreement check):", "",
              "| scenario | " + " | ".join(backends) + " |", "|---|" + "---:|" * len(backends)]
    for sc in scenarios:
        vals = [_value(rows, sc, "automaton", b, "duration_s") for b in backends]
        lines.append(f"| {sc} | " + " | ".join(f"{v:.9f}" if v is not None else "" for v in vals)
                     + " |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", help="built-in names (default: all)")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--accuracy", type=float, default=1e-4)
    parser.add_argument("--out", default="results", help="output directory")
    args = parser.parse_args(argv)
    rows = run(args.scenarios or None, repeat=args.repeat, accuracy=args.accuracy)
    out = FilePath(args.out)
    out.mkdir(parents=True, exist_ok=True)
    import csv

    with open(out / "bench_automaton.csv", "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    command = "python -m comparisons.bench_automaton " + " ".join(sys.argv[1:] if argv is None
                                                                  else argv)
    (out / "bench_automaton.md").write_text(markdown(rows, command.strip(), args.accuracy),
                                            encoding="utf-8")
    print(f"wrote {out / 'bench_automaton.csv'} and {out / 'bench_automaton.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
