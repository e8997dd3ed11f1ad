"""Executing the harness' runs: one in this process (:func:`execute`), or many
in worker processes or on Dask (:func:`run_all`, over :mod:`comparisons.execution`).

Every run is isolated: a method whose import fails or that raises becomes a
row with status ``solver_error`` and the message in ``notes``; nothing aborts
the sweep. Runs are independent tasks, each executed in a worker process that
the harness owns (``--jobs`` of them), or as Dask tasks (``--dask [ADDRESS]``);
a worker that crashes (segfault, abort, out of memory) turns its run into a
``solver_error`` row and one that outlives the wall-clock limit is killed from
outside, a ``time_limit`` row; the sweep goes on with a fresh worker
(:mod:`comparisons.execution`).

The ``auto*`` schedules of the SOCP and toppra runs are resolved by
:mod:`comparisons.methods` from the automaton plan it keeps per process, so
each worker computes a scenario's automaton plan once.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
import time
import warnings
from typing import Any

import numpy as np

from comparisons.runs import RunResult, RunSpec
from formulations.plan import PlanStatus

_SUCCESS, _SOLVER_ERROR, _TIME_LIMIT = (PlanStatus.SUCCESS.value, PlanStatus.SOLVER_ERROR.value,
                                        PlanStatus.TIME_LIMIT.value)


def _load(source: str | dict):
    from formulations.scenario_io import load_scenario, scenario_from_dict

    if isinstance(source, dict):
        return scenario_from_dict(source, default_name=str(source.get("name", "random")))
    return load_scenario(source)



# The note of a row whose automaton plan was made at finer steps than given (the fuzz
# report lists those rows by it).
REFINED_NOTE = "planned at {}x finer steps (the given ones failed)"


class _RunTimeout(BaseException):
    """The harness' wall-clock limit on one run expired (a BaseException, so a
    method's own ``except Exception`` cannot swallow it)."""


def _on_alarm(signum, frame):  # noqa: ARG001 - signal handler signature
    raise _RunTimeout


def execute(source: str | dict, spec: RunSpec, timeout: float | None = None) -> RunResult:
    """Run one spec on one scenario; never raises (failures become a status).

    ``timeout`` (s) is a wall-clock limit enforced with ``SIGALRM`` (POSIX, main
    thread): the run then becomes status ``time_limit``. It interrupts Python
    code (the automaton) but not a solver inside C code until it returns, which
    is why the MI runs also get the solver's own time limit.
    """
    start = time.perf_counter()
    name = source if isinstance(source, str) else str(source.get("name", "random"))
    alarm = bool(timeout) and hasattr(signal, "setitimer") \
        and threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGALRM, _on_alarm) if alarm else None
    try:
        scenario = _load(source)
        name = scenario.name
        from comparisons.methods import run_method

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")  # keep solver warnings out of the progress bar
            if alarm:
                signal.setitimer(signal.ITIMER_REAL, float(timeout))
            try:
                plan = run_method(scenario, spec.method, **spec.options())
            finally:
                if alarm:
                    signal.setitimer(signal.ITIMER_REAL, 0.0)
    except _RunTimeout:
        return RunResult(name, spec, _TIME_LIMIT, wall_time=time.perf_counter() - start,
                         notes=f"stopped by the harness' wall-clock limit of {timeout:g} s")
    except ImportError as exc:
        return RunResult(name, spec, _SOLVER_ERROR, wall_time=time.perf_counter() - start,
                         notes=f"not available: {exc}", exception=type(exc).__name__)
    except Exception as exc:  # noqa: BLE001 - any failure is a row, never an abort
        return RunResult(name, spec, _SOLVER_ERROR, wall_time=time.perf_counter() - start,
                         notes=f"{type(exc).__name__}: {exc}".replace("\n", " ")[:300],
                         exception=type(exc).__name__)
    finally:
        if alarm:
            signal.signal(signal.SIGALRM, previous)
    wall = time.perf_counter() - start
    status = getattr(plan.status, "value", str(plan.status))
    duration = plan.duration
    notes = ""
    if duration is not None and not math.isfinite(duration):
        duration = None
    if status == _SUCCESS and duration is None:
        status, notes = _SOLVER_ERROR, "plan reported success without a finite duration"
    if plan.failure is not None:
        notes = f"failure at xi = {plan.failure.xi:.4g} m: {plan.failure.reason}"
    extras = plan.extras or {}
    solver_status = extras.get("solver_status")
    if solver_status and not notes:
        notes = f"solver status {solver_status}"
    if extras.get("refinement", 1) > 1:  # the automaton's retry at finer steps
        notes = (notes + "; " if notes else "") + REFINED_NOTE.format(extras["refinement"])
    texts = sorted({str(w.message).split(".")[0] for w in caught
                    if not issubclass(w.category, DeprecationWarning | RuntimeWarning)})
    if texts:
        notes = (notes + "; " if notes else "") + "warning: " + "; ".join(texts)
    gap = extras.get("mip_gap", extras.get("gap"))
    has_profile = duration is not None and len(plan.xi) > 1
    check, check_time = None, 0.0
    if spec.check and status == _SUCCESS and has_profile:
        tick = time.perf_counter()
        try:
            check = plan.check().to_dict(scenario)
        except Exception as exc:  # noqa: BLE001 - a failing check is a note, not an abort
            notes = (notes + "; " if notes else "") + f"check failed: {type(exc).__name__}: {exc}"
        check_time = time.perf_counter() - tick
    return RunResult(
        name, spec, status, duration=duration,
        xi=np.asarray(plan.xi, float) if has_profile else None,
        speed=np.asarray(plan.speed, float) if has_profile else None,
        build_time=float(plan.build_time or 0.0), solve_time=float(plan.solve_time or 0.0),
        wall_time=wall, notes=notes,
        mip_gap=float(gap) if isinstance(gap, int | float) and math.isfinite(gap) else None,
        failure_xi=float(plan.failure.xi) if plan.failure is not None else None,
        failure_reason=plan.failure.reason if plan.failure is not None else "",
        check=check, check_time=check_time,
    )


def run_all(tasks: list[tuple[str | dict, RunSpec]], jobs: int = 1, progress: bool = True,
            timeout: float | None = None, *, dask: Any = None, isolate: bool = True,
            kill_grace: float | None = None) -> list[RunResult]:
    """Execute every task; the results in task order, with a tqdm bar on stderr.

    Each run executes in a worker process (``jobs`` of them, or Dask workers when
    ``dask`` is ``True`` for a LocalCluster of ``jobs`` workers, a scheduler address
    or a ``distributed.Client``); ``isolate=False`` runs in this process instead.
    ``timeout`` is the wall-clock limit per run (s): the in-process alarm stops Python
    code at it, and a worker with no answer ``kill_grace`` s later (default
    :data:`comparisons.execution.KILL_GRACE`) is killed. See :mod:`comparisons.execution`.
    A task's source is a built-in scenario name or a scenario dict.
    """
    from tqdm import tqdm

    from comparisons.execution import KILL_GRACE, run_tasks

    results: list[RunResult | None] = [None] * len(tasks)
    bar = tqdm(total=len(tasks), file=sys.stderr, disable=not progress, unit="run",
               desc="mctopp compare", dynamic_ncols=True)

    def done(i: int, result: RunResult) -> None:
        results[i] = result
        bar.set_postfix_str(_short(tasks[i][0], tasks[i][1]), refresh=False)
        bar.update()

    try:
        run_tasks(tasks, done, jobs=jobs, timeout=timeout, dask=dask, isolate=isolate,
                  grace=KILL_GRACE if kill_grace is None else kill_grace)
    finally:
        bar.close()
    return [r for r in results if r is not None]


def _short(source: str | dict, spec: RunSpec) -> str:
    from comparisons.execution import source_name

    return f"{source_name(source)}: {spec.label}"


__all__ = ["execute", "run_all"]
