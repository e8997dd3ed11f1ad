"""Optimise the CoM path itself: move the control points to reduce the minimum time.

``mctopp optimize`` and :func:`mctopp.optimize` (docs/design.md, "Path optimisation").
The variables are the path's control points ``theta`` (the ``[path] points``),
each allowed to move at most ``max_shift`` metres (Euclidean) from its start,
optionally with both end points fixed; in a terrain scenario the body disc
must keep its clearance from the terrain (no body collision anywhere on the
new path, :func:`formulations.terrain.first_collision`).

**Method: projected gradient descent on the SOCP value, the schedule
re-derived from the automaton every few iterations.** Each iteration solves
the Lipp-Boyd SOCP on the current fixed schedule and takes its envelope
gradient (:func:`formulations.sensitivity.socp_sensitivity`, one solve per
gradient), steps along ``-dT/dtheta`` scaled so that the largest point moves
``alpha`` metres, projects every point back into its ball of radius
``max_shift`` and accepts the step when the SOCP's ``T`` on the same schedule
decreases (Armijo, else ``alpha`` is halved, up to :data:`BACKTRACKS` times;
``alpha`` grows by 1.5 after an accepted step). Every ``reschedule_every``
accepted steps, and at the end, the scenario is rebuilt on the new path by
its own rules (:func:`formulations.sensitivity.rederived_scenario`: windows
fixed in ``xi / L`` for explicit stances, the stance derivation re-run for
terrain scenarios), the automaton plans it, and the schedule is re-derived
from that plan (a *schedule change* when the stance sequence differs). The
path returned is the best by the automaton's ``T`` among the checked ones
(the original included), so the automaton's duration never increases.

Why not one CasADi NLP over control points, speeds and forces: that NLP is
non-convex (the moment rows multiply the path's ``x(xi)`` with the force
multipliers), so IPOPT would return a local point of a problem whose
schedule cannot change; the schedule is exactly what a moving path changes
(a stance switch moves, a chatter appears), and only the automaton decides
it. The gradient method keeps every inner problem convex (an SOCP with its
global optimum and multipliers), lets the automaton re-decide the schedule,
and judges the result by the automaton, the toolkit's reference.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from formulations.discretize import as_grid
from formulations.errors import MctoppError, OptionError
from formulations.model import Path, Scenario
from formulations.plan import Plan, PlanStatus
from formulations.schedules import make_schedule
from formulations.sensitivity import (
    NormalisedSchedule,
    free_mask,
    moved_scenario,
    rederived_scenario,
    scenario_source,
    socp_sensitivity,
    solve_with_multipliers,
)

log = logging.getLogger(__name__)

BACKTRACKS = 6
# Halvings towards the best path when the automaton rejects a path (see optimize_path).
JUDGE_BACKTRACKS = 4
ARMIJO = 1e-4
# An accepted step must lower the SOCP's T by more than this (s): below it the
# difference is the solver's accuracy (1e-9 relative on O(1) s), not progress.
MIN_DECREASE = 1e-9


@dataclass
class Iterate:
    """One iteration of the optimiser (for the report and the figure)."""

    iteration: int
    socp_duration: float | None      # T of the SOCP on the current schedule (s)
    automaton_duration: float | None  # T by the automaton when it was run here (s)
    step: float                      # largest point displacement of the step taken (m)
    accepted: bool
    schedule_changed: bool = False


@dataclass
class OptimizeResult:
    """What :func:`optimize_path` returns."""

    original: Scenario
    scenario: Scenario           # on the best path found (the original when none is better)
    plan_before: Plan            # the automaton on the original path
    plan_after: Plan             # the automaton on the returned path
    history: list[Iterate] = field(default_factory=list)
    schedule_changes: int = 0
    stop_reason: str = ""
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def duration_before(self) -> float | None:
        return self.plan_before.duration

    @property
    def duration_after(self) -> float | None:
        return self.plan_after.duration

    @property
    def iterations(self) -> int:
        """Gradient iterations run (accepted or not)."""
        return len(self.history)

    @property
    def shift(self) -> np.ndarray:
        """Displacement of each control point (m), ``(n,)``."""
        return np.linalg.norm(self.scenario.path.points - self.original.path.points, axis=1)

    def report(self) -> dict[str, Any]:
        """The JSON report of ``mctopp optimize``."""
        return {
            "scenario": self.original.name,
            "duration_before": self.duration_before,
            "duration_after": self.duration_after,
            "status_before": self.plan_before.status.value,
            "status_after": self.plan_after.status.value,
            "check_after": (self.plan_after.check().passes(self.scenario)
                            if self.plan_after.status is PlanStatus.SUCCESS else None),
            "iterations": self.iterations,
            "accepted_steps": sum(it.accepted for it in self.history),
            "schedule_changes": self.schedule_changes,
            "max_point_shift": float(self.shift.max()) if self.shift.size else 0.0,
            "length_before": self.original.length,
            "length_after": self.scenario.length,
            "stop_reason": self.stop_reason,
            "settings": self.settings,
            "history": [vars(it) for it in self.history],
        }

    def to_toml(self) -> str:
        """The optimised scenario as a TOML file of the same kind as the original."""
        import tomli_w

        table = scenario_source(self.scenario)
        note = (f"Path optimised by mctopp optimize ({self.iterations} iterations, max shift "
                f"{self.settings.get('max_shift')} m): automaton T {self.duration_before} s -> "
                f"{self.duration_after} s.")
        table["description"] = (f"{table['description']} {note}" if table.get("description")
                                else note)
        return tomli_w.dumps(table)


def _clear(scenario: Scenario, points: np.ndarray) -> bool:
    """True unless the body disc of a terrain scenario would collide on the new path."""
    if scenario.terrain is None:
        return True
    from formulations.terrain import first_collision

    model = scenario.terrain
    return first_collision(Path(points), model.pieces, model.robot.body_radius) is None


def _project(theta: np.ndarray, theta0: np.ndarray, radius: float) -> np.ndarray:
    """Each point back into its ball of ``radius`` (m) around its start."""
    delta = theta - theta0
    norm = np.linalg.norm(delta, axis=1, keepdims=True)
    scale = np.minimum(1.0, radius / np.maximum(norm, 1e-300))
    return theta0 + delta * scale


def _automaton(scenario: Scenario, verify: bool = False) -> Plan:
    """The automaton's plan; ``verify`` (Plan.check(), ~0.3-1 s) only for the plans
    reported (the original's and the returned one), not for every judged path."""
    from automaton import plan_automaton

    return plan_automaton(scenario, verify=verify)


def _schedule(scenario: Scenario, plan: Plan, grid: int) -> NormalisedSchedule:
    return NormalisedSchedule.of(make_schedule(scenario, "auto", as_grid(scenario, grid),
                                               plan=plan))


def _check_options(iterations: int, max_shift: float, grid: int, reschedule_every: int) -> None:
    for name, value in (("iterations", iterations), ("grid", grid),
                        ("reschedule_every", reschedule_every)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise OptionError(name, f"must be a positive integer, got {value!r}")
    if isinstance(max_shift, bool) or not isinstance(max_shift, int | float) \
            or not np.isfinite(max_shift) or max_shift <= 0.0:
        raise OptionError("max_shift", f"must be a positive distance (m), got {max_shift!r}")


def optimize_path(scenario: Scenario, *, iterations: int = 20, max_shift: float = 0.05,
                  fix_ends: bool = False, grid: int = 200, reschedule_every: int = 3,
                  backend: str = "cvxpy") -> OptimizeResult:
    """Move the control points of ``scenario``'s path to reduce its minimum time (module doc).

    ``iterations``: gradient iterations; ``max_shift`` (m): how far each point
    may move from its start; ``fix_ends``: keep the first and last point;
    ``grid``: SOCP intervals; ``reschedule_every``: accepted steps between two
    automaton runs; ``backend``: the SOCP backend of the multipliers.
    """
    _check_options(iterations, max_shift, grid, reschedule_every)
    settings = {"iterations": iterations, "max_shift": float(max_shift), "fix_ends": fix_ends,
                "grid": grid, "reschedule_every": reschedule_every, "backend": backend}
    plan0 = _automaton(scenario, verify=True)
    result = OptimizeResult(scenario, scenario, plan0, plan0, settings=settings)
    if plan0.status is not PlanStatus.SUCCESS:
        result.stop_reason = f"the original path has no plan ({plan0.status.value})"
        return result
    theta0 = np.asarray(scenario.path.points, float)
    mask = free_mask(theta0.shape[0], theta0.shape[1], fix_ends)
    if not mask.any():
        result.stop_reason = "no free control point (two points, ends fixed)"
        return result

    best_T, best_sc, best_plan = float(plan0.duration or np.inf), scenario, plan0
    try:
        best_sched = _schedule(scenario, plan0, grid)
    except MctoppError as exc:
        result.stop_reason = f"no schedule from the automaton's plan: {exc}"
        return result
    base, nsched, theta = scenario, best_sched, theta0.copy()   # where the schedule was derived
    at_best = True                  # theta is the best path checked so far
    alpha = 0.5 * float(max_shift)
    since = 0
    result.stop_reason = f"{iterations} iterations"
    for it in range(1, iterations + 1):
        sens = socp_sensitivity(moved_scenario(base, theta), nsched, backend, fix_ends=fix_ends)
        grad = np.where(mask, sens.gradient, 0.0) if sens.gradient is not None else None
        gmax = float(np.max(np.linalg.norm(grad, axis=1))) if grad is not None else 0.0
        accepted, step, trial = False, 0.0, theta
        if sens.value is not None and grad is not None and gmax > 0.0:
            for _ in range(BACKTRACKS + 1):
                trial = _project(theta - alpha * grad / gmax, theta0, max_shift)
                step = float(np.max(np.linalg.norm(trial - theta, axis=1)))
                if step > 0.0 and _clear(base, trial):
                    value = _socp_value(base, nsched, trial, backend)
                    predicted = float(np.sum(grad * (trial - theta)))  # < 0 along -grad
                    if value is not None and value < sens.value - MIN_DECREASE \
                            and value <= sens.value + ARMIJO * predicted:
                        accepted = True
                        break
                alpha *= 0.5
        record = Iterate(it, sens.value, None, step if accepted else 0.0, accepted)
        result.history.append(record)
        if accepted:
            theta, at_best = trial, False
            alpha = min(1.5 * alpha, float(max_shift))
            since += 1
            if since < reschedule_every and it < iterations:
                continue
        elif at_best:
            result.stop_reason = ("no descent step on the current schedule"
                                  if sens.value is not None else
                                  f"SOCP on the current schedule: {sens.status.value}")
            break
        # Re-derive the scenario and the schedule on the current path; the automaton judges.
        # A path it rejects (or finds slower) is pulled halfway back to the best one, up to
        # JUDGE_BACKTRACKS times: on a knife-edge scenario (lipm: traversable only while the
        # path stays symmetric about the foot to ~1e-10 m) only short moves survive.
        since = 0
        best_theta = np.asarray(best_sc.path.points, float)
        improved = False
        for _ in range(JUDGE_BACKTRACKS + 1):
            plan, candidate = _judge(scenario, theta)
            if plan is not None:
                record.automaton_duration = plan.duration
            if plan is not None and candidate is not None and plan.duration is not None \
                    and plan.duration < best_T:
                try:
                    new = _schedule(candidate, plan, grid)
                except MctoppError:
                    new = None
                if new is not None:
                    best_T, best_sc, best_plan, best_sched = plan.duration, candidate, plan, new
                    record.schedule_changed = new.stances != nsched.stances
                    result.schedule_changes += int(record.schedule_changed)
                    base, nsched, at_best = candidate, new, True
                    improved = True
                    break
            theta = best_theta + 0.5 * (theta - best_theta)
            alpha *= 0.5
        if not improved:  # back to the best path, with smaller steps
            theta = best_theta
            base, nsched, at_best = best_sc, best_sched, True
    if best_sc is not scenario:
        # The returned plan is verified: a path whose plan fails Plan.check() is not
        # returned (the original is, with the reason).
        best_plan = _automaton(best_sc, verify=True)
        if best_plan.status is not PlanStatus.SUCCESS:
            result.stop_reason += (f"; the best path's plan is {best_plan.status.value} under "
                                   "Plan.check(), kept the original")
            best_sc, best_plan = scenario, plan0
    result.scenario, result.plan_after = best_sc, best_plan
    return result


def _socp_value(base: Scenario, nsched: NormalisedSchedule, points: np.ndarray,
                backend: str) -> float | None:
    """The SOCP's T on the fixed schedule with the path through ``points`` (None: no solve)."""
    try:
        moved = moved_scenario(base, points)
        return solve_with_multipliers(moved, nsched.on(moved), backend).value
    except MctoppError:  # e.g. the schedule not valid on the moved windows
        return None


def _judge(scenario: Scenario, theta: np.ndarray) -> tuple[Plan | None, Scenario | None]:
    """The automaton's plan of the scenario rebuilt on ``theta`` (None when it cannot be)."""
    try:
        candidate = rederived_scenario(scenario, theta)
    except MctoppError as exc:  # e.g. a terrain path with no stance left
        log.info("re-derivation failed: %s", exc)
        return None, None
    plan = _automaton(candidate)
    return (plan if plan.status is PlanStatus.SUCCESS else None), candidate


__all__ = ["Iterate", "OptimizeResult", "optimize_path"]
