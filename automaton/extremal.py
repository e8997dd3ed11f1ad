"""Extremal arcs: AF and DB as one routine, integrated per mode until an event.

The *extremal* is ``db/deta = 2 p(xi, b)`` in the direction of travel ``eta``
(``p = u_max`` forward, AF; ``p = -u_min`` backward, DB), integrated per *mode*
(one stance ``k``) with ``scipy.integrate.solve_ivp`` (:mod:`automaton.integration`)
and terminal event functions:
``b - b_max,k`` (own top: MVC contact or stance speed limit),
``b_min,k - b`` (own floor), ``b - s_max^2``, ``max_{j != k} p_j - p_k``
over the stances admissible at ``b`` (best-stance change: discontinuous
where ``j`` becomes admissible, which Brent locates as well),
``b - b_floor`` (zero speed) and, in DB, ``b - b_forward(xi)``
(intersection with the forward trajectory, a cubic Hermite interpolant of
its samples). The right-hand side uses the continuous extension of
``u_max,k`` beyond the stance's own speed range so Runge-Kutta stages that
overshoot an event by rounding stay finite. A mode that reaches a stance's own
curve either crosses it (the next stance) or slides along it
(:meth:`automaton.scans.Scans.slide`, a Filippov sliding mode).

Every integration stops exactly at the window end (``t_bound``), where the MVC
may jump. Rules for events and modes at one point (each once a loop, a stall
or an infeasible success on seeded random terrains):

* an event that starts on or beyond its surface fires at the start only if the
  profile moves outward (the handler then picks the next mode at that point);
  one the profile moves away from is armed past ``1e-9 L`` and offset by its
  start value, with a short first step so a dip narrower than a step is not
  jumped (:meth:`Extremal._arm`);
* a best-stance event is confirmed by a probe ``PROBE`` ahead along the
  profile (the other stance's own curve moves in ``xi`` too), else by its side
  in ``b``; if the current stance stays best, the event was rounding and is
  armed past the probe (:meth:`Extremal._fired`);
* a mode that leaves a stance's own curve outward excludes that stance (from the
  best-stance event and from the far side of a curve that coincides with its
  own) until the profile crosses back over that curve (``e_back``); a mode
  chosen at a root of a sliding mode's margins (a tangency) commits ``COMMIT``
  before the curve's events are armed; stances whose curve lies on the sliding
  curve do not count as its outside (:meth:`Context.drop_on_curve`);
* a stance whose polygon ends inside its validity window (empty just past the
  point) is neither crossed nor slid along: its ``b_min`` / ``b_max`` events fire
  at the edge, and the mode hands over to the best other stance at the same
  ``(xi, b)`` (:meth:`Context.vanished`);
* an arc that left a curve outward is stepped at most ``sample_step``, so that
  re-entering and leaving that stance's range within one step is not missed;
* inside one extremal, a (mode, window) entered twice at one ``xi`` is a cycle
  between event handlers: a ``solver_error`` at once.
"""

from __future__ import annotations

import math

import numpy as np

from formulations.plan import PlanStatus

from . import compiled
from .context import Context
from .integration import arc_samples, solve
from .scans import Scans
from .states import KEEP_BETTER, Abort, Left, Mode, Outcome, Piece, SlideMode, StanceMode, State
from .tolerances import (
    B_TOL,
    COMMIT,
    DEFECT_AT,
    DEFECT_FLOOR,
    DEFECT_RUNS,
    M_TOL,
    PROBE,
    SAME_XI,
    SLIDE_START,
    STIFF_STEPS,
)

# The event names of an arc by (has a curve left outward, has a forward reference): the
# five of every arc, then e_back and e_int where they apply (the kernels' slot names).
_NAMES = {(back, ref): compiled.EVENT_NAMES[:5] + (("e_back",) if back else ())
          + (("e_int",) if ref else ()) for back in (False, True) for ref in (False, True)}
_SLOTS = {names: [compiled.EVENT_NAMES.index(nm) for nm in names] for names in _NAMES.values()}


class Extremal:
    """AF (``sigma = +1``) and DB (``sigma = -1``) arcs on a :class:`Context`; sliding
    modes along a stance's own curve are the :class:`Scans`' ``slide``."""

    def __init__(self, ctx: Context, scans: Scans):
        self.ctx = ctx
        self.scans = scans

    def extremal(self, x0: float, b0: float, sigma: int, state: State, ref=None,
                 first_keep: tuple[str, ...] = ()):
        """Integrate AF (sigma = +1) or DB (sigma = -1) from ``(x0, b0)``.

        Returns ``(pieces, outcome, xi, b)`` with outcome one of ``END``,
        ``MVC``, ``JUMP`` (the next window's MVC is below the speed),
        ``INTERSECTION``; failures raise :class:`Abort`. Pieces are in the
        direction of travel. ``first_keep``: the first mode's ``keep`` (events its
        caller knows to be inward just past ``x0``, see :meth:`_integrate`).
        """
        pieces: list[Piece] = []
        xi, b = x0, b0
        j = self.ctx.window(xi, sigma)
        mode: Mode = StanceMode(self.ctx.pick_mode(xi, b, j, sigma), first_keep)
        # Modes entered at the current xi (reset when xi advances): a mode entered
        # twice at one point is a cycle between event handlers.
        here: list[tuple[Mode, int]] = []
        x_here = xi
        tol_x = SAME_XI * max(1.0, self.ctx.L)
        while True:
            if abs(xi - x_here) > tol_x:
                here, x_here = [], xi
            if (mode, j) in here:
                raise Abort(xi, f"automaton cycle: {state} mode {self._mode_name(mode)} "
                            f"re-entered at xi = {xi:.9g} m", PlanStatus.SOLVER_ERROR)
            here.append((mode, j))
            if len(self.ctx.sets[j]) == 0:
                raise self.ctx.fail_no_stance(j)
            if isinstance(mode, StanceMode) and mode.k < 0:
                if b >= self.ctx.mvc(xi, j) * (1 - 1e-7):
                    return pieces, Outcome.MVC, xi, b
                raise Abort(xi, "zero or min speed: no valid stance admits the speed "
                            f"{math.sqrt(max(b, 0)):.6g} m/s")
            if isinstance(mode, StanceMode):
                piece, xi, b, what, info = self._integrate(xi, b, j, sigma, mode.k, state, ref,
                                                           mode.keep, mode.left)
            else:
                x_in, b_in = xi, b
                piece, xi, b, what, info = self.scans.slide(xi, j, sigma, mode, state, ref)
                starts_at = piece.b[0] if piece is not None and len(piece.xi) else b
                if abs(starts_at - b_in) > SLIDE_START * max(1.0, b_in):
                    raise Abort(x_in, f"discontinuous profile: {state} slide on "
                                f"{self.ctx.names[mode.k]}'s b_{mode.kind} starts at b = "
                                f"{starts_at:.9g}, reached at b = {b_in:.9g}",
                                PlanStatus.SOLVER_ERROR)
            if piece is not None and len(piece.xi) > 1:
                pieces.append(piece)
            if what == Outcome.MVC and ref is not None and ref[1] <= xi <= ref[2] \
                    and b >= float(ref[0](xi)) - 1e-7 * max(1.0, b):
                what = Outcome.INTERSECTION  # met the forward trajectory where it lies on the MVC
            if what in (Outcome.INTERSECTION, Outcome.MVC):
                return pieces, what, xi, b
            if what == Outcome.FAIL:
                raise Abort(xi, info)
            if what == Outcome.WINDOW:
                if (sigma > 0 and xi >= self.ctx.L) or (sigma < 0 and xi <= 0.0):
                    return pieces, Outcome.END, xi, b
                j = self.ctx.window(xi, sigma)
                if len(self.ctx.sets[j]) == 0:
                    raise self.ctx.fail_no_stance(j)
                if b > self.ctx.mvc(xi, j) * (1 + 1e-7) + 1e-12:
                    return pieces, Outcome.JUMP, xi, b
                mode = StanceMode(self.ctx.pick_mode(xi, b, j, sigma))
                continue
            mode = info  # a new mode chosen by the event handler

    def _mode_name(self, mode: Mode) -> str:
        if isinstance(mode, StanceMode):
            return self.ctx.names[mode.k] if mode.k >= 0 else "(none)"
        return f"slide on {self.ctx.names[mode.k]} b_{mode.kind}"

    def _integrate(self, x0: float, b0: float, j: int, sigma: int, k: int, state: State, ref,
                   keep: tuple[str, ...] = (), left: Left | None = None):
        """One solve_ivp run in mode ``k`` until a terminal event or the window end.

        ``keep`` (a :class:`StanceMode`'s): the names of events the
        caller knows to be inward just past ``x0`` (stance ``k`` confirmed best
        past a best-stance event; a sliding mode left inward at a tangency),
        armed past the start even if they read as crossed at ``x0`` by rounding.
        ``left = Left(k_left, kind)``: the profile has just left stance
        ``k_left``'s own ``b_kind`` curve outward, so ``k_left`` takes no part in
        the best-stance event (it is admissible at ``x0`` only by rounding, and
        the two would swap at one point forever) until the profile crosses back
        over that curve (event ``e_back``).
        """
        eng = self.ctx.eng
        x_end = self.ctx.window_end(j, sigma)
        span = abs(x_end - x0)
        gone = self._left_set(x0, left)
        others = [i for i in self.ctx.sets[j] if i != k and i not in gone]
        # A stance whose polygon ends right ahead of x0 takes no part until past that
        # probe: it cannot become the mode, and its better slice at x0 made two modes
        # swap (terrain_s0_149). Only near the start: a polygon that is empty there
        # and appears further on is a candidate again.
        ending = {i for i in others if self.ctx.ends_ahead(x0, j, sigma, int(i))}
        soon = PROBE * max(1.0, self.ctx.L)
        cap = self.ctx.cap
        names = _NAMES[left is not None, ref is not None]
        if span <= 0:
            return None, x0, b0, Outcome.WINDOW, None
        keep_at = self._keep_distances(keep, left)
        # A curve left outward (e_back armed) is typically re-entered and, where both
        # curves run onto the s_max^2 cap, met again within one long RK45 step: the
        # event's two sign changes cancel at the step ends and the better stance inside
        # is missed (random_s0_175: DB 2e-5 s slow on faces, right on lp-warm). Such an
        # arc is stepped at most sample_step, the resolution of the plan's output.
        max_step = self.ctx.sample_step if left is not None else math.inf
        sol = None
        data = self.ctx.kernel_data
        packed = None if ref is None else ref[3]
        if data is not None and (ref is None or packed is not None):
            # The compiled arc (automaton.compiled): the same events in the kernels'
            # slots, the same arming, scipy's RK45 compiled; None hands it back.
            arc = compiled.arc_data(k, sigma, x0, self.ctx.b_floor, M_TOL, others, ending,
                                    soon, left, ref is not None,
                                    0.0 if ref is None else ref[1],
                                    0.0 if ref is None else ref[2], eng.n)
            packed = compiled.empty_reference(cap) if packed is None else packed
            armed = self._arm_compiled(data, arc, packed, names, b0, span, keep_at)
            if armed is not None:
                arming, first_step, at_start = armed
                if at_start is not None:
                    return self._fired(None, x0, b0, j, sigma, k, {at_start}, left)
                sol = compiled.solve(data, compiled.armed(arc, arming), packed, span, b0,
                                     first_step, max_step, self.ctx.rtol,
                                     1e-15 * max(1.0, cap), self.ctx.u_tol,
                                     DEFECT_FLOOR * max(1.0, self.ctx.L), DEFECT_RUNS, STIFF_STEPS,
                                     DEFECT_AT, self.ctx.sample_step, self.ctx.L,
                                     self.ctx.kappa, self.ctx.probe_events)
                if sol is not None:
                    names = compiled.EVENT_NAMES
                    if sol.status < 0:
                        raise Abort(x0, "integrator failed", PlanStatus.SOLVER_ERROR)
        if sol is None:
            rhs, events = self._python_events(x0, sigma, k, others, ending, soon, left, ref)
            events, first_step, at_start = self._arm(events, rhs, b0, span, keep=keep_at)
            if at_start is not None:
                # An event surface is crossed outward right at the start (the mode is
                # not admissible just past x0): no integration, the handler decides.
                return self._fired(None, x0, b0, j, sigma, k, {at_start}, left)
            for ev in events:
                ev.terminal = True
                ev.direction = 1
            sol = solve(self.ctx, rhs, span, b0, events, first_step, x0, max_step)
        eta_f = float(sol.t[-1])
        b_f = float(sol.y[0, -1])
        fired = [i for i, te in enumerate(sol.t_events)
                 if len(te) and abs(te[0] - eta_f) <= 1e-12 * max(1, span)]
        etas, bs, d_eta = arc_samples(self.ctx, sol, span)
        bs[0], bs[-1] = b0, b_f
        piece = Piece(state)
        if isinstance(sol, compiled.ArcSolution):
            piece.fn = compiled.DenseArc(sol, x0, sigma, span)
        else:
            dense = sol.sol
            piece.fn = lambda x: dense(np.clip(sigma * (np.asarray(x) - x0), 0.0, span))[0]
        piece.extend(x0 + sigma * etas, np.maximum(bs, 0.0), sigma * d_eta, self.ctx.names[k])
        xi_f = x0 + sigma * eta_f
        if not fired:
            return piece, (x_end if sol.status == 0 else xi_f), b_f, Outcome.WINDOW, None
        return self._fired(piece, xi_f, b_f, j, sigma, k, {names[i] for i in fired}, left)

    def _python_events(self, x0: float, sigma: int, k: int, others: list, ending: set,
                       soon: float, left: Left | None, ref):
        """The right-hand side and the event functions of an arc for scipy's
        ``solve_ivp`` (the arcs the kernels hand back, engines without them): ``(rhs,
        events)``, the events named as :data:`automaton.compiled.EVENT_NAMES`, in that
        order (``e_back`` only with ``left``, ``e_int`` only with ``ref``)."""
        eng = self.ctx.eng
        cap = self.ctx.cap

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
            p = self.ctx.push(lo, hi, sigma)
            pk = hi_e[k] if sigma > 0 else -lo_e[k]
            best = max((p[i] for i in others if eta > soon or i not in ending),
                       default=-np.inf)
            if not np.isfinite(best):
                return -1.0
            if not math.isfinite(pk):  # k's own extension empty (+1) or unbounded (-1)
                return 1.0 if pk < 0 else -1.0
            return best - pk - M_TOL * (1 + abs(pk))

        def e_zero(eta, y):
            return self.ctx.b_floor - y[0]

        events = [e_top, e_bot, e_cap, e_better, e_zero]
        if left is not None:
            k_left, kind_left = left.k, left.kind

            def e_back(eta, y):
                blo, bhi = eng.b_ranges(xi_of(eta))
                v = bhi[k_left] - y[0] if kind_left == "max" else y[0] - blo[k_left]
                return v if np.isfinite(v) else -1.0

            events.append(e_back)
        if ref is not None:
            f_ref, r_lo, r_hi = ref[:3]

            def e_int(eta, y):
                x = xi_of(eta)
                if x < r_lo or x > r_hi:
                    return -1.0
                return y[0] - float(f_ref(x))

            events.append(e_int)
        return rhs, events

    def _keep_distances(self, keep: tuple[str, ...], left: Left | None) -> dict[str, float]:
        """Arming distance (m) of each event its caller knows to be inward at the start.

        Past a best-stance event the caller probed ``PROBE`` ahead; off a
        sliding curve (inward or outward at a root of its margins) the profile
        and the curve part at second order only, so the curve's events wait
        ``COMMIT``: the mode is admissible meanwhile (it is the new stance's
        own extremal), and its choice costs at most O(COMMIT^2) in ``b``.
        """
        scale = max(1.0, self.ctx.L)
        out = {name: (PROBE if name == "e_better" else COMMIT) * scale for name in keep}
        if left is not None:
            out["e_back"] = COMMIT * scale
        return out

    def _arm_rule(self, names, values_at, b0, span, keep):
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
        ``values_at(eta, b) -> (status, db/deta, [values of the events names])``;
        status != 0: the caller cannot answer (the result is then ``None``).
        Returns ``({name: (arm distance, offset)}, first_step, at_start)``; events
        not named are not armed (they fire on any crossing).
        """
        delta = 1e-9 * max(1.0, self.ctx.L)
        if delta >= span:
            return {}, None, None
        status, f0, g0s = values_at(0.0, b0)
        if status:
            return None
        b_d = b0 + f0 * delta
        status, _, g_ds = values_at(delta, b_d)
        if status:
            return None
        return self._arm_verdict(names, g0s, g_ds, b0, span, keep, delta)

    def _arm_compiled(self, data, arc, ref, names, b0: float, span: float, keep):
        """:meth:`_arm_rule` of a compiled arc: both probes in one kernel call
        (:func:`automaton.compiled.probes`), the event values read in ``names``' order."""
        delta = 1e-9 * max(1.0, self.ctx.L)
        if delta >= span:
            return {}, None, None
        s0, _, g0, s1, g1 = compiled.probes(data, arc, ref, b0, delta)
        if s0 or s1:
            return None
        slots = _SLOTS[names]
        v0, v1 = g0.tolist(), g1.tolist()
        return self._arm_verdict(names, [v0[i] for i in slots], [v1[i] for i in slots], b0,
                                 span, keep, delta)

    def _arm_verdict(self, names, g0s, g_ds, b0: float, span: float, keep, delta: float):
        """The arming decisions of :meth:`_arm_rule` from the event values ``g0s`` at the
        start and ``g_ds`` the probe ``delta`` ahead."""
        band = B_TOL * max(1.0, abs(b0))
        keep = keep or {}
        arming, short = {}, False
        for name, g0, g_d in zip(names, g0s, g_ds, strict=True):
            if g0 < -band:
                continue
            outward = g_d > g0 or (g_d == g0 and g0 > band)
            if outward and name not in keep:
                return {}, None, name
            # A kept event (known inward just past the start by the caller) is
            # armed from its distance on, without offset if it reads as outward.
            arming[name] = (keep.get(name, delta), 0.0 if outward else max(g0, 0.0))
            # Leaving rest (b0 = 0 under e_zero) needs no short step: b grows linearly.
            short = short or name != "e_zero"
        return arming, (min(span, 1e-3 * self.ctx.scan_step) if short else None), None

    def _arm(self, events, rhs, b0, span, keep=None):
        """:meth:`_arm_rule` on Python event functions: ``(events armed, first_step,
        at_start)``, each armed event ``ev - offset`` from its distance on, ``-1``
        before (so it means a crossing, not the start on its surface)."""

        def values_at(eta, b):
            return 0, rhs(eta, [b])[0], [ev(eta, [b]) for ev in events]

        arming, first_step, at_start = self._arm_rule([ev.__name__ for ev in events],
                                                      values_at, b0, span, keep)
        if at_start is not None:
            return events, None, at_start
        armed = []
        for ev in events:
            if ev.__name__ not in arming:
                armed.append(ev)
                continue
            arm, offset = arming[ev.__name__]

            def late(eta, y, ev=ev, offset=offset, arm=arm):
                return ev(eta, y) - offset if eta >= arm else -1.0

            late.__name__ = ev.__name__
            armed.append(late)
        return armed, first_step, None

    def _fired(self, piece, xi_f, b_f, j, sigma, k, fired_names, left: Left | None = None):
        """Outcome of an integration that stopped on the events ``fired_names``."""
        eng = self.ctx.eng
        one = getattr(eng, "u_extended_one", None)
        if "e_int" in fired_names:
            return piece, xi_f, b_f, Outcome.INTERSECTION, None
        if "e_zero" in fired_names:
            return piece, xi_f, b_f, Outcome.FAIL, "zero or min speed: the speed reaches zero"
        if "e_cap" in fired_names:
            return piece, xi_f, b_f, Outcome.MVC, None
        # k's polygon ending just ahead fires its b_min / b_max events, or the
        # best-stance event (k's own extension turns empty there)
        ended = self.ctx.vanished(xi_f, b_f, j, sigma, k)
        if ended is not None:
            return (piece, xi_f, b_f) + ended
        if "e_top" in fired_names:
            return (piece, xi_f, b_f) + self._leave(xi_f, b_f, j, sigma, k, "max", left)
        if "e_bot" in fired_names:
            return (piece, xi_f, b_f) + self._leave(xi_f, b_f, j, sigma, k, "min", left)
        # Best-stance change (internal transition), or back over a curve left outward.
        excl = self._left_set(xi_f, left) if "e_back" not in fired_names else set()
        new = self.ctx.pick_mode(xi_f, b_f, j, sigma, excl)
        # a better stance whose polygon ends right ahead is no mode to take (the
        # two would hand the point to each other: terrain_s0_149 on lp-warm)
        while new >= 0 and new != k and self.ctx.ends_ahead(xi_f, j, sigma, new):
            excl = set(excl) | {new}
            new = self.ctx.pick_mode(xi_f, b_f, j, sigma, excl)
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
            d = PROBE * max(1.0, self.ctx.L)
            x_p = xi_f + sigma * d
            probe = -1
            if self.ctx.bps[j] <= x_p <= self.ctx.bps[j + 1]:
                probe = self.ctx.pick_mode(x_p, b_f + 2.0 * p_k * d, j, sigma, excl)
            if probe < 0 or probe == k:
                b_p = self.ctx.above(b_f) if p_k > 0 else self.ctx.below(b_f)
                probe = self.ctx.pick_mode(xi_f, b_p, j, sigma, excl)
            if probe >= 0 and probe != k:
                new = probe
            else:
                # k stays best just past xi_f: the event was rounding; integrate on
                # with it armed past the start.
                return piece, xi_f, b_f, Outcome.MODE, StanceMode(k, KEEP_BETTER)
        return piece, xi_f, b_f, Outcome.MODE, StanceMode(new)

    def _leave(self, xi, b, j, sigma, k, kind, left: Left | None = None):
        """Stance ``k``'s own curve reached: cross it, slide along it, or stop.

        ``left = Left(k_left, kind_left)``: the profile left ``k_left``'s own
        ``kind_left`` curve outward just before; where that is the same side
        (two stances' ``b_max`` curves meeting at the MVC) ``k_left`` is not an
        option beyond ``k``'s curve either.
        """
        outer_b = self.ctx.above(b) if kind == "max" else self.ctx.below(b)
        lo, hi = self.ctx.slices(xi, outer_b, j)
        p_out = self.ctx.push(lo, hi, sigma).copy()
        p_out[k] = -np.inf  # leaving k's own range
        self.ctx.drop_on_curve(p_out, xi, b, kind)
        if left is not None and left.kind == kind:
            p_out[left.k] = -np.inf
        if not np.isfinite(p_out).any():
            if kind == "max":
                return Outcome.MVC, None
            return Outcome.FAIL, "zero or min speed: below the minimum speed of every valid stance"
        jo = int(np.argmax(p_out))
        d_beta = sigma * self.ctx.slope(kind, k, xi, j, sigma)  # slope in the travel direction
        f_out = 2.0 * float(p_out[jo])
        tol = M_TOL * (1 + abs(d_beta))
        if kind == "max":
            if f_out >= d_beta - tol:
                return Outcome.MODE, StanceMode(jo, left=Left(k, kind))
            return Outcome.MODE, SlideMode(kind, k)
        if f_out <= d_beta + tol:
            return Outcome.MODE, StanceMode(jo, left=Left(k, kind))
        return Outcome.MODE, SlideMode(kind, k)

    def _left_set(self, xi: float, left: Left | None) -> set[int]:
        """Stances a mode that just left ``left = Left(k, kind)`` leaves behind at ``xi``:
        ``k`` and every stance whose own ``kind`` curve lies on ``k``'s there."""
        if left is None:
            return set()
        k, kind = left.k, left.kind
        p = np.zeros(len(self.ctx.names))
        beta = self.ctx.curve(kind, k, xi, 0)
        if np.isfinite(beta):
            self.ctx.drop_on_curve(p, xi, beta, kind)
        return {k} | {int(i) for i in np.flatnonzero(p == -np.inf)}

