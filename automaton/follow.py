"""FF and SA: following the maximum velocity curve, and searching it for critical points.

FF rides the MVC (a scan of :meth:`automaton.scans.Scans.scan`) while a stance
or a chatter pair can hold it: with ``U^-`` the union of the slices just below
the curve, ``2 max U^- >= MVC' >= 2 min U^-``. The first margin to fail ends
FF: forced deceleration (AF next, off the curve inward) or forced acceleration
(SA next). Chatter labels: the stance with the largest ``u_max`` (accelerates
relative to the MVC) and the one with the smallest ``u_min`` (decelerates)
when no single stance holds the curve.

Critical points (SA): the first zero of ``2 min U^-(xi, MVC) - MVC'`` after a
forced-acceleration stretch (Brent on the scan), or the bottom of an MVC jump
at a window end. The MVC's slope is that of the stance curve achieving it
(:meth:`Context.slope`), so critical points at V-kinks of the MVC are exact.

The scans evaluate their grid points ahead in batches (:meth:`FollowSearch._ff_many`)
and root-find one point at a time: on the planar ``faces`` engine every point goes
through the compiled kernel :func:`automaton.kernels.ff_2d`
(:meth:`FollowSearch.compiled_ff`), elsewhere through the engine's many-``xi``
queries (the same floats as its one-point path).
"""

from __future__ import annotations

import math

import numpy as np

from formulations.plan import CHATTER_SEPARATOR

from . import kernels
from .context import Context
from .scans import Curve, Scans
from .states import Abort, Outcome, Piece, State, memo
from .tolerances import B_TOL, FD_STEP, KINK, M_TOL, SIDE, TIE


class FollowSearch:
    """FF (:meth:`follow`) and SA (:meth:`search`) along the MVC of a :class:`Context`."""

    def __init__(self, ctx: Context, scans: Scans):
        self.ctx = ctx
        self.scans = scans
        self._no_many = False  # the engine declined many-xi queries (equality rows)

    def _ff_kernel(self, xs: np.ndarray, j: int):
        """:func:`automaton.kernels.ff_2d` at every ``x`` of ``xs`` in window ``j`` (its
        raw arrays), or ``None`` without kernels or stances."""
        data = self.ctx.kernel_data
        if data is None or not self.ctx.set_lists[j]:
            return None
        return kernels.ff_2d(
            data, np.ascontiguousarray(xs, dtype=float), self.ctx.st_arrays[j],
            self.ctx.masks[j], float(self.ctx.bps[j]), float(self.ctx.bps[j + 1]), SIDE, M_TOL,
            FD_STEP, B_TOL, TIE, KINK)

    def compiled_ff(self, xs: np.ndarray, j: int):
        """``((margins, beta, d_beta, label), min_speed, holds)`` at every ``x`` of ``xs``
        by :func:`automaton.kernels.ff_2d` (the rules of :meth:`ff_margins`,
        :meth:`Context.min_speed` and :meth:`ff_holders`, compiled; ``holds`` a mask
        over the stances), ``None`` for a point the kernel leaves to the Python path
        (equality rows neither trivial nor one line, a NaN slice); ``None`` without
        kernels."""
        out = self._ff_kernel(xs, j)
        if out is None:
            return None
        status, margins, beta, d_beta, kind, la, lb, holds, ms = out
        names = self.ctx.names
        out = []
        for i in range(len(xs)):
            if status[i]:
                out.append(None)
                continue
            if kind[i] == kernels.LABEL_ONE:
                label = names[int(la[i])]
            elif kind[i] == kernels.LABEL_PAIR:
                label = CHATTER_SEPARATOR.join(sorted({names[int(la[i])], names[int(lb[i])]}))
            else:
                label = ""
            out.append(((margins[i].copy(), float(beta[i]), float(d_beta[i]), label),
                        float(ms[i]), holds[i]))
        return out

    def _ff_slices(self, x, j, beta):
        """Slices ``(lo, hi, ok)`` of :meth:`ff_margins`: just below the MVC ``beta``,
        or on it when nothing is admissible below (``None`` when neither is)."""
        lo, hi = self.ctx.slices(x, self.ctx.below(beta), j)
        ok = np.isfinite(hi)
        if not ok.any():
            lo, hi = self.ctx.slices(x, beta, j)
            ok = np.isfinite(hi)
            if not ok.any():
                return None
        return lo, hi, ok

    @staticmethod
    def _ff_need(d_beta):
        """``u`` that follows the MVC (``d beta / dxi / 2``) and its tolerance."""
        need = 0.5 * d_beta
        return need, M_TOL * (1 + abs(need))

    @staticmethod
    def _ff_holds(lo, hi, ok, need, tol) -> np.ndarray:
        """Indices of the stances whose slice contains ``need`` (each holds the MVC alone)."""
        return np.flatnonzero(ok & (lo <= need + tol) & (hi >= need - tol))

    def ff_holders(self, x, j) -> set[str]:
        """Stances that can hold the MVC alone at ``x`` (the ``holds`` of :meth:`ff_margins`)."""
        fast = self.compiled_ff(np.array([x]), j)
        if fast is not None and fast[0] is not None:
            return {self.ctx.names[int(k)] for k in np.flatnonzero(fast[0][2])}
        beta = self.ctx.mvc(x, j)
        if not math.isfinite(beta) or beta <= 0:
            return set()
        sl = self._ff_slices(x, j, beta)
        if sl is None:
            return set()
        lo, hi, ok = sl
        need, tol = self._ff_need(self.ctx.slope("mvc", -1, x, j))
        return {self.ctx.names[int(k)] for k in self._ff_holds(lo, hi, ok, need, tol)}

    def ff_margins(self, x, j):
        """FF margins on the MVC: (not forced decel, not forced accel) and the label."""
        fast = self.compiled_ff(np.array([x]), j)
        if fast is not None and fast[0] is not None:
            return fast[0][0]
        beta = self.ctx.mvc(x, j)
        if not math.isfinite(beta) or beta <= 0:
            return np.array([-1.0, -1.0]), beta, 0.0, ""
        d_beta = self.ctx.slope("mvc", -1, x, j)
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
            label = self.ctx.names[int(holds[np.argmax(hi[holds])])]
        else:
            label = CHATTER_SEPARATOR.join(sorted({self.ctx.names[int(np.argmax(hi))],
                                                   self.ctx.names[int(np.argmin(lo))]}))
        return margins, beta, d_beta, label

    def _ff_many(self, xs: np.ndarray, j: int):
        """``(ff_margins(x, j), min_speed(x, j))`` at every ``x`` of ``xs``, batched.

        The same rules as :meth:`ff_margins`, :meth:`Context.mvc`, :meth:`Context.slope`
        and :meth:`Context.min_speed` on the engine's many-``xi`` queries (``many_b_ranges``,
        ``many_u_ranges``: the one-``xi`` floats, bit for bit on the built-ins);
        points off the common case (curve not finite or not positive, a one-sided
        slope, no slice just below the curve) go through the one-point methods.
        ``None`` when the engine has no many-``xi`` queries.
        """
        if len(xs) and self.ctx.kernel_data is not None:
            fast = self.compiled_ff(xs, j)
            if fast is not None:
                return [(r[0], r[1]) if r is not None else
                        (self.ff_margins(x, j), self.ctx.min_speed(x, j))
                        for x, r in zip(xs.tolist(), fast, strict=True)]
        many = getattr(self.ctx.eng, "many_b_ranges", None)
        st = self.ctx.set_lists[j]
        if many is None or self._no_many or not st or len(xs) == 0:
            return None
        N = len(xs)
        a = np.maximum(xs - FD_STEP, self.ctx.bps[j])
        c = np.minimum(xs + FD_STEP, self.ctx.bps[j + 1])
        res = many(np.concatenate([xs, a, c]))
        if res is None:
            self._no_many = True
            return None
        blo, bhi, rows = res
        mv = np.minimum(self.ctx.cap, bhi[:, st].max(axis=1))
        beta, f_a, f_c = mv[:N], mv[N:2 * N], mv[2 * N:]
        capb = self.ctx.cap * (1 - B_TOL)
        at_cap = (beta >= capb) & (f_a >= capb) & (f_c >= capb)
        # Below the cap: the slope of the stance curve achieving the MVC (see slope).
        b0, b_a, b_c = bhi[:N][:, st], bhi[N:2 * N][:, st], bhi[2 * N:][:, st]
        best = b0.max(axis=1)
        tied = b0 >= (best - TIE * np.maximum(1.0, np.abs(best)))[:, None]
        below = beta < capb
        with np.errstate(invalid="ignore", divide="ignore"):
            own = (b_c - b_a) / (c - a)[:, None]
            active = np.where(tied, own, -np.inf).max(axis=1)
            own_ok = np.where(tied, np.isfinite(b_a) & np.isfinite(b_c), True).all(axis=1)
            d_beta = np.where(at_cap, 0.0, np.where(below, active, (f_c - f_a) / (c - a)))
        one_point = (~np.isfinite(beta) | (beta <= 0)
                     | (below & ~own_ok)
                     | (~at_cap & ~below & ~(np.isfinite(f_a) & np.isfinite(f_c))))
        b_below = beta - SIDE * np.maximum(1.0, beta)
        lo, hi = self.ctx.eng.many_u_ranges(tuple(v[:N] for v in rows), blo[:N], bhi[:N],
                                            np.where(one_point, 0.0, b_below))
        out = self.ctx.masks[j]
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
        names = self.ctx.names
        results = []
        for i, x in enumerate(xs.tolist()):
            if one_point[i]:
                results.append((self.ff_margins(x, j), self.ctx.min_speed(x, j)))
                continue
            if any_hold[i]:
                label = names[int(best_hold[i])]
            else:
                label = CHATTER_SEPARATOR.join(sorted({names[int(i_hi[i])], names[int(i_lo[i])]}))
            results.append(((margins[i], float(beta[i]), float(d_beta[i]), label), float(ms[i])))
        return results

    def _ff_batch(self, xs: np.ndarray, j: int):
        """The smaller of FF's two margins at every ``x`` of ``xs`` by one call of
        :func:`automaton.kernels.ff_2d`, NaN where the kernel leaves the point to the
        Python path; ``None`` without kernels (:meth:`Scans.dip` then reads the
        margins one point at a time)."""
        out = self._ff_kernel(xs, j)
        if out is None:
            return None
        status, margins = out[:2]
        return np.where(status == 0, margins.min(axis=1), np.nan)

    def follow(self, x0: float):
        """FF from ``(x0, MVC(x0))``; returns ``(piece, outcome, xi, b)``.

        ``outcome``: ``Outcome.DECEL`` (forced deceleration, or the MVC jumps up at a
        window end), ``Outcome.ACCEL`` (forced acceleration, or the MVC jumps down)
        or ``Outcome.END`` (the path end).
        """
        piece = Piece(State.FF)
        x = x0
        while True:
            j = self.ctx.window(x, 1)
            if len(self.ctx.sets[j]) == 0:
                raise self.ctx.fail_no_stance(j)
            x_end = self.ctx.window_end(j, 1)
            sub = Piece(State.FF)
            steps: list = []
            # The scan asks for the margins and the sample at the same abscissae.
            ffm = memo(lambda z, j=j: self.ff_margins(z, j))

            def prefetch(xs, j=j, cache=ffm.cache):
                for z, (ff, _) in zip(xs.tolist(), self._ff_many(xs, j) or (), strict=False):
                    cache.setdefault(z, ff)

            x_stop, idx = self.scans.scan(x, x_end, 1, lambda z, f=ffm: f(z)[0], sub, ffm,
                                          skip_start=True, prefetch=prefetch,
                                          holders=lambda z, j=j: self.ff_holders(z, j),
                                          curve=Curve(self.ctx, "mvc", -1, j),
                                          compiled=(kernels.SCAN_FF, j), steps=steps)
            dip = self.scans.dip(sub, 1, lambda z, f=ffm: f(z)[0], ffm, steps,
                                 lambda xs, j=j: self._ff_batch(xs, j))
            if dip is not None:
                sub, x_stop, idx = dip
            if sub.xi:
                piece.add_all(sub.xi, sub.b, sub.db,
                              [sub.labels[0] if sub.labels else "", *sub.labels])
            b_stop = self.ctx.mvc(x_stop, j)
            if idx == 0:
                return piece, Outcome.DECEL, x_stop, b_stop
            if idx == 1:
                return piece, Outcome.ACCEL, x_stop, b_stop
            if x_stop >= self.ctx.L:
                return piece, Outcome.END, x_stop, b_stop
            j2 = self.ctx.window(x_stop, 1)
            if len(self.ctx.sets[j2]) == 0:
                raise self.ctx.fail_no_stance(j2)
            right = self.ctx.mvc(x_stop, j2)
            tol = 1e-7 * max(1.0, b_stop)
            if right < b_stop - tol:
                return piece, Outcome.ACCEL, x_stop, b_stop
            if right > b_stop + tol:
                return piece, Outcome.DECEL, x_stop, b_stop
            x = x_stop

    def search(self, x0: float, skip_first: bool = False):
        """SA from ``x0`` along the MVC: the next critical point ``(xi, b, window)``, or
        ``None`` at the path end. Every search decides just past its start (the
        first window's scan has ``skip_start``); ``skip_first`` (the start is the
        critical point just handled) is not read here, it keys the revisit rule
        (``SA+skip``, :meth:`Automaton.enter`)."""
        x = x0
        first = True
        while True:
            j = self.ctx.window(x, 1)
            if len(self.ctx.sets[j]) == 0:
                raise self.ctx.fail_no_stance(j)
            x_end = self.ctx.window_end(j, 1)

            def margin(z, j=j):
                beta = self.ctx.mvc(z, j)
                if not np.isfinite(beta) or beta <= self.ctx.min_speed(z, j) * (1 - 1e-9) - 1e-12 \
                        or beta <= 0:
                    return np.array([1.0, -1.0])
                m, *_ = self.ff_margins(z, j)
                return np.array([-m[1], 1.0])  # forced acceleration while m[1] < 0

            # The scan asks for the margins and the sample (the MVC) at the same abscissae.
            sam = memo(lambda z, j=j, f=margin: (f(z, j), self.ctx.mvc(z, j)))

            def prefetch(xs, j=j, cache=sam.cache):
                for z, (ff, ms) in zip(xs.tolist(), self._ff_many(xs, j) or (), strict=False):
                    m, beta = ff[0], ff[1]
                    if not math.isfinite(beta) or beta <= ms * (1 - 1e-9) - 1e-12 or beta <= 0:
                        cache.setdefault(z, (np.array([1.0, -1.0]), beta))
                    else:
                        cache.setdefault(z, (np.array([-m[1], 1.0]), beta))

            sub = Piece(State.SA)
            x_stop, idx = self.scans.scan(x, x_end, 1, lambda z, f=sam: f(z)[0], sub,
                                          lambda z, f=sam: (None, f(z)[1], 0.0, ""),
                                          skip_start=first, prefetch=prefetch,
                                          compiled=(kernels.SCAN_SA, j), sub_sample=True)
            self.ctx.record([sub])
            first = False
            if idx == 1:
                raise Abort(x_stop, "zero or min speed: no valid stance admits any speed "
                            "(minimum speed curve above the maximum)")
            if idx == 0:
                return x_stop, self.ctx.mvc(x_stop, j), j
            if x_stop >= self.ctx.L:
                return None
            j2 = self.ctx.window(x_stop, 1)
            if len(self.ctx.sets[j2]) == 0:
                raise self.ctx.fail_no_stance(j2)
            left, right = self.ctx.mvc(x_stop, j), self.ctx.mvc(x_stop, j2)
            if right > left + 1e-7 * max(1.0, left):
                return x_stop, left, j  # the MVC jumps up: the forced stretch ends here
            if right < left - 1e-7 * max(1.0, left):
                m = margin(x_stop, j2)
                if m[0] <= 0 and m[1] > 0:
                    return x_stop, right, j2  # bottom of a downward jump
            x = x_stop

