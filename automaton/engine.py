"""Per-``xi`` slice data of every stance polygon, for the automaton's inner loop.

The automaton asks, at one arc length ``xi`` at a time, for every stance of
the current validity window:

* ``b_min,S(xi)``, ``b_max,S(xi)`` (paper eq. (7)),
* ``u_min,S(xi, b)``, ``u_max,S(xi, b)`` (eq. (6) restricted to one stance),
  both exactly (empty interval ``(+inf, -inf)`` outside the polygon) and as a
  *continuous extension* beyond ``[b_min,S, b_max,S]`` (the envelope lines of
  the polygon's half-planes, ignoring the rows that only bound ``b``) so an
  ODE right-hand side stays finite while a Runge-Kutta stage overshoots an
  event by rounding.

:class:`CompiledFacesEngine` is the engine of the exact ``faces`` backend, planar
and 3-D: the compiled kernels of :mod:`automaton.kernels`, which answer the line
form of a point foot too (below). :class:`FacesEngine` is its numpy reference
(the tests' oracle, and the compiled engine's answer at the points the kernels
hand back): one wrench-map evaluation per ``xi`` for all stances at once, the
stacked half-planes ``G (u, b) <= g`` of every stance sliced with a handful of
numpy operations. Stances whose wrench set is lower-dimensional with a
non-trivial equality at that ``xi`` (one point foot, e.g. the LIPM) use the line
form ``m_u u + m_b b = r`` when it has one equality row and fall back to the
backend's own queries otherwise. :class:`OracleEngine` answers through any
backend's :class:`~formulations.oracle.StanceOracle` (``lp-cold``,
``lp-warm``, ...) with one query per stance.

Both cache the per-``xi`` data (root finding revisits the same abscissae).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from formulations.model import ScalarWrenchMap
from formulations.oracle import EMPTY_HI, EMPTY_LO, Oracle
from formulations.oracle.faces import _interval_on_line

from . import kernels
from .compiled import plain_dot

# Relative feasibility tolerance (same order as the faces backend's).
_TOL = 1e-9
_CACHE_SIZE = 4096
# Up to this many rows per stance the b-range enumerates vertices over row pairs.
_PAIR_ROWS = 24


class _Cache:
    def __init__(self) -> None:
        self.data: dict[float, object] = {}

    def get(self, key: float):
        return self.data.get(key)

    def put(self, key: float, value) -> None:
        if len(self.data) >= _CACHE_SIZE:
            self.data.clear()
        self.data[key] = value


class Engine:
    """Interface: slice queries for all stances at one ``xi`` (arrays over stances)."""

    def __init__(self, oracle: Oracle):
        self.oracle = oracle
        self.scenario = oracle.scenario
        self.n = len(oracle)
        self.evaluations = 0
        # The model's validity rule (formulations.model.validity_slack): closed
        # intervals with a 1e-9 max(1, L) slack, so a stage or event abscissa that
        # rounds past a window end keeps the window's stances (the LP engine without
        # it reported a stance empty at its own validity end, and AF read that as
        # crossing its b_max: random_s0_243).
        self.valid_iv = [self.scenario.validity_windows(st) for st in self.scenario.stances]

    def valid_at(self, xi: float) -> list[int]:
        """Stances valid at ``xi`` by the engines' rule (see ``valid_iv``)."""
        return [k for k, ivs in enumerate(self.valid_iv)
                if any(lo <= xi <= hi for lo, hi in ivs)]

    def b_ranges(self, xi: float) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def u_ranges(self, xi: float, b: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact ``(lo, hi)`` per stance; empty outside the polygon."""
        raise NotImplementedError

    def u_extended(self, xi: float, b: float) -> tuple[np.ndarray, np.ndarray]:
        """Continuous extension of ``(u_min,S, u_max,S)`` in ``b`` (finite near the polygon)."""
        raise NotImplementedError

    def u_extended_one(self, xi: float, b: float, k: int) -> tuple[float, float]:
        """Stance ``k``'s entry of :meth:`u_extended` (engines may answer it faster)."""
        lo, hi = self.u_extended(xi, b)
        return float(lo[k]), float(hi[k])


class OracleEngine(Engine):
    """Any backend, one query per stance (the LP baselines)."""

    def __init__(self, oracle: Oracle):
        super().__init__(oracle)
        self._b = _Cache()
        self._b_one = _Cache()  # (xi, stance) -> its b range
        # (xi, b, stance) -> its exact slice. A warm-started LP answers one query
        # with values that differ at its tolerance between solves (the basis it
        # starts from), and the automaton asks the same point more than once (an
        # event's root, then the mode choice and the next run's start there): two
        # answers made them disagree and repeat a mode at one point
        # (terrain_s0_149, 073 on lp-warm). One answer per point.
        self._u_one = _Cache()

    def b_ranges(self, xi):
        hit = self._b.get(xi)
        if hit is None:
            self.evaluations += 1
            lo = np.full(self.n, EMPTY_LO)
            hi = np.full(self.n, EMPTY_HI)
            # Only stances valid at xi (the engines' rule, valid_iv): fewer LPs,
            # and no LP on geometry where a stance is meaningless.
            for k in self._valid(xi):
                lo[k], hi[k] = self._b_range_of(xi, int(k))
            hit = (lo, hi)
            self._b.put(xi, hit)
        return hit

    def _b_range_of(self, xi: float, k: int) -> tuple[float, float]:
        hit = self._b_one.get((xi, k))
        if hit is None:
            a, c = self.oracle.stances[k].b_range(np.array([xi]))
            hit = (float(a[0]), float(c[0]))
            self._b_one.put((xi, k), hit)
        return hit

    def u_extended_one(self, xi, b, k):
        """Stance ``k`` alone (the ODE's right-hand side): its b range and one
        u slice, not every valid stance's LPs."""
        self.evaluations += 1
        if not any(lo <= xi <= hi for lo, hi in self.valid_iv[k]):
            return EMPTY_LO, EMPTY_HI
        return self._u_clamped(xi, b, k)

    def _u_clamped(self, xi: float, b: float, k: int) -> tuple[float, float]:
        """Stance ``k``'s slice at ``b`` clamped into its own b range: continuous in
        ``b``, and exact inside the polygon."""
        blo, bhi = self._b_range_of(xi, k)
        if not blo <= bhi:
            return EMPTY_LO, EMPTY_HI
        return self._slice_of(xi, min(max(b, blo), bhi), k)

    def _slice_of(self, xi: float, b: float, k: int) -> tuple[float, float]:
        """Stance ``k``'s exact slice at ``(xi, b)``, one LP answer per point (cached)."""
        key = (xi, b, k)
        hit = self._u_one.get(key)
        if hit is None:
            a, c = self.oracle.stances[k].u_range(np.array([xi]), np.array([b]))
            hit = (float(a[0]), float(c[0]))
            self._u_one.put(key, hit)
        return hit

    def u_ranges(self, xi, b):
        """Exact slices of the stances whose own b range holds ``b``: an LP's
        feasibility tolerance also answers a slice up to ~1e-6 b beyond a polygon's
        tip, where its ``b_ranges`` (and the faces engines) read it empty. A mode
        taken there integrated outside the polygon and its best-stance event never
        fired again (terrain_s19_043 on lp-warm: a 9 N residual)."""
        self.evaluations += 1
        lo = np.full(self.n, EMPTY_LO)
        hi = np.full(self.n, EMPTY_HI)
        for k in self._valid(xi):
            blo, bhi = self._b_range_of(xi, int(k))
            if blo <= b <= bhi:
                lo[k], hi[k] = self._slice_of(xi, b, int(k))
        return lo, hi

    def _valid(self, xi: float) -> list[int]:
        return self.valid_at(xi)

    def u_extended(self, xi, b):
        self.b_ranges(xi)  # all valid stances' b ranges at once (cached per xi)
        lo = np.full(self.n, EMPTY_LO)
        hi = np.full(self.n, EMPTY_HI)
        self.evaluations += 1
        for k in self._valid(xi):
            lo[k], hi[k] = self._u_clamped(xi, b, int(k))
        return lo, hi


class FacesEngine(Engine):
    """The ``faces`` backend in numpy (stacked half-planes of all stances): the compiled
    engine's reference and fallback."""

    def __init__(self, oracle: Oracle):
        super().__init__(oracle)
        self._scalars()
        self._stack()

    def _scalars(self) -> None:
        """What every faces engine needs: stance scales, the wrench map, ``u_box``."""
        sc = self.scenario
        self.scale = np.array([so.faces.scale for so in self.oracle.stances])
        self.wmap = ScalarWrenchMap(sc)
        self.a_eps = 1e-12 * sc.mass * (1.0 + float(np.abs(sc.path.points).max()))
        self.u_box = float(sc.u_bound())

    def _stack(self) -> None:
        """The numpy path's data: every stance's faces padded to ``kmax`` rows."""
        faces = [so.faces for so in self.oracle.stances]
        sc = self.scenario
        # Box rows appended to every stance, as the faces backend does.
        box_H = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
        box_g = np.array([self.u_box, self.u_box, sc.b_cap, 0.0])
        self.kmax = max(f.H.shape[0] for f in faces) + 4 if faces else 4
        w = faces[0].H.shape[1] if faces and faces[0].H.size else (3 if sc.dim == 2 else 6)
        n, K = self.n, self.kmax
        # Padded per-stance face data: padding rows 0 . z <= 1 (always true).
        self.H = np.zeros((n, K - 4, w))
        self.h = np.ones((n, K - 4))
        self.pad = np.ones((n, K - 4), bool)
        self.E: list[np.ndarray] = []
        self.e: list[np.ndarray] = []
        for k, f in enumerate(faces):
            m = f.H.shape[0]
            if m:
                self.H[k, :m] = f.H
                self.h[k, :m] = f.h
                self.pad[k, :m] = False
            self.E.append(f.E)
            self.e.append(f.e)
        self.box_H = box_H
        self.box_g = box_g
        self.has_eq = np.array([f.E.shape[0] > 0 for f in faces], bool)
        self._data = _Cache()
        self._bdata = _Cache()
        self.G_buf = np.zeros((n, K, 2))
        self.g_buf = np.ones((n, K))
        self.G_buf[:, -4:] = box_H
        self.g_buf[:, -4:] = box_g
        self.any_pad = bool(self.pad.any())
        self.eq_idx = [k for k in range(n) if self.has_eq[k]]
        self.kind0 = np.zeros(n, int)
        self.pair_i, self.pair_j = np.triu_indices(K, 1)
        self.H_c = [np.ascontiguousarray(f.H) for f in faces]
        self.h_c = [np.asarray(f.h, float) for f in faces]
        self._one = _Cache()

    # ------------------------------------------------------------------
    def _xi_data(self, xi: float):
        hit = self._data.get(xi)
        if hit is not None:
            return hit
        self.evaluations += 1
        A, c = self.wmap(xi)  # (w, 2), (w,)
        G = self.G_buf.copy()
        g = self.g_buf.copy()
        HA = self.H @ A
        G[:, :-4] = HA
        g[:, :-4] = self.h - self.H @ c
        if self.any_pad:
            G[:, :-4][self.pad] = 0.0
            g[:, :-4][self.pad] = 1.0
        # Equalities M z = r per stance: kind 0 = none/trivial, 1 = line, 2 = other,
        # 3 = infeasible.
        kind = self.kind0.copy()
        line = {}
        for k in self.eq_idx:
            M = self.E[k] @ A
            r = self.e[k] - self.E[k] @ c
            tol = _TOL * self.scale[k]
            if np.all(np.abs(M) <= tol):
                kind[k] = 0 if np.all(np.abs(r) <= tol) else 3
            elif M.shape[0] == 1 and abs(M[0, 0]) > tol:
                kind[k] = 1
                line[k] = (float(M[0, 0]), float(M[0, 1]), float(r[0]))
            else:
                kind[k] = 2
        a = G[:, :, 0]
        # Rows of H are unit normals, so |G| ~ m (1 + |x|): an absolute threshold on
        # the u coefficient relative to that scale separates u-bounding rows.
        pos = a > self.a_eps
        neg = a < -self.a_eps
        inv_a = np.divide(1.0, a, out=np.zeros_like(a), where=pos | neg)
        # Envelope lines u = c - s b of the rows bounding u above (up) and below (lw).
        ga, gba = g * inv_a, G[:, :, 1] * inv_a
        up_c = np.where(pos, ga, np.inf)
        lw_c = np.where(neg, ga, -np.inf)
        special = [k for k in range(self.n) if kind[k] != 0]
        hit = (G, g, pos, neg, inv_a, kind, line, special, up_c, lw_c, gba)
        self._data.put(xi, hit)
        return hit

    def _b_data(self, xi: float):
        """Exact ``(b_min,S, b_max,S)`` of every stance (computed on demand, cached).

        Full-dimensional case: the extreme ``b`` of a bounded polygon is attained
        at a vertex, and every vertex is the intersection of two rows that
        satisfies all rows; all pairs are enumerated at once (rows <= ~20).
        """
        hit = self._bdata.get(xi)
        if hit is not None:
            return hit
        G, g, pos, neg, inv_a, kind, line, special = self._xi_data(xi)[:8]
        # Only the stances valid at xi (closed intervals, 1e-9 L slack, as
        # CompiledFacesEngine and OracleEngine do; the planner only uses the current
        # window's stances): the others are reported empty.
        valid = [k for k in range(self.n) if any(lo <= xi <= hi for lo, hi in self.valid_iv[k])]
        if len(valid) < self.n:
            blo, bhi = np.full(self.n, EMPTY_LO), np.full(self.n, EMPTY_HI)
            if valid:
                rows = (G[valid], g[valid], pos[valid], neg[valid], inv_a[valid])
                blo[valid], bhi[valid] = (self._b_width(*rows) if self.kmax <= _PAIR_ROWS
                                          else self._b_newton(*rows))
            special = [k for k in special if k in valid]
        elif self.kmax <= _PAIR_ROWS:
            blo, bhi = self._b_width(G, g, pos, neg, inv_a)
        else:
            blo, bhi = self._b_newton(G, g, pos, neg, inv_a)
        for k in special:
            if kind[k] == 1:
                mu, mb, r = line[k]
                # z = (r/mu, 0) + t (-mb/mu, 1): t is b itself.
                z0 = np.array([[r / mu, 0.0]])
                d = np.array([[-mb / mu, 1.0]])
                t_lo, t_hi = _interval_on_line(G[k][None], g[k][None], z0, d)
                blo[k], bhi[k] = (t_lo[0], t_hi[0]) if t_lo[0] <= t_hi[0] else (EMPTY_LO, EMPTY_HI)
            elif kind[k] == 2:
                a2, c2 = self.oracle.stances[k].b_range(np.array([xi]))
                blo[k], bhi[k] = a2[0], c2[0]
            else:
                blo[k], bhi[k] = EMPTY_LO, EMPTY_HI
        blo = np.maximum(blo, 0.0)
        empty = blo > bhi
        blo[empty], bhi[empty] = EMPTY_LO, EMPTY_HI
        hit = (blo, bhi)
        self._bdata.put(xi, hit)
        return hit

    def b_ranges(self, xi):
        return self._b_data(xi)

    def _b_width(self, G, g, pos, neg, inv_a):
        """Exact b-range from the pairwise widths (few rows).

        The slice at ``b`` is non-empty iff every pair (row j bounding u above,
        row k below) has width ``alpha_jk + beta_jk b >= 0`` and the rows with
        zero ``u`` coefficient hold: intersect those half-lines in ``b``.
        """
        gb = G[:, :, 1]
        up_c = np.where(pos, g * inv_a, np.nan)
        up_s = np.where(pos, -gb * inv_a, np.nan)
        lw_c = np.where(neg, g * inv_a, np.nan)
        lw_s = np.where(neg, -gb * inv_a, np.nan)
        alpha = up_c[:, :, None] - lw_c[:, None, :]
        beta = up_s[:, :, None] - lw_s[:, None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            root = -alpha / beta
            scale = np.maximum(1.0, np.abs(alpha))
            flat = np.abs(beta) <= 1e-15 * scale
            hi = np.where(~flat & (beta < 0), root, np.inf).min(axis=(1, 2))
            lo = np.where(~flat & (beta > 0), root, -np.inf).max(axis=(1, 2))
            bad = np.any(flat & (alpha < -_TOL * scale), axis=(1, 2))
            zero = ~(pos | neg)
            direct = g / gb
            hi = np.minimum(hi, np.where(zero & (gb > 0), direct, np.inf).min(axis=1))
            lo = np.maximum(lo, np.where(zero & (gb < 0), direct, -np.inf).max(axis=1))
            bad |= np.any(zero & (gb == 0) & (g < -_TOL * np.maximum(1.0, np.abs(g))), axis=1)
        bad |= lo > hi + _TOL * np.maximum(1.0, np.abs(np.where(np.isfinite(hi), hi, 0.0)))
        hi = np.maximum(hi, lo)
        return np.where(bad, EMPTY_LO, lo), np.where(bad, EMPTY_HI, hi)

    def _b_pairs(self, G, g):
        """Vertex enumeration over all row pairs (few rows)."""
        i, j = self.pair_i, self.pair_j
        Gi, Gj = G[:, i], G[:, j]  # (n, P, 2)
        gi, gj = g[:, i], g[:, j]
        det = Gi[..., 0] * Gj[..., 1] - Gi[..., 1] * Gj[..., 0]
        scale = np.abs(Gi).max(axis=2) * np.abs(Gj).max(axis=2)
        ok = np.abs(det) > 1e-12 * scale
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        zu = (gi * Gj[..., 1] - gj * Gi[..., 1]) * inv
        zb = (Gi[..., 0] * gj - Gj[..., 0] * gi) * inv
        resid = (G[:, None, :, 0] * zu[:, :, None] + G[:, None, :, 1] * zb[:, :, None]
                 - g[:, None, :])
        tol = _TOL * np.maximum(1.0, np.abs(g))[:, None, :]
        feas = ok & np.all(resid <= tol, axis=2)
        return np.where(feas, zb, np.inf).min(axis=1), np.where(feas, zb, -np.inf).max(axis=1)

    def _b_newton(self, G, g, pos, neg, inv_a):
        """Largest / smallest root of the concave width ``w(b) = u_max(b) - u_min(b)``.

        ``w`` is concave and piecewise linear in ``b``, so Newton's method
        started outside the root (at the b-bounds of the rows with zero
        ``u`` coefficient) lands on a new linear piece at every step and
        stops after finitely many steps; vectorised over stances, O(rows)
        per step (used when the pair enumeration would be large, e.g. 3-D).
        """
        gb = G[:, :, 1]
        zero = ~(pos | neg)
        with np.errstate(divide="ignore", invalid="ignore"):
            direct = g / gb
        top = np.where(zero & (gb > 0), direct, np.inf).min(axis=1)
        bottom = np.maximum(np.where(zero & (gb < 0), direct, -np.inf).max(axis=1), 0.0)
        slope_rows = -gb * inv_a  # d bound / d b per row
        out = []
        for start, sign in ((top, -1.0), (bottom, 1.0)):
            b = start.copy()
            done = np.zeros(len(b), bool)
            empty = ~np.isfinite(b)
            for _ in range(4 * self.kmax):
                bound = (g - gb * b[:, None]) * inv_a
                bh = np.where(pos, bound, np.inf)
                bl = np.where(neg, bound, -np.inf)
                ih, il = bh.argmin(axis=1), bl.argmax(axis=1)
                r = np.arange(len(b))
                w = bh[r, ih] - bl[r, il]
                dw = slope_rows[r, ih] - slope_rows[r, il]
                tol = _TOL * np.maximum(1.0, np.abs(bh[r, ih]))
                done |= w >= -tol
                # Moving inward must increase w; otherwise the polygon is empty.
                bad = ~done & (sign * dw <= 0)
                empty |= bad
                done |= bad
                if done.all():
                    break
                with np.errstate(divide="ignore", invalid="ignore"):
                    b = np.where(done, b, b - w / dw)
            out.append(np.where(empty, np.nan, b))
        bhi, blo = out
        bad = np.isnan(bhi) | np.isnan(blo) | (blo > bhi)
        return np.where(bad, EMPTY_LO, blo), np.where(bad, EMPTY_HI, bhi)

    def _slices(self, xi, b):
        G, g, pos, neg, inv_a, kind, line, special, up_c, lw_c, gba = self._xi_data(xi)
        shift = gba * b
        hi = (up_c - shift).min(axis=1)
        lo = (lw_c - shift).max(axis=1)
        if not special:
            return lo, hi
        for k in special:
            if kind[k] == 1:
                mu, mb, r = line[k]
                lo[k] = hi[k] = (r - mb * b) / mu
            elif kind[k] == 2:
                blo, bhi = self._b_data(xi)
                bb = min(max(b, blo[k]), bhi[k]) if blo[k] <= bhi[k] else b
                a2, c2 = self.oracle.stances[k].u_range(np.array([xi]), np.array([bb]))
                lo[k], hi[k] = a2[0], c2[0]
            else:
                lo[k], hi[k] = EMPTY_LO, EMPTY_HI
        return lo, hi

    def u_ranges(self, xi, b):
        lo, hi = self._slices(xi, b)
        blo, bhi = self._b_data(xi)
        tol = _TOL * np.maximum(1.0, np.abs(b))
        inside = (b >= blo - tol) & (b <= bhi + tol)
        lo = np.where(inside, lo, EMPTY_LO)
        hi = np.where(inside, np.maximum(hi, lo), EMPTY_HI)
        return lo, hi

    def u_extended(self, xi, b):
        # The envelope lines of the polygon's half-planes, continued beyond its
        # b-range; callers only use a stance near where its polygon exists.
        return self._slices(xi, b)

    # -- many abscissae at once (the scans along the MVC) -------------------------
    def _valid_many(self, xs: np.ndarray) -> np.ndarray:
        """``(N, n)``: stance ``k`` valid at ``xs[i]`` (the rule of the one-``xi`` paths)."""
        valid = np.zeros((len(xs), self.n), bool)
        for k, ivs in enumerate(self.valid_iv):
            for lo, hi in ivs:
                valid[:, k] |= (xs >= lo) & (xs <= hi)
        return valid

    @staticmethod
    def _scatter_b(valid: np.ndarray, lo: np.ndarray, hi: np.ndarray):
        """``(N, n)`` b ranges from those of the valid pairs: clipped at ``b >= 0``,
        empty (``(+inf, -inf)``) where inverted or not valid."""
        lo = np.maximum(lo, 0.0)
        empty = lo > hi
        lo[empty], hi[empty] = EMPTY_LO, EMPTY_HI
        blo = np.full(valid.shape, EMPTY_LO)
        bhi = np.full(valid.shape, EMPTY_HI)
        blo[valid], bhi[valid] = lo, hi
        return blo, bhi

    def many_b_ranges(self, xs: np.ndarray):
        """:meth:`b_ranges` at every ``xi`` of ``xs``: ``(N, n)`` arrays and the rows.

        The rows of :meth:`_xi_data` for all ``xi`` at once (``wmap`` per ``xi``,
        stacked products) and :meth:`_b_newton` / :meth:`_b_width` on every
        valid (``xi``, stance) pair together (each pair's iteration is
        independent of the others'). ``None`` when a stance has equality rows.
        """
        if self.eq_idx:
            return None
        N = len(xs)
        self.evaluations += N
        w = self.H.shape[2]
        A = np.empty((N, w, 2))
        c = np.empty((N, w))
        for i, x in enumerate(xs.tolist()):
            A[i], c[i] = self.wmap(x)
        G = np.repeat(self.G_buf[None], N, axis=0)
        g = np.repeat(self.g_buf[None], N, axis=0)
        G[:, :, :-4] = np.matmul(self.H[None], A[:, None])
        g[:, :, :-4] = self.h - np.matmul(self.H[None], c[:, None, :, None])[..., 0]
        if self.any_pad:
            G[:, :, :-4][:, self.pad] = 0.0
            g[:, :, :-4][:, self.pad] = 1.0
        a = G[..., 0]
        pos = a > self.a_eps
        neg = a < -self.a_eps
        inv_a = np.divide(1.0, a, out=np.zeros_like(a), where=pos | neg)
        valid = self._valid_many(xs)
        lo = hi = np.zeros(0)
        if valid.any():
            sel = (G[valid], g[valid], pos[valid], neg[valid], inv_a[valid])
            lo, hi = self._b_width(*sel) if self.kmax <= _PAIR_ROWS else self._b_newton(*sel)
        blo, bhi = self._scatter_b(valid, lo, hi)
        return blo, bhi, (a, G[..., 1], g, pos, neg, inv_a, valid)

    def many_u_ranges(self, rows, blo: np.ndarray, bhi: np.ndarray, b: np.ndarray):
        """:meth:`u_ranges` at ``(xi_i, b_i)`` from the rows of :meth:`many_b_ranges`."""
        a, gb, g, pos, neg, inv_a, valid = rows
        bb = b[:, None, None]
        line = g * inv_a - (gb * inv_a) * bb
        hi = np.where(pos, line, np.inf).min(axis=2)
        lo = np.where(neg, line, -np.inf).max(axis=2)
        tol = (_TOL * np.maximum(1.0, np.abs(b)))[:, None]
        inside = (b[:, None] >= blo - tol) & (b[:, None] <= bhi + tol) & valid
        return (np.where(inside, lo, EMPTY_LO), np.where(inside, np.maximum(hi, lo), EMPTY_HI))

    # -- one stance (the ODE right-hand side) -----------------------------------
    def _stance_data(self, xi: float, k: int):
        """Stance ``k``'s envelope lines at ``xi`` (its face rows only, one product).

        ``(up_c, up_s, lw_c, lw_s)``: the rows ``G = H_k [A | c]`` bounding ``u``
        above (``u <= c - s b``) and below, without the box rows (their lines are
        ``u <= u_box``, ``u >= -u_box``); ``None`` when stance ``k`` has equality
        rows (the per-``xi`` kinds of :meth:`_xi_data` decide those). Cached:
        RK45's last two stages share one abscissa.
        """
        if self.has_eq[k]:
            return None
        key = (xi, k)
        hit = self._one.get(key)
        if hit is None:
            self.evaluations += 1
            A, c = self.wmap(xi)
            P = self.H_c[k] @ np.column_stack((A, c))
            a, gb = P[:, 0], P[:, 1]
            g = self.h_c[k] - P[:, 2]
            pos = a > self.a_eps
            neg = a < -self.a_eps
            inv_a = np.divide(1.0, a, out=np.zeros_like(a), where=pos | neg)
            ga, gba = g * inv_a, gb * inv_a
            hit = (ga[pos], gba[pos], ga[neg], gba[neg])
            self._one.put(key, hit)
        return hit

    def _equality_line(self, xi: float, k: int) -> tuple[float, float, float] | None:
        """Stance ``k``'s equality row at ``xi`` as the line ``mu u + mb b = r`` its
        polygon lies on (kind 1 of :meth:`_xi_data`: the same products and tests, for
        this stance alone), or ``None`` for the other kinds (no equality rows, a
        trivial or infeasible one, several)."""
        if not self.has_eq[k]:
            return None
        hit = self._data.get(xi)
        if hit is not None:
            kind, line = hit[5], hit[6]
            return line[k] if kind[k] == 1 else None
        A, c = self.wmap(xi)
        M = self.E[k] @ A
        r = self.e[k] - self.E[k] @ c
        tol = _TOL * self.scale[k]
        if np.all(np.abs(M) <= tol) or not (M.shape[0] == 1 and abs(M[0, 0]) > tol):
            return None
        return float(M[0, 0]), float(M[0, 1]), float(r[0])

    def _on_line(self, xi: float, b: float, k: int) -> tuple[float, float] | None:
        """:meth:`u_extended`'s entry for a stance on its equality line at ``xi``
        (``u = (r - mb b) / mu``, as :meth:`_slices` sets it), else ``None``."""
        line = self._equality_line(xi, k)
        if line is None:
            return None
        mu, mb, r = line
        u = float((r - mb * b) / mu)
        return u, u

    def u_extended_one(self, xi, b, k):
        """Stance ``k``'s entry of :meth:`u_extended` from its own rows (new abscissae)."""
        hit = self._data.get(xi)
        one = self._stance_data(xi, k) if hit is None else None
        if one is None:
            on_line = self._on_line(xi, b, k)  # a point foot's polygon: one row, no stack
            if on_line is not None:
                return on_line
            lo, hi = self.u_extended(xi, b)
            return float(lo[k]), float(hi[k])
        up_c, up_s, lw_c, lw_s = one
        # The box rows' lines u <= u_box - 0 b and u >= -u_box - (-0) b, exactly.
        hi = (up_c - up_s * b).min() if up_c.size else math.inf
        lo = (lw_c - lw_s * b).max() if lw_c.size else -math.inf
        return max(float(lo), -self.u_box), min(float(hi), self.u_box)


@functools.cache
def equality_rounding(width: int, trials: int = 64) -> bool:
    """Whether numpy rounds the numpy path's one-row equality products ``E[k] @ A``
    (``1 x w`` by ``w x 2``, ``A`` laid out as :class:`ScalarWrenchMap` returns it) and
    ``E[k] @ c`` as a plain sequence of products and sums (``True``) or not.

    The compiled kernels form a point foot's line ``(m_u, m_b) = E A``,
    ``r = e - E c`` (:func:`automaton.kernels._equality_kind`) with this rounding, else
    with :func:`automaton.kernels._dot3`'s fused chain, so that the line and the slices
    on it are the numpy path's to the bit (an ulp in ``m_u`` would move an ODE's steps on
    that stance). One row makes these BLAS's matrix-vector products, not the
    matrix products of ``H @ A`` (a fused chain); measured a plain sequence on an
    AMD EPYC (OpenBLAS). Decided on seeded random probes in those shapes (``w`` = 3
    planar, 6 in 3-D); a BLAS that rounds them neither way gets the chain, and the
    line then agrees with the numpy path's to an ulp, not to the bit.
    """
    rng = np.random.default_rng(20261220)
    for _ in range(trials):
        E = rng.normal(size=(1, width))
        A = (rng.normal(size=(width, 2)) if width == 3
             else np.array(rng.normal(size=(2, width))).T)  # 3-D: the map's transposed rows
        c = rng.normal(size=width)
        got = [float((E @ A)[0, 0]), float((E @ A)[0, 1]), float((E @ c)[0])]
        for col, ref in zip((A[:, 0], A[:, 1], c), got, strict=True):
            if plain_dot(E[0], col) != ref:
                return False
    return True


class CompiledFacesEngine(FacesEngine):
    """The ``faces`` engine on compiled kernels (:mod:`automaton.kernels`), planar and 3-D.

    Same maths and the same tolerances as :class:`FacesEngine`, row for row: per
    ``xi`` the wrench map ``M = [A | c]`` of eq. (5) (the spline's pieces by
    Horner), then per row ``G = H A``, ``g = h - H c`` and its envelope line
    ``u <= c_r - s_r b`` (``a > eps``) or ``u >= c_r - s_r b`` (``a < -eps``)
    with ``c_r = g / a``, ``s_r = G_b / a``, or a pure ``b`` bound; the exact
    b-range is the pairwise-width rule of :meth:`FacesEngine._b_width` (all
    pairs of an upper and a lower line). Results agree with the numpy path to
    rounding, except that, like :class:`OracleEngine`, stances not valid at
    ``xi`` (closed intervals, 1e-9 L slack) are reported empty: the planner only
    uses the stances of the current window. :meth:`u_extended_one` forms one
    stance's rows only (the ODE right-hand side, evaluated at new abscissae).

    The scenario travels to the kernels as one tuple, :attr:`kernel_data`
    (numba freezes globals at compile time): the planner's compiled scans and
    arcs take it, the one-``xi`` Python queries below call the same kernels.

    Equality rows ``E w = e`` (a lower-dimensional wrench set) are sorted per ``xi``
    into the kinds of :meth:`FacesEngine._xi_data` by the same products and tests
    (:func:`automaton.kernels._equality_kind`). A point foot (the LIPM's, the terrain
    corpus's one-contact stances) is kind 1, one row ``m_u u + m_b b = r`` with
    ``m_u != 0``: its polygon is a segment of that line, which the kernels answer
    as the numpy path does -- the b-range is the interval of
    :func:`~formulations.oracle.faces._interval_on_line` along
    ``(u, b) = (r / m_u, 0) + b (-m_b / m_u, 1)`` through its face rows and the box
    (then ``b >= 0``), the slice at any ``b`` the point ``(r - m_b b) / m_u``
    (continued beyond the b-range, the ODE's extension) -- so the planner's scans
    and arcs on such stances stay compiled. ``E A`` and ``E c`` are rounded as the
    numpy path's one-row products (:func:`equality_rounding`), so lines and slices
    are its floats; the face rows' ``g = h - H c`` are the kernels' (a fused chain,
    where numpy's stacked ``H @ c`` may differ in the last bit), so b-range ends
    may differ from the numpy path's by an ulp. Only where a stance valid at ``xi``
    is kind 2 (several independent rows) do the numpy path and the oracle's own
    queries answer that ``xi``.

    Used for every ``faces`` oracle, planar and 3-D (in 3-D the wrench map is 6 x 3
    and the face rows have 6 columns, passed as (rows, 2, 3) so the kernels compile
    a 3-D case of their own); a wide stance's b-range costs the kernels O(rows) per
    point (:func:`automaton.kernels._range_walk`). Up to ``_PAIR_ROWS`` rows the numpy
    path enumerates pairs too, and the two agree bit for bit; above it the numpy path's b-range is
    Newton's iteration, which stops within ~1e-9 of the pairs' exact range (planar
    fuzz scenarios with 21-27-row stances: the same events, T within 4e-12
    relative). In 3-D there is no ballistic point (``x'`` and ``x''`` span a plane
    that need not contain ``g``).
    """

    def __init__(self, oracle: Oracle):
        # The numpy path's padded stacks are built on first use (_numpy): only a
        # point where a valid stance's equality rows are neither trivial nor one line
        # (kind 2 of _xi_data) goes there.
        Engine.__init__(self, oracle)
        self._scalars()
        self._stacked = False
        sc = self.scenario
        self.cap = float(sc.b_cap)
        self.eps = float(self.a_eps)
        # All stances' rows stacked, with each stance's offset and count; the
        # equality rows E w = e (lower-dimensional wrench sets) likewise.
        counts = [so.faces.H.shape[0] for so in oracle.stances]
        e_counts = [so.faces.E.shape[0] for so in oracle.stances]
        self.counts = counts
        self.h_off = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        # Face rows as the kernels take them: (rows, 3) planar, (rows, 2, 3) in 3-D
        # (force, moment coefficients; the array's ndim tells the kernels which).
        shape = (-1, 3) if sc.dim == 2 else (-1, 2, 3)
        self.E_all = np.vstack([so.faces.E.reshape(-1, 3 * (sc.dim - 1))
                                for so in oracle.stances]).reshape(shape)
        self.e_counts = e_counts
        self.e_off = np.concatenate([[0], np.cumsum(e_counts)[:-1]]).astype(np.int64)
        self.tols = [_TOL * float(v) for v in self.scale]
        self.k_H = np.ascontiguousarray(
            np.vstack([so.faces.H.reshape(-1, 3 * (sc.dim - 1)) for so in oracle.stances]),
            dtype=float).reshape(shape)
        self.h_arr = np.concatenate([so.faces.h for so in oracle.stances]).astype(float)
        self._py = _Cache()
        self._pyb = _Cache()
        wm = self.wmap
        self.k_path = (float(wm.L), wm.tx_breaks, wm.tx_coef_array, wm.c_breaks,
                       wm.c_coef_array,
                       float(sc.mass), float(sc.gravity[0]), float(sc.gravity[1]))
        self.g2 = float(sc.gravity[2]) if sc.dim == 3 else 0.0
        iv = [(lo, hi, k) for k, ivs in enumerate(self.valid_iv) for lo, hi in ivs]
        self.kernel_data = self.k_path + (
            self.k_H, self.h_arr, self.h_off, np.array(counts, np.int64),
            np.ascontiguousarray(self.E_all, dtype=float),
            np.concatenate([so.faces.e for so in oracle.stances]).astype(float),
            self.e_off, np.array(e_counts, np.int64), np.array(self.tols, float),
            np.array([v[0] for v in iv], float), np.array([v[1] for v in iv], float),
            np.array([v[2] for v in iv], np.int64),
            self.eps, self.u_box, self.cap, _TOL, self.g2,
            equality_rounding(3 * (sc.dim - 1)))

    def _numpy(self) -> CompiledFacesEngine:
        """This engine with the numpy path's data built (once), for its fallbacks."""
        if not self._stacked:
            self._stack()
            self._stacked = True
        return self

    @staticmethod
    def eligible(oracle: Oracle) -> bool:
        """Whether this engine serves ``oracle``: any ``faces`` oracle with stances."""
        return len(oracle.stances) > 0

    def _M(self, xi: float) -> np.ndarray:
        """``[A | c]`` (3 x 3, 6 x 3 in 3-D) of eq. (5) at ``xi``
        (:func:`automaton.kernels.wrench_2d`)."""
        return kernels.wrench_2d(xi, *self.k_path, self.g2)

    def _lines(self, xi: float):
        """Envelope lines of every stance at ``xi``, the mask of stances that have
        them and ``M`` (:func:`automaton.kernels.point_2d`, which also gives the
        b-ranges, cached for :meth:`_b_py`), or ``False`` where the equality rows of a
        stance valid at ``xi`` are neither trivial nor one line (kind 2 of
        :meth:`FacesEngine._xi_data`: the numpy path then answers this ``xi``)."""
        hit = self._py.get(xi)
        if hit is not None:
            return hit
        self.evaluations += 1
        # Stances not valid at xi are reported empty, as OracleEngine does (the
        # planner only uses the stances valid on the current window; the slack
        # keeps them when a stage abscissa rounds past a window end).
        status, M, L, C, active, blo, bhi = kernels.point_2d(self.kernel_data, xi)
        if status:
            self._py.put(xi, False)
            return False
        hit = ((L, C), active, M)
        self._py.put(xi, hit)
        self._pyb.put(xi, (blo, bhi, blo.tolist(), bhi.tolist()))
        return hit

    def u_extended_one(self, xi, b, k):
        """Stance ``k``'s entry of :meth:`u_extended` only (the ODE right-hand side).

        A Runge-Kutta stage abscissa is new, so only stance ``k``'s rows are
        formed (not cached; :func:`automaton.kernels.u_one_2d`).
        """
        hit = self._py.get(xi)
        if hit is None:
            self.evaluations += 1
            status, lo, hi = kernels.u_extended_one_2d(self.kernel_data, xi, b, k)
            if status:
                # equality rows neither trivial nor one line (kind 2 of _xi_data; a
                # point foot's line is the kernel's): the numpy path, which asks the
                # oracle's own stance queries
                lo_a, hi_a = FacesEngine.u_extended(self._numpy(), xi, b)
                return float(lo_a[k]), float(hi_a[k])
            return lo, hi
        if hit is False:
            lo, hi = FacesEngine.u_extended(self._numpy(), xi, b)
            return float(lo[k]), float(hi[k])
        (L, C), active, _ = hit
        if not active[k]:
            return EMPTY_LO, EMPTY_HI
        return kernels.slice_one_2d(L, C, k, b)

    def _b_py(self, xi: float):
        hit = self._pyb.get(xi)
        if hit is not None:
            return hit
        if self._lines(xi) is False:
            a, c = FacesEngine._b_data(self._numpy(), xi)
            hit = (a, c, a.tolist(), c.tolist())
            self._pyb.put(xi, hit)
            return hit
        hit = self._pyb.get(xi)
        if hit is None:  # evicted between the two caches' clearings: compute again
            _, _, _, _, _, blo, bhi = kernels.point_2d(self.kernel_data, xi)
            hit = (blo, bhi, blo.tolist(), bhi.tolist())
            self._pyb.put(xi, hit)
        return hit

    def ballistic(self, xi: float) -> tuple[float, float] | None:
        """The ballistic point ``(u, b) = (x' . g, x'' . g / |x''|^2)`` at ``xi`` (2-D).

        With zero contact force (``phi = 0``) eq. (5) reads ``x' u + x'' b = g``,
        and (4), (1), (2) hold trivially: in 2-D, where ``x'`` and ``x''`` span
        the plane wherever the path curves, this point lies in every stance's
        polygon whenever ``0 <= b <= s_max^2``. ``None`` where it does not
        (or ``x''`` vanishes). Where nothing but the ballistic motion is
        admissible the polygon is that point, and the pairwise widths of its
        half-planes come out negative by rounding: the LP and the oracle's plane
        section keep it, so the b-ranges do too (random stances: 12 of 1957
        queries disagreed with the LP before, 0 after).
        """
        u_b, b_b = kernels.ballistic_2d(self._M(xi), float(self.scenario.mass), self.cap, _TOL)
        return None if math.isnan(b_b) else (u_b, b_b)

    def b_ranges(self, xi):
        return self._b_py(xi)[:2]

    def _slices_py(self, xi: float, b: float):
        got = self._lines(xi)
        if got is False:
            return None
        (L, C), active, _ = got
        lo, hi = kernels.slices_2d(L, C, active, b)
        return lo.tolist(), hi.tolist()

    def u_extended(self, xi, b):
        res = self._slices_py(xi, b)
        if res is None:
            return FacesEngine.u_extended(self._numpy(), xi, b)
        return np.array(res[0], dtype=float), np.array(res[1], dtype=float)

    # The scans' batched queries on this engine are the compiled kernels
    # (automaton.kernels.ff_2d, curve_fill_2d); without them (``compiled=False``)
    # the scans ask one point at a time, through the Python queries below.
    many_b_ranges = None

    def u_ranges(self, xi, b):
        lo, hi = self.u_lists(xi, b)
        return np.array(lo, dtype=float), np.array(hi, dtype=float)

    def b_lists(self, xi: float) -> tuple[list, list]:
        """:meth:`b_ranges` as lists of floats (the planner's scalar paths)."""
        return self._b_py(xi)[2:]

    def u_lists(self, xi: float, b: float) -> tuple[list, list]:
        """:meth:`u_ranges` as lists of floats (the planner's scalar paths)."""
        res = self._slices_py(xi, b)
        if res is None:
            lo, hi = FacesEngine.u_ranges(self._numpy(), xi, b)
            return lo.tolist(), hi.tolist()
        lo, hi = res
        _, _, blo, bhi = self._b_py(xi)
        tol = _TOL * max(1.0, abs(b))
        for k in range(self.n):
            if blo[k] - tol <= b <= bhi[k] + tol:
                hi[k] = max(hi[k], lo[k])
            else:
                lo[k], hi[k] = EMPTY_LO, EMPTY_HI
        return lo, hi


def make_engine(oracle: Oracle) -> Engine:
    """The fast path for ``faces``, the generic one for every other backend."""
    if oracle.backend == "faces":
        if CompiledFacesEngine.eligible(oracle):
            return CompiledFacesEngine(oracle)
        return FacesEngine(oracle)
    return OracleEngine(oracle)
