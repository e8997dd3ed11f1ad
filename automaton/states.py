"""The automaton's vocabulary: profile pieces, the exploration trace, aborts and modes."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formulations.plan import PlanStatus

# Third entry of a stance mode: -1, or the names of the events that the caller
# knows to be inward at the mode's start (armed past it, see Extremal._arm).
KEEP_BETTER = ("e_better",)
KEEP_TOP = ("e_top", "e_cap")
KEEP_BOT = ("e_bot",)


def memo(fn):
    """``fn(x)`` memoised on the float ``x`` (pure functions of one abscissa)."""
    cache: dict[float, object] = {}

    def wrapped(x):
        key = float(x)
        hit = cache.get(key)
        if hit is None:
            hit = cache[key] = fn(key)
        return hit

    wrapped.cache = cache  # filled ahead by the scans' batched evaluations
    return wrapped


class Abort(Exception):
    """Internal: the automaton cannot continue (converted to a Plan status)."""

    def __init__(self, xi: float, reason: str, status: PlanStatus = PlanStatus.INFEASIBLE):
        super().__init__(reason)
        self.xi = xi
        self.reason = reason
        self.status = status


@dataclass(frozen=True)
class TraceRun:
    """One run of the automaton as it explored the phase plane (paper Figs. 3-6).

    ``state`` is AF, FF, SA or DB; ``xi`` (m) and ``speed`` (m/s) are its samples
    in the order they were produced (DB runs backward in ``xi``); ``stance`` has
    one label per interval. Runs appear in ``plan.extras["trace"]`` in the order
    the automaton made them, including the forward stretches that a later DB
    splice discarded and the SA searches along the MVC.
    """

    state: str
    xi: np.ndarray
    speed: np.ndarray
    stance: tuple[str, ...]


@dataclass
class Piece:
    """Samples of one profile piece (xi increasing), with state and stance labels."""

    state: str
    xi: list[float] = field(default_factory=list)
    b: list[float] = field(default_factory=list)
    db: list[float] = field(default_factory=list)
    labels: list[str] = field(default_factory=list)  # one per interval
    fn: object = None  # vectorised exact b(xi) on this piece (ODE pieces), for the duration

    def add(self, xi: float, b: float, db: float, label: str) -> None:
        if self.xi and abs(xi - self.xi[-1]) <= 1e-15 * max(1.0, abs(xi)):
            self.b[-1], self.db[-1] = b, db
            return
        if self.xi:
            self.labels.append(label)
        self.xi.append(xi)
        self.b.append(b)
        self.db.append(db)

    def extend(self, xs: np.ndarray, bs: np.ndarray, ds: np.ndarray, label: str) -> None:
        """:meth:`add` of every sample in order, all with ``label`` (bulk when no merges)."""
        xl = xs.tolist()
        if len(xl) > 1 and not self.xi:
            gaps = np.abs(np.diff(xs)) > 1e-15 * np.maximum(1.0, np.abs(xs[1:]))
            if gaps.all():
                self.xi.extend(xl)
                self.b.extend(bs.tolist())
                self.db.extend(ds.tolist())
                self.labels.extend([label] * (len(xl) - 1))
                return
        for x, b, d in zip(xl, bs.tolist(), ds.tolist(), strict=True):
            self.add(x, b, d, label)

    def reversed(self) -> Piece:
        return Piece(self.state, self.xi[::-1], self.b[::-1], self.db[::-1], self.labels[::-1],
                     self.fn)


