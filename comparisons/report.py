"""Report writing of the comparison harness: the CSV of every run and the
Markdown summary (date, command, machine, package versions, settings, bound
checks, statuses, timings, per-scenario tables and known limitations).
"""

from __future__ import annotations

import csv
import datetime as _dt
import math
import platform
from collections import defaultdict
from collections.abc import Iterable, Sequence
from pathlib import Path as FilePath

import numpy as np

from comparisons.analysis import MI_REL_TOL, P_FORMAL, P_MIN, SOLVER_REL_TOL, SPEED_B_TOL
from comparisons.environment import cpu_model, package_versions
from comparisons.runs import METHOD_ORDER, Check, RunResult, RunSpec, Settings
from formulations.plan import PlanStatus

# Shifts of the shifted geometric means in the report (qpbenchmark habit):
# compute times in seconds shifted by 10 ms, so sub-millisecond runs do not
# dominate; duration ratios T / T_automaton are >= ~1 and need no shift.
SGM_TIME_SHIFT = 0.01

CSV_COLUMNS = [
    "scenario", "method", "backend", "schedule", "grid", "switch_cost", "status", "duration",
    "gap", "gap_rel", "tolerance", "speed_tolerance", "bound_holds", "build_time",
    "solve_time", "wall_time", "versions", "notes",
]



# -- versions, machine -------------------------------------------------------------
_PACKAGES = ["numpy", "scipy", "highspy", "cvxpy", "clarabel", "PySCIPOpt", "casadi", "toppra",
             "copp-py", "numba",
             "pandas", "tqdm"]
_METHOD_PACKAGES = {
    ("automaton", None): ["mctopp", "numpy", "scipy", "highspy"],
    ("socp", "cvxpy"): ["cvxpy", "clarabel"], ("socp", "casadi"): ["casadi"],
    ("toppra", None): ["toppra"], ("copp", None): ["copp-py"],
    ("relaxation", None): ["cvxpy", "clarabel"],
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
        "automaton_le_copp": "T_automaton <= T_copp(sigma, N) + tol",
        "relax_le_mi": "T_relax(N) <= T_MI(N) (same grid)",
        "mi_le_socp": "T_MI(N) <= T_SOCP(sigma, N) (same grid)",
        "mi_le_toppra": "T_MI(N) <= T_toppra(sigma, N) + tol",
        "mi_le_copp": "T_MI(N) <= T_copp(sigma, N) + tol",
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
    statuses = [s.value for s in PlanStatus]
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
        "cannot carry a schedule alone (a stance used outside its validity is a schedule error).",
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


__all__ = ["CSV_COLUMNS", "SGM_TIME_SHIFT", "harness_versions", "shifted_geometric_mean",
           "write_csv", "write_markdown"]
