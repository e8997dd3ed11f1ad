"""Scans along a curve ``beta(xi)``, and the sliding modes of AF / DB on a stance's own curve.

Where the profile lies on a curve -- FF on the MVC (:mod:`automaton.follow`), and
AF/DB on one stance's own ``b_max,S`` or ``b_min,S`` curve, a Filippov sliding
mode on the discontinuity of ``p`` in ``b`` -- the profile is the curve
``beta(xi)`` itself and nothing is integrated. :meth:`Scans.scan` walks along
``xi`` (step ``scan_step``) over the margins that keep the sliding mode alive
(inner side pushes into the curve, outer side pushes back, e.g. for FF
``2 max U^- >= beta' >= 2 min U^-`` with ``U^-`` the union of slices just
below the curve) and locates the first sign change by ``brentq``. ``beta'``
is a central finite difference of the exact curve (``FD_STEP``, 1e-6 m). A
margin that dips below zero and recovers within one scan step is missed by the
scan: that is the one place where an event can be stepped over (state the step
with ``scan_step``). FF's and a sliding mode's margins are read again at the
samples of their piece (``sample_step`` apart at most) and the piece is cut at
the first that fails (:meth:`Scans.dip`); SA, which has no piece, reads them at
``sample_step`` inside every grid step (``sub_sample``). A scan's root is
bracketed from its probe point and classified by the margin failing just past
it.

Chatter labels are ``"A|B"``: in a sliding mode the stance below the curve and
the one above it (in FF see :mod:`automaton.follow`). A scan interval carries
the stances of both its ends (the holding stance or pair can change inside a
step), so a one-interval ``"A|B"`` also marks a plain switch on the curve.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from formulations.plan import CHATTER_SEPARATOR

from . import kernels
from .context import Context
from .states import KEEP_BOT, KEEP_TOP, Left, Outcome, Piece, SlideMode, StanceMode, State, memo
from .tolerances import B_TOL, DEEP, FD_STEP, KINK, TIE


class Curve:
    """A sliding curve (stance ``k``'s ``b_max`` / ``b_min``, ``kind`` ``"max"`` /
    ``"min"``) or the MVC of window ``j`` (``"mvc"``): ``curve(xi) -> (beta,
    d beta / d xi)`` by the context's curve queries (central slope)."""

    def __init__(self, ctx: Context, kind: str, k: int, j: int):
        self.ctx, self.kind, self.k, self.j = ctx, kind, k, j

    def __call__(self, z: float) -> tuple[float, float]:
        c = self.ctx
        if self.kind == "mvc":
            return c.mvc(z, self.j), c.slope("mvc", -1, z, self.j)
        return c.curve(self.kind, self.k, z, self.j), c.slope(self.kind, self.k, z, self.j)


_CURVE_KINDS = {"mvc": kernels.CURVE_MVC, "max": kernels.CURVE_MAX, "min": kernels.CURVE_MIN}


class Scans:
    """The scan along a curve and the sliding modes on a stance's own curve."""

    def __init__(self, ctx: Context):
        self.ctx = ctx

    def scan(self, x0, x_end, sigma, margin_fn, piece, sample_fn, skip_start=False,
             prefetch=None, holders=None, curve=None, compiled=None, steps=None,
             sub_sample=False):
        """Walk from ``x0`` towards ``x_end`` until a margin of ``margin_fn`` drops to <= 0.

        Samples ``piece`` with ``sample_fn(x) -> (margins, beta, d_beta, label, ...)``.
        Returns ``(x_stop, index of the margin that failed or None at x_end)``.
        ``prefetch(xs)``, if given, evaluates the scan's grid points ahead in
        batches (8, 16, ... 64 points: a scan that stops early wastes little);
        root finding between them stays one point at a time. ``holders(x)``, if
        given, names the stances that can hold the curve alone at ``x`` (see
        :meth:`_fill`). ``compiled = (kernels.SCAN_FF or SCAN_SA, window)``: the
        scan FF's or SA's ``margin_fn`` and ``sample_fn`` stand for, run whole by
        :func:`automaton.kernels.scan_mvc_2d` where the engine has kernels. ``steps``,
        if given, receives the scan's own samples ``(x, label)`` in travel order
        (for :meth:`dip`). ``sub_sample`` (SA, which has no output samples for
        :meth:`dip` to read again): the margins are read at ``sample_step`` inside
        every grid step whose end passes, and the first sub-sample that fails ends
        the step (terrain_s19_014: SA passed a valley of the MVC 18 mm wide whose
        rising wall ends the forced acceleration, between two grid points 14.6 mm
        apart, both forced; the DB from the next critical point met the valley's
        wall, and the search found that point again: a cycle).
        """
        span = abs(x_end - x0)
        n = max(1, int(math.ceil(span / self.ctx.scan_step)))
        xs = x0 + sigma * np.linspace(0.0, span, n + 1)
        if compiled is not None and self.ctx.kernel_data is not None:
            done = self._compiled_scan(compiled, xs, sigma, skip_start, span)
            if done is not None:
                samples, x_stop, failed = done
                self._fill(piece, samples, sigma, holders, curve, steps)
                return x_stop, failed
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
            x_probe = x0 + sigma * min(1e-9 * max(1.0, self.ctx.L), 0.5 * span)
            m_prev = margin_fn(x_probe)
            record(xs[0])
            if m_prev.min() > 0:
                x_left = x_probe
            if m_prev.min() <= 0:
                self._fill(piece, samples, sigma, holders, curve, steps)
                return float(xs[0]), int(np.argmin(m_prev))
        elif m_prev.min() <= 0:
            record(xs[0])
            self._fill(piece, samples, sigma, holders, curve, steps)
            return float(xs[0]), int(np.argmin(m_prev))
        else:
            record(xs[0])
        for i in range(1, len(xs)):
            ensure(i)
            x = xs[i]
            m = margin_fn(x)
            if sub_sample and m.min() > 0:
                z_ok, z_no, m_no = self.first_bracket(margin_fn, x_left, x, m)
                if m_no.min() <= 0:  # a sub-sample fails: the step ends there
                    x_left, x, m = z_ok, z_no, m_no
            if m.min() <= 0:
                if margin_fn(x_left).min() > 0:
                    root, failed = self._first_root(margin_fn, x_left, x, m, sigma)
                else:
                    root, failed = x_left, self._failing(margin_fn, x_left, x, m, sigma)
                record(root)
                self._fill(piece, samples, sigma, holders, curve, steps)
                return float(root), failed
            record(x)
            x_left = float(x)
        self._fill(piece, samples, sigma, holders, curve, steps)
        return float(xs[-1]), None

    def _first_root(self, margin_fn, x_left: float, x: float, m: np.ndarray, sigma: int):
        """``(root, index of the failing margin)`` of the first root in ``[x_left, x]``
        (the margins positive at ``x_left``, ``m`` failing at ``x``): brentq on the
        step, and again on :meth:`first_bracket`'s bracket if its root lies past it."""
        z_ok, z_no, m_no = self.first_bracket(margin_fn, x_left, x, m)
        root = brentq(lambda z: float(margin_fn(z).min()), x_left, x,
                      xtol=1e-13, rtol=1e-15)
        if not min(z_ok, z_no) <= root <= max(z_ok, z_no):
            # a later root of the step: again on the first one's bracket
            x, m = z_no, m_no
            root = brentq(lambda z: float(margin_fn(z).min()), z_ok, z_no,
                          xtol=1e-13, rtol=1e-15)
        root = self._first_zero(margin_fn, z_ok, root, sigma)
        return root, self._failing(margin_fn, root, x, m, sigma)

    def _first_zero(self, margin_fn, z_ok: float, root: float, sigma: int) -> float:
        """The first point of a stretch where a margin is zero, brentq's ``root`` in it.

        A margin of a curve clipped at ``s_max^2`` reaches zero and stays there (a
        slide's cap margin ``s_max^2 - beta`` past the point where its ``b_max``
        meets the cap), and brentq stops at any zero of that stretch:
        terrain_s22_166 slid 9 um past the kink, and its last chord cut the corner,
        10 N outside the stances. Where the margins still fail ``1e-9 max(1, L)``
        before ``root`` (a transversal root has them positive there), bisection from
        ``z_ok`` (margins positive) finds the stretch's start to brentq's tolerance.
        """
        step = 1e-9 * max(1.0, self.ctx.L)
        if abs(root - z_ok) <= step or margin_fn(root - sigma * step).min() > 0:
            return root
        good, bad = z_ok, root - sigma * step
        while abs(bad - good) > 1e-13 + 1e-15 * abs(bad):
            mid = 0.5 * (good + bad)
            if margin_fn(mid).min() > 0:
                good = mid
            else:
                bad = mid
        return bad

    @staticmethod
    def _failing(margin_fn, root: float, x: float, m: np.ndarray, sigma: int) -> int:
        """The margin that fails at a root found in a step ending at ``x`` (``m`` its
        margins there): the one failing just past the root (another may fail later in
        the same step and be the lowest at its end); brentq's root is within ~1e-13 of
        the sign change, on either side of it when the margin jumps."""
        m_root = margin_fn(root)
        if m_root.min() > 0:
            z = root + sigma * 1e-12 * max(1.0, abs(root))
            m_z = margin_fn(z) if (z - x) * sigma < 0 else m
            m_root = m_z if m_z.min() <= 0 else m
        return int(np.argmin(m_root))

    def first_bracket(self, margin_fn, x_left: float, x: float, m: np.ndarray):
        """The bracket ``(z_ok, z_no, margins at z_no)`` of the first root of a grid
        step ``[x_left, x]`` (the margins positive at ``x_left``, ``m`` failing at ``x``).

        A step can hold several roots, brentq converges to any of them, and a scan
        must stop at the first: SA ran past the end of a forced acceleration at the
        bottom of a V of the MVC, to another one 14 mm on in the same 15 mm step
        (terrain_s14_058: the DB from that critical point met the MVC before the
        forward profile, and the search found it again: a cycle). The step is
        sub-sampled at ``sample_step``: the first sub-sample that fails and the one
        before it (the step's last sub-sample and ``x`` where none fails). The scan
        runs brentq on the whole step as before and again on this bracket only if
        its root lies outside it, so a step whose root brentq finds first keeps its
        float.
        """
        n_sub = int(math.ceil(abs(x - x_left) / self.ctx.sample_step))
        z_ok = x_left
        for r in range(1, n_sub):
            z = x_left + (x - x_left) * r / n_sub
            m_z = margin_fn(z)
            if m_z.min() <= 0:
                return z_ok, z, m_z
            z_ok = z
        return z_ok, x, m

    def _compiled_scan(self, spec, xs, sigma, skip_start, span):
        """``(samples, x_stop, failed margin or None)`` of an FF / SA scan by
        :func:`automaton.kernels.scan_mvc_2d`, or ``None`` where it leaves the scan
        to the Python path (equality rows neither trivial nor one line, or a NaN
        slice, on the way)."""
        mode, j = spec
        ctx = self.ctx
        probe = float(xs[0]) + sigma * min(1e-9 * max(1.0, ctx.L), 0.5 * span)
        status, x_stop, failed, sx, sb, sd, sk, sa, sl = kernels.scan_mvc_2d(
            ctx.kernel_data, mode, np.ascontiguousarray(xs, dtype=float), bool(skip_start),
            probe, ctx.st_arrays[j], ctx.masks[j], float(ctx.bps[j]), float(ctx.bps[j + 1]),
            ctx.scan_rules, ctx.sample_step)
        if status:
            return None
        names = ctx.names
        samples = []
        for x, beta, d_beta, kind, a, b in zip(sx.tolist(), sb.tolist(), sd.tolist(),
                                                 sk.tolist(), sa.tolist(), sl.tolist(),
                                                 strict=True):
            if kind == kernels.LABEL_ONE:
                label = names[a]
            elif kind == kernels.LABEL_PAIR:
                label = CHATTER_SEPARATOR.join(sorted({names[a], names[b]}))
            else:
                label = ""
            samples.append((x, beta, d_beta, label))
        return samples, float(x_stop), (None if failed < 0 else int(failed))

    def _fill(self, piece, samples, sigma, holders=None, curve=None, steps=None):
        """Add the scan's samples to ``piece``, with the label of each interval.

        ``curve(x) -> (beta, d beta / dxi)``, if given, densifies intervals longer
        than ``sample_step`` with points on the exact curve: the profile between
        samples is read as constant ``u`` (the chord), which on a curved sliding
        or MVC piece is off the curve by ``h^2 |beta''| / 8``; at the scan step
        that could leave the convex hull of the stances holding the curve
        (regression 1142: a 1.4 N dynamics residual), at ``sample_step`` it is
        16 times smaller.
        """
        if steps is not None:
            steps.extend((smp[0], smp[3]) for smp in samples)
        dense = self._densify(samples, sigma, curve) if curve is not None else None
        out_x: list[float] = []
        out_b: list[float] = []
        out_d: list[float] = []
        out_l: list[str] = []
        joined_of: dict[tuple[str, str], str] = {}  # labels that need no holders
        for i, (x, beta, d_beta, label) in enumerate(samples):
            # The interval ending at sample i carries the stances of both its ends
            # (the holding stance or chatter pair can change inside a scan step).
            prev = samples[i - 1][3] if i > 0 else label
            joined = joined_of.get((prev, label))
            if joined is None:
                both = prev.split(CHATTER_SEPARATOR) + label.split(CHATTER_SEPARATOR)
                names = {n for n in both if n}
                if holders is not None and len(names) == 2 and len(both) == 2:
                    # Two single stances, the preferred one changing inside the step:
                    # when one of them holds the curve at both ends, the interval is
                    # that stance alone (a plain switch at a sample), not chatter.
                    if prev in holders(x):
                        names = {prev}
                    elif label in holders(samples[i - 1][0]):
                        names = {label}
                    joined = CHATTER_SEPARATOR.join(sorted(names))
                else:
                    joined = joined_of[prev, label] = CHATTER_SEPARATOR.join(sorted(names))
            if dense is not None and i > 0:
                zs, cs, dcs = dense[i - 1]
                out_x.extend(zs)
                out_b.extend(cs)  # clipped at 0 by _densify
                out_d.extend(dcs)
                out_l.extend([joined] * len(zs))
            elif curve is not None and i > 0:
                xa, beta_a, d_a = samples[i - 1][:3]
                n = int(math.ceil(abs(x - xa) / self.ctx.sample_step))
                pts = [(xa, beta_a, sigma * d_a)]
                for m in range(1, n):
                    z = xa + (x - xa) * m / n
                    pts.append((z, *curve(z)))
                pts.append((x, beta, sigma * d_beta))
                for z, c, dc in self._refine_curve(pts, curve)[1:-1]:
                    out_x.append(z)
                    out_b.append(max(c, 0.0))
                    out_d.append(dc)
                    out_l.append(joined)
            # d_beta is in the travel direction; store d/dxi.
            out_x.append(x)
            out_b.append(max(beta, 0.0))
            out_d.append(sigma * d_beta)
            out_l.append(joined)
        piece.add_all(out_x, out_b, out_d, out_l)

    def _densify(self, samples, sigma, curve: Curve):
        """:meth:`_fill`'s points ``(xs, betas, slopes)`` on the curve inside every sample
        interval at once by :func:`automaton.kernels.curve_fill_2d` (the per-interval
        loop and :meth:`_refine_curve`, compiled: the same points), or ``None`` without
        kernels or where the kernel leaves a point to the Python path. The betas are
        clipped at 0, as the profile stores them."""
        data = self.ctx.kernel_data
        if data is None or len(samples) < 2:
            return None
        xs = np.array([smp[0] for smp in samples])
        cs = np.array([smp[1] for smp in samples])
        ds = sigma * np.array([smp[2] for smp in samples])
        j = curve.j
        status, z, c, dc, counts = kernels.curve_fill_2d(
            data, _CURVE_KINDS[curve.kind], curve.k, self.ctx.st_arrays[j],
            float(self.ctx.bps[j]), float(self.ctx.bps[j + 1]), xs[:-1], cs[:-1], ds[:-1],
            xs[1:], cs[1:], ds[1:], self.ctx.sample_step, 1e-9 * max(1.0, self.ctx.L),
            self.ctx.kappa, self.ctx.u_tol, FD_STEP, B_TOL, TIE, KINK)
        if status:
            return None
        zl, cl, dl = z.tolist(), np.maximum(c, 0.0).tolist(), dc.tolist()
        out, at = [], 0
        for m in counts.tolist():
            out.append((zl[at:at + m], cl[at:at + m], dl[at:at + m]))
            at += m
        return out

    def _refine_curve(self, pts: list, curve) -> list:
        """Bisect the intervals of curve samples ``(x, beta, dbeta/dxi)`` whose chord
        misses the curve (the rule of :func:`automaton.integration.refine_chords`), up to 8 times: a
        kink of a sliding curve or of the MVC between two samples (a vertex of the
        polygon becoming the top) left a 0.5 N residual on its chord
        (random_s1_087)."""
        for _ in range(8):
            out, split = [pts[0]], False
            for (xa, ca, _), (xb, cb, db) in zip(pts[:-1], pts[1:], strict=True):
                h = xb - xa
                if abs(h) > 1e-9 * max(1.0, self.ctx.L):
                    zm = 0.5 * (xa + xb)
                    cm, dm = curve(zm)
                    miss = self.ctx.chord_miss((cb - ca) / h, dm, 0.5 * (ca + cb), cm)
                    if math.isfinite(cm) and miss > self.ctx.u_tol:
                        out.append((zm, cm, dm))
                        split = True
                out.append((xb, cb, db))
            pts = out
            if not split:
                break
        return sorted(pts) if pts[0][0] <= pts[-1][0] else sorted(pts, reverse=True)

    def slide_margins(self, xi, j, sigma, kind, k):
        """Margins (> 0 keeps sliding) and the chatter label on stance ``k``'s curve."""
        beta = self.ctx.curve(kind, k, xi, j)
        if not np.isfinite(beta):
            return np.array([-1.0, -1.0]), beta, 0.0, "", -1, -1
        d_beta = sigma * self.ctx.slope(kind, k, xi, j, sigma)
        b_in = self.ctx.below(beta) if kind == "max" else self.ctx.above(beta)
        b_out = self.ctx.above(beta) if kind == "max" else self.ctx.below(beta)
        lo_i, hi_i = self.ctx.slices(xi, b_in, j)
        lo_o, hi_o = self.ctx.slices(xi, b_out, j)
        p_in = self.ctx.push(lo_i, hi_i, sigma)
        # The inner side also one DEEP step further in: a polygon whose top (bottom)
        # edge is nearly flat reaches its full slice only ~1e-7 b inside the curve,
        # and the tip probed at SIDE reads as not pushing into it (random_s1_087:
        # a false exit from the sliding mode, then 13 N outside the polygon). A
        # profile that close to the curve is on it for the check (m |x''| 1e-6 b N).
        b_deep = beta - DEEP * max(1.0, beta) if kind == "max" else beta + DEEP * max(1.0, beta)
        lo_d, hi_d = self.ctx.slices(xi, b_deep, j)
        p_in = np.fmax(p_in, self.ctx.push(lo_d, hi_d, sigma))
        p_out = self.ctx.push(lo_o, hi_o, sigma).copy()
        # Outside its own curve stance k is not admissible (an LP backend's
        # tolerance can still report a slice there), as in Extremal._leave.
        p_out[k] = -np.inf
        self.ctx.drop_on_curve(p_out, xi, beta, kind)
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
        label = (CHATTER_SEPARATOR.join(sorted({self.ctx.names[ji], self.ctx.names[jo]}))
                 if jo >= 0 else self.ctx.names[ji])
        return margins, beta, d_beta, label, ji, jo

    def dip(self, piece: Piece, sigma: int, margin_fn, sample_fn, steps: list, many=None):
        """A scanned piece cut where its margins dip below zero between scan points.

        The scan reads the margins at its grid (``scan_step``) only, so a dip
        narrower than a step goes unseen, and the plan rides a curve it cannot
        follow through it (terrain_s11_089: the inner margin of a slide along a
        ``b_max`` negative for 0.8 mm past a kink of it, inside a 7.7 mm step, and
        a 0.58 N residual; terrain_s12_034: FF on the speed cap where for 7.4 mm no
        stance reaches ``u >= 0``, inside a 10 mm step, and 0.24 N). Both dips lie
        where something changes inside a step: a kink of the curve, which the fill
        refines (intervals under half a ``sample_step``), or the stances holding
        the curve, whose labels differ at the step's two ends (``steps``: the
        scan's samples ``(x, label)``). The margins are read again at the piece's
        samples there (``sample_step`` apart at most, the resolution of
        :meth:`Plan.check`), in travel order, the last one excepted (the scan's
        own stop); at the first that fails, its root is located from the sample
        before it (the scan's rule, :meth:`_first_root`) and the piece ends there. ``many(xs)``, if
        given, returns the smallest margin at many points at once (FF's compiled
        batch; NaN where a point is to be read one at a time). Returns ``(piece,
        root, index of the failing margin)`` or ``None`` (no dip).
        """
        xs = list(piece.xi)
        if len(xs) < 3:
            return None
        x = np.array(xs)
        h = np.abs(np.diff(x))
        fine = 0.5 * self.ctx.sample_step
        near = np.zeros(len(xs), bool)  # next to a refined interval
        near[1:-1] = (h[:-1] < fine) | (h[1:] < fine)
        for (a, la), (c, lc) in zip(steps[:-1], steps[1:], strict=True):
            if la != lc:  # the holding stances change inside this step
                near |= (x > min(a, c)) & (x < max(a, c))
        near[0] = near[-1] = False
        suspect = np.flatnonzero(near).tolist()
        if not suspect:
            return None
        low = many(np.array([xs[i] for i in suspect])) if many is not None else None
        # read one at a time: every suspect, or those where the batch fails or abstains
        todo = suspect if low is None else [suspect[q] for q in np.flatnonzero(~(low > 0))]
        for i in todo:
            m = margin_fn(xs[i])
            if m.min() > 0:
                continue
            x_prev = xs[i - 1]
            if margin_fn(x_prev).min() <= 0:
                return None  # the scan's start decided on its own (a tangency)
            root, failed = self._first_root(margin_fn, x_prev, xs[i], m, sigma)
            cut = Piece(piece.state)
            _, beta, d_beta, _ = sample_fn(root)[:4]
            labels = list(piece.labels)  # one per interval; add_all takes one per point
            cut.add_all(xs[:i], list(piece.b)[:i], list(piece.db)[:i], [""] + labels[:i - 1])
            cut.add(root, max(beta, 0.0), sigma * d_beta, labels[i - 1])
            return cut, float(root), failed
        return None

    def slide(self, x0: float, j: int, sigma: int, mode: SlideMode, state: State, ref):
        """Sliding mode along stance ``k``'s ``b_max`` / ``b_min`` curve (chatter in AF / DB)."""
        kind, k = mode.kind, mode.k
        x_end = self.ctx.window_end(j, sigma)

        # The scan asks for the margins and the sample at the same abscissae.
        slm = memo(lambda x: self.slide_margins(x, j, sigma, kind, k))

        def margin_fn(x):
            m = slm(x)[0]
            extra = []
            beta = self.ctx.curve(kind, k, x, j)
            extra.append(self.ctx.cap - beta)
            if ref is not None:
                f_ref, r_lo, r_hi = ref[:3]
                if r_lo <= x <= r_hi:
                    extra.append(float(f_ref(x)) - beta)
            return np.concatenate([m, extra])

        piece = Piece(state)
        steps: list = []
        x_stop, idx = self.scan(x0, x_end, sigma, margin_fn, piece, slm,
                                curve=Curve(self.ctx, kind, k, j), steps=steps)
        dip = self.dip(piece, sigma, margin_fn, slm, steps)
        if dip is not None:
            piece, x_stop, idx = dip
        b_stop = self.ctx.curve(kind, k, x_stop, j)
        if idx is None:
            return piece, x_stop, b_stop, Outcome.WINDOW, None
        if idx >= 3:
            return piece, x_stop, b_stop, Outcome.INTERSECTION, None
        if idx == 2:
            return piece, x_stop, b_stop, Outcome.MVC, None
        ended = self.ctx.vanished(x_stop, b_stop, j, sigma, k) if math.isfinite(b_stop) else None
        if ended is not None:
            return (piece, x_stop, b_stop) + ended
        m, beta, d_beta, label, ji, jo = self.slide_margins(x_stop, j, sigma, kind, k)
        if idx == 0:  # the inner side no longer pushes into the curve: leave inward
            # (tangent to the curve at x_stop: its own event is inward past it)
            keep = (KEEP_TOP if kind == "max" else KEEP_BOT) if ji == k else ()
            return piece, x_stop, b_stop, Outcome.MODE, StanceMode(ji, keep)
        if jo < 0:
            if kind == "max":
                return piece, x_stop, b_stop, Outcome.MVC, None
            return piece, x_stop, b_stop, Outcome.FAIL, "zero or min speed"
        return piece, x_stop, b_stop, Outcome.MODE, StanceMode(jo, left=Left(k, kind))

