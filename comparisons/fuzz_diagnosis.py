"""Which side is wrong: refining the fuzz's failed bound checks (``mctopp fuzz --diagnose``).

A failed check between the automaton and a discretised method means one of two
things: the discretised method converges more slowly than the harness'
Richardson tolerance (from the sweep's grids) assumes, or the automaton is
wrong. Refinement decides, per scenario with such a failure:

* the discretised side at twice and four times the sweep's finest grid (the
  HiGHS MI at ``2 N_max, 4 N_max`` for ``automaton_le_mi``, ``speed_pointwise`` and
  ``infeasible_consistent``; the relaxation likewise for ``relax_le_automaton``);
* the automaton (``faces``) at 8 times finer scan and sample steps (``L / 1024``,
  ``L / 4096``), which moves its duration only by its integration tolerance
  (~1e-8 relative) where its decisions are right.

Verdicts (``VERDICTS``):

``automaton right (converging)``
    the refined automaton keeps its status and its duration within
    ``STEP_REL_TOL`` (1e-6, the backend agreement bar of the fuzz), and the
    discretised method's gap to it shrinks monotonically over ``N_max, 2 N_max,
    4 N_max`` (duration checks), or the coarse method's feasibility disappears
    at the refined grids (``infeasible_consistent``: a coarse grid is
    optimistic between its points);
``automaton moves``
    the refined automaton changes status or duration by more than
    ``STEP_REL_TOL``: the automaton is suspect (a decision depends on its steps);
``unresolved``
    neither (e.g. the refined MI hits its time limit, or the gap does not shrink).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from .analysis import max_speed_difference
from .harness import Check, RunResult, RunSpec, run_all

STEP_REL_TOL = 1e-6
REFINE_FACTORS = (2, 4)
REFINED_STEPS = (1024, 4096)  # scan, sample steps as fractions of L (defaults 128, 512)
MI_TIME_LIMIT = 60.0
VERDICTS = ("automaton right (converging)", "automaton moves", "unresolved")
# checks that compare the automaton with a discretised method, and that method's name
DIAGNOSED = {"automaton_le_mi": "mi", "speed_pointwise": "mi",
             "infeasible_consistent": "mi", "relax_le_automaton": "relaxation"}


@dataclass
class Diagnosis:
    """The verdict on one scenario's failed checks of one kind."""

    scenario: str
    check: str
    count: int          # failed checks of this kind on the scenario
    verdict: str
    automaton: str      # original and refined automaton: "T (T refined)" or statuses
    series: str         # the discretised method over the sweep's and the refined grids


def _automaton_refined(source: dict[str, Any]) -> tuple[str, float | None]:
    from automaton import plan_automaton
    from formulations.scenario_io import scenario_from_dict

    sc = scenario_from_dict(source, str(source["name"]))
    scan, sample = (sc.length / n for n in REFINED_STEPS)
    plan = plan_automaton(sc, scan_step=scan, sample_step=sample)
    return plan.status.value, plan.duration


def diagnose(results: Sequence[RunResult], checks: Sequence[Check],
             sources: Sequence[dict[str, Any]], jobs: int = 1,
             progress: bool = False) -> list[Diagnosis]:
    """Refine every scenario with a failed check of :data:`DIAGNOSED` (module docstring)."""
    failed: dict[tuple[str, str], int] = {}
    for c in checks:
        if c.holds is False and c.name in DIAGNOSED:
            failed[(c.scenario, c.name)] = failed.get((c.scenario, c.name), 0) + 1
    if not failed:
        return []
    by_name = {str(s["name"]): s for s in sources}
    runs: dict[str, list[RunResult]] = {}
    for r in results:
        runs.setdefault(r.scenario, []).append(r)
    tasks = []
    for scen, name in sorted(failed):
        method = DIAGNOSED[name]
        grids = [r.spec.grid for r in runs[scen] if r.spec.method == method and r.spec.grid]
        finest = max(grids) if grids else 100
        for f in REFINE_FACTORS:
            spec = (RunSpec("mi", backend="highs", grid=f * finest, time_limit=MI_TIME_LIMIT)
                    if method == "mi" else RunSpec("relaxation", grid=f * finest))
            if (by_name[scen], spec) not in tasks:
                tasks.append((by_name[scen], spec))
    refined = run_all(tasks, jobs=jobs, progress=progress, timeout=MI_TIME_LIMIT + 30.0)
    for r in refined:
        runs[r.scenario].append(r)
    automaton_cache: dict[str, tuple[str, float | None]] = {}
    out = []
    for (scen, name), count in sorted(failed.items()):
        if scen not in automaton_cache:
            automaton_cache[scen] = _automaton_refined(by_name[scen])
        out.append(_verdict(scen, name, count, runs[scen], automaton_cache[scen]))
    return out


def _verdict(scen: str, name: str, count: int, runs: list[RunResult],
             refined: tuple[str, float | None]) -> Diagnosis:
    method = DIAGNOSED[name]
    auto = next((r for r in runs if r.spec.method == "automaton" and r.spec.backend == "faces"),
                None)
    series = sorted((r for r in runs if r.spec.method == method and r.spec.grid
                     and (method != "mi" or r.spec.backend == "highs")),
                    key=lambda r: r.spec.grid)
    text = ", ".join(f"N={r.spec.grid}: " + (f"{r.duration:.6g}" if r.ok else r.status)
                     for r in series)
    status, t_ref = refined
    if auto is None:
        return Diagnosis(scen, name, count, "unresolved", "no faces run", text)
    steady = status == auto.status and (
        not auto.ok or (t_ref is not None
                        and abs(t_ref - auto.duration) <= STEP_REL_TOL * auto.duration))
    shown = (f"{auto.duration:.7g} ({t_ref:.7g})" if auto.ok and t_ref is not None
             else f"{auto.status} ({status})")
    if not steady:
        return Diagnosis(scen, name, count, "automaton moves", shown, text)
    finest = series[-len(REFINE_FACTORS) - 1:]  # N_max and the refined grids
    if name == "infeasible_consistent":
        converging = not auto.ok and all(r.status == "infeasible"
                                         for r in finest[-len(REFINE_FACTORS):])
    else:
        # speed_pointwise: the largest speed difference along the path; otherwise T
        gaps = [(max_speed_difference(r, auto) if name == "speed_pointwise"
                 else abs(auto.duration - r.duration)) for r in finest if r.ok]
        converging = (auto.ok and len(gaps) == len(finest) >= 2 and None not in gaps
                      and all(a > b for a, b in zip(gaps, gaps[1:], strict=False)))
    verdict = "automaton right (converging)" if converging else "unresolved"
    return Diagnosis(scen, name, count, verdict, shown, text)


def diagnosis_markdown(rows: Sequence[Diagnosis]) -> list[str]:
    """The report section: counts by check and verdict, then one line per scenario."""
    lines = ["## Which side is wrong (automatic refinement, `--diagnose`)", "",
             "Every scenario with a failed automaton-vs-discretisation check, refined as "
             "comparisons/fuzz_diagnosis.py describes: the discretised method at 2x and 4x "
             f"its finest grid (HiGHS MI time limit {MI_TIME_LIMIT:g} s), the automaton "
             f"(faces) at scan/sample steps L/{REFINED_STEPS[0]}, L/{REFINED_STEPS[1]}.", ""]
    if not rows:
        return lines + ["No such failure.", ""]
    lines += ["| check | scenarios | " + " | ".join(VERDICTS) + " |",
              "|---|---:|" + "---:|" * len(VERDICTS)]
    for name in sorted({d.check for d in rows}):
        mine = [d for d in rows if d.check == name]
        lines.append(f"| {name} | {len(mine)} | "
                     + " | ".join(str(sum(d.verdict == v for d in mine)) for v in VERDICTS)
                     + " |")
    lines += ["", "Per scenario (automaton T, refined in brackets; the discretised series):", ""]
    lines += [f"- {d.scenario}: {d.check} (x{d.count}): **{d.verdict}**; automaton "
              f"{d.automaton}; {DIAGNOSED[d.check]} {d.series}" for d in rows]
    return lines + [""]


__all__ = ["DIAGNOSED", "Diagnosis", "STEP_REL_TOL", "VERDICTS", "diagnose",
           "diagnosis_markdown"]
