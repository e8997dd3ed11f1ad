"""The state machine of the automaton (paper section IV, Fig. 7): AF, FF, SA, DB, S, F.

States: AF (accelerate forward with ``u_max``), FF (follow the maximum
velocity curve), SA (search ahead along the MVC for the critical point that
ends a forced-acceleration stretch), DB (decelerate backward with ``u_min``
until the curve meets the forward trajectory, then splice), S, F.

The forward run (AF, FF) builds the forward trajectory; each critical point
found by SA starts a DB that must meet it (:meth:`Automaton.reference`), and the
DB replaces the forward trajectory beyond the intersection
(:meth:`Automaton.splice`). Rules at the junctions: the forward run restarts
from the DB's own start below a critical point (a continuous profile), the
forward reference is one interpolant per piece (no overshoot at a splice), and
a splice cuts on the piece's exact ``b(xi)``; an SA that reaches the path end
makes the end the final critical point, so the forward trajectory may stop
short of ``L`` and the final DB must meet it before its last sample
(:meth:`Automaton.finish`); an SA that starts at the critical point just
handled searches past it. A DB from a critical point starts ``CP_OFFSET``
(1e-6 relative, in ``b``) below it to step off the tangency with the MVC there.

Termination
-----------
Every transition either advances ``xi`` or enters a (state, internal state,
``xi``, ``b``) the run has not entered before, and a revisit is a
``solver_error`` naming the cycle at once (:meth:`Automaton.enter` for AF, FF,
SA and DB; inside one extremal, a (mode, window) entered twice at one ``xi``).
Why that terminates: the forward front (where the next AF, FF or SA starts)
never moves back -- a DB starts at a critical point ahead of it and the forward
run resumes there -- and at one front there are finitely many (state, mode, b)
to enter (a mode per valid stance and curve, b from the curves and the start
point), so a run either moves its front on or ends; each AF/DB integration,
FF or SA scan or slide ends at an event, a window end or the path end, which
are finitely many per unit length away unless they repeat at one point. The
transition cap ``MAX_TRANSITIONS`` is a backstop that no plan reaches.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import CubicHermiteSpline, PPoly

from formulations.model import Scenario
from formulations.plan import Event, PlanStatus

from . import compiled
from .context import Context
from .engine import Engine
from .extremal import Extremal
from .follow import FollowSearch
from .scans import Scans
from .states import KEEP_TOP, Abort, Outcome, Piece, State, TraceRun
from .tolerances import CP_OFFSET, MAX_TRANSITIONS, SAME_XI


def curve_hermite(x: np.ndarray, b: np.ndarray, db: np.ndarray) -> PPoly:
    """scipy's ``CubicHermiteSpline(x, b, db)`` of a curve piece's samples, built by
    ``PPoly.construct_fast``: on each interval ``[x_i, x_i+1]`` the cubic with values
    ``b_i, b_i+1`` and slopes ``db_i, db_i+1`` (m^2/s^2, m/s^2).

    The coefficients are scipy's, operation for operation (so the interpolant is
    bitwise the same, ``tests/test_automaton.py``); what is skipped is its input
    validation (array-API dispatch, finiteness, ordering: 0.2 of 0.25 ms a call, nine
    calls in a biped_rough plan). The samples are known good here (``x`` strictly
    increasing); anything else goes through scipy, which raises as before.
    """
    if len(x) < 2 or not (np.isfinite(b).all() and np.isfinite(db).all()):
        return CubicHermiteSpline(x, b, db)
    dx = np.diff(x)
    slope = np.diff(b) / dx
    t = (db[:-1] + db[1:] - 2 * slope) / dx
    return PPoly.construct_fast(np.stack((t / dx, (slope - db[:-1]) / dx - t, db[:-1], b[:-1])),
                                x)


class Automaton:
    """One run of the automaton on a scenario: the state machine over the
    :class:`Extremal` arcs and the :class:`FollowSearch` scans of one :class:`Context`."""

    def __init__(self, scenario: Scenario, engine: Engine, scan_step: float, sample_step: float,
                 rtol: float, compiled: bool = True, probe_events: bool = True):
        self.ctx = Context(scenario, engine, scan_step, sample_step, rtol, compiled,
                           probe_events)
        self.scans = Scans(self.ctx)
        self.arcs = Extremal(self.ctx, self.scans)
        self.ff = FollowSearch(self.ctx, self.scans)
        self.events: list[Event] = []
        self.transitions = 0
        self.visits: list[tuple[str, float, float]] = []  # (state, xi, b) entered

    @property
    def trace(self) -> list[TraceRun]:
        """The runs made so far, in order (``plan.extras["trace"]``)."""
        return self.ctx.trace

    def enter(self, state: State, xi: float, b: float, skip: bool = False) -> None:
        """Record that ``state`` starts at ``(xi, b)``; a revisit is a cycle: abort at once.

        A visit is the automaton state with its internal state where that decides
        what happens next (``AF``, ``FF``, ``SA``, ``SA+skip`` for an SA that
        searches past its start, ``DB``; the extremal's modes are checked inside
        :meth:`Extremal.extremal`).
        """
        label = f"{state}+skip" if skip else str(state)
        tol_x = SAME_XI * max(1.0, self.ctx.L)
        for st, x, bb in self.visits:
            if st == label and abs(x - xi) <= tol_x and abs(bb - b) <= 1e-9 * max(1.0, abs(b)):
                raise Abort(xi, f"automaton cycle: {label} re-entered at xi = {xi:.9g} m, "
                            f"speed {math.sqrt(max(b, 0.0)):.9g} m/s after "
                            f"{self.transitions} transitions", PlanStatus.SOLVER_ERROR)
        self.visits.append((label, float(xi), float(b)))

    def event(self, xi: float, b: float, source: State, target: State, reason: str) -> None:
        """Log the transition ``source -> target`` at ``(xi, b)`` (states as plain strings)."""
        self.transitions += 1
        if self.transitions > MAX_TRANSITIONS:
            raise Abort(xi, "too many automaton transitions", PlanStatus.SOLVER_ERROR)
        self.events.append(Event(float(xi), float(math.sqrt(max(b, 0.0))), str(source),
                                 str(target), reason))

    # -- main loop --------------------------------------------------------------
    def run(self):
        sc = self.ctx.sc
        b_start, b_end = sc.start_speed**2, sc.end_speed**2
        j0, jL = self.ctx.window(0.0, 1), self.ctx.window(self.ctx.L, -1)
        if len(self.ctx.sets[j0]) == 0:
            raise self.ctx.fail_no_stance(j0)
        if len(self.ctx.sets[jL]) == 0:
            raise self.ctx.fail_no_stance(jL)
        for x, bb, j, what in ((0.0, b_start, j0, "start"), (self.ctx.L, b_end, jL, "end")):
            if bb > self.ctx.mvc(x, j) * (1 + 1e-9) + 1e-12:
                raise Abort(x, f"{what} speed above the maximum velocity curve")
            if bb < self.ctx.min_speed(x, j) * (1 - 1e-9) - 1e-12:
                raise Abort(x, f"{what} speed below the minimum speed of every valid stance")
        forward: list[Piece] = []
        state, x, b = State.AF, 0.0, b_start
        if b_start >= self.ctx.mvc(0.0, j0) * (1 - 1e-9):
            m, *_ = self.ff.ff_margins(0.0, j0)
            state = State.SA if m[1] < 0 else State.FF
        sa_skip = False
        last_cp = None
        # After a DB from a critical point on the MVC the plan continues in FF from
        # the critical point; the DB starts CP_OFFSET below it, so the forward run
        # starts there too (a continuous profile) as a short AF that reaches the MVC
        # within about (CP_OFFSET b) / (2 (u_max - MVC'/2)): logged as FF.
        bridge, b_cp = False, 0.0
        decel_at: float | None = None  # xi of FF's last forced deceleration
        while True:
            if state in (State.AF, State.FF):
                self.enter(state, x, b)
            if state == State.AF:
                x_start, b_start = x, b
                pieces, outcome, x, b = self.arcs.extremal(x, b, 1, State.AF)
                if outcome == Outcome.MVC and decel_at == x_start and x == x_start:
                    # FF's scan found the MVC unfollowable here (forced deceleration),
                    # yet AF read its own stance's curve as reached at once: at a
                    # V-kink of the MVC, where two stances' b_max cross, rounding of
                    # an LP backend picked the one whose curve falls ahead
                    # (terrain_s0_073 on lp-warm). FF's verdict stands: AF leaves the
                    # curve inward, its curve events armed past COMMIT.
                    pieces, outcome, x, b = self.arcs.extremal(x_start, b_start, 1, State.AF,
                                                               first_keep=KEEP_TOP)
                decel_at = None
                if bridge and (outcome != Outcome.MVC or x - x_start > self.ctx.scan_step):
                    # Not a short climb back onto the curve: FF at the critical point
                    # was forced to decelerate at once.
                    self.event(x_start, b_cp, State.FF, State.AF, "forced deceleration")
                    bridge = False
                if bridge:
                    for p in pieces:
                        p.state = State.FF
                self.ctx.record(pieces)
                forward.extend(pieces)
                source = State.FF if bridge else State.AF
                if outcome == Outcome.END:
                    self.event(x, b, source, State.DB, "end of path reached")
                    return self.finish(forward, b_end)
                elif outcome == Outcome.JUMP:
                    self.event(x, b, source, State.SA, "forced acceleration" if bridge
                               else "non-followable max speed")
                    state = State.SA
                else:  # on the MVC
                    j = self.ctx.window(x, 1)
                    m, *_ = self.ff.ff_margins(x, j)
                    if m[1] < 0:
                        self.event(x, b, source, State.SA, "forced acceleration" if bridge
                                   else "non-followable max speed")
                        state = State.SA
                    else:
                        if not bridge:
                            self.event(x, b, State.AF, State.FF, "followable max speed")
                        state = State.FF
                        b = self.ctx.mvc(x, j)
                bridge = False
            elif state == State.FF:
                piece, outcome, x, b = self.ff.follow(x)
                self.ctx.record([piece])
                if len(piece.xi) > 1:
                    forward.append(piece)
                if outcome == Outcome.END:
                    self.event(x, b, State.FF, State.DB, "end of path reached")
                    return self.finish(forward, b_end)
                elif outcome == Outcome.DECEL:
                    self.event(x, b, State.FF, State.AF, "forced deceleration")
                    state = State.AF
                    decel_at = x
                else:
                    self.event(x, b, State.FF, State.SA, "forced acceleration")
                    state = State.SA
            elif state == State.SA:
                # A search starting at the critical point just handled (FF off it
                # was forced to accelerate again: a tangency of the margin) looks
                # past it, or it would find the same point forever.
                again = last_cp is not None and abs(x - last_cp) <= 1e-12 * max(1.0, self.ctx.L)
                self.enter(State.SA, x, 0.0, skip=sa_skip or again)
                found = self.ff.search(x, skip_first=sa_skip or again)
                sa_skip = False
                if found is None:
                    self.event(self.ctx.L, b_end, State.SA, State.DB, "end of path reached")
                    return self.finish(forward, b_end)
                xc, bc, jc = found
                last_cp = xc
                self.event(xc, bc, State.SA, State.DB, "critical point located")
                b0 = bc * (1 - CP_OFFSET) if bc > 0 else bc
                ref = self.reference(forward)
                self.enter(State.DB, xc, max(b0, 0.0))
                try:
                    pieces, outcome, xi_i, b_i = self.arcs.extremal(xc, max(b0, 0.0), -1,
                                                                    State.DB, ref)
                except Abort as exc:
                    self.event(exc.xi, 0.0, State.DB, State.F, "zero or min speed")
                    raise
                self.ctx.record(pieces)
                if outcome == Outcome.INTERSECTION:
                    forward = self.splice(forward, pieces, xi_i)
                    self.event(xi_i, b_i, State.DB, State.FF, "intersection found")
                    jr = self.ctx.window(xc, 1)
                    x = xc
                    # Continue from the DB's own start (xc, b0): the profile stays
                    # continuous (a jump of CP_OFFSET b at one sample is a huge u).
                    if bc < self.ctx.mvc(xc, jr) * (1 - 1e-7):
                        self.event(xc, bc, State.FF, State.AF, "forced deceleration")
                    else:
                        bridge, b_cp = True, bc
                    state, b = State.AF, max(b0, 0.0)
                elif outcome == Outcome.END:
                    self.event(0.0, b_i, State.DB, State.F, "no intersection")
                    raise Abort(0.0, "no intersection: the start speed is too high to "
                                f"slow down for the critical point at xi = {xc:.6g} m")
                else:
                    self.event(xi_i, b_i, State.DB, State.SA, "no intersection")
                    state, x, sa_skip = State.SA, xc, True

    def reference(self, forward: list[Piece]):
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
            x_lo, x_hi = float(p.xi[0]), float(p.xi[-1])
            if parts and x_hi <= parts[-1][1]:
                continue
            if p.fn is not None:
                f = p.fn
            else:
                xs = np.array(p.xi, dtype=float)
                bs, ds = np.array(p.b, dtype=float), np.array(p.db, dtype=float)
                up = xs[1:] - xs[:-1] > 0  # np.diff's differences
                if not up.all():  # samples that do not advance are left out
                    keep = np.concatenate([[True], up])
                    xs, bs, ds = xs[keep], bs[keep], ds[keep]
                f = curve_hermite(xs, bs, ds)
            parts.append((x_lo, x_hi, f))
        if not parts:
            return None
        starts = np.array([a for a, _, _ in parts])
        cap = self.ctx.cap

        def b_forward(x):
            i = max(int(np.searchsorted(starts, x, side="right")) - 1, 0)
            return min(float(np.asarray(parts[i][2](x))), cap)

        # The compiled DB arcs read the same parts packed (None: a part they cannot,
        # e.g. an arc integrated by scipy; that DB then runs through scipy too).
        packed = (compiled.pack_reference(parts, cap) if self.ctx.kernel_data is not None
                  else None)
        return b_forward, parts[0][0], parts[-1][1], packed

    def splice(self, forward, db_pieces, xi_cut):
        kept = []
        for p in forward:
            if p.xi[-1] <= xi_cut:
                kept.append(p)
                continue
            if p.xi[0] >= xi_cut:
                break
            n = int(np.searchsorted(p.xi, xi_cut, side="left"))
            q = Piece(p.state, p.xi[:n], p.b[:n], p.db[:n], p.labels[:max(n - 1, 0)], p.fn)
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
            raise Abort(self.ctx.L, "forward trajectory is empty", PlanStatus.SOLVER_ERROR)
        # SA reaching the end (a forced-acceleration stretch up to the end: the
        # end point is the final critical point) leaves the forward trajectory
        # short of L: the final DB then has to meet it before its last sample.
        reached = ref[2] >= self.ctx.L * (1 - 1e-12)
        tol = 1e-9 * max(1.0, self.ctx.cap)
        if reached:
            b_f = float(ref[0](self.ctx.L))
            if b_end > b_f + tol:
                self.event(self.ctx.L, b_end, State.DB, State.F, "no intersection")
                raise Abort(self.ctx.L, f"end speed {math.sqrt(b_end):.6g} m/s is not reachable "
                            f"(at most {math.sqrt(max(b_f, 0)):.6g} m/s)")
            if b_end >= b_f - tol:
                self.event(self.ctx.L, b_end, State.DB, State.S, "final intersection")
                return forward
        try:
            pieces, outcome, xi_i, b_i = self.arcs.extremal(self.ctx.L, b_end, -1, State.DB, ref)
        except Abort as exc:
            self.event(exc.xi, 0.0, State.DB, State.F, "zero or min speed")
            raise
        self.ctx.record(pieces)
        if outcome != Outcome.INTERSECTION:
            self.event(xi_i, b_i, State.DB, State.F, "no intersection")
            raise Abort(xi_i, "no intersection: the final deceleration does not meet the "
                        "forward trajectory")
        self.event(xi_i, b_i, State.DB, State.S, "final intersection")
        return self.splice(forward, pieces, xi_i)


