"""Compiled kernels of the automaton's planar ``faces`` engine (numba, ``cache=True``).

The automaton asks for stance polygons one ``xi`` at a time, thousands of times
per plan; in plain Python each query costs tens of microseconds of interpreter
time on a few dozen floats. These kernels do the same arithmetic compiled:

``wrench_2d``
    the arc-length spline at ``xi`` (``t(xi)`` by its cubic Hermite pieces,
    then the natural cubic ``c(t)``, ``c'``, ``c''`` by Horner), ``x' = c'/|c'|``,
    ``x'' = (c'' - (c''.x') x') / |c'|^2`` and the wrench map of eqs. (4), (5)
    about the origin: ``w = A (u, b) + c`` with ``A`` (3 x 2) and ``c`` (3),
    returned as the 3 x 3 matrix ``M = [A | c]``;
``lines_2d``
    per stance, the rows ``G (u, b) <= g`` of its face description
    (``G = H [A]``, ``g = h - H c``, plus the box ``|u| <= u_box``,
    ``0 <= b <= s_max^2``) sorted into envelope lines ``u <= c_r - s_r b``
    (``a > eps``), ``u >= c_r - s_r b`` (``a < -eps``) and pure ``b`` bounds;
``b_ranges_2d``
    the exact ``[b_min,S, b_max,S]`` (eq. (7)): the slice at ``b`` is non-empty
    iff every pair of an upper and a lower line has width ``alpha + beta b >= 0``
    and the pure ``b`` rows hold, so the range is an intersection of half-lines
    in ``b``; a range lost to rounding at the ballistic point (zero contact
    force, see :meth:`automaton.engine.FacesEngine2D.ballistic`) is restored;
``slices_2d`` / ``u_one_2d``
    ``u_min,S(b)``, ``u_max,S(b)`` from the lines (continued beyond the b-range:
    the ODE's right-hand side), for all stances or one stance's rows only.

The arithmetic is that of :class:`automaton.engine.FacesEngine2D`'s Python path
row for row, ``H [A | c]`` by the same BLAS product as numpy's. Scenario data
travel as arguments (numba freezes globals at compile time) and all kernels live
in this one module (numba's cache does not see a changed callee in another file).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

EMPTY_LO = math.inf
EMPTY_HI = -math.inf


@njit(cache=True)
def _piece_index(breaks: np.ndarray, x: float) -> int:
    """``bisect_right(breaks, x) - 1`` clipped to a valid piece."""
    i = np.searchsorted(breaks, x, side="right") - 1
    return min(max(i, 0), breaks.shape[0] - 2)


@njit(cache=True)
def wrench_2d(xi: float, length: float, tx_breaks: np.ndarray, tx_coef: np.ndarray,
              c_breaks: np.ndarray, c_coef: np.ndarray, mass: float, g0: float,
              g1: float) -> np.ndarray:
    """``M = [A | c]`` (3 x 3) of eq. (5) about the origin at ``xi`` (see module doc).

    ``tx_coef`` (pieces, 4): cubic coefficients of ``t(xi)``, highest first;
    ``c_coef`` (pieces, 4, 2): those of the planar curve ``c(t)``.
    """
    x = min(max(xi, 0.0), length)
    i = _piece_index(tx_breaks, x)
    d = x - tx_breaks[i]
    t = ((tx_coef[i, 0] * d + tx_coef[i, 1]) * d + tx_coef[i, 2]) * d + tx_coef[i, 3]
    p = _piece_index(c_breaks, t)
    s = t - c_breaks[p]
    a0x, a0y = c_coef[p, 0, 0], c_coef[p, 0, 1]
    a1x, a1y = c_coef[p, 1, 0], c_coef[p, 1, 1]
    a2x, a2y = c_coef[p, 2, 0], c_coef[p, 2, 1]
    a3x, a3y = c_coef[p, 3, 0], c_coef[p, 3, 1]
    x0 = ((a0x * s + a1x) * s + a2x) * s + a3x
    x1 = ((a0y * s + a1y) * s + a2y) * s + a3y
    d1x = (3.0 * a0x * s + 2.0 * a1x) * s + a2x
    d1y = (3.0 * a0y * s + 2.0 * a1y) * s + a2y
    d2x = 6.0 * a0x * s + 2.0 * a1x
    d2y = 6.0 * a0y * s + 2.0 * a1y
    sp2 = d1x * d1x + d1y * d1y
    inv = 1.0 / math.sqrt(sp2)
    tx, ty = d1x * inv, d1y * inv
    dot = d2x * tx + d2y * ty
    kx, ky = (d2x - dot * tx) / sp2, (d2y - dot * ty) / sp2
    m = mass
    out = np.empty((3, 3))
    out[0, 0], out[0, 1], out[0, 2] = m * tx, m * kx, -m * g0
    out[1, 0], out[1, 1], out[1, 2] = m * ty, m * ky, -m * g1
    out[2, 0] = m * (x0 * ty - x1 * tx)
    out[2, 1] = m * (x0 * ky - x1 * kx)
    out[2, 2] = -m * (x0 * g1 - x1 * g0)
    return out


@njit(cache=True)
def lines_2d(M: np.ndarray, H: np.ndarray, h: np.ndarray, offsets: np.ndarray,
             counts: np.ndarray, active: np.ndarray, eps: float, u_box: float, cap: float):
    """Envelope lines of every active stance at one ``xi`` (see module doc).

    Returns ``(up_c, up_s, n_up, lw_c, lw_s, n_lw, z_gb, z_g, n_z)``: per stance
    (rows of the ``(n, R + 2)`` arrays) the upper lines ``u <= up_c - up_s b``
    (the box line ``u <= u_box`` first), the lower lines, and the pure-``b`` rows
    ``z_gb b <= z_g`` (the box rows ``b <= cap``, ``-b <= 0`` first). Inactive
    stances have no lines.
    """
    n = counts.shape[0]
    # rows (a, G_b, H c) = H [A | c]: one matrix product (BLAS, as numpy's)
    P = np.dot(H, M)
    width = 2
    for k in range(n):
        width = max(width, counts[k] + 2)
    up_c = np.empty((n, width))
    up_s = np.empty((n, width))
    lw_c = np.empty((n, width))
    lw_s = np.empty((n, width))
    z_gb = np.empty((n, width))
    z_g = np.empty((n, width))
    n_up = np.zeros(n, np.int64)
    n_lw = np.zeros(n, np.int64)
    n_z = np.zeros(n, np.int64)
    for k in range(n):
        if not active[k]:
            continue
        up_c[k, 0], up_s[k, 0] = u_box * 1.0, 0.0 * 1.0
        lw_c[k, 0], lw_s[k, 0] = u_box * -1.0, 0.0 * -1.0
        z_gb[k, 0], z_g[k, 0] = 1.0, cap
        z_gb[k, 1], z_g[k, 1] = -1.0, 0.0
        iu, il, iz = 1, 1, 2
        for r in range(offsets[k], offsets[k] + counts[k]):
            a, gb = P[r, 0], P[r, 1]
            g = h[r] - P[r, 2]
            if a > eps:
                inv = 1.0 / a
                up_c[k, iu], up_s[k, iu] = g * inv, gb * inv
                iu += 1
            elif a < -eps:
                inv = 1.0 / a
                lw_c[k, il], lw_s[k, il] = g * inv, gb * inv
                il += 1
            else:
                z_gb[k, iz], z_g[k, iz] = gb, g
                iz += 1
        n_up[k], n_lw[k], n_z[k] = iu, il, iz
    return up_c, up_s, n_up, lw_c, lw_s, n_lw, z_gb, z_g, n_z


@njit(cache=True)
def b_ranges_2d(up_c, up_s, n_up, lw_c, lw_s, n_lw, z_gb, z_g, n_z, active: np.ndarray,
                tol: float, ballistic_b: float):
    """Exact ``(b_min, b_max)`` per stance from :func:`lines_2d` (see module doc).

    ``ballistic_b``: ``b`` of the ballistic point at this ``xi`` (NaN if it is not
    admissible): an active stance whose range comes out empty, or whose range
    just misses it, keeps it (rounding of a polygon that is that point).
    """
    n = n_up.shape[0]
    blo = np.full(n, EMPTY_LO)
    bhi = np.full(n, EMPTY_HI)
    for k in range(n):
        if not active[k]:
            continue
        lo, hi, bad = -math.inf, math.inf, False
        for j in range(n_up[k]):
            cj, sj = up_c[k, j], up_s[k, j]
            for i in range(n_lw[k]):
                alpha = cj - lw_c[k, i]
                beta = lw_s[k, i] - sj
                scale = alpha if alpha > 1.0 else (-alpha if alpha < -1.0 else 1.0)
                if (beta if beta >= 0.0 else -beta) <= 1e-15 * scale:
                    if alpha < -tol * scale:
                        bad = True
                elif beta < 0.0:
                    r = -alpha / beta
                    if r < hi:
                        hi = r
                else:
                    r = -alpha / beta
                    if r > lo:
                        lo = r
        for i in range(n_z[k]):
            gb, g = z_gb[k, i], z_g[k, i]
            if gb > 0.0:
                r = g / gb
                if r < hi:
                    hi = r
            elif gb < 0.0:
                r = g / gb
                if r > lo:
                    lo = r
            elif g < -tol * max(1.0, abs(g)):
                bad = True
        if lo > hi + tol * max(1.0, abs(hi) if math.isfinite(hi) else 0.0):
            bad = True
        hi = max(hi, lo)
        if not bad:
            lo = max(lo, 0.0)
            if lo <= hi:
                blo[k], bhi[k] = lo, hi
        if not math.isnan(ballistic_b):
            if blo[k] > bhi[k]:
                blo[k] = bhi[k] = ballistic_b
            elif ballistic_b > bhi[k]:
                bhi[k] = ballistic_b
            elif ballistic_b < blo[k]:
                blo[k] = ballistic_b
    return blo, bhi


@njit(cache=True)
def slice_one_2d(up_c, up_s, n_up, lw_c, lw_s, n_lw, k: int, b: float):
    """Stance ``k``'s ``(u_min, u_max)`` at ``b`` from :func:`lines_2d`'s lines."""
    v_hi = up_c[k, 0] - up_s[k, 0] * b
    for j in range(1, n_up[k]):
        v = up_c[k, j] - up_s[k, j] * b
        if v < v_hi:
            v_hi = v
    v_lo = lw_c[k, 0] - lw_s[k, 0] * b
    for i in range(1, n_lw[k]):
        v = lw_c[k, i] - lw_s[k, i] * b
        if v > v_lo:
            v_lo = v
    return v_lo, v_hi


@njit(cache=True)
def slices_2d(up_c, up_s, n_up, lw_c, lw_s, n_lw, active: np.ndarray, b: float):
    """``(u_min, u_max)`` per active stance at ``b`` from its lines (inactive: empty)."""
    n = n_up.shape[0]
    lo = np.full(n, EMPTY_LO)
    hi = np.full(n, EMPTY_HI)
    for k in range(n):
        if active[k]:
            lo[k], hi[k] = slice_one_2d(up_c, up_s, n_up, lw_c, lw_s, n_lw, k, b)
    return lo, hi


@njit(cache=True)
def u_one_2d(M: np.ndarray, H: np.ndarray, h: np.ndarray, offset: int, count: int,
             eps: float, u_box: float, b: float):
    """One stance's ``(u_min, u_max)`` at ``b`` from its own rows (the ODE's right-hand
    side at a new abscissa): the lines of :func:`lines_2d` for that stance, fused."""
    v_hi = u_box * 1.0 - (0.0 * 1.0) * b
    v_lo = u_box * -1.0 - (0.0 * -1.0) * b
    P = np.dot(H[offset:offset + count], M)
    for i in range(count):
        a = P[i, 0]
        if a > eps or a < -eps:
            gb, hc = P[i, 1], P[i, 2]
            inv = 1.0 / a
            v = (h[offset + i] - hc) * inv - (gb * inv) * b
            if a > eps:
                if v < v_hi:
                    v_hi = v
            elif v > v_lo:
                v_lo = v
    return v_lo, v_hi


@njit(cache=True)
def ballistic_2d(M: np.ndarray, mass: float, cap: float, tol: float):
    """The ballistic point ``(u, b) = (x'.g, x''.g / |x''|^2)`` from ``M`` (zero contact
    force in eq. (5)), ``(nan, nan)`` where ``x''`` vanishes or ``b`` is outside
    ``[0, cap]`` (to ``tol``); ``b`` clipped into ``[0, cap]``."""
    a00, a01, a10, a11 = M[0, 0], M[0, 1], M[1, 0], M[1, 1]
    c0, c1 = M[0, 2], M[1, 2]
    m = mass
    kk = (a01 * a01 + a11 * a11) / (m * m)
    if kk <= 1e-18:
        return math.nan, math.nan
    u_b = -(a00 * c0 + a10 * c1) / (m * m)
    b_b = -(a01 * c0 + a11 * c1) / (m * m) / kk
    if not -tol * max(1.0, cap) <= b_b <= cap * (1 + tol):
        return math.nan, math.nan
    return u_b, min(max(b_b, 0.0), cap)
