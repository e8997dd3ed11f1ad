"""Stance schedules: one stance per grid interval (docs/design.md, "Schedules and layers").

A :class:`Schedule` fixes which stance carries the contact forces on each
interval ``[xi_k, xi_k+1]`` of a :class:`~formulations.discretize.Grid`. The
fixed-schedule formulations (Lipp-Boyd SOCP, toppra) then solve a convex
problem. A schedule is checked at the interval midpoints: a stance used on
an interval whose midpoint lies outside its validity raises
:class:`~formulations.errors.ScheduleError` naming the stance and ``xi``.
On the formulations' default grid
(:func:`~formulations.discretize.validity_grid`, a node on every stance
validity end) that is the same as validity on the whole interval; on a grid
passed explicitly (e.g. uniform) an interval straddling a validity end may
use the stance on up to half an interval where it is not valid.

Sources (:func:`make_schedule`):

``single:NAME``
    one stance on the whole path;
``FILE`` (TOML)
    ``[[schedule]]`` entries ``stance = "NAME"`` and ``until = XI`` (arc
    length, m, strictly increasing; the last ``until`` may be omitted and then
    means the path end). Interval ``k`` takes the first entry with
    ``xi_mid,k < until``;
``auto``
    derived from an automaton plan passed in as ``plan`` (:func:`schedule_from_plan`;
    this module never runs the automaton: the layer above, :mod:`comparisons.methods`
    and :func:`mctopp.plan`, computes the plan and resolves the schedule): each grid
    interval takes the automaton's stance at its midpoint, i.e. the schedule
    switches at the grid node nearest the automaton's transition point;
``auto-after`` / ``auto-before``
    the paper's Fig. 2 h.2 / h.3: switch *just after* / *just before* the
    nominal transition, where "just" is **one grid interval**: at every
    switch of the ``auto`` schedule the outgoing stance is kept for one more
    interval (after) or the incoming stance starts one interval earlier
    (before). Where the shifted stance is not valid on that interval the
    nominal stance is kept and the fact is recorded in ``Schedule.notes``.

Chatter: an automaton interval labelled ``"A|B"`` has no single-stance
equivalent. It is resolved per grid interval by ``chatter="alternate"``
(default): the chattering stances valid at the midpoint in turn, one interval
each, which approximates the chatter's convex combination as the grid is
refined (on gap_hop at N = 400 the SOCP is then within 0.2 % of the
automaton); or by ``chatter="bmax"``: the stance with the larger ``b_max,S``
(eq. (7)) at the midpoint, ties to the first listed. ``bmax`` cannot hold a
speed that only the chatter can hold: on gap_hop (both stances admit the cap
``s_max^2`` over the gap, so the tie picks 'bridge') the SOCP is 40 % slower
than the automaton.

A scenario with one stance needs no automaton: every ``auto*`` source is
that stance.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .discretize import Grid, as_grid
from .errors import ScheduleError
from .model import Scenario
from .plan import CHATTER_SEPARATOR, Plan

AUTO_SOURCES = ("auto", "auto-after", "auto-before")
CHATTER_RULES = ("bmax", "alternate")


@dataclass(frozen=True)
class Schedule:
    """One stance name per grid interval, validated against the scenario."""

    grid: Grid
    stances: tuple[str, ...]
    source: str = "user"
    notes: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        if len(self.stances) != self.grid.n_intervals:
            raise ScheduleError(
                f"schedule: {len(self.stances)} stances for {self.grid.n_intervals} intervals")

    @property
    def names(self) -> list[str]:
        """Distinct stance names in order of first use."""
        return list(dict.fromkeys(self.stances))

    def intervals_of(self, name: str) -> np.ndarray:
        """Indices of the intervals scheduled with stance ``name``."""
        return np.flatnonzero(np.asarray(self.stances) == name)

    def runs(self) -> list[tuple[str, float, float]]:
        """``(stance, xi_start, xi_end)`` of each maximal constant stretch."""
        out: list[tuple[str, float, float]] = []
        xi = self.grid.xi
        start = 0
        for k in range(1, len(self.stances) + 1):
            if k == len(self.stances) or self.stances[k] != self.stances[start]:
                out.append((self.stances[start], float(xi[start]), float(xi[k])))
                start = k
        return out

    @property
    def switch_nodes(self) -> np.ndarray:
        """Grid nodes ``k`` where interval ``k - 1`` and ``k`` have different stances."""
        s = np.asarray(self.stances)
        return np.flatnonzero(s[1:] != s[:-1]) + 1


def grid_for(scenario: Scenario, grid: int | Grid, schedule: object) -> Grid:
    """:func:`~formulations.discretize.as_grid`, except that a :class:`Schedule`
    brings its own grid.

    A schedule is bound to the grid it was built on; an int ``grid`` equal to its
    number of intervals then means that grid (whatever its nodes, e.g. uniform),
    not the default one. Any other mismatch is left to ``make_schedule`` to report.
    """
    if isinstance(schedule, Schedule) and not isinstance(grid, Grid) \
            and int(grid) == schedule.grid.n_intervals:
        return schedule.grid
    return as_grid(scenario, grid)


def validate_schedule(scenario: Scenario, schedule: Schedule) -> Schedule:
    """Raise :class:`ScheduleError` unless every interval's stance is valid at its midpoint."""
    mid = schedule.grid.mid
    names = np.asarray(schedule.stances)
    for name in schedule.names:
        try:
            stance = scenario.stance(name)
        except Exception as exc:
            raise ScheduleError(f"schedule: unknown stance {name!r} "
                                f"(scenario {scenario.name!r} has "
                                f"{', '.join(s.name for s in scenario.stances)})") from exc
        idx = np.flatnonzero(names == name)
        bad = idx[~scenario.is_valid(stance, mid[idx])]
        if bad.size:
            raise ScheduleError(
                f"schedule: stance {name!r} is not valid at xi = {mid[bad[0]]:.6g} m "
                f"(interval {bad[0]}; valid on {_fmt_valid(stance.valid)})")
    return schedule


def _fmt_valid(valid: tuple[tuple[float, float], ...]) -> str:
    return ", ".join(f"[{lo:.6g}, {hi:.6g}]" for lo, hi in valid) or "nowhere"


def single_schedule(scenario: Scenario, grid: Grid, name: str) -> Schedule:
    """``name`` on every interval."""
    return validate_schedule(
        scenario, Schedule(grid, (name,) * grid.n_intervals, source=f"single:{name}"))


def schedule_from_entries(scenario: Scenario, grid: Grid, entries: Sequence[dict],
                          source: str = "file") -> Schedule:
    """Schedule from ``[{"stance": NAME, "until": XI}, ...]`` (the TOML form)."""
    if not entries:
        raise ScheduleError(f"schedule ({source}): no [[schedule]] entries")
    names: list[str] = []
    ends: list[float] = []
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict) or "stance" not in entry:
            raise ScheduleError(f"schedule[{i}].stance ({source}): missing")
        if not isinstance(entry["stance"], str):
            raise ScheduleError(f"schedule[{i}].stance ({source}): must be a string")
        last = i == len(entries) - 1
        until = entry.get("until", scenario.length if last else None)
        if isinstance(until, bool) or not isinstance(until, int | float):
            raise ScheduleError(f"schedule[{i}].until ({source}): must be a number (arc length, m)")
        if ends and until <= ends[-1]:
            raise ScheduleError(f"schedule[{i}].until ({source}): {until} does not increase "
                                f"(previous {ends[-1]})")
        names.append(entry["stance"])
        ends.append(float(until))
    mid = grid.mid
    which = np.searchsorted(np.asarray(ends), mid, side="right")
    if which.max() >= len(ends):
        k = int(np.argmax(which >= len(ends)))
        raise ScheduleError(f"schedule[{len(ends) - 1}].until ({source}): {ends[-1]} m ends "
                            f"before the path (xi = {mid[k]:.6g} m of {scenario.length:.6g} m)")
    stances = tuple(names[j] for j in which)
    return validate_schedule(scenario, Schedule(grid, stances, source=source))


def load_schedule_file(scenario: Scenario, grid: Grid, path: str | os.PathLike) -> Schedule:
    """Read a TOML schedule file (``[[schedule]]`` with ``stance``, ``until``)."""
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise ScheduleError(f"schedule: cannot read {os.fspath(path)!r}: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ScheduleError(f"schedule: {os.fspath(path)!r} is not valid TOML: {exc}") from exc
    entries = data.get("schedule")
    if not isinstance(entries, list):
        raise ScheduleError(f"schedule: {os.fspath(path)!r} has no [[schedule]] array")
    return schedule_from_entries(scenario, grid, entries, source=os.path.basename(path))


def _resolve_chatter(scenario: Scenario, labels: list[str], mid: np.ndarray,
                     chatter: str) -> tuple[list[str], list[str]]:
    """Replace ``"A|B"`` labels by one stance per interval (module docstring)."""
    from .oracle import EXACT_BACKEND, StanceOracle, make_stance_oracle

    if chatter not in CHATTER_RULES:
        raise ScheduleError(f"schedule: chatter rule {chatter!r} unknown; use "
                            f"{' or '.join(CHATTER_RULES)}")
    out = list(labels)
    notes: list[str] = []
    oracles: dict[str, StanceOracle] = {}
    turn = 0
    for k, label in enumerate(labels):
        if CHATTER_SEPARATOR not in label:
            turn = 0
            continue
        options = [n for n in label.split(CHATTER_SEPARATOR)
                   if bool(scenario.is_valid(n, mid[k]))]
        if not options:
            raise ScheduleError(f"schedule: no stance of chatter {label!r} is valid at "
                                f"xi = {mid[k]:.6g} m")
        if chatter == "alternate":
            out[k] = options[turn % len(options)]
            turn += 1
        else:
            best = -np.inf
            for name in options:
                if name not in oracles:
                    oracles[name] = make_stance_oracle(scenario, scenario.stance(name),
                                                       EXACT_BACKEND)
                hi = float(oracles[name].b_range(np.array([mid[k]]))[1][0])
                if hi > best:
                    best, out[k] = hi, name
        notes.append(f"interval {k} (xi = {mid[k]:.4g}): chatter {label!r} -> {out[k]!r}")
    return out, notes


def schedule_from_plan(scenario: Scenario, grid: Grid, plan: Plan, variant: str = "auto",
                       chatter: str = "alternate") -> Schedule:
    """Derive a schedule from an automaton plan (see the module docstring).

    Grid interval ``k`` takes the plan's label on the plan interval that
    contains the grid midpoint; ``variant`` shifts every switch by one grid
    interval (``auto-after``: later, ``auto-before``: earlier).
    """
    if variant not in AUTO_SOURCES:
        raise ScheduleError(f"schedule: unknown variant {variant!r}; use {', '.join(AUTO_SOURCES)}")
    if not plan.stance or len(plan.xi) != len(plan.stance) + 1:
        raise ScheduleError("schedule: the automaton plan has no stance labels to derive from"
                            + (f" (status {plan.status.value})" if plan.status else ""))
    mid = grid.mid
    j = np.clip(np.searchsorted(plan.xi, mid, side="right") - 1, 0, len(plan.stance) - 1)
    labels = [plan.stance[i] for i in j]
    missing = [k for k, label in enumerate(labels) if not label]
    if missing:
        raise ScheduleError(f"schedule: the automaton plan has no stance at "
                            f"xi = {mid[missing[0]]:.6g} m (status {plan.status.value})")
    labels, notes = _resolve_chatter(scenario, labels, mid, chatter)
    nominal = list(labels)
    if variant != "auto":
        switches = [k for k in range(1, len(nominal)) if nominal[k] != nominal[k - 1]]
        for k in switches:
            # after: interval k keeps the outgoing stance; before: interval k-1 takes the incoming.
            target, name = (k, nominal[k - 1]) if variant == "auto-after" else (k - 1, nominal[k])
            if bool(scenario.is_valid(name, mid[target])):
                labels[target] = name
            else:
                notes.append(f"{variant}: {name!r} not valid at xi = {mid[target]:.4g}; "
                             f"kept the nominal switch at node {k}")
    return validate_schedule(
        scenario, Schedule(grid, tuple(labels), source=f"{variant}({chatter})", notes=tuple(notes)))


def make_schedule(scenario: Scenario, spec: str | Schedule | Sequence[str], grid: Grid,
                  plan: Plan | None = None, chatter: str = "alternate") -> Schedule:
    """A validated :class:`Schedule` from any source (module docstring).

    ``spec`` is ``"single:NAME"``, ``"auto"``, ``"auto-after"``,
    ``"auto-before"``, a TOML file path, a :class:`Schedule` (checked against
    ``grid``) or a sequence of stance names, one per interval. ``plan`` is the
    automaton plan to derive ``auto*`` schedules from; it is required for them
    unless the scenario has a single stance (the formulations do not run the
    automaton: :func:`comparisons.methods.resolve_schedule` does).
    """
    if isinstance(spec, Schedule):
        if len(spec.grid.xi) != len(grid.xi) or not np.allclose(spec.grid.xi, grid.xi):
            raise ScheduleError("schedule: was built for a different grid")
        return validate_schedule(scenario, spec)
    if not isinstance(spec, str):
        return validate_schedule(scenario, Schedule(grid, tuple(spec), source="list"))
    if spec.startswith("single:"):
        name = spec.split(":", 1)[1]
        if not name:
            raise ScheduleError("schedule: 'single:' needs a stance name, e.g. single:left")
        return single_schedule(scenario, grid, name)
    if spec in AUTO_SOURCES:
        if plan is None and len(scenario.stances) == 1:
            sched = single_schedule(scenario, grid, scenario.stances[0].name)
            return Schedule(grid, sched.stances, source=f"{spec}(single stance)")
        if plan is None:
            raise ScheduleError(f"schedule: {spec!r} needs an automaton plan (plan=...); "
                                "mctopp.plan and comparisons.methods resolve it")
        return schedule_from_plan(scenario, grid, plan, variant=spec, chatter=chatter)
    if spec.lower().endswith(".toml") or os.path.isfile(spec):
        return load_schedule_file(scenario, grid, spec)
    raise ScheduleError(f"schedule: {spec!r} is not single:NAME, auto, auto-after, auto-before "
                        "or an existing TOML file")


def needs_automaton(scenario: Scenario, spec: object) -> bool:
    """True when ``spec`` is an ``auto*`` source that needs an automaton plan."""
    return isinstance(spec, str) and spec in AUTO_SOURCES and len(scenario.stances) > 1
