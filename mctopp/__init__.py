"""mctopp's Python API: a thin facade over ``formulations``, ``automaton`` and ``comparisons``.

::

    import mctopp

    sc = mctopp.load_scenario("gap_hop")              # a built-in name or a TOML path
    plan = mctopp.plan(sc)                             # the automaton (the reference)
    socp = mctopp.plan(sc, method="socp", grid=400)    # auto schedule from the automaton
    report = socp.check()                              # forces re-derived by LP
    better = mctopp.optimize(sc, iterations=10)        # move the path itself (lower T)
    mctopp.methods()                                   # what is available here

:func:`plan` is :func:`comparisons.methods.run_method`, the same path as
``mctopp plan``: options are checked (an unknown or invalid one raises
:class:`OptionError` naming it), the ``auto``, ``auto-after`` and
``auto-before`` schedules of the fixed-schedule methods are resolved here
from the automaton's plan (computed once per scenario and process), and a
solver failure is a plan status, not an exception. :func:`compare` runs the
comparison harness (:mod:`comparisons.harness`) and returns its rows and
bound checks instead of writing files. :func:`optimize` moves the path's control
points to lower the automaton's duration (:mod:`comparisons.optimize`, the same path
as ``mctopp optimize``).

Note: the name ``automaton`` of this project's engine package is also the
name of an unrelated package on the Python package index; install mctopp
(``pip install -e .``), not ``automaton``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from formulations import (
    MctoppError,
    OptionError,
    Scenario,
    ScenarioError,
    ScheduleError,
    SolverError,
    SolverNotFound,
    builtin_names,
    load_scenario,
    parse_scenario,
)
from formulations.plan import FeasibilityReport, Plan, PlanStatus

__version__ = "0.1.0"


def _scenario(scenario: Scenario | str) -> Scenario:
    return scenario if isinstance(scenario, Scenario) else load_scenario(scenario)


def plan(scenario: Scenario | str, method: str = "automaton", **options: Any) -> Plan:
    """Plan ``scenario`` (a :class:`Scenario`, built-in name or TOML path) with ``method``.

    Options per method (:data:`comparisons.methods.METHOD_OPTIONS`):
    ``automaton``: ``backend`` (an oracle backend); ``socp``: ``backend``
    (cvxpy | casadi), ``schedule`` (``auto`` default, ``auto-after``,
    ``auto-before``, ``single:NAME``, a TOML file, one stance per interval or a
    :class:`~formulations.schedules.Schedule`), ``grid`` (intervals, default
    200), ``chatter``, ``time_limit`` (s); ``toppra``: ``schedule``, ``grid``,
    ``chatter``, ``at``; ``mi``: ``solver``, ``grid`` (default 50),
    ``switch_cost`` (s per switch), ``min_dwell`` (m), ``time_limit`` (s);
    ``relaxation``: ``grid``, ``switch_cost``, ``min_dwell``.
    """
    from comparisons.methods import METHOD_OPTIONS, METHODS, run_method

    METHODS.require(method)
    unknown = sorted(set(options) - set(METHOD_OPTIONS[method]))
    if unknown:
        raise OptionError(unknown[0], f"not an option of method {method!r} (its options: "
                          f"{', '.join(METHOD_OPTIONS[method]) or 'none'})")
    return run_method(_scenario(scenario), method, **options)


def optimize(scenario: Scenario | str, *, iterations: int = 20, max_shift: float = 0.05,
             fix_ends: bool = False, grid: int = 200, reschedule_every: int = 3,
             backend: str = "cvxpy") -> Any:
    """Move the control points of ``scenario``'s path to reduce its minimum time.

    Projected gradient descent on the Lipp-Boyd SOCP's value with the envelope
    gradient ``dT/dtheta`` (:mod:`formulations.sensitivity`), each point at most
    ``max_shift`` m from its start (``fix_ends``: the end points stay), the body
    kept clear of the terrain; the schedule is re-derived and the path judged by
    the automaton every ``reschedule_every`` accepted steps. Returns a
    :class:`comparisons.optimize.OptimizeResult`: ``.scenario`` (the best path
    found), ``.plan_before`` / ``.plan_after`` (the automaton), ``.history``,
    ``.report()`` and ``.to_toml()``. An invalid option raises :class:`OptionError`.
    """
    from comparisons.optimize import optimize_path

    return optimize_path(_scenario(scenario), iterations=iterations, max_shift=max_shift,
                         fix_ends=fix_ends, grid=grid, reschedule_every=reschedule_every,
                         backend=backend)


@dataclass(frozen=True)
class Availability:
    """One registry entry as seen here: ``available`` and, if not, why and how to install."""

    kind: str
    name: str
    description: str
    available: bool
    missing: str | None
    hint: str


def _report(registry: Any) -> list[Availability]:
    return [Availability(registry.kind, e.name, e.description, e.missing() is None, e.missing(),
                         e.hint) for e in registry.values()]


def methods() -> list[Availability]:
    """The planning methods and whether each is available here (the method registry)."""
    from comparisons.methods import METHODS

    return _report(METHODS)


def backends() -> list[Availability]:
    """Oracle backends, SOCP backends and MI solvers, with their availability."""
    from formulations.oracle import ORACLE_BACKENDS
    from formulations.registry import MI_SOLVERS
    from formulations.socp import SOCP_BACKENDS

    return _report(ORACLE_BACKENDS) + _report(SOCP_BACKENDS) + _report(MI_SOLVERS)


@dataclass
class Comparison:
    """What :func:`compare` returns: every run, every bound check, the wall time (s)."""

    results: list[Any]  # comparisons.runs.RunResult
    checks: list[Any]   # comparisons.runs.Check
    elapsed: float
    settings: Any       # comparisons.runs.Settings

    @property
    def failed(self) -> list[Any]:
        """The bound checks that fail (``holds is False``)."""
        return [c for c in self.checks if c.holds is False]

    def table(self) -> Any:
        """The runs as a pandas DataFrame (the columns of ``comparison.csv``'s core)."""
        import pandas as pd

        return pd.DataFrame([{
            "scenario": r.scenario, "method": r.spec.method, "backend": r.spec.backend,
            "schedule": r.spec.schedule, "grid": r.spec.grid, "switch_cost": r.spec.switch_cost,
            "status": r.status, "duration": r.duration, "gap": r.gap,
            "tolerance": r.tolerance, "bound_holds": r.bound_holds,
            "build_time": r.build_time, "solve_time": r.solve_time, "notes": r.notes,
        } for r in self.results])


def compare(scenarios: Sequence[Scenario | str | dict] | None = None, *, mode: str = "quick",
            grids: Sequence[int] | None = None, jobs: int = 1, progress: bool = False,
            isolate: bool = True) -> Comparison:
    """Run the comparison harness on ``scenarios`` (default: every built-in).

    ``mode``: ``quick`` (what CI runs), ``full`` or ``random`` (the settings of
    :mod:`comparisons.runs`); ``grids`` as ``mctopp compare --grid``; ``jobs``
    worker processes (``isolate=False`` runs in this process). A
    :class:`Scenario` object is passed by its source table.
    """
    from comparisons.harness import compare as run_compare
    from comparisons.runs import full_settings, quick_settings, random_settings

    settings_of = {"quick": quick_settings, "full": full_settings, "random": random_settings}
    if mode not in settings_of:
        raise OptionError("mode", f"must be one of {', '.join(settings_of)}, got {mode!r}")
    if grids is not None and any(isinstance(n, bool) or not isinstance(n, int) or n <= 0
                                 for n in grids):
        raise OptionError("grids", f"must be positive numbers of intervals, got {list(grids)}")
    sources: list[str | dict] = []
    for s in scenarios if scenarios is not None else builtin_names():
        if isinstance(s, Scenario):
            if not s.source:
                raise OptionError("scenarios", f"scenario {s.name!r} has no source table")
            sources.append({**s.source, "name": s.name})
        else:
            sources.append(s)
    settings = settings_of[mode](grids)
    results, checks, elapsed = run_compare(sources, settings, jobs=jobs, progress=progress,
                                           isolate=isolate)
    return Comparison(results, checks, elapsed, settings)


__all__ = [
    "Availability", "Comparison", "FeasibilityReport", "MctoppError", "OptionError", "Plan",
    "PlanStatus", "Scenario", "ScenarioError", "ScheduleError", "SolverError", "SolverNotFound",
    "backends", "builtin_names", "compare", "load_scenario", "methods", "optimize",
    "parse_scenario", "plan",
]
