"""The automaton's vocabulary: states, outcomes, modes, profile pieces, the trace, aborts."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from functools import cached_property

import numpy as np

from formulations.plan import PlanStatus


class State(StrEnum):
    """States of the automaton (paper Fig. 7); the values are the strings of
    ``Event.source`` / ``Event.target``, ``Segment.state`` and ``TraceRun.state``.

    AF: accelerate forward with ``u_max``; FF: follow the maximum velocity curve;
    SA: search ahead along the MVC for the critical point that ends a
    forced-acceleration stretch; DB: decelerate backward with ``u_min`` until the
    curve meets the forward trajectory; S: success; F: failure.
    """

    AF = "AF"
    FF = "FF"
    SA = "SA"
    DB = "DB"
    S = "S"
    F = "F"


class Outcome(StrEnum):
    """How an arc (:mod:`automaton.extremal`), a slide or a scan ended.

    END: the path end; MVC: on the maximum velocity curve (or above every other
    stance's range); JUMP: at a window end whose next MVC is below the speed;
    INTERSECTION: met the forward trajectory (DB); DECEL / ACCEL: FF forced to
    decelerate / accelerate; WINDOW: at the window end (internal to an arc);
    FAIL: zero or minimum speed (with a reason); MODE: a new mode at the point
    (with the mode).
    """

    END = "end"
    MVC = "mvc"
    JUMP = "jump"
    INTERSECTION = "intersection"
    DECEL = "decel"
    ACCEL = "accel"
    WINDOW = "window"
    FAIL = "fail"
    MODE = "mode"


# Events of a stance mode that the caller knows to be inward at the mode's start
# (armed past it, see Extremal._arm): past a confirmed best-stance event, off a
# sliding mode's b_max / b_min curve at a tangency.
KEEP_BETTER = ("e_better",)
KEEP_TOP = ("e_top", "e_cap")
KEEP_BOT = ("e_bot",)


@dataclass(frozen=True)
class Left:
    """The profile has just left stance ``k``'s own ``b_kind`` curve outward (``kind``
    ``"max"`` or ``"min"``): ``k`` takes no part in the best-stance event until the
    profile crosses back over that curve (see :meth:`Extremal._integrate`)."""

    k: int
    kind: str


@dataclass(frozen=True)
class StanceMode:
    """Integrate stance ``k``'s extremal (``k = -1``: no stance admits the speed).

    ``keep``: names of events inward just past the start (armed past it);
    ``left``: the curve the profile has just left outward, if any.
    """

    k: int
    keep: tuple[str, ...] = ()
    left: Left | None = None


@dataclass(frozen=True)
class SlideMode:
    """Slide along stance ``k``'s own ``b_kind`` curve (a Filippov sliding mode)."""

    kind: str
    k: int


Mode = StanceMode | SlideMode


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

    state: str  # a State's value
    samples_xi: list[float] | np.ndarray  # as recorded (m): a piece's list or array
    samples_b: list[float] | np.ndarray  # b = speed^2 as recorded (m^2/s^2)
    stance: tuple[str, ...]

    # Formed on first read: a plan records every run, a figure reads a few.
    @cached_property
    def xi(self) -> np.ndarray:
        """The run's abscissae (m)."""
        return np.array(self.samples_xi, dtype=float)

    @cached_property
    def speed(self) -> np.ndarray:
        """The run's speeds ``sqrt(max(b, 0))`` (m/s)."""
        return np.sqrt(np.maximum(np.array(self.samples_b, dtype=float), 0.0))


def _appended(a: np.ndarray, v: float) -> np.ndarray:
    """A new float array: ``a`` then ``v`` (``np.append`` without its reshaping)."""
    out = np.empty(len(a) + 1)
    out[:-1] = a
    out[-1] = v
    return out


@dataclass
class Piece:
    """Samples of one profile piece (xi increasing), with state and stance labels.

    ``xi``, ``b``, ``db`` are lists, or -- an integrated arc's samples taken whole by
    :meth:`extend` -- float arrays (read-only by convention: a piece that grows turns
    them into new arrays or lists); both index, slice, ``len`` and
    ``np.array`` alike. Arrays spare the conversion of every sample to a Python float
    and back (an arc has hundreds of samples); :meth:`add` appends to them (a spliced
    piece's closing sample), :meth:`add_all` turns them into lists first.
    """

    state: State
    xi: list[float] | np.ndarray = field(default_factory=list)
    b: list[float] | np.ndarray = field(default_factory=list)
    db: list[float] | np.ndarray = field(default_factory=list)
    labels: list[str] = field(default_factory=list)  # one per interval
    fn: object = None  # vectorised exact b(xi) on this piece (ODE pieces), for the duration

    def _listed(self) -> None:
        """Arrays of samples as lists (before the piece grows by many points)."""
        if isinstance(self.xi, np.ndarray):
            self.xi, self.b, self.db = self.xi.tolist(), self.b.tolist(), self.db.tolist()

    def add(self, xi: float, b: float, db: float, label: str) -> None:
        """One sample at the end; within ``1e-15 max(1, |xi|)`` of the last one it
        replaces that one's ``b`` and ``db`` instead. Arrays stay arrays (new ones: a
        piece's arrays may be shared with the piece it was cut from, or a trace)."""
        if isinstance(self.xi, np.ndarray):
            if len(self.xi) and abs(xi - self.xi[-1]) <= 1e-15 * max(1.0, abs(xi)):
                self.b, self.db = self.b.copy(), self.db.copy()
                self.b[-1], self.db[-1] = b, db
                return
            if len(self.xi):
                self.labels.append(label)
            self.xi, self.b, self.db = (_appended(self.xi, xi), _appended(self.b, b),
                                        _appended(self.db, db))
            return
        if self.xi and abs(xi - self.xi[-1]) <= 1e-15 * max(1.0, abs(xi)):
            self.b[-1], self.db[-1] = b, db
            return
        if self.xi:
            self.labels.append(label)
        self.xi.append(xi)
        self.b.append(b)
        self.db.append(db)

    def add_all(self, xs: list[float], bs: list[float], ds: list[float],
                labels: list[str]) -> None:
        """:meth:`add` of every point in order, in bulk between the points that merge.

        A point merges where it is within ``1e-15 max(1, |xi|)`` of the last kept
        sample: the first point against this piece's last sample, a later point
        against its predecessor when that was kept. Runs without a merge are
        appended at once; only the merging points go through :meth:`add`.
        """
        n = len(xs)
        if n == 0:
            return
        self._listed()
        arr = np.asarray(xs, dtype=float)
        # close[i]: point i + 1 lies within the merge distance of point i
        close = np.flatnonzero(np.abs(arr[1:] - arr[:-1])
                               <= 1e-15 * np.maximum(1.0, np.abs(arr[1:]))).tolist()
        start, c = 0, 0
        while start < n:
            x = xs[start]
            if self.xi and abs(x - self.xi[-1]) <= 1e-15 * max(1.0, abs(x)):
                self.add(x, bs[start], ds[start], labels[start])
                start += 1
                continue
            while c < len(close) and close[c] + 1 <= start:
                c += 1
            stop = close[c] + 1 if c < len(close) else n
            # points start .. stop - 1 are all kept
            self.labels.extend(labels[start:stop] if self.xi else labels[start + 1:stop])
            self.xi.extend(xs[start:stop])
            self.b.extend(bs[start:stop])
            self.db.extend(ds[start:stop])
            start = stop

    def extend(self, xs: np.ndarray, bs: np.ndarray, ds: np.ndarray, label: str) -> None:
        """:meth:`add` of every sample in order, all with ``label``: an empty piece whose
        samples do not merge takes the arrays themselves."""
        n = len(xs)
        if n > 1 and len(self.xi) == 0:
            gaps = np.abs(xs[1:] - xs[:-1]) > 1e-15 * np.maximum(1.0, np.abs(xs[1:]))
            if gaps.all():
                self.xi, self.b, self.db = xs, bs, ds
                self.labels = [label] * (n - 1)
                return
        self._listed()
        for x, b, d in zip(xs.tolist(), bs.tolist(), ds.tolist(), strict=True):
            self.add(x, b, d, label)

    def reversed(self) -> Piece:
        return Piece(self.state, self.xi[::-1], self.b[::-1], self.db[::-1], self.labels[::-1],
                     self.fn)


