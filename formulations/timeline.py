"""Per-limb contact timing of a plan on a terrain scenario (paper Fig. 2 h).

A plan labels every interval ``[xi_k, xi_k+1]`` with a stance (a contact
set). A terrain scenario also knows which limb holds which contact in each
stance (:attr:`formulations.terrain.TerrainModel.assignments`, each with
its own validity). :func:`limb_timeline` turns the plan into, for each
limb, the sequence of contact phases (touch-down and lift-off times and arc
lengths) and the swings between them.

Rules:

* interval ``k`` takes the assignment of its stance valid at the interval's
  midpoint; several valid assignments (limbs swapping contacts) are broken
  by keeping as many limbs as possible where they were on interval
  ``k - 1``, then by the assignment's order;
* a chattering interval ``"A|B"`` uses ``A``'s assignment and is listed in
  :attr:`Timeline.chatter` (the limbs of a chatter alternate infinitely
  fast between both stances, which no real limb does);
* times are the plan's own time law (:meth:`formulations.plan.Plan.times`).

The instantaneous transitions of the automaton (the paper's Fig. 2 h.1)
become zero-length swings. The "switch after" / "switch before" conversions
of h.2 / h.3 are the schedules ``auto-after`` / ``auto-before`` of
:mod:`formulations.schedules`: plan with ``--method socp --schedule
auto-after`` and the timeline of that plan shows the converted timing.
A limb with ``swing_time > 0`` has every swing between two contacts shorter
than that reported in :attr:`Timeline.shortfalls` (limb, times, shortfall).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .model import validity_windows
from .plan import CHATTER_SEPARATOR, Plan


@dataclass(frozen=True)
class ContactPhase:
    """A limb on one contact from touch-down to lift-off (s, and m of ``xi``)."""

    limb: str
    contact: str
    t_down: float
    t_up: float
    xi_down: float
    xi_up: float

    def to_dict(self) -> dict[str, Any]:
        return {"limb": self.limb, "contact": self.contact, "t_down": self.t_down,
                "t_up": self.t_up, "xi_down": self.xi_down, "xi_up": self.xi_up}


@dataclass(frozen=True)
class Swing:
    """A limb in the air from ``t_start`` to ``t_end``; ``None`` contacts at the plan's ends."""

    limb: str
    t_start: float
    t_end: float
    from_contact: str | None
    to_contact: str | None

    @property
    def duration(self) -> float:
        return self.t_end - self.t_start

    def to_dict(self) -> dict[str, Any]:
        return {"limb": self.limb, "t_start": self.t_start, "t_end": self.t_end,
                "from": self.from_contact, "to": self.to_contact, "duration": self.duration}


@dataclass(frozen=True)
class Shortfall:
    """A swing between two contacts shorter than the limb's ``swing_time``."""

    limb: str
    t_start: float
    t_end: float
    swing_time: float

    @property
    def shortfall(self) -> float:
        return self.swing_time - (self.t_end - self.t_start)

    def to_dict(self) -> dict[str, Any]:
        return {"limb": self.limb, "t_start": self.t_start, "t_end": self.t_end,
                "swing_time": self.swing_time, "shortfall": self.shortfall}


@dataclass
class Timeline:
    """Contact phases and swings per limb, in time order."""

    limbs: list[str]
    phases: list[ContactPhase] = field(default_factory=list)
    swings: list[Swing] = field(default_factory=list)
    shortfalls: list[Shortfall] = field(default_factory=list)
    chatter: list[tuple[float, float, str]] = field(default_factory=list)
    duration: float = 0.0

    def of(self, limb: str) -> tuple[list[ContactPhase], list[Swing]]:
        return ([p for p in self.phases if p.limb == limb],
                [s for s in self.swings if s.limb == limb])

    def to_dict(self) -> dict[str, Any]:
        """The ``"timeline"`` object of ``mctopp plan --json``."""
        return {"limbs": list(self.limbs), "duration": self.duration,
                "phases": [p.to_dict() for p in self.phases],
                "swings": [s.to_dict() for s in self.swings],
                "shortfalls": [s.to_dict() for s in self.shortfalls],
                "chatter": [{"t_start": a, "t_end": b, "stance": lab}
                            for a, b, lab in self.chatter]}


def interval_assignments(plan: Plan) -> list[tuple[str | None, ...]]:
    """The limb assignment (contact name or ``None`` per limb) of every plan interval."""
    model = plan.scenario.terrain
    if model is None:
        raise ValueError(f"{plan.scenario.name} is not a terrain scenario")
    n_limbs = len(model.robot.limbs)
    mid = 0.5 * (plan.xi[:-1] + plan.xi[1:])
    slack = plan.scenario.validity_slack
    out: list[tuple[str | None, ...]] = []
    previous: tuple[str | None, ...] = (None,) * n_limbs
    for k, label in enumerate(plan.stance):
        if not label:
            out.append((None,) * n_limbs)
            continue
        name = label.split(CHATTER_SEPARATOR)[0]
        options = model.assignments[name]
        # the model's validity rule (closed windows widened by validity_slack)
        valid = [a for a in options
                 if any(lo <= mid[k] <= hi for lo, hi in validity_windows(a.valid, slack))] \
            or list(options)
        best = max(valid, key=lambda a: sum(x == y for x, y in zip(a.limbs, previous,
                                                                   strict=True)))
        previous = best.limbs
        out.append(best.limbs)
    return out


def limb_timeline(plan: Plan) -> Timeline:
    """Contact phases, swings and swing-time shortfalls of every limb of ``plan``.

    Needs a successful plan (finite times) on a terrain scenario.
    """
    model = plan.scenario.terrain
    if model is None:
        raise ValueError(f"{plan.scenario.name} is not a terrain scenario")
    limbs = model.robot.limbs
    times = plan.times()
    if not plan.ok or not np.all(np.isfinite(times)):
        raise ValueError("a timeline needs a successful plan with finite times")
    per_interval = interval_assignments(plan)
    tl = Timeline([limb.name for limb in limbs], duration=float(times[-1]))
    for k0, k1, label in label_runs(list(plan.stance)):
        if CHATTER_SEPARATOR in label:
            tl.chatter.append((float(times[k0]), float(times[k1]), label))
    for i, limb in enumerate(limbs):
        states = [a[i] for a in per_interval]
        runs = [r for r in label_runs(states) if r[2] is not None]
        for k0, k1, contact in runs:
            tl.phases.append(ContactPhase(limb.name, contact, float(times[k0]),
                                          float(times[k1]), float(plan.xi[k0]),
                                          float(plan.xi[k1])))
        # Swings: before the first contact, between contacts, after the last.
        bounds = [(None, 0)] + [(c, k1) for _, k1, c in runs]
        starts = [k0 for k0, _, _ in runs] + [len(states)]
        for (frm, k_up), k_down, nxt in zip(bounds, starts, [c for _, _, c in runs] + [None],
                                            strict=True):
            if k_down == k_up and (frm is None or nxt is None):
                continue  # no time in the air at the plan's ends
            swing = Swing(limb.name, float(times[k_up]), float(times[k_down]), frm, nxt)
            tl.swings.append(swing)
            if frm is not None and nxt is not None and swing.duration < limb.swing_time:
                tl.shortfalls.append(Shortfall(limb.name, swing.t_start, swing.t_end,
                                               limb.swing_time))
    tl.phases.sort(key=lambda p: (p.t_down, tl.limbs.index(p.limb)))
    tl.swings.sort(key=lambda s: (s.t_start, tl.limbs.index(s.limb)))
    return tl


def label_runs(values: list) -> list[tuple[int, int, Any]]:
    """Maximal runs ``(k_start, k_end, value)`` of equal values (``k_end`` exclusive):
    per-interval stance labels or states (also the plots' segments)."""
    out = []
    start = 0
    for k in range(1, len(values) + 1):
        if k == len(values) or values[k] != values[start]:
            out.append((start, k, values[start]))
            start = k
    return out


# A stretch of at least CHATTER_MIN_RUNS consecutive runs, each at most
# CHATTER_RUN_INTERVALS grid intervals long, is shown as one chatter item: a
# fixed schedule that alternates stances interval by interval (the SOCP's
# "alternate" rule on gap_hop) would otherwise print dozens of switches.
CHATTER_MIN_RUNS = 4
CHATTER_RUN_INTERVALS = 2


def stance_sequence(labels: list[str]) -> str:
    """The stance sequence of per-interval ``labels`` for a summary line.

    ``start -> bridge -> end``; a chattering stretch (see above) is compressed
    to ``bridge|end (chatter x39)``: the stances used in it in order of first
    use, and its number of runs. Empty labels (no stance) are skipped.
    """
    runs = [(k1 - k0, lab) for k0, k1, lab in label_runs(list(labels)) if lab]
    parts: list[str] = []
    i = 0
    while i < len(runs):
        j = i
        while j < len(runs) and runs[j][0] <= CHATTER_RUN_INTERVALS:
            j += 1
        if j - i >= CHATTER_MIN_RUNS:
            names = list(dict.fromkeys(n for _, lab in runs[i:j]
                                       for n in lab.split(CHATTER_SEPARATOR)))
            parts.append(f"{CHATTER_SEPARATOR.join(names)} (chatter x{j - i})")
            i = j
            continue
        if not parts or parts[-1] != runs[i][1]:
            parts.append(runs[i][1])
        i += 1
    return " -> ".join(parts)


def timeline_or_none(plan: Plan) -> dict[str, Any] | None:
    """``limb_timeline(plan).to_dict()`` for a successful terrain plan, else ``None``."""
    if plan.scenario.terrain is None or not plan.ok or len(plan.xi) < 2 \
            or not math.isfinite(float(plan.times()[-1])):
        return None
    return limb_timeline(plan).to_dict()
