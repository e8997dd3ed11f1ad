"""The comparison harness behind ``mctopp compare`` (DESIGN.md §3).

On every scenario it runs each planning method on a sequence of grids, then
checks the bound chain of the continuous problem

    T_relax  <=  T_automaton  <=  T_MI(switching cost >= 0)  <=  T_SOCP(sigma), T_toppra(sigma)

and the pointwise speed bound ``s_automaton(xi) >= s_other(xi)``.

Tolerances are taken from each method itself, never from a loose constant:

* discretisation: a method run on grids ``N < M`` changes by
  ``d = |T(N) - T(M)|``. With two grids, first-order Richardson (the Lipp-Boyd
  midpoint rule and toppra's collocation are O(dxi)) gives the error at ``N``
  as ``d M / (M - N)`` (``2 d`` for ``M = 2N``), and the same value is used at
  ``M``. With three or more grids the order ``p`` observed on the nearest
  triple (clipped to [0.5, 1]) replaces 1: ``err(N) = d / (1 - (N/M)^p)`` and,
  at the finest grid, ``err(M) = d (N/M)^p / (1 - (N/M)^p)``. This matters:
  near stance-validity edges the discretisations converge sub-linearly on
  coarse grids (observed p ~ 0.7 on random scenarios at N = 50..200). For
  speeds, ``d`` is the largest difference of the two profiles over the union
  of their nodes (``b`` linear between nodes), with the same factor. With
  three or more grids the duration tolerance is at least the first-order
  envelope ``C / N``, ``C`` the steepest ``|dT / d(1/N)|`` between any two
  grids of the series: convergence can stall on one pair (tripod_3d: T(100)
  ~ T(200), then T(400) moves by 2e-3 s towards the automaton).
* solver: :data:`SOLVER_REL_TOL` relative on durations (interior-point and
  simplex optimality tolerances are <= 1e-8 on the objective; 1e-6 leaves a
  margin for the sqrt in the time objective), :data:`MI_REL_TOL` for
  branch-and-bound (HiGHS' default relative MIP gap, 1e-4; a proven gap
  reported by the solver is used when larger), and
  ``SPEED_B_TOL * b_cap`` on ``b = s^2`` for pointwise checks (interior-point
  feasibility ~1e-8 in ``b`` is ``sqrt(1e-8) s_max = 1e-4 s_max`` in speed at
  ``b = 0``).
* the automaton: the spread of its durations over the oracle backends plus
  :data:`SOLVER_REL_TOL`.

Checks on one grid (relaxation <= MI <= SOCP on the same grid) are exact
discrete inequalities and carry only solver tolerances.

Every run is isolated: a method whose import fails or that raises becomes a
row with status ``solver_error`` and the message in ``notes``; nothing aborts
the sweep. Runs are independent tasks, each executed in a worker process that
the harness owns (``--jobs`` of them), or as Dask tasks (``--dask [ADDRESS]``);
a worker that crashes (segfault, abort, out of memory) turns its run into a
``solver_error`` row and one that outlives the wall-clock limit is killed from
outside, a ``time_limit`` row; the sweep goes on with a fresh worker
(:mod:`comparisons.execution`).
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import math
import platform
import signal
import sys
import threading
import time
import warnings
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from comparisons.environment import cpu_model, package_versions

# -- tolerances (see module docstring for the reasons) -------------------------
SOLVER_REL_TOL = 1e-6
MI_REL_TOL = 1e-4
SPEED_B_TOL = 1e-8
# Shifts of the shifted geometric means in the report (qpbenchmark habit):
# compute times in seconds shifted by 10 ms, so sub-millisecond runs do not
# dominate; duration ratios T / T_automaton are >= ~1 and need no shift.
SGM_TIME_SHIFT = 0.01

METHOD_ORDER = ("automaton", "relaxation", "mi", "socp", "toppra")

CSV_COLUMNS = [
    "scenario", "method", "backend", "schedule", "grid", "switch_cost", "status", "duration",
    "gap", "gap_rel", "tolerance", "speed_tolerance", "bound_holds", "build_time",
    "solve_time", "wall_time", "versions", "notes",
]


# -- run specification and result ----------------------------------------------
@dataclass(frozen=True)
class RunSpec:
    """One planning run: method and its options (grid ``None`` for the automaton)."""

    method: str
    backend: str | None = None     # oracle backend, SOCP backend or MI solver
    schedule: str | None = None
    grid: int | None = None
    switch_cost: float = 0.0
    time_limit: float | None = None
    check: bool = False            # also run Plan.check() on a success (mctopp fuzz)

    def options(self) -> dict[str, Any]:
        opts: dict[str, Any] = {"grid": self.grid}
        if self.method in ("automaton", "socp"):
            opts["backend"] = self.backend
        if self.method in ("socp", "toppra"):
            opts["schedule"] = self.schedule
        if self.method == "mi":
            opts.update(solver=self.backend, switch_cost=self.switch_cost,
                        time_limit=self.time_limit)
        return opts

    @property
    def series(self) -> tuple:
        """Everything but the grid: runs of one series differ only in N."""
        return (self.method, self.backend, self.schedule, self.switch_cost)

    @property
    def label(self) -> str:
        parts = [self.method]
        if self.backend:
            parts.append(self.backend)
        if self.schedule:
            parts.append(self.schedule)
        if self.switch_cost:
            parts.append(f"lambda={self.switch_cost:g}")
        if self.grid:
            parts.append(f"N={self.grid}")
        return "/".join(parts)


@dataclass
class RunResult:
    """What the harness keeps of a Plan (light enough to cross processes)."""

    scenario: str
    spec: RunSpec
    status: str
    duration: float | None = None
    xi: np.ndarray | None = None
    speed: np.ndarray | None = None
    build_time: float = 0.0
    solve_time: float = 0.0
    wall_time: float = 0.0
    notes: str = ""
    mip_gap: float | None = None
    failure_xi: float | None = None   # Plan.failure, when the method reports one
    failure_reason: str = ""
    check: dict[str, Any] | None = None  # FeasibilityReport.to_dict() (spec.check, success)
    check_time: float = 0.0
    exception: str = ""  # type name when the run raised (the row is then solver_error)
    # filled by the analysis
    gap: float | None = None
    gap_rel: float | None = None
    tolerance: float | None = None
    speed_tolerance: float | None = None
    bound_holds: bool | None = None

    @property
    def ok(self) -> bool:
        return self.status == "success" and self.duration is not None


@dataclass
class Check:
    """One bound check: ``lhs <= rhs + tol`` (values in seconds or m/s)."""

    scenario: str
    name: str
    lhs: str
    rhs: str
    grid: int | None
    lhs_value: float | None
    rhs_value: float | None
    tol: float | None
    holds: bool | None  # None: not verifiable (a partner run failed, so no tolerance)
    message: str = ""


@dataclass
class Settings:
    """What a sweep runs; see :func:`quick_settings` and :func:`full_settings`."""

    name: str
    grids: list[int]
    mi_grids: list[int]
    oracle_backends: list[str]
    socp_backends: list[str]
    schedules: list[str]            # "auto*" variants; single-stance ones are added per scenario
    single_stances: bool
    toppra: bool = True
    mi_solvers: list[str] = field(default_factory=list)
    switch_costs: list[float] = field(default_factory=lambda: [0.0])
    switch_cost_solvers: list[str] = field(default_factory=list)
    mi_time_limit: float | None = None
    relaxation: bool = True
    run_timeout: float | None = None  # harness wall-clock limit per run (s)
    mi_max_grid: dict[str, int] = field(default_factory=dict)  # slow solvers: largest N

    def describe(self) -> str:
        single = " + single:<stance valid on the whole path>" if self.single_stances else ""
        return (f"mode {self.name}; grids {self.grids}; MI grids {self.mi_grids}; "
                f"oracle backends {self.oracle_backends}; SOCP backends {self.socp_backends}; "
                f"schedules {self.schedules}{single}; toppra {'on' if self.toppra else 'off'}; "
                f"MI solvers {self.mi_solvers or 'none'} (switching costs {self.switch_costs} "
                f"s/switch with {self.switch_cost_solvers or 'none'}; largest N "
                f"{self.mi_max_grid or 'all'}), MI time limit "
                f"{self.mi_time_limit} s; relaxation {'on' if self.relaxation else 'off'}; "
                f"wall-clock limit per run {self.run_timeout} s")


def quick_settings(grids: Sequence[int] | None = None) -> Settings:
    """What CI runs: small grids, the cheap backends, MI at small N with a time limit.

    N = 50 and 100: at N = 25 the SOCP on ``hill_single`` is still pre-asymptotic
    (T(25) ~ T(50) but T(100) - T(50) = 4e-3 s), so a 25/50 tolerance is too small.
    """
    g = _grid_sequence(grids, default=50, count=3)
    return Settings(
        name="quick", grids=g, mi_grids=[n for n in g if n <= 100] or g[:2],
        oracle_backends=["faces", "lp-warm"], socp_backends=["cvxpy", "casadi"],
        schedules=["auto"], single_stances=True, mi_solvers=["scip", "highs"],
        switch_costs=[0.0, 0.05], switch_cost_solvers=["scip"], mi_time_limit=60.0,
        run_timeout=120.0,
    )


def gate_settings() -> Settings:
    """The CI gate of tests/test_bounds.py: the quick chain with one backend per
    method (backend agreement is tested in the methods' own tests)."""
    s = quick_settings()
    s.name, s.oracle_backends, s.socp_backends, s.mi_solvers = "gate", ["faces"], ["cvxpy"], \
        ["scip"]
    return s


def full_settings(grids: Sequence[int] | None = None) -> Settings:
    """Every backend, schedule and solver on a longer grid sequence."""
    g = _grid_sequence(grids, default=50, count=4)
    return Settings(
        name="full", grids=g, mi_grids=[n for n in g if n <= 200] or g[:2],
        oracle_backends=["faces", "lp-warm", "lp-cold"], socp_backends=["cvxpy", "casadi"],
        schedules=["auto", "auto-after", "auto-before"], single_stances=True,
        mi_solvers=["scip", "bonmin", "highs"], switch_costs=[0.0, 0.05],
        switch_cost_solvers=["scip", "bonmin"], mi_time_limit=60.0, run_timeout=300.0,
        mi_max_grid={"bonmin": 100},
    )


def random_settings(grids: Sequence[int] | None = None) -> Settings:
    """For random scenarios: automaton, SOCP/toppra on the automaton schedule, relaxation,
    and the HiGHS MI on the same grids: the one feasible method that still runs when
    the automaton finds a path untraversable (no schedule can be derived then), so the
    verdict "infeasible" is cross-checked on every such scenario."""
    g = _grid_sequence(grids, default=50, count=3)
    return Settings(
        name="random", grids=g, mi_grids=g, oracle_backends=["faces"],
        socp_backends=["cvxpy"], schedules=["auto"], single_stances=False, run_timeout=60.0,
        mi_solvers=["highs"], mi_time_limit=30.0,
    )


def _grid_sequence(grids: Sequence[int] | None, default: int, count: int = 2) -> list[int]:
    """``[N, 2N, ...]`` from one N; a given list is sorted (at least two grids)."""
    if not grids:
        return [default * 2**k for k in range(count)]
    grids = sorted({int(n) for n in grids})
    if len(grids) == 1:
        grids = [grids[0], 2 * grids[0]]
    return grids


def _covers_path(stance, length: float) -> bool:
    """Whether the stance's validity intervals cover ``[0, L]``."""
    reach = 0.0
    for lo, hi in sorted(stance.valid):
        if lo > reach + 1e-12:
            return False
        reach = max(reach, hi)
    return reach >= length - 1e-12


def plan_runs(scenario, settings: Settings) -> list[RunSpec]:
    """The runs of one scenario under ``settings`` (sorted, deterministic)."""
    runs = [RunSpec("automaton", backend=b) for b in settings.oracle_backends]
    schedules = list(settings.schedules)
    if settings.single_stances:
        schedules += [f"single:{s.name}" for s in scenario.stances
                      if _covers_path(s, scenario.length)]
    for n in settings.grids:
        if settings.relaxation:
            runs.append(RunSpec("relaxation", grid=n))
        for sched in schedules:
            runs += [RunSpec("socp", backend=b, schedule=sched, grid=n)
                     for b in settings.socp_backends]
            if settings.toppra:
                runs.append(RunSpec("toppra", schedule=sched, grid=n))
    for n in settings.mi_grids:
        for solver in settings.mi_solvers:
            for lam in settings.switch_costs:
                if lam and solver not in settings.switch_cost_solvers:
                    continue
                if n > settings.mi_max_grid.get(solver, n):
                    continue
                runs.append(RunSpec("mi", backend=solver, grid=n, switch_cost=lam,
                                    time_limit=settings.mi_time_limit))
    return runs


# -- executing one run -----------------------------------------------------------
def _load(source: str | dict):
    from formulations.scenario_io import load_scenario, scenario_from_dict

    if isinstance(source, dict):
        return scenario_from_dict(source, default_name=str(source.get("name", "random")))
    return load_scenario(source)


# Per-process cache of the automaton plan (faces backend) that the auto*
# schedules are derived from, so each process computes it once per scenario.
_AUTOMATON_CACHE: dict[tuple, Any] = {}


def _cache_key(scenario) -> tuple:
    return (scenario.name, repr(sorted(scenario.source.items())) if scenario.source else "")


def _cached_automaton(scenario):
    """The faces-backend automaton plan of ``scenario`` (None if it cannot be made:
    the method then derives the schedule itself and reports the reason)."""
    key = _cache_key(scenario)
    if key not in _AUTOMATON_CACHE:
        from comparisons.methods import run_method

        try:
            _AUTOMATON_CACHE[key] = run_method(scenario, "automaton", backend="faces")
        except Exception:  # noqa: BLE001 - the SOCP/toppra run reports it
            _AUTOMATON_CACHE[key] = None
    return _AUTOMATON_CACHE[key]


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
                options = spec.options()
                if spec.method in ("socp", "toppra") and (spec.schedule or "").startswith("auto"):
                    options["automaton_plan"] = _cached_automaton(scenario)
                plan = run_method(scenario, spec.method, **options)
                if spec.method == "automaton" and spec.backend == "faces":
                    _AUTOMATON_CACHE[_cache_key(scenario)] = plan
            finally:
                if alarm:
                    signal.setitimer(signal.ITIMER_REAL, 0.0)
    except _RunTimeout:
        return RunResult(name, spec, "time_limit", wall_time=time.perf_counter() - start,
                         notes=f"stopped by the harness' wall-clock limit of {timeout:g} s")
    except ImportError as exc:
        return RunResult(name, spec, "solver_error", wall_time=time.perf_counter() - start,
                         notes=f"not available: {exc}", exception=type(exc).__name__)
    except Exception as exc:  # noqa: BLE001 - any failure is a row, never an abort
        return RunResult(name, spec, "solver_error", wall_time=time.perf_counter() - start,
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
    if status == "success" and duration is None:
        status, notes = "solver_error", "plan reported success without a finite duration"
    if plan.failure is not None:
        notes = f"failure at xi = {plan.failure.xi:.4g} m: {plan.failure.reason}"
    extras = plan.extras or {}
    solver_status = extras.get("solver_status")
    if solver_status and not notes:
        notes = f"solver status {solver_status}"
    texts = sorted({str(w.message).split(".")[0] for w in caught
                    if not issubclass(w.category, DeprecationWarning | RuntimeWarning)})
    if texts:
        notes = (notes + "; " if notes else "") + "warning: " + "; ".join(texts)
    gap = extras.get("mip_gap", extras.get("gap"))
    has_profile = duration is not None and len(plan.xi) > 1
    check, check_time = None, 0.0
    if spec.check and status == "success" and has_profile:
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


# -- analysis --------------------------------------------------------------------
def _b_interp(xi_ref: np.ndarray, speed_ref: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """Speed of a profile at ``xi``: ``b`` is linear between samples (constant u)."""
    return np.sqrt(np.maximum(np.interp(xi, xi_ref, speed_ref**2), 0.0))


def _solver_tol(r: RunResult) -> float:
    rel = MI_REL_TOL if r.spec.method == "mi" else SOLVER_REL_TOL
    if r.mip_gap is not None:
        rel = max(rel, r.mip_gap)
    return rel * abs(r.duration or 0.0)


# Orders of convergence allowed when estimated from three grids: at most the
# formal order 1 of the O(dxi) discretisations (no credit for super-convergence),
# at least 0.5 (an observed order below that, or no decrease, is noise or a
# pre-asymptotic grid: 0.5 gives the generous factor 1 / (1 - 2^-0.5) = 3.4).
P_FORMAL, P_MIN = 1.0, 0.5


def _observed_order(t: Sequence[float], g: Sequence[int]) -> float:
    """Order ``p`` from three grids ``g0 < g1 < g2`` (``T = T* + C N^-p``), clipped."""
    d1, d2 = abs(t[0] - t[1]), abs(t[1] - t[2])
    if d1 <= 0.0 or d2 <= 0.0:
        return P_FORMAL if d2 <= d1 else P_MIN
    p = math.log(d1 / d2) / math.log(g[1] / g[0])
    return min(P_FORMAL, max(P_MIN, p))


def _speed_diff(a: RunResult, b: RunResult) -> float | None:
    if a.xi is None or b.xi is None:
        return None
    nodes = np.union1d(a.xi, b.xi)
    return float(np.max(np.abs(_b_interp(a.xi, a.speed, nodes)
                               - _b_interp(b.xi, b.speed, nodes))))


def _discretisation_tolerances(results: list[RunResult], b_cap: float) -> None:
    """Fill ``tolerance`` and ``speed_tolerance`` of every gridded run (module docstring).

    Series of two grids: first-order Richardson, ``d M / (M - N)`` at both.
    Series of three or more: the observed order ``p`` of the nearest triple
    (clipped to [P_MIN, P_FORMAL]) gives ``err(N) = d / (1 - (N/M)^p)`` for a grid
    with a finer partner ``M`` and ``err(M) = d (N/M)^p / (1 - (N/M)^p)`` at the
    finest grid (Richardson with the observed order, as in Roache's grid
    convergence index without its safety factor). With three or more grids the
    tolerance is the larger of that and the first-order envelope ``C / N``,
    ``C = max |T(N_a) - T(N_b)| / |1/N_a - 1/N_b|`` over all pairs of the series.
    """
    series: dict[tuple, list[RunResult]] = defaultdict(list)
    for r in results:
        if r.spec.grid is not None and r.ok:
            series[r.spec.series].append(r)
    speed_floor = math.sqrt(SPEED_B_TOL * b_cap)
    for runs in series.values():
        runs.sort(key=lambda r: r.spec.grid)
        if len(runs) < 2:
            continue  # no partner grid: the tolerance stays unknown (None)
        t = [r.duration for r in runs]
        g = [r.spec.grid for r in runs]
        last = len(runs) - 1
        envelope_c = max(abs(t[a] - t[b]) / (1.0 / g[a] - 1.0 / g[b])
                         for a in range(len(runs)) for b in range(a + 1, len(runs)))
        for i, r in enumerate(runs):
            j = i + 1 if i < last else i - 1          # partner
            lo, hi = min(i, j), max(i, j)
            d = abs(t[lo] - t[hi])
            if len(runs) < 3:
                factor = g[hi] / (g[hi] - g[lo])      # order 1, used at both grids
            else:
                k = min(max(lo - (1 if hi == last and lo > 0 else 0), 0), last - 2)
                p = _observed_order(t[k:k + 3], g[k:k + 3])
                q = (g[lo] / g[hi]) ** p
                factor = 1.0 / (1.0 - q) if i == lo else q / (1.0 - q)
            # first-order envelope: |T(N) - T*| <= C / N with C the steepest observed
            # |dT / d(1/N)| over all pairs; catches a stalled pair (T(N) ~ T(2N) but
            # T(4N) moves, seen on tripod_3d at N = 100, 200, 400)
            envelope = envelope_c / r.spec.grid if len(runs) >= 3 else 0.0
            r.tolerance = max(d * factor, envelope) + _solver_tol(r)
            sd = _speed_diff(runs[lo], runs[hi])
            if sd is not None:
                r.speed_tolerance = sd * factor + speed_floor


def _automaton_reference(results: list[RunResult]) -> tuple[RunResult | None, float]:
    """The automaton run used as reference (faces first) and its tolerance."""
    auto = [r for r in results if r.spec.method == "automaton"]
    ok = [r for r in auto if r.ok]
    if not ok:
        verdict = [r for r in auto if r.status == "infeasible"]
        return (verdict[0] if verdict else None), 0.0
    ref = next((r for r in ok if r.spec.backend == "faces"), ok[0])
    spread = max(abs(r.duration - ref.duration) for r in ok)
    tol = spread + SOLVER_REL_TOL * ref.duration
    for r in ok:
        r.tolerance = tol
    return ref, tol


# MI solvers that minimise time exactly (the highs variant maximises sum b and
# only then evaluates the time: its plan is feasible, not minimum-time).
EXACT_MI = ("scip", "bonmin", "relax-round")


def analyse(results: list[RunResult], b_cap: float) -> list[Check]:
    """Gaps, tolerances and the bound checks of one scenario (mutates ``results``)."""
    if not results:
        return []
    scen = results[0].scenario
    checks: list[Check] = []
    _discretisation_tolerances(results, b_cap)

    def add(name, lhs, rhs, grid, lv, rv, tol, holds, msg=""):
        checks.append(Check(scen, name, lhs, rhs, grid, lv, rv, tol,
                            None if holds is None else bool(holds), msg))

    others = [r for r in results if r.spec.method != "automaton"]
    by_grid: dict[int, list[RunResult]] = defaultdict(list)
    for r in others:
        by_grid[r.spec.grid].append(r)

    # same grid, no automaton needed: relax <= MI(0) <= SOCP(sigma), MI(0) <= MI(lambda)
    for n, runs in sorted(by_grid.items(), key=lambda kv: kv[0] or 0):
        relax = [r for r in runs if r.spec.method == "relaxation" and r.ok]
        mi_ok = [r for r in runs if r.spec.method == "mi" and r.ok]
        mi0 = [r for r in mi_ok if not r.spec.switch_cost and r.spec.backend in EXACT_MI]
        for lo in relax:
            for hi in (r for r in mi_ok if not r.spec.switch_cost):
                tol = _solver_tol(lo) + _solver_tol(hi)
                add("relax_le_mi", lo.spec.label, hi.spec.label, n, lo.duration, hi.duration, tol,
                    lo.duration <= hi.duration + tol)
        for lo in mi0:
            for hi in runs:
                if hi.spec.method == "socp" and hi.ok:
                    tol = _solver_tol(lo) + _solver_tol(hi)
                    add("mi_le_socp", lo.spec.label, hi.spec.label, n, lo.duration, hi.duration,
                        tol, lo.duration <= hi.duration + tol)
                elif hi.spec.method == "toppra" and hi.ok:
                    if lo.tolerance is None or hi.tolerance is None:
                        add("mi_le_toppra", lo.spec.label, hi.spec.label, n, lo.duration,
                            hi.duration, None, None, "no tolerance: a partner grid failed")
                        continue
                    tol = lo.tolerance + hi.tolerance
                    add("mi_le_toppra", lo.spec.label, hi.spec.label, n, lo.duration,
                        hi.duration, tol, lo.duration <= hi.duration + tol)
            for hi in mi_ok:
                if hi.spec.switch_cost and hi.spec.backend == lo.spec.backend:
                    tol = _solver_tol(lo) + _solver_tol(hi)
                    add("mi_le_mi_switch_cost", lo.spec.label, hi.spec.label, n, lo.duration,
                        hi.duration, tol, lo.duration <= hi.duration + tol)

    ref, auto_tol = _automaton_reference(results)
    auto_runs = [r for r in results if r.spec.method == "automaton"]
    if ref is None:
        add("automaton_available", "automaton", "", None, None, None, None, False,
            "no automaton verdict: " + "; ".join(f"{r.spec.backend}: {r.status} {r.notes}"
                                                 for r in auto_runs)[:300])
        _row_verdicts(results, checks)
        return checks
    verdicts = {r.status for r in auto_runs}
    if len(verdicts) > 1:
        add("automaton_backends_agree", "automaton", "automaton", None, None, None, None, False,
            "; ".join(f"{r.spec.backend}: {r.status}" for r in auto_runs))

    if ref.status == "infeasible":
        # untraversable: every feasible method must say so. A schedule cannot be
        # derived from an infeasible automaton plan, so those runs are not counted.
        # The relaxation is exempt: it takes (u, b) in the convex hull of the
        # stances' polygons, across b too, so it can bridge speed ranges that no
        # stance (nor chatter at fixed b) admits.
        for r in others:
            if (r.spec.schedule or "").startswith("auto") and r.status == "solver_error" \
                    and "ScheduleError" in r.notes:
                continue
            if r.spec.method == "relaxation":
                continue
            holds = r.status == "infeasible"
            add("infeasible_consistent", "automaton", r.spec.label, r.spec.grid, None, None, None,
                holds, "" if holds else f"automaton infeasible but {r.spec.label}: {r.status} "
                f"{r.notes}")
        _row_verdicts(results, checks)
        return checks

    T = ref.duration
    for r in results:
        if r.ok:
            r.gap = r.duration - T
            r.gap_rel = r.gap / T if T > 0 else None

    # T_relax <= T_automaton;  T_automaton <= T_MI, T_SOCP, T_toppra
    for r in others:
        if r.spec.method == "relaxation" and r.ok:
            name, lv, rv = "relax_le_automaton", r.duration, T
            lhs, rhs = r.spec.label, "automaton"
        elif r.spec.method in ("mi", "socp", "toppra") and r.duration is not None and \
                r.status in ("success", "time_limit"):
            name, lv, rv = "automaton_le_" + r.spec.method, T, r.duration
            lhs, rhs = "automaton", r.spec.label
        else:
            continue
        tol_r = r.tolerance
        if tol_r is None and r.status == "time_limit":
            # an incumbent is an upper bound on T_MI(N); borrow the largest tolerance of
            # its series (coarser grids carry larger errors); none: not checkable
            mates = [m.tolerance for m in others if m.spec.series == r.spec.series
                     and m.tolerance is not None]
            if not mates:
                continue
            tol_r = max(mates)
        if tol_r is None:
            add(name, lhs, rhs, r.spec.grid, lv, rv, None, None,
                "no tolerance: the partner grid of this series failed")
            continue
        tol = tol_r + auto_tol
        add(name, lhs, rhs, r.spec.grid, lv, rv, tol, lv <= rv + tol)

    # pointwise s_automaton(xi) >= s_other(xi) for every *feasible* method. Not for
    # the relaxation: with z in [0, 1] it mixes stances at different (u, b), i.e. it
    # convexifies in b too, which the automaton's chatter (convex in u at fixed b,
    # DESIGN.md §2(a)) does not; only its duration is a bound (T_relax <= T_automaton).
    if ref.xi is not None:
        for r in others:
            if not r.ok or r.xi is None or r.spec.method == "relaxation":
                continue
            excess = r.speed - _b_interp(ref.xi, ref.speed, r.xi)
            k = int(np.argmax(excess))
            where = f"s_other - s_automaton = {excess[k]:.3g} m/s at xi = {r.xi[k]:.4g} m"
            if r.speed_tolerance is None:
                add("speed_pointwise", r.spec.label, "automaton", r.spec.grid, float(excess[k]),
                    0.0, None, None, "no tolerance: the partner grid failed; " + where)
                continue
            holds = excess[k] <= r.speed_tolerance
            add("speed_pointwise", r.spec.label, "automaton", r.spec.grid, float(excess[k]), 0.0,
                r.speed_tolerance, holds, "" if holds else where)

    # T_MI(N) -> T_automaton without switching cost: the gap must not grow
    series: dict[tuple, list[RunResult]] = defaultdict(list)
    for r in others:
        if r.spec.method == "mi" and not r.spec.switch_cost and r.ok \
                and r.spec.backend in EXACT_MI:
            series[r.spec.series].append(r)
    for runs in series.values():
        runs.sort(key=lambda r: r.spec.grid)
        if len(runs) < 2:
            continue
        coarse, fine = runs[0], runs[-1]
        tol = _solver_tol(coarse) + _solver_tol(fine) + auto_tol
        gaps = ", ".join(f"N={r.spec.grid}: {r.gap:+.3e} s" for r in runs)
        add("mi_converges", coarse.spec.label, fine.spec.label, fine.spec.grid, abs(fine.gap),
            abs(coarse.gap), tol, abs(fine.gap) <= abs(coarse.gap) + tol, gaps)

    _row_verdicts(results, checks)
    return checks


def _row_verdicts(results: list[RunResult], checks: list[Check]) -> None:
    """``bound_holds`` of a row: all checks naming it hold (None if none does)."""
    for r in results:
        mine = [c.holds for c in checks if r.spec.label in (c.lhs, c.rhs)
                and (c.grid == r.spec.grid or r.spec.grid is None)]
        if r.spec.method == "automaton":
            mine = [c.holds for c in checks
                    if c.name in ("automaton_backends_agree", "automaton_available")]
        mine = [m for m in mine if m is not None]
        r.bound_holds = all(mine) if mine else None


# -- versions, machine -------------------------------------------------------------
_PACKAGES = ["numpy", "scipy", "highspy", "cvxpy", "clarabel", "PySCIPOpt", "casadi", "toppra",
             "pandas", "tqdm"]
_METHOD_PACKAGES = {
    ("automaton", None): ["mctopp", "numpy", "scipy", "highspy"],
    ("socp", "cvxpy"): ["cvxpy", "clarabel"], ("socp", "casadi"): ["casadi"],
    ("toppra", None): ["toppra"], ("relaxation", None): ["cvxpy", "clarabel"],
    ("mi", "scip"): ["cvxpy", "PySCIPOpt"], ("mi", "bonmin"): ["casadi"],
    ("mi", "highs"): ["highspy"],
}


def harness_versions() -> dict[str, str]:
    return package_versions(["mctopp", *_PACKAGES])


def _row_versions(spec: RunSpec, versions: dict[str, str]) -> str:
    key = (spec.method, spec.backend if spec.method in ("socp", "mi") else None)
    names = _METHOD_PACKAGES.get(key, ["mctopp"])
    return " ".join(f"{n}={versions.get(n, '?')}" for n in names)


# -- output ------------------------------------------------------------------------
def _fmt(value: float | None, spec: str = ".6g") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return format(value, spec)


def _sort_key(r: RunResult) -> tuple:
    s = r.spec
    return (r.scenario, METHOD_ORDER.index(s.method) if s.method in METHOD_ORDER else 99,
            s.backend or "", s.schedule or "", s.switch_cost, s.grid or 0)


def write_csv(path: FilePath, results: list[RunResult], versions: dict[str, str]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(CSV_COLUMNS)
        for r in sorted(results, key=_sort_key):
            s = r.spec
            writer.writerow([
                r.scenario, s.method, s.backend or "", s.schedule or "",
                s.grid if s.grid is not None else "", _fmt(s.switch_cost, "g"), r.status,
                _fmt(r.duration, ".9g"), _fmt(r.gap, ".3e"), _fmt(r.gap_rel, ".3e"),
                _fmt(r.tolerance, ".3e"), _fmt(r.speed_tolerance, ".3e"),
                "" if r.bound_holds is None else str(r.bound_holds).lower(),
                _fmt(r.build_time, ".4g"), _fmt(r.solve_time, ".4g"), _fmt(r.wall_time, ".4g"),
                _row_versions(s, versions), r.notes,
            ])


def shifted_geometric_mean(values: Iterable[float], shift: float) -> float:
    """``exp(mean(log(v + shift))) - shift``."""
    v = np.asarray(list(values), float)
    if v.size == 0:
        return float("nan")
    return float(np.exp(np.mean(np.log(v + shift))) - shift)


def write_markdown(path: FilePath, results: list[RunResult], checks: list[Check],
                   settings: Settings, versions: dict[str, str], elapsed: float,
                   command: str, jobs: int, extra_notes: Sequence[str] = ()) -> None:
    now = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    failed = [c for c in checks if c.holds is False]
    unverified = [c for c in checks if c.holds is None]
    scenarios = sorted({r.scenario for r in results})
    lines = [
        "# mctopp comparison",
        "",
        f"- date: {now}",
        f"- command: `{command}` ({len(results)} runs, {elapsed:.1f} s wall time, {jobs} job(s))",
        f"- machine: {cpu_model()}, {_cpu_count()} logical CPUs, "
        f"{platform.system()} {platform.release()}",
        "- packages: " + ", ".join(f"{k} {v}" for k, v in versions.items()),
        f"- settings: {settings.describe()}",
        f"- scenarios: {len(scenarios)}; bound checks: {len(checks)}, "
        f"{len(checks) - len(failed) - len(unverified)} hold, {len(failed)} fail, "
        f"{len(unverified)} unverified (a partner run failed, so no tolerance)",
        "",
        "Tolerances: a gridded run's `tolerance` is the Richardson error estimate of "
        "its own series: with two grids N < M, |T(N) - T(M)| M/(M-N) (twice the N vs 2N "
        "change) at both; with three or more, d / (1 - (N/M)^p) at N and "
        "d (N/M)^p / (1 - (N/M)^p) at the finest grid, p the order observed on the "
        f"nearest three grids clipped to [{P_MIN:g}, {P_FORMAL:g}], and at least the "
        "first-order envelope C/N (C = the largest |T(N_a) - T(N_b)| / |1/N_a - 1/N_b| of "
        "the series); plus the solver tolerance "
        f"({SOLVER_REL_TOL:g} relative; MI {MI_REL_TOL:g} or the reported gap); "
        "`speed tol` is the same estimate on speeds (largest difference over the union "
        "of both grids' nodes) plus "
        f"sqrt({SPEED_B_TOL:g} b_cap). The automaton's tolerance is the spread of its "
        f"durations over oracle backends plus {SOLVER_REL_TOL:g} relative. `gap` is "
        "T - T_automaton (s). Same-grid checks (relaxation <= MI <= SOCP) use solver "
        "tolerances only.",
        "",
        "## Bound checks",
        "",
    ]
    by_name: dict[str, list[Check]] = defaultdict(list)
    for c in checks:
        by_name[c.name].append(c)
    lines += ["| check | meaning | runs | hold | fail | unverified |",
              "|---|---|---:|---:|---:|---:|"]
    meaning = {
        "relax_le_automaton": "T_relax(N) <= T_automaton + tol",
        "automaton_le_mi": "T_automaton <= T_MI(N) + tol",
        "automaton_le_socp": "T_automaton <= T_SOCP(sigma, N) + tol",
        "automaton_le_toppra": "T_automaton <= T_toppra(sigma, N) + tol",
        "relax_le_mi": "T_relax(N) <= T_MI(N) (same grid)",
        "mi_le_socp": "T_MI(N) <= T_SOCP(sigma, N) (same grid)",
        "mi_le_toppra": "T_MI(N) <= T_toppra(sigma, N) + tol",
        "mi_le_mi_switch_cost": "T_MI(N, 0) <= T_MI(N, lambda)",
        "speed_pointwise": "s_other(xi_k) <= s_automaton(xi_k) + speed tol (not the relaxation)",
        "mi_converges": "|T_MI(N_max) - T_auto| <= |T_MI(N_min) - T_auto| + tol",
        "infeasible_consistent": "automaton infeasible => method infeasible (not the relaxation)",
        "automaton_backends_agree": "oracle backends give the same verdict",
        "automaton_available": "the automaton produced a plan or an infeasibility verdict",
    }
    for name in sorted(by_name):
        cs = by_name[name]
        nf = sum(c.holds is False for c in cs)
        nu = sum(c.holds is None for c in cs)
        lines.append(f"| {name} | {meaning.get(name, '')} | {len(cs)} | {len(cs) - nf - nu} | "
                     f"{nf} | {nu} |")
    for title, group in (("Failures", failed), ("Unverified", unverified)):
        if not group:
            continue
        lines += ["", f"{title}:", ""]
        for c in group[:200]:
            values = ", ".join(f"{k} {_fmt(v, f)}" for k, v, f in (
                ("lhs", c.lhs_value, ".6g"), ("rhs", c.rhs_value, ".6g"), ("tol", c.tol, ".3g"))
                if v is not None)
            lines.append(f"- {c.scenario}: {c.name}: {c.lhs}" + (f" vs {c.rhs}" if c.rhs else "")
                         + (f" (N={c.grid})" if c.grid else "") + (f": {values}" if values else "")
                         + (f". {c.message}" if c.message else ""))
        if len(group) > 200:
            lines.append(f"- ... and {len(group) - 200} more (see the CSV)")
    conv = [c for c in checks if c.name == "mi_converges"]
    if conv:
        lines += ["", "## Convergence of T_MI(N) towards T_automaton (no switching cost)", ""]
        for c in conv:
            lines.append(f"- {c.scenario} / {c.lhs.rsplit('/', 1)[0]}: {c.message} "
                         f"({'non-increasing' if c.holds else 'GROWS'})")

    lines += _status_summary(results)
    lines += _timing_summary(results)
    if len(scenarios) <= 30:
        for scen in scenarios:
            lines += _scenario_table(scen, [r for r in results if r.scenario == scen])
    lines += ["", "## Known limitations", ""]
    lines += [f"- {n}" for n in _limitations(results, settings, extra_notes)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _cpu_count() -> int:
    import os

    return os.cpu_count() or 1


def _status_summary(results: list[RunResult]) -> list[str]:
    counts: dict[tuple, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for r in results:
        counts[(r.spec.method, r.spec.backend or "")][r.status] += 1
    statuses = ["success", "infeasible", "time_limit", "solver_error"]
    lines = ["", "## Statuses", "", "| method | backend | " + " | ".join(statuses) + " |",
             "|---|---|" + "---:|" * len(statuses)]
    for (m, b), c in sorted(counts.items(), key=lambda kv: (METHOD_ORDER.index(kv[0][0])
                                                             if kv[0][0] in METHOD_ORDER else 99,
                                                             kv[0][1])):
        lines.append(f"| {m} | {b} | " + " | ".join(str(c.get(s, 0)) for s in statuses) + " |")
    return lines


def _timing_summary(results: list[RunResult]) -> list[str]:
    groups: dict[tuple, list[RunResult]] = defaultdict(list)
    for r in results:
        if r.ok:
            key = (r.spec.method, r.spec.backend or "", _schedule_kind(r.spec.schedule),
                   r.spec.grid or 0)
            groups[key].append(r)
    lines = [
        "", "## Timings and durations (shifted geometric means over scenarios)", "",
        f"Compute time = build + solve (s), shifted geometric mean with shift {SGM_TIME_SHIFT:g} s "
        "(exp(mean(log(t + shift))) - shift); `T/T_auto` = geometric mean of the traversal "
        "duration over the automaton's (dimensionless, shift 0) on scenarios where both succeeded.",
        "", "| method | backend | schedule | N | successes | compute time (s) | T/T_auto |",
        "|---|---|---|---:|---:|---:|---:|",
    ]
    for key in sorted(groups, key=lambda k: (METHOD_ORDER.index(k[0]) if k[0] in METHOD_ORDER
                                             else 99, k[1], k[2], k[3])):
        rs = groups[key]
        t = shifted_geometric_mean([r.build_time + r.solve_time for r in rs], SGM_TIME_SHIFT)
        ratios = [1.0 + r.gap_rel for r in rs if r.gap_rel is not None and 1.0 + r.gap_rel > 0]
        ratio = shifted_geometric_mean(ratios, 0.0) if ratios else None
        lines.append(f"| {key[0]} | {key[1]} | {key[2]} | {key[3] or ''} | {len(rs)} | "
                     f"{t:.4g} | {_fmt(ratio, '.5f')} |")
    return lines


def _schedule_kind(schedule: str | None) -> str:
    if not schedule:
        return ""
    return "single" if schedule.startswith("single:") else schedule


def _scenario_table(scen: str, rows: list[RunResult]) -> list[str]:
    lines = [
        "", f"## {scen}", "",
        "| method | backend | schedule | N | lambda | status | T (s) | gap (s) | tol (s) | "
        "speed tol (m/s) | bounds | build (s) | solve (s) | notes |",
        "|---|---|---|---:|---:|---|---:|---:|---:|---:|---|---:|---:|---|",
    ]
    for r in sorted(rows, key=_sort_key):
        s = r.spec
        holds = {None: "", True: "hold", False: "**FAIL**"}[r.bound_holds]
        lines.append(
            f"| {s.method} | {s.backend or ''} | {s.schedule or ''} | {s.grid or ''} | "
            f"{_fmt(s.switch_cost, 'g') if s.switch_cost else ''} | {r.status} | "
            f"{_fmt(r.duration, '.6f')} | {_fmt(r.gap, '+.2e')} | {_fmt(r.tolerance, '.1e')} | "
            f"{_fmt(r.speed_tolerance, '.1e')} | {holds} | {_fmt(r.build_time, '.3g')} | "
            f"{_fmt(r.solve_time, '.3g')} | {r.notes[:120].replace('|', '/')} |")
    return lines


def _limitations(results: list[RunResult], settings: Settings,
                 extra: Sequence[str]) -> list[str]:
    notes = [
        "Tolerances are Richardson estimates: a method still pre-asymptotic on the "
        "grids (e.g. the SOCP on hill_single at N = 25: T(25) ~ T(50) but T(100) - "
        "T(50) = 4e-3 s) is underestimated, hence N >= 50; two-grid series (MI in "
        "quick mode) use the first-order rule without the C/N envelope.",
        "The grids have a node on every stance validity end (discretize.validity_grid), so "
        "a stance is used only where it is valid on the whole interval; the dynamics are "
        "still imposed at midpoints (gridpoints for toppra), which is optimistic by O(dxi) "
        "where the polygon changes fast: near a start from rest where u_max(xi, 0) changes "
        "sign inside the first interval (random_s0_119: u_max(xi, 0) < 0 for xi < 0.0096 m, "
        "the MI at N = 50 imposes it at 0.0167 m) and near critical points, by amounts "
        "the N vs 2N change does not always capture.",
        "Only stances valid on the whole path get a single-stance schedule; the others "
        "cannot carry a schedule alone (DESIGN.md: a stance outside its validity is an error).",
        "MI runs stopped by the time limit count only in the automaton <= MI check "
        "(an incumbent is an upper bound), not in same-grid checks.",
        "Pointwise speed checks compare node speeds with the automaton's dense profile, "
        "linear in b = s^2 between its samples.",
    ]
    missing = sorted({f"{r.spec.method}" + (f" ({r.spec.backend})" if r.spec.backend else "")
                      for r in results if r.notes.startswith("not available")})
    if missing:
        notes.append("Not available in this run (import failed): " + ", ".join(missing) + ".")
    return notes + list(extra)


# -- entry point ---------------------------------------------------------------------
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
    "Check", "RunResult", "RunSpec", "Settings", "analyse", "compare", "execute",
    "full_settings", "main", "plan_runs", "quick_settings", "random_settings",
    "shifted_geometric_mean",
]
