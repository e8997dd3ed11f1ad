"""The fuzz corpus behind ``mctopp fuzz``: the automaton against everything, on random terrain.

Scenario ``i`` of seed ``S`` is drawn from ``numpy.random.default_rng([S, i])`` by the
generator of the corpus (``--corpus``, :func:`comparisons.random_terrain.corpus_dicts`):

``terrain`` (default; :mod:`comparisons.random_terrain`, version
    :data:`~comparisons.random_terrain.CORPUS_VERSION`, scenarios ``terrain_s<S>_<iii>``):
    random floors with steps and pits, short ceilings and walls, 2-4-limb robots; the
    contacts and stances are derived by the terrain pipeline (:mod:`formulations.terrain`);
``gait`` (:mod:`comparisons.random_scenarios`, scenarios ``random_s<S>_<iii>``): walking
    gaits with hand-placed footholds and stance windows; the corpus of the fuzz reports
    committed before the terrain corpus.

Both are mostly traversable, some deliberately broken, labelled by ``kind``; ``fuzz.md``
names the corpus. On each scenario it runs

* the automaton with every oracle backend (``formulations.oracle.available_backends()``;
  ``lp-cold``, the slowest, on a seeded subset: scenario ``i`` runs a backend or method
  of share ``f`` (:attr:`FuzzSettings.fractions`, ``--lp-cold-fraction``) when
  ``default_rng([S, i, 1]).random() < f``), with :meth:`Plan.check` on every success
  (one LP per interval, ~0.2 s per automaton plan),
* the relaxation and the HiGHS MI (``solver="highs"``) on the grids of the settings,

through the harness (:func:`comparisons.harness.run_all`, one isolated task per run
with a wall-clock limit, so a looping automaton becomes ``time_limit``), and then
checks:

``automaton_terminates``  no automaton run ends in ``solver_error`` or ``time_limit``,
``automaton_plan_check``  every checked automaton success passes ``Plan.check()``
                          with the standard tolerances (``FeasibilityReport.passes``),
``automaton_backends_duration``  the backends' durations agree with faces within
                          :data:`BACKEND_REL_TOL` (relative),
``feasible_consistent``   automaton success => no relaxation or MI run says infeasible,

plus every bound check of :func:`comparisons.harness.analyse` with its tolerances
(``relax_le_automaton``, ``automaton_le_mi``, ``relax_le_mi``, ``speed_pointwise``,
``infeasible_consistent``, ``automaton_backends_agree``, ...).

Outputs ``OUT/fuzz.csv`` (long format, one row per run: :data:`FUZZ_COLUMNS`) and
``OUT/fuzz.md`` (date, corpus, command, CPU, versions, counts by status per method,
every failure with its reason and ``xi``, timings). ``--failures DIR`` also writes each
scenario with an automaton failure as ``DIR/<name>.toml`` (a terrain scenario as its
``[robot]`` / ``[[terrain]]`` table, so ``mctopp plan DIR/<name>.toml`` re-derives it)
and one line per case to ``DIR/INDEX.txt``.
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import math
import platform
import statistics
import sys
import time
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from comparisons.environment import cpu_model
from comparisons.harness import (
    SOLVER_REL_TOL,
    Check,
    RunResult,
    RunSpec,
    analyse,
    harness_versions,
    run_all,
)
from comparisons.random_scenarios import scenario_kind
from comparisons.random_terrain import DEFAULT_CORPUS, corpus_dicts, corpus_label
from comparisons.runner import REFINED_NOTE

# Relative agreement of automaton durations over oracle backends. The backends
# answer the same polygon queries to ~1e-9 (LP optimality vs. exact half-spaces);
# the automaton integrates AF/DB at rtol 1e-8 and locates events by Brent's method,
# so the same decisions give durations within ~1e-8. 1e-6 is the bar of the
# automaton's own backend test on the built-ins; a larger difference means the
# backends led the automaton to different decisions.
BACKEND_REL_TOL = 1e-6
# Statuses of an automaton run that are a bug, not a verdict.
AUTOMATON_BAD = ("solver_error", "time_limit")

FUZZ_COLUMNS = [
    "scenario", "kind", "method", "backend", "grid", "status", "duration", "failure_xi",
    "failure_reason", "solve_time", "build_time", "wall_time", "check_time",
    "dynamics_residual", "cone_violation", "speed_excess", "invalid_stance", "check_worst_xi",
    "check_ok", "tolerance", "bound_holds", "notes",
]


@dataclass
class FuzzSettings:
    """What runs on each scenario (defaults sized for 1000 scenarios in 40 min on 2 cores)."""

    # Three grids, so that the harness' tolerances use the observed order and the
    # first-order envelope C/N: with two (50/100, 30/60, 40/80) a stalled pair
    # (T(N) ~ T(2N) while T(4N) still moves) gave tolerances of 1e-4..1e-2 s on 2-6 of
    # 100 scenarios whose MI converges to the automaton from below; 25/50/100 flagged
    # none of six such cases and costs about as much as 50/100 (N = 100 dominates).
    grids: list[int] = field(default_factory=lambda: [25, 50, 100])     # relaxation
    mi_grids: list[int] = field(default_factory=lambda: [25, 50, 100])  # HiGHS MI
    backends: list[str] | None = None       # None: formulations.oracle.available_backends()
    check_backends: tuple[str, ...] | None = None  # Plan.check() on these; None: all
    # share of scenarios (a seeded subset) that run an automaton backend or a method
    # ("relaxation", "mi"); 1 when not listed
    fractions: dict[str, float] = field(default_factory=lambda: {"lp-cold": 0.2})
    # harness wall-clock limit per run (s): a looping automaton (seen: up to 80 s on
    # faces, minutes on lp-warm) becomes time_limit without eating the sweep's budget
    run_timeout: float = 20.0
    # per-backend limits above run_timeout: lp-cold solves every polygon query as a
    # fresh LP (~100x faces); its plans take 3-20 s alone and up to ~40 s on a loaded
    # machine, so 20 s cut a slow tail (6 of 221 in the first 1000-scenario run)
    backend_timeouts: dict[str, float] = field(default_factory=lambda: {"lp-cold": 120.0})
    mi_time_limit: float = 20.0             # HiGHS' own limit (it cannot be interrupted)

    def oracle_backends(self) -> list[str]:
        if self.backends is not None:
            return list(self.backends)
        from formulations.oracle import available_backends

        return available_backends()

    def timeout(self, spec: RunSpec) -> float:
        """Wall-clock limit (s) of one run."""
        if spec.method == "automaton" and spec.backend in self.backend_timeouts:
            return max(self.run_timeout, float(self.backend_timeouts[spec.backend]))
        return self.run_timeout

    def fraction(self, name: str) -> float:
        return float(self.fractions.get(name, 1.0))

    def checked(self, backend: str) -> bool:
        return self.check_backends is None or backend in self.check_backends

    def describe(self) -> str:
        subsets = ", ".join(f"{b} on a seeded {self.fraction(b):.0%} subset"
                            for b in [*self.oracle_backends(), "relaxation", "mi"]
                            if self.fraction(b) < 1.0)
        checked = "all" if self.check_backends is None else list(self.check_backends)
        return (f"automaton backends {self.oracle_backends()}"
                + (f" ({subsets})" if subsets else "")
                + f", Plan.check() on every success of {checked}; "
                f"relaxation N = {self.grids}; HiGHS MI N = {self.mi_grids} (time limit "
                f"{self.mi_time_limit:g} s); wall-clock limit {self.run_timeout:g} s per run"
                + "".join(f" ({b}: {t:g} s)" for b, t in sorted(self.backend_timeouts.items())
                          if b in self.oracle_backends()))


def scenario_sources(n: int, seed: int, start: int = 0,
                     corpus: str = DEFAULT_CORPUS) -> list[dict[str, Any]]:
    """Tables of scenarios ``start .. start + n - 1`` of ``corpus`` (``terrain`` or ``gait``,
    :func:`comparisons.random_terrain.corpus_dicts`; each from ``default_rng([seed, i])``)."""
    return corpus_dicts(n, seed, start, corpus)


def in_subset(seed: int, index: int, fraction: float) -> bool:
    """Seeded choice of the scenarios that run a backend of share ``fraction``: one
    uniform draw from ``default_rng([seed, index, 1])`` (depends on (seed, i) only; the
    subsets of smaller shares are nested in those of larger ones)."""
    return fraction >= 1.0 or (fraction > 0.0
                               and np.random.default_rng([seed, index, 1]).random() < fraction)


def fuzz_specs(settings: FuzzSettings, seed: int = 0, index: int = 0) -> list[RunSpec]:
    """The runs of scenario ``index`` of ``seed`` (sorted, deterministic)."""
    specs = [RunSpec("automaton", backend=b, check=settings.checked(b))
             for b in settings.oracle_backends()
             if in_subset(seed, index, settings.fraction(b))]
    if in_subset(seed, index, settings.fraction("relaxation")):
        specs += [RunSpec("relaxation", grid=n) for n in settings.grids]
    if in_subset(seed, index, settings.fraction("mi")):
        specs += [RunSpec("mi", backend="highs", grid=n, time_limit=settings.mi_time_limit)
                  for n in settings.mi_grids]
    return specs


@dataclass
class FuzzRun:
    """Everything one fuzz sweep produced."""

    results: list[RunResult]
    checks: list[Check]
    kinds: dict[str, str]
    elapsed: float
    settings: FuzzSettings


def fuzz(sources: Sequence[dict[str, Any]], settings: FuzzSettings, seed: int = 0,
         start: int = 0, jobs: int = 1, progress: bool = True, dask: Any = None) -> FuzzRun:
    """Run and check every scenario of ``sources`` (number ``start + k`` of ``seed``).

    ``dask``: ``None`` (local isolated workers), ``True`` (a LocalCluster of ``jobs``
    workers), a scheduler address or a ``Client``, as in :func:`run_all`.
    """
    from formulations.scenario_io import scenario_from_dict

    tick = time.perf_counter()
    tasks: list[tuple[dict, RunSpec]] = []
    kinds, caps = {}, {}
    for k, source in enumerate(sources):
        name = str(source["name"])
        kinds[name] = scenario_kind(str(source.get("description", "")))
        caps[name] = scenario_from_dict(source, name).b_cap
        tasks += [(source, spec) for spec in fuzz_specs(settings, seed, start + k)]
    # one sweep per wall-clock limit (the harness takes one limit per sweep)
    groups: dict[float, list[tuple[dict, RunSpec]]] = defaultdict(list)
    for task in tasks:
        groups[settings.timeout(task[1])].append(task)
    results = []
    for limit in sorted(groups):
        results += run_all(groups[limit], jobs=jobs, progress=progress, timeout=limit, dask=dask)
    by_scen: dict[str, list[RunResult]] = defaultdict(list)
    for r in results:
        by_scen[r.scenario].append(r)
    checks: list[Check] = []
    for name in sorted(by_scen):
        checks += fuzz_checks(by_scen[name], caps[name])
    return FuzzRun(results, checks, kinds, time.perf_counter() - tick, settings)


def fuzz_checks(results: list[RunResult], b_cap: float) -> list[Check]:
    """The fuzz's own checks of one scenario (module docstring), then the harness' bounds."""
    if not results:
        return []
    scen = results[0].scenario
    checks: list[Check] = []

    def add(name, lhs, rhs, grid, lv, rv, tol, holds, msg=""):
        checks.append(Check(scen, name, lhs, rhs, grid, lv, rv, tol, bool(holds), msg))

    for r in results:
        add("no_exception", r.spec.label, "", r.spec.grid, None, None, None, not r.exception,
            f"{r.exception}: {r.notes}" if r.exception else "")
    auto = [r for r in results if r.spec.method == "automaton"]
    for r in auto:
        bad = r.status in AUTOMATON_BAD
        add("automaton_terminates", r.spec.label, "", None, None, None, None, not bad,
            f"{r.status} after {r.wall_time:.2f} s: " + (describe_failure(r) if bad else ""))
        if r.check is not None:
            add("automaton_plan_check", r.spec.label, "", None, r.check["dynamics_residual"],
                r.check["cone_violation"], None, r.check["ok"],
                "" if r.check["ok"] else describe_check(r.check))
    ok = [r for r in auto if r.ok]
    ref = next((r for r in ok if r.spec.backend == "faces"), ok[0] if ok else None)
    for r in ok:
        if r is ref:
            continue
        tol = BACKEND_REL_TOL * ref.duration
        diff = r.duration - ref.duration
        add("automaton_backends_duration", r.spec.label, ref.spec.label, None, r.duration,
            ref.duration, tol, abs(diff) <= tol, f"T - T_ref = {diff:+.3e} s")
    if ref is not None:
        for r in results:
            if r.spec.method in ("relaxation", "mi") and r.status == "infeasible":
                add("feasible_consistent", ref.spec.label, r.spec.label, r.spec.grid,
                    ref.duration, None, None, False,
                    f"automaton success (T = {ref.duration:.6g} s) but {r.spec.label} "
                    f"infeasible: {r.notes}")
    return checks + analyse(results, b_cap)


def describe_failure(r: RunResult) -> str:
    """Reason and xi of a failed run in one line."""
    if r.failure_xi is not None:
        return f"at xi = {r.failure_xi:.6g} m: {r.failure_reason}"
    return r.notes or r.status


def describe_check(check: dict[str, Any]) -> str:
    xi = check.get("worst_xi")
    return (f"dynamics residual {check['dynamics_residual']:.3g}, cone violation "
            f"{check['cone_violation']:.3g}, speed excess {check['speed_excess']:.3g} m/s, "
            f"invalid stance {check['invalid_stance']}"
            + (f", worst at xi = {xi:.6g} m" if xi is not None else ""))


# -- output ------------------------------------------------------------------------
def _fmt(value: Any, spec: str = ".6g") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    if isinstance(value, bool):
        return str(value).lower()
    return format(value, spec)


def write_csv(path: FilePath, run: FuzzRun) -> None:
    """One row per run, :data:`FUZZ_COLUMNS`."""
    order = {"automaton": 0, "relaxation": 1, "mi": 2}
    rows = sorted(run.results, key=lambda r: (r.scenario, order.get(r.spec.method, 9),
                                              r.spec.backend or "", r.spec.grid or 0))
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(FUZZ_COLUMNS)
        for r in rows:
            c = r.check or {}
            writer.writerow([
                r.scenario, run.kinds.get(r.scenario, ""), r.spec.method, r.spec.backend or "",
                r.spec.grid or "", r.status, _fmt(r.duration, ".9g"), _fmt(r.failure_xi, ".9g"),
                r.failure_reason, _fmt(r.solve_time, ".4g"), _fmt(r.build_time, ".4g"),
                _fmt(r.wall_time, ".4g"), _fmt(r.check_time or None, ".4g"),
                _fmt(c.get("dynamics_residual"), ".3e"), _fmt(c.get("cone_violation"), ".3e"),
                _fmt(c.get("speed_excess"), ".3e"), _fmt(c.get("invalid_stance"), "d"),
                _fmt(c.get("worst_xi"), ".6g"), _fmt(c.get("ok")), _fmt(r.tolerance, ".3e"),
                _fmt(r.bound_holds), r.notes,
            ])


def _quantiles(values: list[float]) -> str:
    if not values:
        return "| | | |"
    v = sorted(values)
    return (f"{statistics.median(v):.3g} | {v[min(len(v) - 1, int(0.95 * len(v)))]:.3g} | "
            f"{v[-1]:.3g} |")


def write_markdown(path: FilePath, run: FuzzRun, command: str, jobs: int,
                   corpus: str = DEFAULT_CORPUS) -> None:
    """The report: setup, statuses, every failure with reason and xi, timings."""
    versions = harness_versions()
    now = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    results, checks = run.results, run.checks
    scenarios = sorted(run.kinds)
    failed = [c for c in checks if c.holds is False]
    unverified = [c for c in checks if c.holds is None]
    faces = {r.scenario: r for r in results
             if r.spec.method == "automaton" and r.spec.backend == "faces"}
    kinds = defaultdict(lambda: defaultdict(int))
    for name in scenarios:
        kinds[run.kinds[name]][faces[name].status if name in faces else "missing"] += 1
    n_feasible = sum(r.status == "success" for r in faces.values())
    per_backend: dict[str, int] = defaultdict(int)
    for r in results:
        if r.spec.method == "automaton":
            per_backend[r.spec.backend or ""] += 1
    crashes = [r for r in results if r.exception]
    lines = [
        "# mctopp fuzz", "",
        f"- date: {now}",
        f"- scenarios: {corpus_label(corpus)}",
        f"- command: `{command}` ({len(results)} runs on {len(scenarios)} scenarios, "
        f"{run.elapsed:.1f} s wall time, {jobs} job(s), "
        f"{run.elapsed / max(len(scenarios), 1):.2f} s per scenario)",
        f"- machine: {cpu_model()}, {_cpu_count()} logical CPUs, "
        f"{platform.system()} {platform.release()}",
        "- packages: " + ", ".join(f"{k} {v}" for k, v in versions.items()),
        f"- settings: {run.settings.describe()}; automaton runs per backend: "
        + ", ".join(f"{b} {n}" for b, n in sorted(per_backend.items())),
        f"- automaton (faces) feasible on {n_feasible} of {len(scenarios)} scenarios "
        f"({n_feasible / max(len(scenarios), 1):.1%})",
        f"- runs that raised an exception: {len(crashes)}",
        f"- checks: {len(checks)}, {len(failed)} fail, {len(unverified)} unverified "
        "(a partner run failed, so no tolerance)",
        "",
        "Scenarios: the corpus above (scenario i from default_rng([seed, i])). "
        "Checks: comparisons/fuzz.py; bound checks and their tolerances: "
        "comparisons/harness.py (Richardson estimates from each grid series plus "
        f"{SOLVER_REL_TOL:g} relative). Backend durations must agree with faces within "
        f"{BACKEND_REL_TOL:g} relative; Plan.check() uses the standard tolerances "
        "(1e-3 m max(|g|, 1) N on forces, 1e-9 s_max on speed).",
        "", "## Scenario kinds and the automaton's verdict (faces)", "",
        "| kind | scenarios | success | infeasible | solver_error | time_limit |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for kind in sorted(kinds):
        c = kinds[kind]
        lines.append(f"| {kind} | {sum(c.values())} | " + " | ".join(
            str(c.get(s, 0)) for s in ("success", "infeasible", "solver_error", "time_limit"))
            + " |")
    lines += _status_table(results)
    lines += _checks_table(checks)
    lines += _failure_lists(results, checks, run.kinds)
    lines += _timing_tables(results)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _cpu_count() -> int:
    import os

    return os.cpu_count() or 1


def _status_table(results: list[RunResult]) -> list[str]:
    statuses = ["success", "infeasible", "time_limit", "solver_error"]
    counts: dict[tuple, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    for r in results:
        counts[(r.spec.method, r.spec.backend or "", r.spec.grid or 0)][r.status] += 1
    lines = ["", "## Statuses by method", "",
             "| method | backend | N | " + " | ".join(statuses) + " |",
             "|---|---|---:|" + "---:|" * len(statuses)]
    for key in sorted(counts, key=_method_key):
        c = counts[key]
        lines.append(f"| {key[0]} | {key[1]} | {key[2] or ''} | "
                     + " | ".join(str(c.get(s, 0)) for s in statuses) + " |")
    return lines


def _method_key(key: tuple) -> tuple:
    order = {"automaton": 0, "relaxation": 1, "mi": 2}
    return (order.get(key[0], 9),) + tuple(key[1:])


def _checks_table(checks: list[Check]) -> list[str]:
    by_name: dict[str, list[Check]] = defaultdict(list)
    for c in checks:
        by_name[c.name].append(c)
    lines = ["", "## Checks", "", "| check | runs | hold | fail | unverified |",
             "|---|---:|---:|---:|---:|"]
    for name in sorted(by_name):
        cs = by_name[name]
        nf = sum(c.holds is False for c in cs)
        nu = sum(c.holds is None for c in cs)
        lines.append(f"| {name} | {len(cs)} | {len(cs) - nf - nu} | {nf} | {nu} |")
    return lines


def _failure_lists(results: list[RunResult], checks: list[Check],
                   kinds: dict[str, str]) -> list[str]:
    lines = ["", "## Automaton failures (solver_error, time_limit, failed Plan.check())", ""]
    bad = [r for r in results if r.spec.method == "automaton"
           and (r.status in AUTOMATON_BAD or (r.check is not None and not r.check["ok"]))]
    for r in sorted(bad, key=lambda r: (r.scenario, r.spec.backend or "")):
        what = (f"{r.status} {describe_failure(r)}" if r.status in AUTOMATON_BAD
                else f"success, T = {r.duration:.6g} s, fails Plan.check(): "
                + describe_check(r.check))
        lines.append(f"- {r.scenario} ({kinds.get(r.scenario, '')}) / {r.spec.backend}: "
                     f"{what} ({r.wall_time:.2f} s)")
    if not bad:
        lines.append("None.")
    mark = REFINED_NOTE.split("{}")[1]
    refined = sorted((r for r in results if r.spec.method == "automaton" and mark in r.notes),
                     key=lambda r: (r.scenario, r.spec.backend or ""))
    if refined:
        lines += ["", "Planned again at finer steps (the default steps failed; "
                  "`plan_automaton`'s refinement):", ""]
        lines += [f"- {r.scenario} / {r.spec.backend}: {r.status}; {r.notes}" for r in refined]
    lines += ["", "## Failed checks", ""]
    failed = [c for c in checks if c.holds is False
              and c.name not in ("automaton_terminates", "automaton_plan_check")]
    for c in failed:
        values = ", ".join(f"{k} {_fmt(v, f)}" for k, v, f in (
            ("lhs", c.lhs_value, ".6g"), ("rhs", c.rhs_value, ".6g"), ("tol", c.tol, ".3g"))
            if v is not None)
        lines.append(f"- {c.scenario} ({kinds.get(c.scenario, '')}): {c.name}: {c.lhs}"
                     + (f" vs {c.rhs}" if c.rhs else "") + (f" (N={c.grid})" if c.grid else "")
                     + (f": {values}" if values else "") + (f". {c.message}" if c.message else ""))
    if not failed:
        lines.append("None (beyond the automaton failures above).")
    errors = [r for r in results if r.spec.method != "automaton" and r.status == "solver_error"]
    if errors:
        lines += ["", "## Other methods' solver errors", ""]
        lines += [f"- {r.scenario} / {r.spec.label}: {r.notes}" for r in errors]
    return lines


def _timing_tables(results: list[RunResult]) -> list[str]:
    groups: dict[tuple, list[RunResult]] = defaultdict(list)
    for r in results:
        groups[(r.spec.method, r.spec.backend or "", r.spec.grid or 0)].append(r)
    lines = ["", "## Timings (wall time of a run, s)", "",
             "| method | backend | N | runs | mean | median | p95 | max | Plan.check() mean |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for key in sorted(groups, key=_method_key):
        rs = groups[key]
        walls = [r.wall_time for r in rs]
        checked = [r.check_time for r in rs if r.check is not None]
        check_mean = f" {statistics.fmean(checked):.3g} |" if checked else " |"
        lines.append(f"| {key[0]} | {key[1]} | {key[2] or ''} | {len(rs)} | "
                     f"{statistics.fmean(walls):.3g} | " + _quantiles(walls) + check_mean)
    # automaton backends against faces: duration ratio and solve-time ratio
    faces = {r.scenario: r for r in results if r.spec.method == "automaton"
             and r.spec.backend == "faces" and r.ok}
    lines += ["", "Automaton backends against faces on scenarios both solved "
              "(the reference of the backend checks):", "",
              "| backend | scenarios | max abs(T / T_faces - 1) | median solve time ratio |",
              "|---|---:|---:|---:|"]
    for backend in sorted({r.spec.backend for r in results if r.spec.method == "automaton"}):
        pairs = [(r, faces[r.scenario]) for r in results if r.spec.method == "automaton"
                 and r.spec.backend == backend and r.ok and r.scenario in faces]
        if not pairs:
            continue
        dev = max(abs(r.duration / f.duration - 1.0) for r, f in pairs)
        ratio = statistics.median(r.solve_time / max(f.solve_time, 1e-9) for r, f in pairs)
        lines.append(f"| {backend} | {len(pairs)} | {dev:.2e} | {ratio:.3g} |")
    return lines


def source_toml(source: dict[str, Any]) -> str:
    """A scenario table as a loadable TOML file: a terrain table (``[robot]`` /
    ``[[terrain]]``) as itself (``tomli_w``), so ``mctopp plan FILE`` re-derives its
    stances; an explicit one through the validating loader and
    :func:`formulations.scenario_io.scenario_to_toml`."""
    from formulations.scenario_io import scenario_from_dict, scenario_to_toml

    name = str(source.get("name", "scenario"))
    if "robot" in source or "terrain" in source:
        import tomli_w

        scenario_from_dict(source, name)  # validated like a file before it is written
        return tomli_w.dumps(_plain(source))
    return scenario_to_toml(scenario_from_dict(source, name))


def _plain(value: Any) -> Any:
    """``value`` with numpy scalars as Python numbers (tomli_w writes only those)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def write_failures(directory: FilePath, run: FuzzRun, sources: Sequence[dict[str, Any]],
                   slow: float = 5.0, command: str = "") -> int:
    """Each scenario whose automaton run failed (bad status, > ``slow`` s, or a success
    failing Plan.check()) or that failed any other check, as ``<name>.toml`` plus one line
    per case in ``INDEX.txt`` (name, backend, status, reason, failure xi, seconds, check
    residual or the check's values). Returns the number of cases."""
    directory.mkdir(parents=True, exist_ok=True)
    by_name = {str(s["name"]): s for s in sources}
    lines = []
    for r in sorted(run.results, key=lambda r: (r.scenario, r.spec.backend or "")):
        if r.spec.method != "automaton":
            continue
        bad_check = r.check is not None and not r.check["ok"]
        if not (r.status in AUTOMATON_BAD or r.wall_time > slow or bad_check):
            continue
        (directory / f"{r.scenario}.toml").write_text(source_toml(by_name[r.scenario]),
                                                      encoding="utf-8")
        residual = (f"residual {r.check['dynamics_residual']:.3g} cone "
                    f"{r.check['cone_violation']:.3g} at xi {_fmt(r.check['worst_xi'])}"
                    if r.check is not None else "residual -")
        lines.append("\t".join([
            r.scenario, r.spec.backend or "", r.status + (" CHECK-FAIL" if bad_check else ""),
            r.failure_reason or r.notes or "-",
            f"xi {_fmt(r.failure_xi)}" if r.failure_xi is not None else "xi -",
            f"{r.wall_time:.2f} s", residual, f"[{run.kinds.get(r.scenario, '')}]"]))
    # bound / consistency failures (e.g. automaton infeasible while the MI finds a plan);
    # those that only restate an automaton failure listed above are left out
    listed = {line.split("\t", 1)[0] for line in lines}
    for c in run.checks:
        if c.holds is False and c.name not in ("automaton_terminates", "automaton_plan_check",
                                               "automaton_available") \
                and not (c.name == "automaton_backends_agree" and c.scenario in listed):
            (directory / f"{c.scenario}.toml").write_text(source_toml(by_name[c.scenario]),
                                                          encoding="utf-8")
            lines.append("\t".join([
                c.scenario, f"{c.lhs} vs {c.rhs}" + (f" N={c.grid}" if c.grid else ""),
                f"CHECK {c.name}", c.message or "-", "xi -", "-",
                " ".join(f"{k} {_fmt(v, '.6g')}" for k, v in (
                    ("lhs", c.lhs_value), ("rhs", c.rhs_value), ("tol", c.tol))
                    if v is not None) or "-",
                f"[{run.kinds.get(c.scenario, '')}]"]))
    now = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    header = [f"# {command} ({now}; automaton runs slower than {slow:g} s are listed too)",
              "# name\tbackend\tstatus\treason\tfailure xi\tseconds\tcheck residual\t[kind]"]
    (directory / "INDEX.txt").write_text("\n".join(header + lines) + "\n", encoding="utf-8")
    return len(lines)


# -- entry point ---------------------------------------------------------------------
def settings_from_args(args: argparse.Namespace) -> FuzzSettings:
    s = FuzzSettings()
    if getattr(args, "grid", None):
        s.grids = s.mi_grids = sorted({int(n) for n in args.grid})
    if getattr(args, "lp_cold_fraction", None) is not None:
        s.fractions["lp-cold"] = float(args.lp_cold_fraction)
    if getattr(args, "timeout", None):
        s.run_timeout = float(args.timeout)
    return s


def main(args: argparse.Namespace) -> int:
    """``mctopp fuzz``: writes ``OUT/fuzz.{csv,md}``; exit 1 if any check fails."""
    jobs = max(1, int(args.jobs or 1))
    settings = settings_from_args(args)
    corpus = getattr(args, "corpus", None) or DEFAULT_CORPUS
    sources = scenario_sources(int(args.n), int(args.seed), int(args.start or 0), corpus)
    dask = getattr(args, "dask", None)
    if dask:  # one Dask client (and LocalCluster) for the whole sweep
        from .execution import dask_client

        with dask_client(dask, jobs) as client:
            run = fuzz(sources, settings, seed=int(args.seed), start=int(args.start or 0),
                       jobs=jobs, dask=client)
    else:
        run = fuzz(sources, settings, seed=int(args.seed), start=int(args.start or 0),
                   jobs=jobs)
    out = FilePath(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "mctopp fuzz " + " ".join(_argv_of(args))
    write_csv(out / "fuzz.csv", run)
    write_markdown(out / "fuzz.md", run, command, jobs, corpus)
    if getattr(args, "diagnose", False):
        from .fuzz_diagnosis import diagnose, diagnosis_markdown

        rows = diagnose(run.results, run.checks, sources, jobs=jobs)
        with (out / "fuzz.md").open("a", encoding="utf-8") as fh:
            fh.write("\n" + "\n".join(diagnosis_markdown(rows)))
    if getattr(args, "failures", None):
        write_failures(FilePath(args.failures), run, sources, command=command)
    failed = [c for c in run.checks if c.holds is False]
    print(f"mctopp fuzz: {len(run.results)} runs on {len(sources)} scenarios in "
          f"{run.elapsed:.1f} s; {len(run.checks)} checks, {len(failed)} fail; "
          f"wrote {out / 'fuzz'}.csv and .md", file=sys.stderr)
    for c in failed[:10]:
        print(f"  FAIL {c.scenario}: {c.name} {c.lhs}" + (f" vs {c.rhs}" if c.rhs else "")
              + (f" (N={c.grid})" if c.grid else "") + f" {c.message}", file=sys.stderr)
    return 1 if failed else 0


def _argv_of(args: argparse.Namespace) -> list[str]:
    parts = ["--n", str(args.n), "--seed", str(args.seed)]
    if getattr(args, "corpus", None):
        parts += ["--corpus", str(args.corpus)]
    if args.start:
        parts += ["--start", str(args.start)]
    if args.jobs and args.jobs > 1:
        parts += ["--jobs", str(args.jobs)]
    if getattr(args, "grid", None):
        parts += ["--grid", *map(str, args.grid)]
    dask = getattr(args, "dask", None)
    if dask:
        parts += ["--dask"] + ([] if dask is True else [str(dask)])
    if getattr(args, "lp_cold_fraction", None) is not None:
        parts += ["--lp-cold-fraction", f"{args.lp_cold_fraction:g}"]
    if getattr(args, "timeout", None):
        parts += ["--timeout", f"{args.timeout:g}"]
    if getattr(args, "diagnose", False):
        parts += ["--diagnose"]
    return parts


__all__ = [
    "BACKEND_REL_TOL", "FUZZ_COLUMNS", "FuzzRun", "FuzzSettings", "fuzz", "fuzz_checks",
    "fuzz_specs", "in_subset", "main", "scenario_sources", "source_toml", "write_csv",
    "write_failures", "write_markdown",
]
