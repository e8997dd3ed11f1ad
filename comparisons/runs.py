"""Run specifications and sweep settings of the comparison harness.

A :class:`RunSpec` is one planning run (method, backend or solver, schedule,
grid, switching cost); :class:`Settings` say which runs a sweep makes on each
scenario (:func:`plan_runs`); a :class:`RunResult` is what the harness keeps of
a run's :class:`~formulations.plan.Plan` (light enough to cross processes) and
a :class:`Check` one bound check of :mod:`comparisons.analysis`. Statuses are
the values of :class:`~formulations.plan.PlanStatus`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formulations.plan import PlanStatus

METHOD_ORDER = ("automaton", "relaxation", "mi", "socp", "toppra", "copp")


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
        if self.method in ("socp", "toppra", "copp"):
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
        return self.status == PlanStatus.SUCCESS.value and self.duration is not None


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
    copp: bool = True               # COPP's compiled TOPP-RA on the same schedules as toppra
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
                f"copp {'on' if self.copp else 'off'}; "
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
            if settings.copp:
                runs.append(RunSpec("copp", schedule=sched, grid=n))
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


__all__ = ["METHOD_ORDER", "Check", "RunResult", "RunSpec", "Settings", "full_settings",
           "gate_settings", "plan_runs", "quick_settings", "random_settings"]
