"""The hybrid bang-bang automaton of the paper (section IV, Fig. 7).

States: AF (accelerate forward with ``u_max``), FF (follow the maximum
velocity curve), SA (search ahead along the MVC for the critical point that
ends a forced-acceleration stretch), DB (decelerate backward with ``u_min``
until the curve meets the forward trajectory, then splice), S, F.

Semantics: the answer is the pointwise-maximal solution of
the differential inclusion ``db/dxi = 2u``, ``u in conv U(xi, b)`` with
``U(xi, b) = union over valid S with b in [b_min,S, b_max,S] of
[u_min,S(xi, b), u_max,S(xi, b)]`` and ``0 < b <= MVC(xi)``.

How events are found
--------------------
* **Validity-interval ends** are known numbers: the path is split at every
  stance validity end, each window ``[xi_j, xi_{j+1}]`` has a fixed stance set
  (validity at its midpoint), and every integration stops exactly at the
  window end (``t_bound``), where the MVC may jump.
* **AF and DB** are one routine, the *extremal* ``db/deta = 2 p(xi, b)`` in
  the direction of travel ``eta`` (``p = u_max`` forward, ``p = -u_min``
  backward), integrated per *mode* (one stance ``k``) with
  ``scipy.integrate.solve_ivp`` (RK45, dense output) and terminal event
  functions located by scipy's Brent root finder on the dense output:
  ``b - b_max,k`` (own top: MVC contact or stance speed limit),
  ``b_min,k - b`` (own floor), ``b - s_max^2``, ``max_{j != k} p_j - p_k``
  over the stances admissible at ``b`` (best-stance change: discontinuous
  where ``j`` becomes admissible, which Brent locates as well),
  ``b - b_floor`` (zero speed) and, in DB, ``b - b_forward(xi)``
  (intersection with the forward trajectory, a cubic Hermite interpolant of
  its samples). The right-hand side uses the continuous extension of
  ``u_max,k`` beyond the stance's own speed range so Runge-Kutta stages that
  overshoot an event by rounding stay finite. solve_ivp was chosen over an
  exact piecewise solution because ``xi`` enters through the spline path
  nonlinearly; an adaptive Runge-Kutta method with event location is both
  accurate (rtol 1e-8 on b) and needs few right-hand sides (RK45 beats DOP853
  here: ``u_max`` has kinks in ``b`` where the active half-plane changes, which
  make high-order steps fail). scipy's integrator is used as is (its per-step
  overhead on a 1-vector is ~30 % of a plan; re-writing the solver to save it
  is not ours to do).
* **Sliding / chatter** (FF on the MVC, and AF/DB on one stance's own
  ``b_max,S`` or ``b_min,S`` curve, a Filippov sliding mode on the
  discontinuity of ``p`` in ``b``): the profile is the curve ``beta(xi)``
  itself, nothing is integrated. The automaton scans along ``xi`` (step
  ``scan_step``) the margins that keep the sliding mode alive (inner side
  pushes into the curve, outer side pushes back, e.g. for FF
  ``2 max U^- >= beta' >= 2 min U^-`` with ``U^-`` the union of slices just
  below the curve) and locates the first sign change by ``brentq``.
  ``beta'`` is a central finite difference of the exact curve (``1e-6`` m).
  A margin that dips below zero and recovers within one scan step is
  missed: that is the one place where an event can be stepped over (state
  the step with ``scan_step``).
* **Critical points** (SA): the first zero of ``2 min U^-(xi, MVC) - MVC'``
  after a forced-acceleration stretch (Brent on the scan), or the bottom of
  an MVC jump at a window end.

Robustness rules (each once a loop, a stall or an infeasible success on seeded
random terrains; the regression scenarios in ``tests/regressions`` and the
fuzz corpus of :mod:`comparisons.fuzz` keep them): an SA that reaches the path
end makes the end the final critical point, so the forward trajectory may stop
short of ``L`` and the final DB must meet it before its last sample; an SA that
starts at the critical point just handled searches past it; a scan's root is
bracketed from its probe point and classified by the margin failing just past
it; a polygon that empties inside its validity window gets one-sided slopes;
and, for events and modes at one point:

* an event that starts on or beyond its surface fires at the start only if the
  profile moves outward (the handler then picks the next mode at that point);
  one the profile moves away from is armed past ``1e-9 L`` and offset by its
  start value, with a short first step so a dip narrower than a step is not
  jumped (:meth:`_Automaton._arm`);
* a best-stance event is confirmed by a probe ``_PROBE`` ahead along the
  profile (the other stance's own curve moves in ``xi`` too), else by its side
  in ``b``; if the current stance stays best, the event was rounding and is
  armed past the probe;
* a mode that leaves a stance's own curve outward excludes that stance (from the
  best-stance event and from the far side of a curve that coincides with its
  own) until the profile crosses back over that curve (``e_back``); a mode
  chosen at a root of a sliding mode's margins (a tangency) commits ``_COMMIT``
  before the curve's events are armed; stances whose curve lies on the sliding
  curve do not count as its outside;
* the MVC's slope is that of the stance curve achieving it, so critical points
  at V-kinks of the MVC are exact (a central difference across the kink moved
  them up to 1e-6 m);
* the forward run restarts from the DB's own start below a critical point (a
  continuous profile), the forward reference is one interpolant per piece (no
  overshoot at a splice), and a splice cuts on the piece's exact ``b(xi)``;
* a stance whose polygon ends inside its validity window (empty just past the
  point) is neither crossed nor slid along: its ``b_min`` / ``b_max`` events fire
  at the edge, and the mode hands over to the best other stance at the same
  ``(xi, b)`` (:meth:`_Automaton._vanished`);
* an arc that left a curve outward is stepped at most ``sample_step``, so that
  re-entering and leaving that stance's range within one step is not missed;
* RK45 runs are under a posteriori defect control and the output samples under
  chord control (see :meth:`_Automaton._solve`, :meth:`_Automaton._refine_chords`).

Termination
-----------
Every transition either advances ``xi`` or enters a (state, internal state,
``xi``, ``b``) the run has not entered before, and a revisit is a
``solver_error`` naming the cycle at once (:meth:`_Automaton.enter` for AF, FF,
SA and DB; inside one extremal, a (mode, window) entered twice at one ``xi``).
Why that terminates: the forward front (where the next AF, FF or SA starts)
never moves back -- a DB starts at a critical point ahead of it and the forward
run resumes there -- and at one front there are finitely many (state, mode, b)
to enter (a mode per valid stance and curve, b from the curves and the start
point), so a run either moves its front on or ends; each AF/DB integration,
FF or SA scan or slide ends at an event, a window end or the path end, which
are finitely many per unit length away unless they repeat at one point. The
transition cap ``_MAX_TRANSITIONS`` is a backstop that no plan reaches.
Every ``success`` passes :meth:`Plan.check` (``verify=True``, the default),
otherwise it is reported as ``solver_error``.

Chatter labels are ``"A|B"``: in FF the stance with the largest ``u_max``
(accelerates relative to the MVC) and the one with the smallest ``u_min``
(decelerates) when no single stance holds the curve; in a sliding mode the
stance below the curve and the one above it. A scan interval carries the
stances of both its ends (the holding stance or pair can change inside a
step), so a one-interval ``"A|B"`` also marks a plain switch on the MVC.
A DB from a critical point starts ``1e-6`` (relative, in ``b``) below it to
step off the tangency with the MVC there.

Durations: ``T = int dxi / sqrt(b)`` per sample interval by 5-point
Gauss-Legendre on the exact dense output of the AF/DB pieces (on a cubic
Hermite of ``(b, db/dxi)`` for FF and sliding pieces), with the samples
graded geometrically where ``b`` changes fast (rest at a path end, where
the constant-``u`` rule ``dt = 2 dxi / (s_k + s_{k+1})`` of
:meth:`Plan.times` is used); about 1e-6 relative on the built-ins with the
defaults (``Plan.times()`` on the same samples agrees to ~1e-5).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from itertools import groupby

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicHermiteSpline
from scipy.optimize import brentq

from formulations.errors import MctoppError
from formulations.model import Scenario
from formulations.oracle import Oracle
from formulations.plan import (
    CHATTER_SEPARATOR,
    Event,
    Failure,
    Plan,
    PlanStatus,
    Segment,
    check_tolerances,
)
from formulations.timelaw import interval_times

from .engine import Engine, make_engine

# Relative tolerance on the squared speed for "on the curve" decisions.
_B_TOL = 1e-9
# One-sided probe offset (relative, in b) just above / below a curve: above the
# engine's 1e-9 inclusion tolerance so the probe really is on one side.
_SIDE = 1e-8
# Second, deeper probe (relative, in b) of a sliding mode's inner side.
_DEEP = 1e-6
# Look-ahead (relative to max(1, L), m) of the best-stance probe past an event:
# beyond the 1e-9 bands of the engine and of _arm, short of any real feature.
_PROBE = 1e-8
# Commitment (relative to max(1, L), m) of a mode chosen at a root of a sliding
# mode's margins: the curve's own events are armed this far past the start.
_COMMIT = 1e-6
# Third entry of a stance mode: -1, or the names of the events that the caller
# knows to be inward at the mode's start (armed past it, see _arm).
_KEEP_BETTER = ("e_better",)
_KEEP_TOP = ("e_top", "e_cap")
_KEEP_BOT = ("e_bot",)
# Defect control of the RK45 runs (_Automaton._solve): at most this many runs per
# integration, probing each step at these fractions of its length.
_DEFECT_RUNS = 200
# An RK45 run of more steps than this is retried with LSODA (stiff stretches).
_STIFF_STEPS = 400
_DEFECT_AT = np.array([0.25, 0.5, 0.75])
# Two stance curves within this (relative) of each other achieve the MVC together.
_TIE = 1e-12
# Step of the central finite difference of a curve beta(xi) (m).
_FD_STEP = 1e-6
# One-sided slopes of a stance curve that differ by more than this (relative) mark a
# kink (a smooth curve's differ by ~_FD_STEP |beta''|, 1e-4 at a curvature of 100).
_KINK = 1e-3
# Margin tolerance (m/s^2, scaled by 1 + |value|) for followability tests.
_M_TOL = 1e-7
# DB starts this far (relative, in b) below a critical point: steps off the
# tangency between the DB curve and the MVC there, whose second-order contact
# rounding and finite-difference slopes cannot resolve (changes T by ~1e-7).
_CP_OFFSET = 1e-6
# Backstop only: termination rests on the revisit rule (see _Automaton.enter);
# a plan of the built-ins or the fuzz corpus makes well under 100 transitions.
_MAX_TRANSITIONS = 5000
# Two entries of one state closer than this (relative to max(1, L)) in xi, and
# 1e-9 (relative) in b, are the same point: a revisit, i.e. a cycle.
_SAME_XI = 1e-12


def _memo(fn):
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


class _Abort(Exception):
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


class _Composite:
    """Consecutive solve_ivp runs as one solution (``t``, ``sol``, ``t_events``,
    ``status``, ``y``): each run keeps its first ``n`` steps; the last one decides
    how the integration ended."""

    def __init__(self, parts: list[tuple]):
        ts = [parts[0][0].t[:parts[0][1]]]
        for sol, n in parts[1:]:
            ts.append(sol.t[1:n])
        self.t = np.concatenate(ts)
        self._starts = np.array([float(sol.t[0]) for sol, _ in parts])
        self._dense = [sol.sol for sol, _ in parts]
        last = parts[-1][0]
        self.t_events, self.status, self.y = last.t_events, last.status, last.y

    def sol(self, eta):
        if len(self._dense) == 1:
            return self._dense[0](eta)
        flat = np.atleast_1d(np.asarray(eta, dtype=float))
        idx = np.clip(np.searchsorted(self._starts, flat, side="right") - 1, 0,
                      len(self._dense) - 1)
        out = np.empty(flat.shape)
        for i in np.unique(idx).tolist():
            sel = idx == i
            out[sel] = self._dense[i](flat[sel])[0]
        return out.reshape((1,) + np.shape(eta))


@dataclass
class _Piece:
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

    def reversed(self) -> _Piece:
        return _Piece(self.state, self.xi[::-1], self.b[::-1], self.db[::-1], self.labels[::-1],
                      self.fn)


class _Automaton:
    def __init__(self, scenario: Scenario, engine: Engine, scan_step: float, sample_step: float,
                 rtol: float):
        self.sc = scenario
        self.eng = engine
        self.L = scenario.length
        self.cap = scenario.b_cap
        self.names = [s.name for s in scenario.stances]
        self.rtol = rtol
        self.trace: list[TraceRun] = []
        self.scan_step = scan_step
        self.sample_step = sample_step
        ends = {0.0, self.L}
        for s in scenario.stances:
            for lo, hi in s.valid:
                for v in (lo, hi):
                    if 0.0 < v < self.L:
                        ends.add(float(v))
        self.bps = np.array(sorted(ends))
        self.sets = []
        for a, c in zip(self.bps[:-1], self.bps[1:], strict=False):
            mid = 0.5 * (a + c)
            self.sets.append(np.flatnonzero([bool(s.is_valid(mid)) for s in scenario.stances]))
        self.set_lists = [[int(k) for k in st] for st in self.sets]
        self.masks = []  # stances outside each window
        for st in self.sets:
            out = np.ones(len(scenario.stances), bool)
            out[st] = False
            self.masks.append(out)
        self.events: list[Event] = []
        self.b_floor = 1e-14 * max(1.0, self.cap)
        self.transitions = 0
        self.visits: list[tuple[str, float, float]] = []  # (state, xi, b) entered
        # Chord accuracy of the output samples (see _refine_chords): a tenth of the
        # check's force tolerance per unit mass, and the path's largest curvature.
        self.u_tol = 0.1 * check_tolerances(scenario)[0] / scenario.mass
        xs = np.linspace(0.0, self.L, 513)
        self.kappa = float(np.max(np.linalg.norm(scenario.path.evaluate(xs)[2], axis=-1)))
        self._no_many = False  # the engine declined many-xi queries (equality rows)
        # Plain-float views of the engine's queries where it has them (same values).
        self._b_lists = getattr(engine, "b_lists", engine.b_ranges)
        self._u_lists = getattr(engine, "u_lists", None)
        self.out_lists = [np.flatnonzero(m).tolist() for m in self.masks]

    # -- windows ------------------------------------------------------------
    def window(self, xi: float, sigma: int) -> int:
        """Index of the validity window entered from ``xi`` travelling in ``sigma``."""
        if sigma > 0:
            j = int(np.searchsorted(self.bps, xi, side="right")) - 1
        else:
            j = int(np.searchsorted(self.bps, xi, side="left")) - 1
        return min(max(j, 0), len(self.sets) - 1)

    def window_end(self, j: int, sigma: int) -> float:
        return float(self.bps[j + 1] if sigma > 0 else self.bps[j])

    def empty_stretch(self, j: int) -> tuple[float, float]:
        lo = hi = j
        while lo > 0 and len(self.sets[lo - 1]) == 0:
            lo -= 1
        while hi < len(self.sets) - 1 and len(self.sets[hi + 1]) == 0:
            hi += 1
        return float(self.bps[lo]), float(self.bps[hi + 1])

    def fail_no_stance(self, j: int) -> _Abort:
        a, c = self.empty_stretch(j)
        return _Abort(0.5 * (a + c), f"no valid stance on [{a:.6g}, {c:.6g}] m")

    # -- curve queries ------------------------------------------------------
    def mvc(self, xi: float, j: int) -> float:
        st = self.set_lists[j]
        if not st:
            return -math.inf
        bhi = self._b_lists(xi)[1]
        # Plain max over a handful of entries (numpy fancy indexing costs more).
        return min(self.cap, max([float(bhi[k]) for k in st]))

    def min_speed(self, xi: float, j: int) -> float:
        st = self.set_lists[j]
        if not st:
            return math.inf
        blo, bhi = self._b_lists(xi)
        vals = [float(blo[k]) for k in st if blo[k] <= bhi[k]]
        return min(vals) if vals else math.inf

    def curve(self, kind: str, k: int, xi: float, j: int) -> float:
        if kind == "mvc":
            return self.mvc(xi, j)
        blo, bhi = self.eng.b_ranges(xi)
        return float(bhi[k] if kind == "max" else blo[k])

    def slope(self, kind: str, k: int, xi: float, j: int, sigma: int = 0) -> float:
        """``d beta / d xi`` by central differences inside window ``j``.

        ``sigma`` (+1 / -1, travel direction; 0: central only): at a kink of a
        stance's own curve (its one-sided slopes differ by more than ``_KINK``
        relative), the slope on the side the profile travels into. A central
        difference across a kink -- a stance's ``b_max`` meeting the speed cap,
        a polygon vertex changing its active rows -- mixes the two slopes within
        ``_FD_STEP`` of it: DB started a sliding mode 0.4 um from where a
        ``b_max`` of slope 22.6 m/s^2 meets the cap, read the slope as ~11 that the
        other stance could follow, and the plan left its polygons by 77 N
        (terrain_s0_066).

        Below the cap the MVC's slope is that of the stance curve achieving it
        (of the steepest one where two tie: the MVC's right derivative at a
        kink), not a difference of the max itself: a central difference across a
        kink of the MVC mixes the two slopes within ``_FD_STEP`` of it, which
        moved critical points at V-kinks up to 1e-6 m past the kink (where the
        DB from them cannot start below the MVC: random_s0_061).
        """
        if kind == "mvc":
            if self.mvc(xi, j) < self.cap * (1 - _B_TOL):
                return self._active_slope(xi, j)
            # On the s_max^2 cap (the min with the cap makes the slope 0 there unless
            # a stance's own curve dips below the cap right next to xi).
            lo_ok = self.mvc(max(xi - _FD_STEP, self.bps[j]), j) >= self.cap * (1 - _B_TOL)
            hi_ok = self.mvc(min(xi + _FD_STEP, self.bps[j + 1]), j) >= self.cap * (1 - _B_TOL)
            if lo_ok and hi_ok:
                return 0.0
        a = max(xi - _FD_STEP, self.bps[j])
        c = min(xi + _FD_STEP, self.bps[j + 1])
        f_a, f_c = self.curve(kind, k, a, j), self.curve(kind, k, c, j)
        if sigma and kind != "mvc" and math.isfinite(f_a) and math.isfinite(f_c) \
                and a < xi < c:
            f_x = self.curve(kind, k, xi, j)
            left, right = (f_x - f_a) / (xi - a), (f_c - f_x) / (c - xi)
            if abs(left - right) > _KINK * (1.0 + abs(left) + abs(right)):
                return right if sigma > 0 else left
        # A polygon can become empty inside its validity window (the curve drops to
        # -inf): take the one-sided difference on the side where the curve exists.
        if not math.isfinite(f_c) or not math.isfinite(f_a):
            f_x = self.curve(kind, k, xi, j)
            if math.isfinite(f_x) and math.isfinite(f_a) and a < xi:
                return (f_x - f_a) / (xi - a)
            if math.isfinite(f_x) and math.isfinite(f_c) and c > xi:
                return (f_c - f_x) / (c - xi)
            return 0.0
        return (f_c - f_a) / (c - a)

    def _active_slope(self, xi: float, j: int) -> float:
        """Slope of the stance curve ``b_max,k`` that achieves the MVC at ``xi`` (below the cap)."""
        bhi = self._b_lists(xi)[1]
        st = self.set_lists[j]
        best = max([float(bhi[k]) for k in st])
        tie = _TIE * max(1.0, abs(best))
        return max(self.slope("max", k, xi, j) for k in st if bhi[k] >= best - tie)

    def slices(self, xi: float, b: float, j: int):
        """Per-stance exact slices restricted to window ``j``'s stances."""
        lo, hi = self.eng.u_ranges(xi, b)
        out = self.masks[j]
        if out.any():
            lo, hi = lo.copy(), hi.copy()
            lo[out], hi[out] = np.inf, -np.inf
        return lo, hi

    def below(self, b: float) -> float:
        return b - _SIDE * max(1.0, b)

    def above(self, b: float) -> float:
        return b + _SIDE * max(1.0, b)

    # -- logging ------------------------------------------------------------
    def record(self, pieces: list[_Piece]) -> None:
        """Append pieces to the exploration trace (for the algorithm figures)."""
        for p in pieces:
            if len(p.xi) > 1:
                self.trace.append(TraceRun(p.state, np.array(p.xi),
                                           np.sqrt(np.maximum(np.array(p.b), 0.0)),
                                           tuple(p.labels)))

    def enter(self, state: str, xi: float, b: float) -> None:
        """Record that ``state`` starts at ``(xi, b)``; a revisit is a cycle: abort at once.

        ``state`` names the automaton state with its internal state where that
        decides what happens next (``AF``, ``FF``, ``SA``, ``SA+skip``, ``DB``;
        the extremal's modes are checked inside :meth:`extremal`).
        """
        tol_x = _SAME_XI * max(1.0, self.L)
        for st, x, bb in self.visits:
            if st == state and abs(x - xi) <= tol_x and abs(bb - b) <= 1e-9 * max(1.0, abs(b)):
                raise _Abort(xi, f"automaton cycle: {state} re-entered at xi = {xi:.9g} m, "
                             f"speed {math.sqrt(max(b, 0.0)):.9g} m/s after "
                             f"{self.transitions} transitions", PlanStatus.SOLVER_ERROR)
        self.visits.append((state, float(xi), float(b)))

    def event(self, xi: float, b: float, source: str, target: str, reason: str) -> None:
        self.transitions += 1
        if self.transitions > _MAX_TRANSITIONS:
            raise _Abort(xi, "too many automaton transitions", PlanStatus.SOLVER_ERROR)
        self.events.append(Event(float(xi), float(math.sqrt(max(b, 0.0))), source, target, reason))

    # -- extremal (AF / DB) ---------------------------------------------------
    def push(self, lo: np.ndarray, hi: np.ndarray, sigma: int) -> np.ndarray:
        return hi if sigma > 0 else -lo

    def pick_mode(self, xi: float, b: float, j: int, sigma: int, exclude=()) -> int:
        """Best admissible stance at ``(xi, b)`` not in ``exclude`` (ties broken a little ahead)."""
        lo, hi = self.slices(xi, b, j)
        p = self.push(lo, hi, sigma)
        if exclude:
            p = p.copy()
            p[list(exclude)] = -np.inf
        if not np.isfinite(p).any():
            return -1
        best = float(p.max())
        ties = np.flatnonzero(p >= best - _M_TOL * (1 + abs(best)))
        if len(ties) == 1:
            return int(ties[0])
        d = 1e-6 * max(self.L, 1.0)
        x2 = xi + sigma * d
        if not (self.bps[j] <= x2 <= self.bps[j + 1]):
            return int(ties[0])
        lo2, hi2 = self.eng.u_extended(x2, b + 2 * best * d)
        p2 = self.push(lo2, hi2, sigma)
        return int(ties[np.argmax(p2[ties])])

    def extremal(self, x0: float, b0: float, sigma: int, state: str, ref=None, first_extra=-1):
        """Integrate AF (sigma = +1) or DB (sigma = -1) from ``(x0, b0)``.

        Returns ``(pieces, outcome, xi, b)`` with outcome one of ``end``,
        ``mvc``, ``jump`` (the next window's MVC is below the speed),
        ``intersection``; failures raise :class:`_Abort`. Pieces are in the
        direction of travel. ``first_extra``: the first mode's extra (events its
        caller knows to be inward just past ``x0``, see :meth:`_integrate`).
        """
        pieces: list[_Piece] = []
        xi, b = x0, b0
        j = self.window(xi, sigma)
        mode: tuple = ("stance", self.pick_mode(xi, b, j, sigma), first_extra)
        # Modes entered at the current xi (reset when xi advances): a mode entered
        # twice at one point is a cycle between event handlers.
        here: list[tuple] = []
        x_here = xi
        tol_x = _SAME_XI * max(1.0, self.L)
        while True:
            if abs(xi - x_here) > tol_x:
                here, x_here = [], xi
            if (mode, j) in here:
                raise _Abort(xi, f"automaton cycle: {state} mode {self._mode_name(mode)} "
                             f"re-entered at xi = {xi:.9g} m", PlanStatus.SOLVER_ERROR)
            here.append((mode, j))
            if len(self.sets[j]) == 0:
                raise self.fail_no_stance(j)
            if mode[0] == "stance" and mode[1] < 0:
                if b >= self.mvc(xi, j) * (1 - 1e-7):
                    return pieces, "mvc", xi, b
                raise _Abort(xi, "zero or min speed: no valid stance admits the speed "
                             f"{math.sqrt(max(b, 0)):.6g} m/s")
            if mode[0] == "stance":
                piece, xi, b, what, info = self._integrate(xi, b, j, sigma, mode[1], state, ref,
                                                           extra=mode[2])
            else:
                piece, xi, b, what, info = self._slide(xi, j, sigma, mode, state, ref)
            if piece is not None and len(piece.xi) > 1:
                pieces.append(piece)
            if what == "mvc" and ref is not None and ref[1] <= xi <= ref[2] \
                    and b >= float(ref[0](xi)) - 1e-7 * max(1.0, b):
                what = "intersection"  # met the forward trajectory where it lies on the MVC
            if what in ("intersection", "mvc"):
                return pieces, what, xi, b
            if what == "fail":
                raise _Abort(xi, info)
            if what == "window":
                if (sigma > 0 and xi >= self.L) or (sigma < 0 and xi <= 0.0):
                    return pieces, "end", xi, b
                j = self.window(xi, sigma)
                if len(self.sets[j]) == 0:
                    raise self.fail_no_stance(j)
                if b > self.mvc(xi, j) * (1 + 1e-7) + 1e-12:
                    return pieces, "jump", xi, b
                mode = ("stance", self.pick_mode(xi, b, j, sigma), -1)
                continue
            mode = info  # a new mode chosen by the event handler

    def _mode_name(self, mode: tuple) -> str:
        kind, a, k = mode
        if kind == "stance":
            return self.names[a] if a >= 0 else "(none)"
        return f"slide on {self.names[k]} b_{a}"

    def _integrate(self, x0, b0, j, sigma, k, state, ref, extra=-1):
        """One solve_ivp run in mode ``k`` until a terminal event or the window end.

        ``extra`` (the mode's third entry): ``-1``; or the names of events the
        caller knows to be inward just past ``x0`` (stance ``k`` confirmed best
        past a best-stance event; a sliding mode left inward at a tangency),
        armed past the start even if they read as crossed at ``x0`` by rounding;
        or ``("x", k_left, kind)``: the profile has just left stance
        ``k_left``'s own ``b_kind`` curve outward, so ``k_left`` takes no part in
        the best-stance event (it is admissible at ``x0`` only by rounding, and
        the two would swap at one point forever) until the profile crosses back
        over that curve (event ``e_back``).
        """
        keep = extra if isinstance(extra, tuple) and extra and extra[0] != "x" else ()
        left = extra if isinstance(extra, tuple) and extra and extra[0] == "x" else None
        eng = self.eng
        x_end = self.window_end(j, sigma)
        span = abs(x_end - x0)
        gone = self._left_set(x0, left)
        others = [i for i in self.sets[j] if i != k and i not in gone]
        # A stance whose polygon ends right ahead of x0 takes no part until past that
        # probe: it cannot become the mode, and its better slice at x0 made two modes
        # swap (terrain_s0_149). Only near the start: a polygon that is empty there
        # and appears further on is a candidate again.
        ending = {i for i in others if self._ends_ahead(x0, j, sigma, int(i))}
        soon = _PROBE * max(1.0, self.L)
        cap = self.cap

        def xi_of(eta):
            return x0 + sigma * eta

        # Engines may answer one stance's slice faster (duck-typed test engines may not).
        one = getattr(eng, "u_extended_one", None)

        def rhs(eta, y):
            if one is not None:
                lo, hi = one(xi_of(eta), y[0], k)
            else:
                lo_a, hi_a = eng.u_extended(xi_of(eta), y[0])
                lo, hi = float(lo_a[k]), float(hi_a[k])
            v = hi if sigma > 0 else -lo
            if not math.isfinite(v):
                v = 0.0
            return [2.0 * v]

        def e_top(eta, y):
            _, bhi = eng.b_ranges(xi_of(eta))
            return y[0] - bhi[k] if np.isfinite(bhi[k]) else 1.0

        def e_bot(eta, y):
            blo, _ = eng.b_ranges(xi_of(eta))
            return blo[k] - y[0] if np.isfinite(blo[k]) else 1.0

        def e_cap(eta, y):
            return y[0] - cap

        def e_better(eta, y):
            if not others:
                return -1.0
            x = xi_of(eta)
            lo, hi = eng.u_ranges(x, y[0])
            lo_e, hi_e = eng.u_extended(x, y[0])
            p = self.push(lo, hi, sigma)
            pk = hi_e[k] if sigma > 0 else -lo_e[k]
            best = max((p[i] for i in others if eta > soon or i not in ending),
                       default=-np.inf)
            if not np.isfinite(best):
                return -1.0
            if not math.isfinite(pk):  # k's own extension empty (+1) or unbounded (-1)
                return 1.0 if pk < 0 else -1.0
            return best - pk - _M_TOL * (1 + abs(pk))

        def e_zero(eta, y):
            return self.b_floor - y[0]

        events = [e_top, e_bot, e_cap, e_better, e_zero]
        if left is not None:
            _, k_left, kind_left = left

            def e_back(eta, y):
                blo, bhi = eng.b_ranges(xi_of(eta))
                v = bhi[k_left] - y[0] if kind_left == "max" else y[0] - blo[k_left]
                return v if np.isfinite(v) else -1.0

            events.append(e_back)
        if ref is not None:
            f_ref, r_lo, r_hi = ref

            def e_int(eta, y):
                x = xi_of(eta)
                if x < r_lo or x > r_hi:
                    return -1.0
                return y[0] - float(f_ref(x))

            events.append(e_int)
        if span <= 0:
            return None, x0, b0, "window", None
        events, first_step, at_start = self._arm(events, rhs, b0, span,
                                                 keep=self._keep_distances(keep, left))
        if at_start is not None:
            # An event surface is crossed outward right at the start (the mode is
            # not admissible just past x0): no integration, the handler decides.
            return self._fired(None, x0, b0, j, sigma, k, {at_start}, left)
        for ev in events:
            ev.terminal = True
            ev.direction = 1
        # A curve left outward (e_back armed) is typically re-entered and, where both
        # curves run onto the s_max^2 cap, met again within one long RK45 step: the
        # event's two sign changes cancel at the step ends and the better stance inside
        # is missed (random_s0_175: DB 2e-5 s slow on faces, right on lp-warm). Such an
        # arc is stepped at most sample_step, the resolution of the plan's output.
        max_step = self.sample_step if left is not None else math.inf
        sol = self._solve(rhs, span, b0, events, first_step, x0, max_step)
        eta_f = float(sol.t[-1])
        b_f = float(sol.y[0, -1])
        fired = [i for i, te in enumerate(sol.t_events)
                 if len(te) and abs(te[0] - eta_f) <= 1e-12 * max(1, span)]
        # Samples: solver steps plus a fill so the spacing stays below sample_step
        # (the points of np.linspace(a, c, n + 1)[1:-1] per step, a + i (c - a) / n,
        # formed for all steps at once).
        steps = sol.t
        widths = np.diff(steps)
        counts = np.ceil(widths / self.sample_step).astype(int)
        many = counts > 1
        if many.any():
            reps = counts[many] - 1
            rows = np.repeat(np.flatnonzero(many), reps)
            ramp = np.arange(rows.size) - np.repeat(np.cumsum(reps) - reps, reps) + 1
            fill = steps[rows] + ramp * (widths[rows] / counts[rows])
            etas = np.sort(np.concatenate([steps, fill]))
        else:
            etas = steps
        h = 1e-7 * max(1.0, span)

        def sample(etas):
            # b and the central difference of the dense output, in one evaluation.
            e_hi, e_lo = np.clip(etas + h, 0, span), np.clip(etas - h, 0, span)
            m = len(etas)
            v = sol.sol(np.concatenate([etas, e_hi, e_lo]))[0]
            return v[:m], (v[m:2 * m] - v[2 * m:]) / (e_hi - e_lo)

        bs, d_eta = sample(etas)
        # Grade the samples where b changes by a large factor within an interval
        # (near rest at a path end: b ~ distance): the piecewise-constant-u time law
        # of Plan.times() is accurate when b varies by <= 5% per interval, so
        # insert points with geometrically spaced b (b is near-linear in eta there),
        # down to 2^-20 of the interval next to a zero of b (below that the
        # integrator's absolute error would dominate b).
        ratio = 1.05
        lo_b = np.minimum(bs[:-1], bs[1:])
        hi_b = np.maximum(bs[:-1], bs[1:])
        coarse = np.flatnonzero(hi_b > ratio * lo_b)
        if coarse.size:
            extra = []
            for i in coarse:
                b_a, b_c = bs[i], bs[i + 1]
                lo_v = max(lo_b[i], hi_b[i] * 2.0 ** -20)
                count = int(np.log(hi_b[i] / lo_v) / np.log(ratio))
                levels = lo_v * ratio ** np.arange(1, count + 1)
                levels = levels[levels < hi_b[i]]
                extra.append(etas[i] + (levels - b_a) / (b_c - b_a) * (etas[i + 1] - etas[i]))
            etas = np.unique(np.clip(np.concatenate([etas] + extra), 0.0, span))
            bs, d_eta = sample(etas)
        etas, bs, d_eta = self._refine_chords(etas, bs, d_eta, sample)
        keep = self._resolvable(etas, bs)
        if keep is not None:
            etas, bs, d_eta = etas[keep], bs[keep], d_eta[keep]
        bs[0], bs[-1] = b0, b_f
        piece = _Piece(state)
        dense = sol.sol
        piece.fn = lambda x: dense(np.clip(sigma * (np.asarray(x) - x0), 0.0, span))[0]
        piece.extend(x0 + sigma * etas, np.maximum(bs, 0.0), sigma * d_eta, self.names[k])
        xi_f = xi_of(eta_f)
        if not fired:
            return piece, (x_end if sol.status == 0 else xi_f), b_f, "window", None
        names = [ev.__name__ for ev in events]
        return self._fired(piece, xi_f, b_f, j, sigma, k, {names[i] for i in fired}, left)

    def _solve(self, rhs, span, b0, events, first_step, x0, max_step=math.inf):
        """solve_ivp (RK45, dense output, terminal events) with a posteriori defect control.

        RK45's error estimate assumes a smooth right-hand side; ``u_max`` and
        ``u_min`` have kinks in ``xi`` where the active half-planes of a polygon
        change, and across a cluster of them a long step can pass the estimate
        with ``b`` wrong by 4e-5 relative (random_s0_237: a DB 1e-4 m^2/s^2 above
        the true one, a 0.9 N residual). After each run the defect
        ``|db/deta / 2 - p|`` is measured at three points inside every step
        (m/s^2); from the first step where it exceeds the output's chord
        tolerance the run is redone across that step with a quarter of its
        length as ``max_step`` (down to ``1e-6 L``), then continues with free
        steps (at most ``max_step``). Returns a :class:`_Composite` of the accepted runs.
        """
        cap = self.cap
        parts: list[tuple] = []
        t_a, b_a, fs, ms, until = 0.0, b0, first_step, max_step, span
        floor = 1e-6 * max(1.0, self.L)
        for _ in range(_DEFECT_RUNS):
            sol = solve_ivp(rhs, (t_a, until), [b_a], method="RK45", rtol=self.rtol,
                            atol=1e-15 * max(1.0, cap), events=events, dense_output=True,
                            first_step=fs, max_step=ms)
            if len(sol.t) > _STIFF_STEPS and ms == max_step:
                # Stiff: near a sharp vertex of a polygon u_min (u_max) changes by
                # ~1e5 m/s^2 per m^2/s^2 of b, RK45 creeps with steps of ~1e-9 m
                # and can still leave the polygon (random_s1_087: a 13 N residual).
                # LSODA switches to BDF there.
                stiff = solve_ivp(rhs, (t_a, until), [b_a], method="LSODA", rtol=self.rtol,
                                  atol=1e-15 * max(1.0, cap), events=events,
                                  dense_output=True, max_step=ms)
                if stiff.status >= 0 and len(stiff.t) < len(sol.t):
                    sol = stiff
            if sol.status < 0:
                raise _Abort(x0, f"integrator failed: {sol.message}", PlanStatus.SOLVER_ERROR)
            bad = self._first_defective_step(sol, rhs, floor)
            if bad is None:
                parts.append((sol, len(sol.t)))
                if sol.status == 1 or sol.t[-1] >= span:
                    break
                # the redone stretch is behind: free steps again
                t_a, b_a, fs, ms, until = float(sol.t[-1]), float(sol.y[0, -1]), None, \
                    max_step, span
                continue
            if bad > 0:
                parts.append((sol, bad + 1))
            t_a, b_a = float(sol.t[bad]), float(sol.y[0, bad])
            ms = min(max_step, 0.25 * float(sol.t[bad + 1] - sol.t[bad]))
            until, fs = float(sol.t[bad + 1]), None
        else:
            parts.append((sol, len(sol.t)))
        return _Composite(parts)

    def _first_defective_step(self, sol, rhs, floor: float) -> int | None:
        """Index of the first step of ``sol`` longer than ``floor`` whose dense output
        misses the ODE by more than ``u_tol`` (see :meth:`_solve`), else ``None``."""
        t = sol.t
        if len(t) < 2:
            return None
        h = np.diff(t)
        probes = (t[:-1, None] + h[:, None] * _DEFECT_AT[None, :]).ravel()
        d = 1e-7 * max(1.0, float(t[-1]))
        v = sol.sol(np.concatenate([probes, probes + d, probes - d]))[0]
        m = len(probes)
        slope = (v[m:2 * m] - v[2 * m:]) / (2 * d)
        defect = np.array([abs(0.5 * g - 0.5 * rhs(e, [bb])[0])
                           for e, bb, g in zip(probes.tolist(), v[:m].tolist(), slope.tolist(),
                                               strict=True)]).reshape(len(h), -1).max(axis=1)
        bad = np.flatnonzero((defect > self.u_tol) & (h > floor))
        return int(bad[0]) if bad.size else None

    def _h_acc(self, b):
        """Shortest sample interval (m) whose chord ``u`` the integration resolves.

        RK45 keeps ``b`` to ``rtol b`` (its local error per step, and the dense
        output's between steps), so a chord over ``h`` carries a ``u`` error up to
        ``rtol b / h``; below ``4 rtol b / u_tol`` that exceeds the output's
        chord tolerance (random_s1_282: samples 1e-9 m apart after a short first
        step read u 0.4 m/s^2 off the profile, a 13 N residual). Not less than
        ``1e-9 L`` (rounding of ``xi``).
        """
        return np.maximum(4.0 * self.rtol * np.abs(b) / self.u_tol, 1e-9 * max(1.0, self.L))

    def _resolvable(self, etas, bs):
        """Indices of the samples to keep so that no interval is shorter than
        :meth:`_h_acc` (the first and last always kept), or ``None`` if all are."""
        h_min = self._h_acc(bs)
        if np.all(np.diff(etas) >= h_min[1:]):
            return None
        keep = [0]
        for i in range(1, len(etas) - 1):
            if etas[i] - etas[keep[-1]] >= h_min[i]:
                keep.append(i)
        last = len(etas) - 1
        if len(keep) > 1 and etas[last] - etas[keep[-1]] < h_min[last]:
            keep.pop()
        keep.append(last)
        return np.array(keep)

    def _chord_miss(self, slope, d_mid, b_mean, b_mid):
        """How far a chord misses the profile, as an acceleration (m/s^2; arrays or floats):
        ``|slope - db/dxi(mid)| / 2 + kappa |b_mean - b(mid)|``, about the force residual
        per unit mass that :meth:`Plan.check` reads at the interval's midpoint."""
        return 0.5 * abs(slope - d_mid) + self.kappa * abs(b_mean - b_mid)

    def _refine_chords(self, etas, bs, d_eta, sample):
        """Bisect sample intervals whose chord misses the exact profile.

        A plan is read as constant ``u`` per interval (the chord) and checked at
        the interval midpoint with the mean ``b``; an extremal rides its polygon's
        boundary (``u = u_max`` or ``u_min``), so any chord error shows up as a
        force residual of about ``m (|du| + kappa |db|)`` (``kappa`` the path's
        largest curvature). Intervals where that exceeds a tenth of the check's
        tolerance (:func:`formulations.plan.check_tolerances`) are bisected, up to
        8 times (where ``u`` has a kink inside a step, e.g. an active half-plane
        changing, or ``b`` varies fast).
        """
        for _ in range(8):
            h = np.diff(etas)
            mids = etas[:-1] + 0.5 * h
            b_mid, d_mid = sample(mids)
            b_mean = 0.5 * (bs[:-1] + bs[1:])
            with np.errstate(divide="ignore", invalid="ignore"):
                miss = self._chord_miss(np.diff(bs) / h, d_mid, b_mean, b_mid)
            bad = (miss > self.u_tol) & (h > 2.0 * self._h_acc(b_mean))
            if not bad.any():
                break
            etas = np.sort(np.concatenate([etas, mids[bad]]))
            bs, d_eta = sample(etas)
        return etas, bs, d_eta

    def _keep_distances(self, keep: tuple, left) -> dict[str, float]:
        """Arming distance (m) of each event its caller knows to be inward at the start.

        Past a best-stance event the caller probed ``_PROBE`` ahead; off a
        sliding curve (inward or outward at a root of its margins) the profile
        and the curve part at second order only, so the curve's events wait
        ``_COMMIT``: the mode is admissible meanwhile (it is the new stance's
        own extremal), and its choice costs at most O(_COMMIT^2) in ``b``.
        """
        scale = max(1.0, self.L)
        out = {name: (_PROBE if name == "e_better" else _COMMIT) * scale for name in keep}
        if left is not None:
            out["e_back"] = _COMMIT * scale
        return out

    def _arm(self, events, rhs, b0, span, keep=None):
        """Events that start on or beyond their surface, armed so they mean a crossing.

        scipy fires a direction-+1 event on any sign change ``g <= 0 -> g >= 0``
        between two steps, so an event whose value at the start is ``~0`` (AF off
        the MVC after a forced deceleration, DB on a stance's own curve) fires at
        the start itself whenever the first step ends beyond the surface -- even
        when the profile first moves inward and only comes back later (a dip
        narrower than the step): the run makes no progress and the caller
        repeats it. Each event is probed a distance ``delta`` ahead along the
        initial slope: an event already at or beyond its surface (``g0 >= -band``)
        that moves *outward* fires at the start (returned as ``at_start``: the
        handler chooses the next mode at ``x0``); one that moves *inward* is
        armed only past ``delta`` and offset by ``max(g0, 0)`` (rounding beyond
        the surface), so it fires where the profile comes back, and the first
        step is kept short (``first_step``) so the integrator resolves the dip.
        Returns ``(events, first_step, at_start)``.
        """
        delta = 1e-9 * max(1.0, self.L)
        if delta >= span:
            return events, None, None
        band = _B_TOL * max(1.0, abs(b0))
        b_d = b0 + rhs(0.0, [b0])[0] * delta
        armed, short = [], False
        for ev in events:
            g0 = ev(0.0, [b0])
            if g0 < -band:
                armed.append(ev)
                continue
            g_d = ev(delta, [b_d])
            outward = g_d > g0 or (g_d == g0 and g0 > band)
            keep = keep or {}
            if outward and ev.__name__ not in keep:
                return events, None, ev.__name__
            # A kept event (known inward just past the start by the caller) is
            # armed from its distance on, without offset if it reads as outward.
            offset = 0.0 if outward else max(g0, 0.0)
            arm = keep.get(ev.__name__, delta)

            def late(eta, y, ev=ev, offset=offset, arm=arm):
                return ev(eta, y) - offset if eta >= arm else -1.0

            late.__name__ = ev.__name__
            armed.append(late)
            # Leaving rest (b0 = 0 under e_zero) needs no short step: b grows linearly.
            short = short or ev.__name__ != "e_zero"
        return armed, (min(span, 1e-3 * self.scan_step) if short else None), None

    def _fired(self, piece, xi_f, b_f, j, sigma, k, fired_names, left=None):
        """Outcome of an integration that stopped on the events ``fired_names``."""
        eng = self.eng
        one = getattr(eng, "u_extended_one", None)
        if "e_int" in fired_names:
            return piece, xi_f, b_f, "intersection", None
        if "e_zero" in fired_names:
            return piece, xi_f, b_f, "fail", "zero or min speed: the speed reaches zero"
        if "e_cap" in fired_names:
            return piece, xi_f, b_f, "mvc", None
        # k's polygon ending just ahead fires its b_min / b_max events, or the
        # best-stance event (k's own extension turns empty there)
        ended = self._vanished(xi_f, b_f, j, sigma, k)
        if ended is not None:
            return (piece, xi_f, b_f) + ended
        if "e_top" in fired_names:
            return (piece, xi_f, b_f) + self._leave(xi_f, b_f, j, sigma, k, "max", left)
        if "e_bot" in fired_names:
            return (piece, xi_f, b_f) + self._leave(xi_f, b_f, j, sigma, k, "min", left)
        # Best-stance change (internal transition), or back over a curve left outward.
        excl = self._left_set(xi_f, left) if "e_back" not in fired_names else set()
        new = self.pick_mode(xi_f, b_f, j, sigma, excl)
        # a better stance whose polygon ends right ahead is no mode to take (the
        # two would hand the point to each other: terrain_s0_149 on lp-warm)
        while new >= 0 and new != k and self._ends_ahead(xi_f, j, sigma, new):
            excl = set(excl) | {new}
            new = self.pick_mode(xi_f, b_f, j, sigma, excl)
        if new < 0:
            new = k
        if new == k:
            # The better stance's range was entered across its own b_max / b_min
            # curve and the event point lies on it to within rounding (its exact
            # slice there is empty): decide just past the crossing, where the
            # profile goes -- ahead along it (the other stance's curve moves in xi
            # as well as the profile in b), then on its side in b at xi_f.
            lo_k, hi_k = (eng.u_extended_one(xi_f, b_f, k) if one is not None else
                          tuple(float(v[k]) for v in eng.u_extended(xi_f, b_f)))
            p_k = hi_k if sigma > 0 else -lo_k
            d = _PROBE * max(1.0, self.L)
            x_p = xi_f + sigma * d
            probe = -1
            if self.bps[j] <= x_p <= self.bps[j + 1]:
                probe = self.pick_mode(x_p, b_f + 2.0 * p_k * d, j, sigma, excl)
            if probe < 0 or probe == k:
                b_p = self.above(b_f) if p_k > 0 else self.below(b_f)
                probe = self.pick_mode(xi_f, b_p, j, sigma, excl)
            if probe >= 0 and probe != k:
                new = probe
            else:
                # k stays best just past xi_f: the event was rounding; integrate on
                # with it armed past the start.
                return piece, xi_f, b_f, "mode", ("stance", k, _KEEP_BETTER)
        return piece, xi_f, b_f, "mode", ("stance", new, -1)

    def _ends_ahead(self, xi: float, j: int, sigma: int, k: int) -> bool:
        """Stance ``k``'s polygon is empty a probe ``_PROBE L`` past ``xi`` (in window ``j``)."""
        x_p = xi + sigma * _PROBE * max(1.0, self.L)
        if not self.bps[j] <= x_p <= self.bps[j + 1]:
            return False
        blo, bhi = self.eng.b_ranges(x_p)
        return not blo[k] <= bhi[k]

    def _vanished(self, xi, b, j, sigma, k):
        """Stance ``k``'s polygon ends at ``xi`` inside its window: hand over, or stop.

        A polygon can shrink to nothing inside its validity window (a contact
        whose cone can no longer balance the others). Its ``b_min`` / ``b_max``
        events then fire at the edge although the profile crosses neither curve
        (empty reads as ``b_min = +inf``, ``b_max = -inf``), and neither crossing
        nor sliding along a curve that ends is meaningful: an LP backend's
        degenerate answer at the edge itself sent DB sliding along a ``b_min``
        of 2.38 at a point where faces reads 0 (random_s0_518: 2.6e5 N residual).
        Returns ``None`` if ``k`` is non-empty a probe ``_PROBE L`` past ``xi``;
        else the best other stance at ``b`` there, or ``mvc`` above every other
        stance's range, ``fail`` below.
        """
        if not self._ends_ahead(xi, j, sigma, k):
            return None
        x_p = xi + sigma * _PROBE * max(1.0, self.L)
        blo, bhi = self.eng.b_ranges(x_p)
        new = self.pick_mode(x_p, b, j, sigma, {k})
        if new >= 0:
            return "mode", ("stance", new, -1)
        top = max((float(bhi[i]) for i in self.sets[j] if i != k and blo[i] <= bhi[i]),
                  default=-math.inf)
        if b > top:
            return "mvc", None
        return "fail", "zero or min speed: below the minimum speed of every valid stance"

    def _leave(self, xi, b, j, sigma, k, kind, left=None):
        """Stance ``k``'s own curve reached: cross it, slide along it, or stop.

        ``left = ("x", k_left, kind_left)``: the profile left ``k_left``'s own
        ``kind_left`` curve outward just before; where that is the same side
        (two stances' ``b_max`` curves meeting at the MVC) ``k_left`` is not an
        option beyond ``k``'s curve either.
        """
        outer_b = self.above(b) if kind == "max" else self.below(b)
        lo, hi = self.slices(xi, outer_b, j)
        p_out = self.push(lo, hi, sigma).copy()
        p_out[k] = -np.inf  # leaving k's own range
        self._drop_on_curve(p_out, xi, b, kind)
        if left is not None and left[2] == kind:
            p_out[left[1]] = -np.inf
        if not np.isfinite(p_out).any():
            if kind == "max":
                return "mvc", None
            return "fail", "zero or min speed: below the minimum speed of every valid stance"
        jo = int(np.argmax(p_out))
        d_beta = sigma * self.slope(kind, k, xi, j, sigma)  # slope in the travel direction
        f_out = 2.0 * float(p_out[jo])
        tol = _M_TOL * (1 + abs(d_beta))
        if kind == "max":
            if f_out >= d_beta - tol:
                return "mode", ("stance", jo, ("x", k, kind))
            return "mode", ("slide", kind, k)
        if f_out <= d_beta + tol:
            return "mode", ("stance", jo, ("x", k, kind))
        return "mode", ("slide", kind, k)

    def _left_set(self, xi: float, left) -> set[int]:
        """Stances a mode that just left ``left = ("x", k, kind)`` leaves behind at ``xi``:
        ``k`` and every stance whose own ``kind`` curve lies on ``k``'s there."""
        if left is None:
            return set()
        _, k, kind = left
        p = np.zeros(len(self.names))
        beta = self.curve(kind, k, xi, 0)
        if np.isfinite(beta):
            self._drop_on_curve(p, xi, beta, kind)
        return {k} | {int(i) for i in np.flatnonzero(p == -np.inf)}

    def _drop_on_curve(self, p_out: np.ndarray, xi: float, beta: float, kind: str) -> None:
        """Drop from ``p_out`` the stances whose own ``kind`` curve is on ``beta`` too.

        Beyond a curve ``beta`` (a probe ``_SIDE`` past it) a stance whose own
        ``b_max`` (``b_min``) lies within two probe steps of ``beta`` is admissible
        by tolerance only: typically a stance and a superset of it whose extra
        contact carries no force there, their curves coinciding. Counting it as
        the outside's stance made the two hand the mode to each other at one
        point forever (random_s1_184 on lp-warm).
        """
        blo, bhi = self.eng.b_ranges(xi)
        if kind == "max":
            near = bhi < self.above(self.above(beta))
        else:
            near = blo > self.below(self.below(beta))
        p_out[near] = -np.inf

    def _slide_margins(self, xi, j, sigma, kind, k):
        """Margins (> 0 keeps sliding) and the chatter label on stance ``k``'s curve."""
        beta = self.curve(kind, k, xi, j)
        if not np.isfinite(beta):
            return np.array([-1.0, -1.0]), beta, 0.0, "", -1, -1
        d_beta = sigma * self.slope(kind, k, xi, j, sigma)
        b_in = self.below(beta) if kind == "max" else self.above(beta)
        b_out = self.above(beta) if kind == "max" else self.below(beta)
        lo_i, hi_i = self.slices(xi, b_in, j)
        lo_o, hi_o = self.slices(xi, b_out, j)
        p_in = self.push(lo_i, hi_i, sigma)
        # The inner side also one _DEEP step further in: a polygon whose top (bottom)
        # edge is nearly flat reaches its full slice only ~1e-7 b inside the curve,
        # and the tip probed at _SIDE reads as not pushing into it (random_s1_087:
        # a false exit from the sliding mode, then 13 N outside the polygon). A
        # profile that close to the curve is on it for the check (m |x''| 1e-6 b N).
        b_deep = beta - _DEEP * max(1.0, beta) if kind == "max" else beta + _DEEP * max(1.0, beta)
        lo_d, hi_d = self.slices(xi, b_deep, j)
        p_in = np.fmax(p_in, self.push(lo_d, hi_d, sigma))
        p_out = self.push(lo_o, hi_o, sigma).copy()
        # Outside its own curve stance k is not admissible (an LP backend's
        # tolerance can still report a slice there), as in _leave.
        p_out[k] = -np.inf
        self._drop_on_curve(p_out, xi, beta, kind)
        if not np.isfinite(p_in).any():
            return np.array([-1.0, -1.0]), beta, d_beta, "", -1, -1
        ji = int(np.argmax(p_in))
        jo = int(np.argmax(p_out)) if np.isfinite(p_out).any() else -1
        f_in = 2 * float(p_in[ji])
        f_out = 2 * float(p_out[jo]) if jo >= 0 else (-math.inf if kind == "max" else math.inf)
        if kind == "max":
            margins = np.array([f_in - d_beta, d_beta - f_out])
        else:
            margins = np.array([d_beta - f_in, f_out - d_beta])
        margins = np.where(np.isfinite(margins), margins, 1e9)
        if jo < 0:
            margins[1] = -1.0 if kind == "min" else margins[1]
        label = (CHATTER_SEPARATOR.join(sorted({self.names[ji], self.names[jo]}))
                 if jo >= 0 else self.names[ji])
        return margins, beta, d_beta, label, ji, jo

    def _slide(self, x0, j, sigma, mode, state, ref):
        """Sliding mode along stance ``k``'s ``b_max`` / ``b_min`` curve (chatter in AF / DB)."""
        _, kind, k = mode
        x_end = self.window_end(j, sigma)

        # The scan asks for the margins and the sample at the same abscissae.
        slm = _memo(lambda x: self._slide_margins(x, j, sigma, kind, k))

        def margin_fn(x):
            m = slm(x)[0]
            extra = []
            beta = self.curve(kind, k, x, j)
            extra.append(self.cap - beta)
            if ref is not None:
                f_ref, r_lo, r_hi = ref
                if r_lo <= x <= r_hi:
                    extra.append(float(f_ref(x)) - beta)
            return np.concatenate([m, extra])

        piece = _Piece(state)
        x_stop, idx = self._scan(x0, x_end, sigma, margin_fn, piece, slm,
                                 curve=lambda z: (self.curve(kind, k, z, j),
                                                  self.slope(kind, k, z, j)))
        b_stop = self.curve(kind, k, x_stop, j)
        if idx is None:
            return piece, x_stop, b_stop, "window", None
        if idx >= 3:
            return piece, x_stop, b_stop, "intersection", None
        if idx == 2:
            return piece, x_stop, b_stop, "mvc", None
        ended = self._vanished(x_stop, b_stop, j, sigma, k) if math.isfinite(b_stop) else None
        if ended is not None:
            return (piece, x_stop, b_stop) + ended
        m, beta, d_beta, label, ji, jo = self._slide_margins(x_stop, j, sigma, kind, k)
        if idx == 0:  # the inner side no longer pushes into the curve: leave inward
            # (tangent to the curve at x_stop: its own event is inward past it)
            keep = (_KEEP_TOP if kind == "max" else _KEEP_BOT) if ji == k else -1
            return piece, x_stop, b_stop, "mode", ("stance", ji, keep)
        if jo < 0:
            if kind == "max":
                return piece, x_stop, b_stop, "mvc", None
            return piece, x_stop, b_stop, "fail", "zero or min speed"
        return piece, x_stop, b_stop, "mode", ("stance", jo, ("x", k, kind))

    def _scan(self, x0, x_end, sigma, margin_fn, piece, sample_fn, skip_start=False,
              prefetch=None, holders=None, curve=None):
        """Walk from ``x0`` towards ``x_end`` until a margin of ``margin_fn`` drops to <= 0.

        Samples ``piece`` with ``sample_fn(x) -> (margins, beta, d_beta, label, ...)``.
        Returns ``(x_stop, index of the margin that failed or None at x_end)``.
        ``prefetch(xs)``, if given, evaluates the scan's grid points ahead in
        batches (8, 16, ... 64 points: a scan that stops early wastes little);
        root finding between them stays one point at a time. ``holders(x)``, if
        given, names the stances that can hold the curve alone at ``x`` (see
        :meth:`_fill`).
        """
        span = abs(x_end - x0)
        n = max(1, int(math.ceil(span / self.scan_step)))
        xs = x0 + sigma * np.linspace(0.0, span, n + 1)
        ahead = [0, 8]  # grid points prefetched, next batch size

        def ensure(i):
            if prefetch is not None and i >= ahead[0]:
                stop = min(len(xs), ahead[0] + ahead[1])
                prefetch(xs[ahead[0]:stop])
                ahead[0], ahead[1] = stop, min(2 * ahead[1], 64)

        ensure(0)
        m_prev = margin_fn(xs[0])
        samples = []

        def record(x):
            _, beta, d_beta, label = sample_fn(x)[:4]
            samples.append((x, beta, d_beta, label))

        # Left end of the next root bracket.
        x_left = float(xs[0])
        if skip_start and span > 0:
            # The start is a root of a margin (a tangency): decide just past it,
            # and bracket the next root from there (the margin is zero to within
            # rounding at the start itself).
            x_probe = x0 + sigma * min(1e-9 * max(1.0, self.L), 0.5 * span)
            m_prev = margin_fn(x_probe)
            record(xs[0])
            if m_prev.min() > 0:
                x_left = x_probe
            if m_prev.min() <= 0:
                self._fill(piece, samples, sigma, holders, curve)
                return float(xs[0]), int(np.argmin(m_prev))
        elif m_prev.min() <= 0:
            record(xs[0])
            self._fill(piece, samples, sigma, holders, curve)
            return float(xs[0]), int(np.argmin(m_prev))
        else:
            record(xs[0])
        for i in range(1, len(xs)):
            ensure(i)
            x = xs[i]
            m = margin_fn(x)
            if m.min() <= 0:
                x_prev = x_left
                root = x_prev
                if margin_fn(x_prev).min() > 0:
                    root = brentq(lambda z: float(margin_fn(z).min()), x_prev, x,
                                  xtol=1e-13, rtol=1e-15)
                record(root)
                self._fill(piece, samples, sigma, holders, curve)
                # The margin that fails is the one failing just past the root
                # (another may fail later in the same step and be the lowest at its
                # end); brentq's root is within ~1e-13 of the sign change, on
                # either side of it when the margin jumps.
                m_root = margin_fn(root)
                if m_root.min() > 0:
                    z = root + sigma * 1e-12 * max(1.0, abs(root))
                    m_z = margin_fn(z) if (z - x) * sigma < 0 else m
                    m_root = m_z if m_z.min() <= 0 else m
                return float(root), int(np.argmin(m_root))
            record(x)
            x_left = float(x)
        self._fill(piece, samples, sigma, holders, curve)
        return float(xs[-1]), None

    def _fill(self, piece, samples, sigma, holders=None, curve=None):
        """Add the scan's samples to ``piece``, with the label of each interval.

        ``curve(x) -> (beta, d beta / dxi)``, if given, densifies intervals longer
        than ``sample_step`` with points on the exact curve: the profile between
        samples is read as constant ``u`` (the chord), which on a curved sliding
        or MVC piece is off the curve by ``h^2 |beta''| / 8``; at the scan step
        that could leave the convex hull of the stances holding the curve
        (regression 1142: a 1.4 N dynamics residual), at ``sample_step`` it is
        16 times smaller.
        """
        for i, (x, beta, d_beta, label) in enumerate(samples):
            # The interval ending at sample i carries the stances of both its ends
            # (the holding stance or chatter pair can change inside a scan step).
            prev = samples[i - 1][3] if i > 0 else label
            both = prev.split(CHATTER_SEPARATOR) + label.split(CHATTER_SEPARATOR)
            names = {n for n in both if n}
            if holders is not None and len(names) == 2 and len(both) == 2:
                # Two single stances, the preferred one changing inside the step: when
                # one of them holds the curve at both ends, the interval is that
                # stance alone (a plain switch at a sample), not chatter.
                if prev in holders(x):
                    names = {prev}
                elif label in holders(samples[i - 1][0]):
                    names = {label}
            joined = CHATTER_SEPARATOR.join(sorted(names))
            if curve is not None and i > 0:
                xa, beta_a, d_a = samples[i - 1][:3]
                n = int(math.ceil(abs(x - xa) / self.sample_step))
                pts = [(xa, beta_a, sigma * d_a)]
                for m in range(1, n):
                    z = xa + (x - xa) * m / n
                    pts.append((z, *curve(z)))
                pts.append((x, beta, sigma * d_beta))
                for z, c, dc in self._refine_curve(pts, curve)[1:-1]:
                    piece.add(z, max(c, 0.0), dc, joined)
            # d_beta is in the travel direction; store d/dxi.
            piece.add(x, max(beta, 0.0), sigma * d_beta, joined)

    def _refine_curve(self, pts: list, curve) -> list:
        """Bisect the intervals of curve samples ``(x, beta, dbeta/dxi)`` whose chord
        misses the curve (the rule of :meth:`_refine_chords`), up to 8 times: a
        kink of a sliding curve or of the MVC between two samples (a vertex of the
        polygon becoming the top) left a 0.5 N residual on its chord
        (random_s1_087)."""
        for _ in range(8):
            out, split = [pts[0]], False
            for (xa, ca, _), (xb, cb, db) in zip(pts[:-1], pts[1:], strict=True):
                h = xb - xa
                if abs(h) > 1e-9 * max(1.0, self.L):
                    zm = 0.5 * (xa + xb)
                    cm, dm = curve(zm)
                    miss = self._chord_miss((cb - ca) / h, dm, 0.5 * (ca + cb), cm)
                    if math.isfinite(cm) and miss > self.u_tol:
                        out.append((zm, cm, dm))
                        split = True
                out.append((xb, cb, db))
            pts = out
            if not split:
                break
        return sorted(pts) if pts[0][0] <= pts[-1][0] else sorted(pts, reverse=True)

    # -- FF and SA ------------------------------------------------------------
    def _slices_lists(self, xi: float, b: float, j: int):
        """:meth:`slices` as lists of floats (engines with ``u_lists``)."""
        lo, hi = self._u_lists(xi, b)
        for k in self.out_lists[j]:
            lo[k], hi[k] = math.inf, -math.inf
        return lo, hi

    def _ff_margins_lists(self, x, j, beta, d_beta):
        """The rest of :meth:`ff_margins` on plain floats (same operations, same order).

        ``None`` where the float path would differ from numpy's (a NaN slice).
        """
        lo, hi = self._slices_lists(x, self.below(beta), j)
        isfinite = math.isfinite
        ok = [k for k, v in enumerate(hi) if isfinite(v)]
        if not ok:
            lo, hi = self._slices_lists(x, beta, j)
            ok = [k for k, v in enumerate(hi) if isfinite(v)]
            if not ok:
                return np.array([-1.0, -1.0]), beta, d_beta, ""
        if any(v != v for v in lo) or any(v != v for v in hi):
            return None
        need, tol = self._ff_need(d_beta)
        m0 = max([hi[k] for k in ok]) - need + tol
        m1 = need - min([lo[k] for k in ok]) + tol
        # inf - inf (an unbounded slice against an infinite slope): undecided, count
        # it as failing so the scan stops there rather than feeding NaN to brentq.
        margins = np.array([-1.0 if m0 != m0 else m0, -1.0 if m1 != m1 else m1])
        up, down = need + tol, need - tol
        holds = [k for k in ok if lo[k] <= up and hi[k] >= down]
        if holds:
            # max / min return the first extreme, as argmax / argmin do.
            label = self.names[max(holds, key=hi.__getitem__)]
        else:
            n = range(len(hi))
            label = CHATTER_SEPARATOR.join(sorted({self.names[max(n, key=hi.__getitem__)],
                                                   self.names[min(n, key=lo.__getitem__)]}))
        return margins, beta, d_beta, label

    def _ff_slices(self, x, j, beta):
        """Slices ``(lo, hi, ok)`` of :meth:`ff_margins`: just below the MVC ``beta``,
        or on it when nothing is admissible below (``None`` when neither is)."""
        lo, hi = self.slices(x, self.below(beta), j)
        ok = np.isfinite(hi)
        if not ok.any():
            lo, hi = self.slices(x, beta, j)
            ok = np.isfinite(hi)
            if not ok.any():
                return None
        return lo, hi, ok

    @staticmethod
    def _ff_need(d_beta):
        """``u`` that follows the MVC (``d beta / dxi / 2``) and its tolerance."""
        need = 0.5 * d_beta
        return need, _M_TOL * (1 + abs(need))

    @staticmethod
    def _ff_holds(lo, hi, ok, need, tol) -> np.ndarray:
        """Indices of the stances whose slice contains ``need`` (each holds the MVC alone)."""
        return np.flatnonzero(ok & (lo <= need + tol) & (hi >= need - tol))

    def ff_holders(self, x, j) -> set[str]:
        """Stances that can hold the MVC alone at ``x`` (the ``holds`` of :meth:`ff_margins`)."""
        beta = self.mvc(x, j)
        if not math.isfinite(beta) or beta <= 0:
            return set()
        sl = self._ff_slices(x, j, beta)
        if sl is None:
            return set()
        lo, hi, ok = sl
        need, tol = self._ff_need(self.slope("mvc", -1, x, j))
        return {self.names[int(k)] for k in self._ff_holds(lo, hi, ok, need, tol)}

    def ff_margins(self, x, j):
        """FF margins on the MVC: (not forced decel, not forced accel) and the label."""
        beta = self.mvc(x, j)
        if not math.isfinite(beta) or beta <= 0:
            return np.array([-1.0, -1.0]), beta, 0.0, ""
        d_beta = self.slope("mvc", -1, x, j)
        if self._u_lists is not None:
            res = self._ff_margins_lists(x, j, beta, d_beta)
            if res is not None:
                return res
        sl = self._ff_slices(x, j, beta)
        if sl is None:
            return np.array([-1.0, -1.0]), beta, d_beta, ""
        lo, hi, ok = sl
        need, tol = self._ff_need(d_beta)
        margins = np.array([hi[ok].max() - need + tol, need - lo[ok].min() + tol])
        # inf - inf (an unbounded slice against an infinite slope): undecided, count
        # it as failing so the scan stops there rather than feeding NaN to brentq.
        margins = np.where(np.isnan(margins), -1.0, margins)
        holds = self._ff_holds(lo, hi, ok, need, tol)
        if len(holds):
            label = self.names[int(holds[np.argmax(hi[holds])])]
        else:
            label = CHATTER_SEPARATOR.join(sorted({self.names[int(np.argmax(hi))],
                                                   self.names[int(np.argmin(lo))]}))
        return margins, beta, d_beta, label

    def _ff_many(self, xs: np.ndarray, j: int):
        """``(ff_margins(x, j), min_speed(x, j))`` at every ``x`` of ``xs``, batched.

        The same rules as :meth:`ff_margins`, :meth:`mvc`, :meth:`slope` and
        :meth:`min_speed` on the engine's many-``xi`` queries (``many_b_ranges``,
        ``many_u_ranges``: the one-``xi`` floats, bit for bit on the built-ins);
        points off the common case (curve not finite or not positive, a one-sided
        slope, no slice just below the curve) go through the one-point methods.
        ``None`` when the engine has no many-``xi`` queries.
        """
        many = getattr(self.eng, "many_b_ranges", None)
        st = self.set_lists[j]
        if many is None or self._no_many or not st or len(xs) == 0:
            return None
        N = len(xs)
        a = np.maximum(xs - _FD_STEP, self.bps[j])
        c = np.minimum(xs + _FD_STEP, self.bps[j + 1])
        res = many(np.concatenate([xs, a, c]))
        if res is None:
            self._no_many = True
            return None
        blo, bhi, rows = res
        mv = np.minimum(self.cap, bhi[:, st].max(axis=1))
        beta, f_a, f_c = mv[:N], mv[N:2 * N], mv[2 * N:]
        capb = self.cap * (1 - _B_TOL)
        at_cap = (beta >= capb) & (f_a >= capb) & (f_c >= capb)
        # Below the cap: the slope of the stance curve achieving the MVC (see slope).
        b0, b_a, b_c = bhi[:N][:, st], bhi[N:2 * N][:, st], bhi[2 * N:][:, st]
        best = b0.max(axis=1)
        tied = b0 >= (best - _TIE * np.maximum(1.0, np.abs(best)))[:, None]
        below = beta < capb
        with np.errstate(invalid="ignore", divide="ignore"):
            own = (b_c - b_a) / (c - a)[:, None]
            active = np.where(tied, own, -np.inf).max(axis=1)
            own_ok = np.where(tied, np.isfinite(b_a) & np.isfinite(b_c), True).all(axis=1)
            d_beta = np.where(at_cap, 0.0, np.where(below, active, (f_c - f_a) / (c - a)))
        one_point = (~np.isfinite(beta) | (beta <= 0)
                     | (below & ~own_ok)
                     | (~at_cap & ~below & ~(np.isfinite(f_a) & np.isfinite(f_c))))
        b_below = beta - _SIDE * np.maximum(1.0, beta)
        lo, hi = self.eng.many_u_ranges(tuple(v[:N] for v in rows), blo[:N], bhi[:N],
                                        np.where(one_point, 0.0, b_below))
        out = self.masks[j]
        lo[:, out], hi[:, out] = np.inf, -np.inf
        ok = np.isfinite(hi)
        one_point |= ~ok.any(axis=1)
        need, tol = self._ff_need(d_beta)  # elementwise on the arrays
        with np.errstate(invalid="ignore"):
            m0 = np.where(ok, hi, -np.inf).max(axis=1) - need + tol
            m1 = need - np.where(ok, lo, np.inf).min(axis=1) + tol
            holds = ok & (lo <= (need + tol)[:, None]) & (hi >= (need - tol)[:, None])
        margins = np.where(np.isnan(np.stack((m0, m1), axis=1)), -1.0,
                           np.stack((m0, m1), axis=1))
        best_hold = np.where(holds, hi, -np.inf).argmax(axis=1)
        any_hold = holds.any(axis=1)
        i_hi, i_lo = hi.argmax(axis=1), lo.argmin(axis=1)
        b_st = blo[:N][:, st]
        ok_b = b_st <= bhi[:N][:, st]
        ms = np.where(ok_b, b_st, np.inf).min(axis=1)
        names = self.names
        results = []
        for i, x in enumerate(xs.tolist()):
            if one_point[i]:
                results.append((self.ff_margins(x, j), self.min_speed(x, j)))
                continue
            if any_hold[i]:
                label = names[int(best_hold[i])]
            else:
                label = CHATTER_SEPARATOR.join(sorted({names[int(i_hi[i])], names[int(i_lo[i])]}))
            results.append(((margins[i], float(beta[i]), float(d_beta[i]), label), float(ms[i])))
        return results

    def follow(self, x0: float):
        """FF from ``(x0, MVC(x0))``; returns ``(piece, outcome, xi, b)``."""
        piece = _Piece("FF")
        x = x0
        while True:
            j = self.window(x, 1)
            if len(self.sets[j]) == 0:
                raise self.fail_no_stance(j)
            x_end = self.window_end(j, 1)
            sub = _Piece("FF")
            # The scan asks for the margins and the sample at the same abscissae.
            ffm = _memo(lambda z, j=j: self.ff_margins(z, j))

            def prefetch(xs, j=j, cache=ffm.cache):
                for z, (ff, _) in zip(xs.tolist(), self._ff_many(xs, j) or (), strict=False):
                    cache.setdefault(z, ff)

            x_stop, idx = self._scan(x, x_end, 1, lambda z, f=ffm: f(z)[0], sub, ffm,
                                     skip_start=True, prefetch=prefetch,
                                     holders=lambda z, j=j: self.ff_holders(z, j),
                                     curve=lambda z, j=j: (self.mvc(z, j),
                                                           self.slope("mvc", -1, z, j)))
            for i in range(len(sub.xi)):
                piece.add(sub.xi[i], sub.b[i], sub.db[i], sub.labels[i - 1] if i else
                          (sub.labels[0] if sub.labels else ""))
            b_stop = self.mvc(x_stop, j)
            if idx == 0:
                return piece, "decel", x_stop, b_stop
            if idx == 1:
                return piece, "accel", x_stop, b_stop
            if x_stop >= self.L:
                return piece, "end", x_stop, b_stop
            j2 = self.window(x_stop, 1)
            if len(self.sets[j2]) == 0:
                raise self.fail_no_stance(j2)
            right = self.mvc(x_stop, j2)
            tol = 1e-7 * max(1.0, b_stop)
            if right < b_stop - tol:
                return piece, "accel", x_stop, b_stop
            if right > b_stop + tol:
                return piece, "decel", x_stop, b_stop
            x = x_stop

    def search(self, x0: float, skip_first: bool = False):
        """SA from ``x0`` along the MVC: the next critical point ``(xi, b, window)`` or the end."""
        x = x0
        first = True
        while True:
            j = self.window(x, 1)
            if len(self.sets[j]) == 0:
                raise self.fail_no_stance(j)
            x_end = self.window_end(j, 1)

            def margin(z, j=j):
                beta = self.mvc(z, j)
                if not np.isfinite(beta) or beta <= self.min_speed(z, j) * (1 - 1e-9) - 1e-12 \
                        or beta <= 0:
                    return np.array([1.0, -1.0])
                m, *_ = self.ff_margins(z, j)
                return np.array([-m[1], 1.0])  # forced acceleration while m[1] < 0

            # The scan asks for the margins and the sample (the MVC) at the same abscissae.
            sam = _memo(lambda z, j=j, f=margin: (f(z, j), self.mvc(z, j)))

            def prefetch(xs, j=j, cache=sam.cache):
                for z, (ff, ms) in zip(xs.tolist(), self._ff_many(xs, j) or (), strict=False):
                    m, beta = ff[0], ff[1]
                    if not math.isfinite(beta) or beta <= ms * (1 - 1e-9) - 1e-12 or beta <= 0:
                        cache.setdefault(z, (np.array([1.0, -1.0]), beta))
                    else:
                        cache.setdefault(z, (np.array([-m[1], 1.0]), beta))

            sub = _Piece("SA")
            x_stop, idx = self._scan(x, x_end, 1, lambda z, f=sam: f(z)[0], sub,
                                     lambda z, f=sam: (None, f(z)[1], 0.0, ""),
                                     skip_start=first, prefetch=prefetch)
            self.record([sub])
            first = False
            if idx == 1:
                raise _Abort(x_stop, "zero or min speed: no valid stance admits any speed "
                             "(minimum speed curve above the maximum)")
            if idx == 0:
                return x_stop, self.mvc(x_stop, j), j
            if x_stop >= self.L:
                return None
            j2 = self.window(x_stop, 1)
            if len(self.sets[j2]) == 0:
                raise self.fail_no_stance(j2)
            left, right = self.mvc(x_stop, j), self.mvc(x_stop, j2)
            if right > left + 1e-7 * max(1.0, left):
                return x_stop, left, j  # the MVC jumps up: the forced stretch ends here
            if right < left - 1e-7 * max(1.0, left):
                m = margin(x_stop, j2)
                if m[0] <= 0 and m[1] > 0:
                    return x_stop, right, j2  # bottom of a downward jump
            x = x_stop

    # -- main loop --------------------------------------------------------------
    def run(self):
        sc = self.sc
        b_start, b_end = sc.start_speed**2, sc.end_speed**2
        j0, jL = self.window(0.0, 1), self.window(self.L, -1)
        if len(self.sets[j0]) == 0:
            raise self.fail_no_stance(j0)
        if len(self.sets[jL]) == 0:
            raise self.fail_no_stance(jL)
        for x, bb, j, what in ((0.0, b_start, j0, "start"), (self.L, b_end, jL, "end")):
            if bb > self.mvc(x, j) * (1 + 1e-9) + 1e-12:
                raise _Abort(x, f"{what} speed above the maximum velocity curve")
            if bb < self.min_speed(x, j) * (1 - 1e-9) - 1e-12:
                raise _Abort(x, f"{what} speed below the minimum speed of every valid stance")
        forward: list[_Piece] = []
        state, x, b = "AF", 0.0, b_start
        if b_start >= self.mvc(0.0, j0) * (1 - 1e-9):
            m, *_ = self.ff_margins(0.0, j0)
            state = "SA" if m[1] < 0 else "FF"
        sa_skip = False
        last_cp = None
        # After a DB from a critical point on the MVC the plan continues in FF from
        # the critical point; the DB starts _CP_OFFSET below it, so the forward run
        # starts there too (a continuous profile) as a short AF that reaches the MVC
        # within about (_CP_OFFSET b) / (2 (u_max - MVC'/2)): logged as FF.
        bridge, b_cp = False, 0.0
        decel_at: float | None = None  # xi of FF's last forced deceleration
        while True:
            if state in ("AF", "FF"):
                self.enter(state, x, b)
            if state == "AF":
                x_start, b_start = x, b
                pieces, outcome, x, b = self.extremal(x, b, 1, "AF")
                if outcome == "mvc" and decel_at == x_start and x == x_start:
                    # FF's scan found the MVC unfollowable here (forced deceleration),
                    # yet AF read its own stance's curve as reached at once: at a
                    # V-kink of the MVC, where two stances' b_max cross, rounding of
                    # an LP backend picked the one whose curve falls ahead
                    # (terrain_s0_073 on lp-warm). FF's verdict stands: AF leaves the
                    # curve inward, its curve events armed past _COMMIT.
                    pieces, outcome, x, b = self.extremal(x_start, b_start, 1, "AF",
                                                          first_extra=_KEEP_TOP)
                decel_at = None
                if bridge and (outcome != "mvc" or x - x_start > self.scan_step):
                    # Not a short climb back onto the curve: FF at the critical point
                    # was forced to decelerate at once.
                    self.event(x_start, b_cp, "FF", "AF", "forced deceleration")
                    bridge = False
                if bridge:
                    for p in pieces:
                        p.state = "FF"
                self.record(pieces)
                forward.extend(pieces)
                source = "FF" if bridge else "AF"
                if outcome == "end":
                    self.event(x, b, source, "DB", "end of path reached")
                    state = "DB_END"
                elif outcome == "jump":
                    self.event(x, b, source, "SA", "forced acceleration" if bridge
                               else "non-followable max speed")
                    state = "SA"
                else:  # on the MVC
                    j = self.window(x, 1)
                    m, *_ = self.ff_margins(x, j)
                    if m[1] < 0:
                        self.event(x, b, source, "SA", "forced acceleration" if bridge
                                   else "non-followable max speed")
                        state = "SA"
                    else:
                        if not bridge:
                            self.event(x, b, "AF", "FF", "followable max speed")
                        state = "FF"
                        b = self.mvc(x, j)
                bridge = False
            elif state == "FF":
                piece, outcome, x, b = self.follow(x)
                self.record([piece])
                if len(piece.xi) > 1:
                    forward.append(piece)
                if outcome == "end":
                    self.event(x, b, "FF", "DB", "end of path reached")
                    state = "DB_END"
                elif outcome == "decel":
                    self.event(x, b, "FF", "AF", "forced deceleration")
                    state = "AF"
                    decel_at = x
                else:
                    self.event(x, b, "FF", "SA", "forced acceleration")
                    state = "SA"
            elif state == "SA":
                # A search starting at the critical point just handled (FF off it
                # was forced to accelerate again: a tangency of the margin) looks
                # past it, or it would find the same point forever.
                again = last_cp is not None and abs(x - last_cp) <= 1e-12 * max(1.0, self.L)
                self.enter("SA+skip" if sa_skip or again else "SA", x, 0.0)
                found = self.search(x, skip_first=sa_skip or again)
                sa_skip = False
                if found is None:
                    self.event(self.L, b_end, "SA", "DB", "end of path reached")
                    state = "DB_END"
                    continue
                xc, bc, jc = found
                last_cp = xc
                self.event(xc, bc, "SA", "DB", "critical point located")
                b0 = bc * (1 - _CP_OFFSET) if bc > 0 else bc
                ref = self.reference(forward)
                self.enter("DB", xc, max(b0, 0.0))
                try:
                    pieces, outcome, xi_i, b_i = self.extremal(xc, max(b0, 0.0), -1, "DB", ref)
                except _Abort as exc:
                    self.event(exc.xi, 0.0, "DB", "F", "zero or min speed")
                    raise
                self.record(pieces)
                if outcome == "intersection":
                    forward = self.splice(forward, pieces, xi_i)
                    self.event(xi_i, b_i, "DB", "FF", "intersection found")
                    jr = self.window(xc, 1)
                    x = xc
                    # Continue from the DB's own start (xc, b0): the profile stays
                    # continuous (a jump of _CP_OFFSET b at one sample is a huge u).
                    if bc < self.mvc(xc, jr) * (1 - 1e-7):
                        self.event(xc, bc, "FF", "AF", "forced deceleration")
                    else:
                        bridge, b_cp = True, bc
                    state, b = "AF", max(b0, 0.0)
                elif outcome == "end":
                    self.event(0.0, b_i, "DB", "F", "no intersection")
                    raise _Abort(0.0, "no intersection: the start speed is too high to "
                                 f"slow down for the critical point at xi = {xc:.6g} m")
                else:
                    self.event(xi_i, b_i, "DB", "SA", "no intersection")
                    state, x, sa_skip = "SA", xc, True
            elif state == "DB_END":
                return self.finish(forward, b_end)

    def reference(self, forward: list[_Piece]):
        """The forward trajectory as ``(b_forward(xi), xi_lo, xi_hi)`` for DB's intersection test.

        Piecewise, one interpolant per forward piece: an integrated (AF) piece
        answers from its own dense output, a curve piece (FF, sliding) from the
        cubic Hermite of its own samples, both capped at ``s_max^2``. One
        interpolant through all spliced samples would overshoot at a splice's
        slope discontinuity (onto the cap: regression 1114), and a DB meeting
        the forward run there would not be recognised.
        """
        parts = []
        for p in forward:
            if len(p.xi) < 2:
                continue
            xs = np.array(p.xi)
            if parts and xs[-1] <= parts[-1][1]:
                continue
            if p.fn is not None:
                f = p.fn
            else:
                keep = np.concatenate([[True], np.diff(xs) > 0])
                f = CubicHermiteSpline(xs[keep], np.array(p.b)[keep], np.array(p.db)[keep])
            parts.append((float(xs[0]), float(xs[-1]), f))
        if not parts:
            return None
        starts = np.array([a for a, _, _ in parts])
        cap = self.cap

        def b_forward(x):
            i = max(int(np.searchsorted(starts, x, side="right")) - 1, 0)
            return min(float(np.asarray(parts[i][2](x))), cap)

        return b_forward, parts[0][0], parts[-1][1]

    def splice(self, forward, db_pieces, xi_cut):
        kept = []
        for p in forward:
            if p.xi[-1] <= xi_cut:
                kept.append(p)
                continue
            if p.xi[0] >= xi_cut:
                break
            n = int(np.searchsorted(p.xi, xi_cut, side="left"))
            q = _Piece(p.state, p.xi[:n], p.b[:n], p.db[:n], p.labels[:max(n - 1, 0)], p.fn)
            if len(q.xi) >= 1 and xi_cut > q.xi[-1]:
                # Close the cut piece at the splice point with its own label, so the
                # interval up to the intersection keeps the forward stance.
                w = (xi_cut - p.xi[n - 1]) / (p.xi[n] - p.xi[n - 1])
                # b from the piece's exact b(xi) where it has one: a chord between
                # two samples is off a curved profile by up to h^2 |b''| / 8, a jump
                # at the splice that reads as a huge u over the next, short, interval.
                if p.fn is not None:
                    b_cut = float(np.asarray(p.fn(np.array([xi_cut])))[0])
                else:  # the cubic Hermite of the reference (a curve piece)
                    h = p.xi[n] - p.xi[n - 1]
                    b_cut = ((2 * w**3 - 3 * w**2 + 1) * p.b[n - 1]
                             + (w**3 - 2 * w**2 + w) * h * p.db[n - 1]
                             + (-2 * w**3 + 3 * w**2) * p.b[n] + (w**3 - w**2) * h * p.db[n])
                q.add(xi_cut, b_cut, (1 - w) * p.db[n - 1] + w * p.db[n], p.labels[n - 1])
            if len(q.xi) >= 1:
                kept.append(q)
            break
        for p in reversed(db_pieces):
            kept.append(p.reversed())
        return kept

    def finish(self, forward, b_end):
        ref = self.reference(forward)
        if ref is None:
            raise _Abort(self.L, "forward trajectory is empty", PlanStatus.SOLVER_ERROR)
        # SA reaching the end (a forced-acceleration stretch up to the end: the
        # end point is the final critical point) leaves the forward trajectory
        # short of L: the final DB then has to meet it before its last sample.
        reached = ref[2] >= self.L * (1 - 1e-12)
        tol = 1e-9 * max(1.0, self.cap)
        if reached:
            b_f = float(ref[0](self.L))
            if b_end > b_f + tol:
                self.event(self.L, b_end, "DB", "F", "no intersection")
                raise _Abort(self.L, f"end speed {math.sqrt(b_end):.6g} m/s is not reachable "
                             f"(at most {math.sqrt(max(b_f, 0)):.6g} m/s)")
            if b_end >= b_f - tol:
                self.event(self.L, b_end, "DB", "S", "final intersection")
                return forward
        try:
            pieces, outcome, xi_i, b_i = self.extremal(self.L, b_end, -1, "DB", ref)
        except _Abort as exc:
            self.event(exc.xi, 0.0, "DB", "F", "zero or min speed")
            raise
        self.record(pieces)
        if outcome != "intersection":
            self.event(xi_i, b_i, "DB", "F", "no intersection")
            raise _Abort(xi_i, "no intersection: the final deceleration does not meet the "
                         "forward trajectory")
        self.event(xi_i, b_i, "DB", "S", "final intersection")
        return self.splice(forward, pieces, xi_i)


def plan_automaton(scenario: Scenario, backend: str = "faces", *, scan_step: float | None = None,
                   sample_step: float | None = None, rtol: float = 1e-8,
                   oracle: Oracle | None = None, engine: Engine | None = None,
                   verify: bool = True) -> Plan:
    """Minimum-time speed profile by the hybrid bang-bang automaton (paper §IV, Fig. 7).

    Parameters
    ----------
    scenario : the problem.
    backend : oracle backend name (``formulations.oracle.available_backends()``).
    scan_step : step (m) of the scans along sliding curves (FF, SA, chatter in
        AF/DB); default ``L / 128``. Events are located by Brent's method
        inside a step; features narrower than a step can be missed.
    sample_step : largest spacing (m) of the output samples; default ``L / 512``.
    rtol : relative tolerance of the RK45 integration of AF and DB.
    oracle : reuse an already-built :class:`Oracle` (its build time is then not counted).
    engine : a custom slice engine (:class:`automaton.engine.Engine`: analytic
        polygons in tests); by default the fast path of the oracle's backend.
    verify : run :meth:`Plan.check` on a success (one LP per output interval,
        ~0.3-1 s; its report is kept on the plan) and return ``solver_error``
        instead if it does not pass the standard tolerances
        (:func:`formulations.plan.check_tolerances`): the automaton is the
        reference of every bound, so it never reports an infeasible profile as
        a success. ``False`` for timing the planner alone (the benchmarks).

    Returns
    -------
    Plan with method ``"automaton"``: dense samples ``xi``, ``speed``, one stance
    label per interval (``"A|B"`` for chatter), segments with the automaton
    state, the transition log, ``failure`` when infeasible, ``solve_time``
    (s, including building the oracle unless one was passed in) and ``backend``.
    """
    t0 = time.perf_counter()
    L = scenario.length
    if engine is None:
        if oracle is None:
            oracle = Oracle(scenario, backend)
        engine = make_engine(oracle)
    else:
        oracle = engine.oracle
    t_build = time.perf_counter() - t0
    auto = _Automaton(scenario, engine, scan_step or L / 128, sample_step or L / 512, rtol)
    try:
        try:
            pieces = auto.run()
        except MctoppError as exc:  # an oracle/LP failure: a status, never an exception
            raise _Abort(auto.events[-1].xi if auto.events else 0.0, f"oracle failed: {exc}",
                         PlanStatus.SOLVER_ERROR) from exc
    except _Abort as exc:
        if not auto.events or auto.events[-1].target != "F":
            source = auto.events[-1].target if auto.events else "AF"
            auto.events.append(Event(float(exc.xi), 0.0, source, "F", "zero or min speed"))
        return Plan(scenario=scenario, method="automaton", status=exc.status,
                    failure=Failure(float(exc.xi), exc.reason), events=auto.events,
                    solve_time=time.perf_counter() - t0, build_time=t_build,
                    backend=getattr(oracle, "backend", None),
                    extras={"oracle_evaluations": engine.evaluations, "trace": auto.trace})
    xi_a, b_a, d_left, d_right, fid, fn_list, labels, states = _assemble(pieces, L)
    duration = _duration(xi_a, np.maximum(b_a, 0.0), d_left, d_right, fid, fn_list)
    speed = np.sqrt(np.maximum(b_a, 0.0))
    segments = []
    k = 0
    for (st, lab), run in groupby(zip(states, labels, strict=True)):
        n = sum(1 for _ in run)
        segments.append((st, xi_a[k], xi_a[k + n], lab))
        k += n
    plan = Plan(scenario=scenario, method="automaton", status=PlanStatus.SUCCESS, xi=xi_a,
                speed=speed, stance=labels, events=auto.events, duration=duration,
                segments=[Segment(s, float(a), float(c), lab) for s, a, c, lab in segments],
                solve_time=time.perf_counter() - t0, build_time=t_build,
                backend=getattr(oracle, "backend", None),
                extras={"oracle_evaluations": engine.evaluations, "trace": auto.trace})
    if verify:
        report = plan.check()
        if not report.passes(scenario):
            reason = (f"plan fails Plan.check(): dynamics residual {report.dynamics_residual:.3g}"
                      f", cone violation {report.cone_violation:.3g}, speed excess "
                      f"{report.speed_excess:.3g} m/s, {report.invalid_stance} invalid stance "
                      f"intervals (worst at xi = {report.worst_xi:.6g} m)")
            xi_bad = report.worst_xi if math.isfinite(report.worst_xi) else 0.0
            return Plan(scenario=scenario, method="automaton", status=PlanStatus.SOLVER_ERROR,
                        failure=Failure(float(xi_bad), reason), events=auto.events,
                        solve_time=time.perf_counter() - t0, build_time=t_build,
                        backend=getattr(oracle, "backend", None),
                        extras={"oracle_evaluations": engine.evaluations, "trace": auto.trace,
                                "rejected": plan})
    return plan


def _increasing(xs: list[float], tol: float) -> bool:
    """Every ``xs[i + 1] > xs[i] + tol`` (the merge test of the sample loops, all at once)."""
    a = np.array(xs)
    return bool(np.all(a[1:] > a[:-1] + tol))


def _assemble(pieces: list[_Piece], L: float):
    """Concatenate the profile pieces into one sample sequence (xi increasing).

    A sample within ``1e-14 max(1, L)`` of the last kept one is dropped (a
    piece junction keeps the lower ``b`` of the two: a splice point). Per
    interval: ``db/dxi`` at both ends from its own piece, the stance label, the
    state and how its duration is integrated (``fid``: ``-1`` chord rule for a
    gap between pieces, ``-2`` cubic Hermite of a curve piece, else the index
    of the piece's exact ``b(xi)`` in ``fn_list``; pieces sharing one ``b(xi)``
    share the index). Returns arrays ``xi, b, d_left, d_right, fid``, then
    ``fn_list, labels, states``.
    """
    tol = 1e-14 * max(1.0, L)
    xi, b, labels, states, fid = [], [], [], [], []
    d_left, d_right = [], []
    fn_list: list = []
    fn_index: dict[int, int] = {}
    for p in pieces:
        if p.fn is None:
            f = -2
        else:
            f = fn_index.get(id(p.fn))
            if f is None:
                f = fn_index[id(p.fn)] = len(fn_list)
                fn_list.append(p.fn)
        px = p.xi
        m = len(px)
        i0 = 0
        if xi:
            last = xi[-1] + tol
            while i0 < m and px[i0] <= last:
                i0 += 1
            if i0 > 0:  # piece junction: the lower of the two (a splice point)
                b[-1] = min(b[-1], p.b[0])
        if i0 < m and (m - i0 < 2 or _increasing(px[i0:], tol)):
            # Bulk: every sample from i0 on is kept (xi increases by more than tol).
            if xi:
                # Intervals ending at samples i0..m-1 (i = 0: a gap between pieces).
                if i0 == 0:
                    fid.append(-1)
                    d_left.append(0.0)
                    d_right.append(p.db[0])
                    labels.append(p.labels[0] if p.labels else (labels[-1] if labels else ""))
                    states.append(p.state)
                    start = 1
                else:
                    start = i0
            else:
                start = 1
            n = m - start
            if n > 0:
                fid.extend([f] * n)
                d_left.extend(p.db[start - 1:m - 1])
                d_right.extend(p.db[start:m])
                labels.extend(p.labels[start - 1:m - 1])
                states.extend([p.state] * n)
            xi.extend(px[i0:])
            b.extend(p.b[i0:])
            continue
        for i in range(i0, m):
            if xi and px[i] <= xi[-1] + tol:
                continue
            if xi:
                # An interval inside one piece (its left sample may have been merged
                # with the previous piece's last one) uses that piece's exact b(xi);
                # a gap between pieces (a splice) keeps the chord rule.
                fid.append(f if i > 0 else -1)
                d_left.append(p.db[i - 1] if i > 0 else 0.0)
                d_right.append(p.db[i])
                if i > 0:
                    labels.append(p.labels[i - 1])
                else:
                    labels.append(p.labels[0] if p.labels else (labels[-1] if labels else ""))
                states.append(p.state)
            xi.append(px[i])
            b.append(p.b[i])
    return (np.array(xi), np.array(b), np.array(d_left), np.array(d_right),
            np.array(fid, dtype=int), fn_list, labels, states)


_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)


def _duration(xi: np.ndarray, b: np.ndarray, d_left: np.ndarray, d_right: np.ndarray,
              fid: np.ndarray, fn_list: list) -> float:
    """``T = int dxi / sqrt(b)`` over the samples, more accurately than the chord rule.

    Per interval: 5-point Gauss-Legendre on the exact ``b(xi)`` of an integrated
    (AF/DB) piece (``fid >= 0``: ``fn_list[fid]``), or on the cubic Hermite
    interpolant of ``(b, db/dxi)`` of a curve piece (FF, sliding; ``fid = -2``);
    an interval touching ``b = 0`` (rest), or where ``b`` varies by more than
    5%, or a gap between pieces (``fid = -1``), keeps the constant-``u`` rule
    ``2 dxi / (s_k + s_{k+1})`` (exact for linear ``b``, the behaviour at rest;
    the samples are graded there).
    """
    h = np.diff(xi)
    chord = interval_times(xi, np.sqrt(b))  # the one time law's chord rule
    lo_b, hi_b = np.minimum(b[:-1], b[1:]), np.maximum(b[:-1], b[1:])
    smooth = (lo_b > 0) & (hi_b <= 1.05 * lo_b) & (h > 0) & (fid != -1)
    nodes = 0.5 * (_GL_X + 1.0)  # on [0, 1]
    T = np.where(smooth, 0.0, chord)
    idx = np.flatnonzero(smooth)
    if idx.size:
        x_nodes = xi[idx, None] + h[idx, None] * nodes[None, :]
        # Hermite basis on [0, 1].
        t = nodes[None, :]
        h00, h10 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t
        h01, h11 = -2 * t**3 + 3 * t**2, t**3 - t**2
        bb = (h00 * b[idx, None] + h10 * (h[idx] * d_left[idx])[:, None]
              + h01 * b[idx + 1, None] + h11 * (h[idx] * d_right[idx])[:, None])
        f_idx = fid[idx]
        for g in np.unique(f_idx[f_idx >= 0]).tolist():
            rows = np.flatnonzero(f_idx == g)
            bb[rows] = np.asarray(fn_list[g](x_nodes[rows].ravel())).reshape(len(rows), -1)
        T[idx] = 0.5 * h[idx] * np.sum(_GL_W[None, :] / np.sqrt(np.maximum(bb, 1e-300)), axis=1)
    return float(np.sum(T))
