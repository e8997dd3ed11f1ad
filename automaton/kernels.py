"""Compiled kernels of the automaton's ``faces`` engine (numba, ``cache=True``).

The automaton asks for stance polygons one ``xi`` at a time, thousands of times
per plan; in plain Python each query costs tens of microseconds of interpreter
time on a few dozen floats. These kernels do the same arithmetic compiled:

``wrench_2d``
    the arc-length spline at ``xi`` (``t(xi)`` by its cubic Hermite pieces,
    then the natural cubic ``c(t)``, ``c'``, ``c''`` by Horner), ``x' = c'/|c'|``,
    ``x'' = (c'' - (c''.x') x') / |c'|^2`` and the wrench map of eqs. (4), (5)
    about the origin: ``w = A (u, b) + c`` with ``A`` (3 x 2) and ``c`` (3),
    returned as the 3 x 3 matrix ``M = [A | c]``; for a 3-D path ``A`` is 6 x 2
    (force and moment rows) and ``M`` 6 x 3, and every kernel below reads the
    face rows' width (3 or 6) off the data (the ``_2d`` names are the planar
    engine's, which came first);
``_stance_lines``
    per stance, the rows ``G (u, b) <= g`` of its face description
    (``G = H [A]``, ``g = h - H c``, plus the box ``|u| <= u_box``,
    ``0 <= b <= s_max^2``) sorted into envelope lines ``u <= c_r - s_r b``
    (``a > eps``), ``u >= c_r - s_r b`` (``a < -eps``) and pure ``b`` bounds;
``_stance_range``
    the exact ``[b_min,S, b_max,S]`` (eq. (7)): the slice at ``b`` is non-empty
    iff every pair of an upper and a lower line has width ``alpha + beta b >= 0``
    and the pure ``b`` rows hold, so the range is an intersection of half-lines
    in ``b``; a range lost to rounding at the ballistic point (zero contact
    force, see :meth:`automaton.engine.CompiledFacesEngine.ballistic`) is restored.
    Above ``_WALK_PAIRS`` pairs (a 3-D stance has ~60 x 60) the ends are found
    by walking the concave width's linear pieces inward from the pure ``b``
    bounds (:func:`_range_walk`: O(lines) per step, a few steps), which stops on
    the binding pair's root, the rule's own value for it;
``slices_2d`` / ``u_one_2d``
    ``u_min,S(b)``, ``u_max,S(b)`` from the lines (continued beyond the b-range:
    the ODE's right-hand side), for all stances or one stance's rows only;
``_equality_kind`` / ``_line_range``
    a stance whose wrench set is lower-dimensional (equality rows ``E w = e``)
    sorted at ``xi`` as the numpy path sorts it: trivial rows (its face rows
    alone), trivially infeasible ones (empty), or one row ``m_u u + m_b b = r``
    with ``m_u != 0`` -- a point foot, whose polygon is a segment of that line:
    its b-range the interval of ``b`` on ``(u, b) = (r / m_u, 0) + b (-m_b / m_u,
    1)`` where its face rows and the box hold (then ``b >= 0``), its slice at any
    ``b`` the single point ``(r - m_b b) / m_u`` (the lines' buffers carry it with
    the marker ``n_up = -1``: :func:`_line_into`).

On these the planner's inner loops run compiled, one call each, no Python per
point or step:

``point_2d``
    all of the above at one ``xi`` from the packed scenario tuple (the engine's
    ``kernel_data``); ``ff_2d`` / ``scan_mvc_2d`` FF's margins and the whole FF or
    SA scan along the MVC (the grid, Brent between grid points);
    ``curve_fill_2d`` the points of a sliding curve or the MVC between scan samples;
``_rk45_run`` / ``defect_2d``
    one AF/DB arc run: scipy's RK45 (Dormand-Prince 5(4), its step control and
    dense output) with the arc's terminal events located as ``solve_ivp`` does
    (a sign change between step ends, then brentq on the dense output), and the
    planner's defect test; ``arc_samples_2d`` the arc's output samples;
    ``arc_solve_2d`` the runs under the defect control and their samples, and
    ``arc_probes_2d`` the arming rule's two probes, one call each per arc (a call
    passing the packed tuples costs ~10 us of unboxing).

Every small product is rounded as BLAS (through numpy and scipy) rounds it, so
the compiled path repeats the Python path's floats and scipy's step sequences
(an ulp off, step control turns it into other steps and 1e-9 in T): the
``(rows x 3) @ (3 x 3)`` products as a sequential fused multiply-add chain
(:func:`_dot3`; OpenBLAS on Intel and AMD alike), the dot products of up to 8
terms of RK45 and its dense output as that chain or as a plain multiply-add
sequence (:func:`_ddot`'s ``fused``), whichever this machine's BLAS kernel does
(measured once per process by :func:`automaton.compiled.dot_rounding`: fused on
an Intel Xeon, plain on an AMD EPYC), and a point foot's one-row products ``E A``,
``E c`` as numpy's matrix-vector products round them
(:func:`automaton.engine.equality_rounding`, the data's ``eq_plain``). A point
the kernels cannot answer (a stance valid there with equality rows neither trivial
nor one line, a NaN slice) returns status 1 and the Python path answers it; a
stance not valid at the point cannot force that. Scenario data travel as arguments
(numba freezes globals at compile time) and all kernels live in this one module
(numba's cache does not see a changed callee in another file).

Inside the compiled loops a point is evaluated into buffers made once per kernel
call (:func:`_workspace`), a finite difference's neighbours form only the stances
their curve reads (:func:`_curve_only`), and the small per-stance helpers are
inlined: a dozen small arrays per point, and numba's reference counting of every
array a call passes, cost more than the point's arithmetic. The arithmetic is the
same operations in the same order, so the answers are bit-identical.

The helpers the loops call per point, which allocate nothing and return no array,
compile without numba's reference counting (``_nrt=False``): every array they
unpack from ``data`` or a buffer tuple, and every array they pass on, otherwise
costs an atomic increment and decrement (an out-of-line ``NRT_incref`` /
``NRT_decref`` call), and these were more than half of a densified curve's time
(:func:`curve_fill_2d` on a flat MVC: 2.7 ms, 0.7 ms without). Their callers own
every array they see, so no count is needed; an allocation in such a helper does
not compile (it needs the runtime), and one must not return an array (its caller
would release a reference it was never given).

What keeps the cold compile short: numba types and compiles an inlined helper
again at every call site, and compiles a callee once per distinct argument type (a
literal ``0`` or ``-1`` is a type of its own). So each inlined helper has one call
site per caller (the RK45 stages and the step end in one loop, an event root's
evaluations in one loop of :func:`_brent_event`, every right-hand side through the
non-inlined :func:`_rhs_once`), and constant integer arguments pass as
int64 values (``_MVC``, ``_NO_K``, ``_I0``, ...).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

EMPTY_LO = math.inf
EMPTY_HI = -math.inf


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (LLVM's fma: the FMA instruction where the CPU has
    one, a correctly rounded software fma otherwise)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)

    return sig, codegen


# The small products below are written out as BLAS computes them (measured: OpenBLAS's
# dgemm of (rows x 3) by (3 x 3) and its ddot of up to 8 terms are exactly a sequential
# fused multiply-add chain ``fma(x_n, y_n, ... fma(x_1, y_1, x_0 y_0))``), so the
# compiled path rounds as numpy's ``H @ M`` and scipy's RK45 do, without a BLAS call
# (and its allocation) per product.
_C0, _C1, _C2 = np.int64(0), np.int64(1), np.int64(2)  # M's columns, as int64


@njit(cache=True, _nrt=False)
def _dot3(H, r: int, M, c: int) -> float:
    """``(H @ M)[r, c]`` of a row of ``H`` and a column of ``M``: 3 terms planar, 6 in
    3-D, as one sequential fused multiply-add chain. The layout of ``H`` tells which
    (an array's ``ndim`` is part of its type: numba compiles one case per layout)."""
    if H.ndim == 2:  # planar: H (rows, 3)
        return _fma(H[r, 2], M[2, c], _fma(H[r, 1], M[1, c], H[r, 0] * M[0, c]))
    # 3-D: H (rows, 2, 3), the force then the moment coefficients of each row
    acc = H[r, 0, 0] * M[0, c]
    acc = _fma(H[r, 0, 1], M[1, c], acc)
    acc = _fma(H[r, 0, 2], M[2, c], acc)
    acc = _fma(H[r, 1, 0], M[3, c], acc)
    acc = _fma(H[r, 1, 1], M[4, c], acc)
    return _fma(H[r, 1, 2], M[5, c], acc)


@njit(cache=True, _nrt=False)
def _ddot(x, y, n: int, fused: bool) -> float:
    """``np.dot(x[:n], y[:n])`` of 1-D arrays, rounded as numpy's BLAS rounds the small
    dot products of scipy's RK45: a fused multiply-add chain (``fused``) or a plain
    multiply-then-add sequence (:func:`automaton.compiled.dot_rounding` tells which)."""
    acc = x[0] * y[0]
    if fused:
        for i in range(1, n):
            acc = _fma(x[i], y[i], acc)
    else:
        for i in range(1, n):
            acc = acc + x[i] * y[i]
    return acc


@njit(cache=True, _nrt=False)
def _piece_index(breaks: np.ndarray, x: float) -> int:
    """``bisect_right(breaks, x) - 1`` clipped to a valid piece."""
    i = np.searchsorted(breaks, x, side="right") - 1
    return min(max(i, 0), breaks.shape[0] - 2)


@njit(cache=True)
def wrench_2d(xi: float, length: float, tx_breaks: np.ndarray, tx_coef: np.ndarray,
              c_breaks: np.ndarray, c_coef: np.ndarray, mass: float, g0: float,
              g1: float, g2: float) -> np.ndarray:
    """``M = [A | c]`` of eq. (5) about the origin at ``xi`` (see module doc): 3 x 3 for
    a planar path, 6 x 3 in 3-D (gravity ``(g0, g1)``, or ``(g0, g1, g2)``).

    ``tx_coef`` (pieces, 4): cubic coefficients of ``t(xi)``, highest first;
    ``c_coef`` (pieces, 4, d): those of the curve ``c(t)`` (``d`` = 2 or 3).
    """
    if c_coef.shape[2] == 2:
        out = np.empty((3, 3))
        _wrench_into(out, xi, length, tx_breaks, tx_coef, c_breaks, c_coef, mass, g0, g1, g2)
    else:
        out = np.empty((6, 3))
        _wrench_3d_into(out, xi, length, tx_breaks, tx_coef, c_breaks, c_coef, mass, g0, g1,
                        g2)
    return out


@njit(cache=True, _nrt=False)
def _wrench_3d_into(out, xi: float, length: float, tx_breaks, tx_coef, c_breaks, c_coef,
                    mass: float, g0: float, g1: float, g2: float) -> None:
    """:func:`wrench_2d` of a 3-D path into ``out`` (6 x 3): rows force, moment ``x x f``
    about the origin; the operations of :class:`formulations.dynamics.ScalarWrenchMap`
    (in scalars: no allocation, nothing that costs the planar path a register)."""
    x = min(max(xi, 0.0), length)
    i = _piece_index(tx_breaks, x)
    d = x - tx_breaks[i]
    t = ((tx_coef[i, 0] * d + tx_coef[i, 1]) * d + tx_coef[i, 2]) * d + tx_coef[i, 3]
    p = _piece_index(c_breaks, t)
    s = t - c_breaks[p]
    a0x, a0y, a0z = c_coef[p, 0, 0], c_coef[p, 0, 1], c_coef[p, 0, 2]
    a1x, a1y, a1z = c_coef[p, 1, 0], c_coef[p, 1, 1], c_coef[p, 1, 2]
    a2x, a2y, a2z = c_coef[p, 2, 0], c_coef[p, 2, 1], c_coef[p, 2, 2]
    a3x, a3y, a3z = c_coef[p, 3, 0], c_coef[p, 3, 1], c_coef[p, 3, 2]
    px = ((a0x * s + a1x) * s + a2x) * s + a3x
    py = ((a0y * s + a1y) * s + a2y) * s + a3y
    pz = ((a0z * s + a1z) * s + a2z) * s + a3z
    d1x = (3.0 * a0x * s + 2.0 * a1x) * s + a2x
    d1y = (3.0 * a0y * s + 2.0 * a1y) * s + a2y
    d1z = (3.0 * a0z * s + 2.0 * a1z) * s + a2z
    d2x = 6.0 * a0x * s + 2.0 * a1x
    d2y = 6.0 * a0y * s + 2.0 * a1y
    d2z = 6.0 * a0z * s + 2.0 * a1z
    sp2 = d1x * d1x + d1y * d1y + d1z * d1z
    inv = 1.0 / math.sqrt(sp2)
    tx, ty, tz = d1x * inv, d1y * inv, d1z * inv
    dot = d2x * tx + d2y * ty + d2z * tz
    out[0, 0], out[1, 0], out[2, 0] = mass * tx, mass * ty, mass * tz
    out[0, 1] = mass * ((d2x - dot * tx) / sp2)
    out[1, 1] = mass * ((d2y - dot * ty) / sp2)
    out[2, 1] = mass * ((d2z - dot * tz) / sp2)
    out[0, 2], out[1, 2], out[2, 2] = -mass * g0, -mass * g1, -mass * g2
    for col in range(3):  # the moments x x f of the three force columns
        f0, f1, f2 = out[0, col], out[1, col], out[2, col]
        out[3, col] = py * f2 - pz * f1
        out[4, col] = pz * f0 - px * f2
        out[5, col] = px * f1 - py * f0


@njit(cache=True, inline="always")
def _wrench_of(out, H, xi: float, length: float, tx_breaks, tx_coef, c_breaks, c_coef,
               mass: float, g0: float, g1: float, g2: float) -> None:
    """:func:`wrench_2d` into ``out``, planar or 3-D by the faces' layout: ``H`` is
    (rows, 3) planar, (rows, 2, 3) in 3-D. ``H.ndim`` is a constant of the compiled
    code, so each case compiles to its own wrench alone (neither branch indexes
    ``H``, so both type-check for either layout)."""
    if H.ndim == 2:
        _wrench_into(out, xi, length, tx_breaks, tx_coef, c_breaks, c_coef, mass, g0, g1,
                     g2)
    else:
        _wrench_3d_into(out, xi, length, tx_breaks, tx_coef, c_breaks, c_coef, mass, g0, g1,
                        g2)


@njit(cache=True, inline="always")
def _wrench_into(out, xi: float, length: float, tx_breaks, tx_coef, c_breaks, c_coef,
                 mass: float, g0: float, g1: float, g2: float) -> None:
    """:func:`wrench_2d` of a planar path into ``out`` (3 x 3): the compiled loops reuse
    one buffer (``g2`` unused)."""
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
    out[0, 0], out[0, 1], out[0, 2] = m * tx, m * kx, -m * g0
    out[1, 0], out[1, 1], out[1, 2] = m * ty, m * ky, -m * g1
    out[2, 0] = m * (x0 * ty - x1 * tx)
    out[2, 1] = m * (x0 * ky - x1 * kx)
    out[2, 2] = -m * (x0 * g1 - x1 * g0)


# The line buffers of the compiled loops: one float array ``L`` (6, n, W) with the
# planes up_c, up_s, lw_c, lw_s, z_gb, z_g and one int array ``C`` (3, n) with the
# counts n_up, n_lw, n_z (stance = row): two arrays to pass instead of nine, which
# numba would reference-count one by one at every call.
_UP_C, _UP_S, _LW_C, _LW_S, _Z_GB, _Z_G = 0, 1, 2, 3, 4, 5
_N_UP, _N_LW, _N_Z = 0, 1, 2


@njit(cache=True, inline="always")
def _stance_lines(M, H, h, offsets, counts, k: int, L, C, row: int, eps: float,
                  u_box: float, cap: float) -> None:
    """Stance ``k``'s envelope lines at ``M`` into row ``row`` of the line buffers
    ``L``, ``C`` (the rules in the module doc), its three counts included."""
    L[_UP_C, row, 0], L[_UP_S, row, 0] = u_box * 1.0, 0.0 * 1.0
    L[_LW_C, row, 0], L[_LW_S, row, 0] = u_box * -1.0, 0.0 * -1.0
    L[_Z_GB, row, 0], L[_Z_G, row, 0] = 1.0, cap
    L[_Z_GB, row, 1], L[_Z_G, row, 1] = -1.0, 0.0
    iu, il, iz = 1, 1, 2
    for r in range(offsets[k], offsets[k] + counts[k]):
        a, gb = _dot3(H, r, M, _C0), _dot3(H, r, M, _C1)
        g = h[r] - _dot3(H, r, M, _C2)
        if a > eps:
            inv = 1.0 / a
            L[_UP_C, row, iu], L[_UP_S, row, iu] = g * inv, gb * inv
            iu += 1
        elif a < -eps:
            inv = 1.0 / a
            L[_LW_C, row, il], L[_LW_S, row, il] = g * inv, gb * inv
            il += 1
        else:
            L[_Z_GB, row, iz], L[_Z_G, row, iz] = gb, g
            iz += 1
    C[_N_UP, row], C[_N_LW, row], C[_N_Z, row] = iu, il, iz


@njit(cache=True, inline="always")
def _line_into(L, C, row: int, mu: float, mb: float, r: float) -> None:
    """A stance on the line ``mu u + mb b = r`` (``_EQ_LINE``) into row ``row`` of the
    line buffers: the marker ``n_up = -1`` and ``(r, mb, mu)`` in the first up and low
    entries, so that the slice helpers answer ``u_min = u_max = (r - mb b) / mu``
    (:meth:`automaton.engine.FacesEngine._slices`' arithmetic, continued beyond the
    b-range as the envelope lines are)."""
    L[_UP_C, row, 0], L[_UP_S, row, 0], L[_LW_C, row, 0] = r, mb, mu
    C[_N_UP, row], C[_N_LW, row], C[_N_Z, row] = -1, 0, 0


@njit(cache=True)
def _line_buffers(n: int, width: int):
    """Empty line buffers ``(L, C)`` of ``n`` stances of up to ``width`` lines each
    (no lines in any row)."""
    return np.empty((6, n, width)), np.zeros((3, n), np.int64)


@njit(cache=True)
def _line_width(counts) -> int:
    """Lines per stance at most: its rows and the two box rows (at least 2)."""
    width = 2
    for k in range(counts.shape[0]):
        width = max(width, counts[k] + 2)
    return width


# Above this many (upper, lower) line pairs a stance's b-range is found by walking the
# width's linear pieces (_range_walk, O(lines) per step) instead of visiting every pair.
_WALK_PAIRS = 256


@njit(cache=True, _nrt=False)
def _width_at(L, C, row: int, b: float):
    """The slice width ``w(b) = min_up (c - s b) - max_lw (c - s b)`` of row ``row``'s
    lines and the lines attaining the min and the max (first ones on ties)."""
    j_min = 0
    v_up = L[_UP_C, row, 0] - L[_UP_S, row, 0] * b
    for j in range(1, C[_N_UP, row]):
        v = L[_UP_C, row, j] - L[_UP_S, row, j] * b
        if v < v_up:
            v_up, j_min = v, j
    i_max = 0
    v_lw = L[_LW_C, row, 0] - L[_LW_S, row, 0] * b
    for i in range(1, C[_N_LW, row]):
        v = L[_LW_C, row, i] - L[_LW_S, row, i] * b
        if v > v_lw:
            v_lw, i_max = v, i
    return v_up - v_lw, j_min, i_max


@njit(cache=True, _nrt=False)
def _range_walk(L, C, row: int, z_lo: float, z_hi: float):
    """``(found, lo, hi)``: the pairwise rule's range of row ``row``'s lines within
    ``[z_lo, z_hi]`` (its pure ``b`` bounds, finite: the box rows), by walking the
    width's linear pieces.

    ``w(b)`` is concave and piecewise linear, each piece one (upper, lower) pair's
    width ``alpha + beta b`` (``alpha = c_j - c_i``, ``beta = s_i - s_j``). From
    ``z_hi`` down: where ``w < 0`` the attaining pair must have ``beta < 0`` (else
    ``w`` only falls below there and the slice is empty), and the next abscissa is
    its root ``-alpha / beta``, a point on the range's side of every pair that bound
    so far; where ``w >= 0``, or where that root is not below ``b`` (``w(b) < 0`` by
    rounding at a vertex where the last pair's lines cross), the abscissa is the
    range's end. The root is the pair rule's own formula for that pair, so the end
    equals the rule's minimum over all pairs (to rounding where several pairs meet
    there). Likewise up from ``z_lo``. Each step enters a new linear piece, so a
    walk takes at most as many steps as there are lines. ``found`` is False where a
    walk meets a flat or wrong-signed piece or takes more steps (an empty or
    degenerate polygon): the caller applies the pair rule itself there, tolerances
    and all.
    """
    steps = C[_N_UP, row] + C[_N_LW, row] + 2
    ends = (z_hi, z_lo)
    out_lo, out_hi = z_lo, z_hi
    for side in range(2):
        b = ends[side]
        found = False
        for _ in range(steps):
            w, j, i = _width_at(L, C, row, b)
            if w >= 0.0:
                found = True
                break
            alpha = L[_UP_C, row, j] - L[_LW_C, row, i]
            beta = L[_LW_S, row, i] - L[_UP_S, row, j]
            scale = alpha if alpha > 1.0 else (-alpha if alpha < -1.0 else 1.0)
            if (beta if beta >= 0.0 else -beta) <= 1e-15 * scale:
                break
            # from the top the piece must rise as b falls (beta < 0), from the
            # bottom as b rises (beta > 0); else the slice is empty below / above
            if (side == 0 and beta >= 0.0) or (side == 1 and beta <= 0.0):
                break
            r = -alpha / beta
            # A root that is not inward of b: b is on the pair's feasible side, and
            # w(b) < 0 came from rounding (b is the last pair's root, a vertex where
            # two lines cross): b is the end, as the pairs' minimum (maximum) is.
            if (side == 0 and r >= b) or (side == 1 and r <= b):
                found = True
                break
            b = r
        if not found:
            return False, z_lo, z_hi
        if side == 0:
            out_hi = b
        else:
            out_lo = b
    return True, out_lo, out_hi


@njit(cache=True, inline="always")
def _z_range(L, C, row: int, tol: float):
    """``(lo, hi, bad)`` of row ``row``'s pure ``b`` rows alone (the pair rule's
    treatment of them in :func:`_stance_range`)."""
    lo, hi, bad = -math.inf, math.inf, False
    for i in range(C[_N_Z, row]):
        gb, g = L[_Z_GB, row, i], L[_Z_G, row, i]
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
    return lo, hi, bad


@njit(cache=True, inline="always")
def _stance_range(L, C, row: int, tol: float, ballistic_b: float):
    """``(b_min, b_max)`` of the (valid) stance whose lines are row ``row`` of ``L``,
    ``C`` (the rule in the module doc; :func:`_range_walk` for a wide stance)."""
    b_lo, b_hi = EMPTY_LO, EMPTY_HI
    z_lo, z_hi, bad = _z_range(L, C, row, tol)
    walked = False
    if not bad and C[_N_UP, row] * C[_N_LW, row] > _WALK_PAIRS:
        walked, lo, hi = _range_walk(L, C, row, z_lo, z_hi)
    if not walked:
        lo, hi = -math.inf, math.inf
        for j in range(C[_N_UP, row]):
            cj, sj = L[_UP_C, row, j], L[_UP_S, row, j]
            for i in range(C[_N_LW, row]):
                alpha = cj - L[_LW_C, row, i]
                beta = L[_LW_S, row, i] - sj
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
        # the pure b rows' bounds after the pairs' (a tie keeps the pairs' value)
        if z_hi < hi:
            hi = z_hi
        if z_lo > lo:
            lo = z_lo
    if lo > hi + tol * max(1.0, abs(hi) if math.isfinite(hi) else 0.0):
        bad = True
    hi = max(hi, lo)
    if not bad:
        lo = max(lo, 0.0)
        if lo <= hi:
            b_lo, b_hi = lo, hi
    if not math.isnan(ballistic_b):
        if b_lo > b_hi:
            b_lo = b_hi = ballistic_b
        elif ballistic_b > b_hi:
            b_hi = ballistic_b
        elif ballistic_b < b_lo:
            b_lo = ballistic_b
    return b_lo, b_hi


@njit(cache=True, inline="always")
def _slice_one(L, C, k: int, b: float):
    """Stance ``k``'s ``(u_min, u_max)`` at ``b`` from the line buffers ``L``, ``C``
    (:func:`_stance_lines`'s lines, or :func:`_line_into`'s line)."""
    if C[_N_UP, k] < 0:
        v = (L[_UP_C, k, 0] - L[_UP_S, k, 0] * b) / L[_LW_C, k, 0]
        return v, v
    v_hi = L[_UP_C, k, 0] - L[_UP_S, k, 0] * b
    for j in range(1, C[_N_UP, k]):
        v = L[_UP_C, k, j] - L[_UP_S, k, j] * b
        if v < v_hi:
            v_hi = v
    v_lo = L[_LW_C, k, 0] - L[_LW_S, k, 0] * b
    for i in range(1, C[_N_LW, k]):
        v = L[_LW_C, k, i] - L[_LW_S, k, i] * b
        if v > v_lo:
            v_lo = v
    return v_lo, v_hi


@njit(cache=True, _nrt=False)
def slice_one_2d(L, C, k: int, b: float):
    """:func:`_slice_one` for the Python path (the lines :func:`point_2d` returned)."""
    return _slice_one(L, C, k, b)


@njit(cache=True)
def slices_2d(L, C, active: np.ndarray, b: float):
    """``(u_min, u_max)`` per active stance at ``b`` from its lines (inactive: empty)."""
    n = active.shape[0]
    lo = np.full(n, EMPTY_LO)
    hi = np.full(n, EMPTY_HI)
    for k in range(n):
        if active[k]:
            lo[k], hi[k] = _slice_one(L, C, k, b)
    return lo, hi


@njit(cache=True, _nrt=False)
def u_one_2d(M: np.ndarray, H: np.ndarray, h: np.ndarray, offset: int, count: int,
             eps: float, u_box: float, b: float):
    """One stance's ``(u_min, u_max)`` at ``b`` from its own rows (the ODE's right-hand
    side at a new abscissa): the lines of :func:`_stance_lines` for that stance, fused."""
    v_hi = u_box * 1.0 - (0.0 * 1.0) * b
    v_lo = u_box * -1.0 - (0.0 * -1.0) * b
    for i in range(count):
        a = _dot3(H, offset + i, M, _C0)
        if a > eps or a < -eps:
            gb, hc = _dot3(H, offset + i, M, _C1), _dot3(H, offset + i, M, _C2)
            inv = 1.0 / a
            v = (h[offset + i] - hc) * inv - (gb * inv) * b
            if a > eps:
                if v < v_hi:
                    v_hi = v
            elif v > v_lo:
                v_lo = v
    return v_lo, v_hi


@njit(cache=True, _nrt=False)
def ballistic_2d(M: np.ndarray, mass: float, cap: float, tol: float):
    """The ballistic point ``(u, b) = (x'.g, x''.g / |x''|^2)`` from ``M`` (zero contact
    force in eq. (5)), ``(nan, nan)`` where ``x''`` vanishes or ``b`` is outside
    ``[0, cap]`` (to ``tol``); ``b`` clipped into ``[0, cap]``."""
    if M.shape[0] != 3:  # 3-D: x' and x'' span a plane that need not hold g
        return math.nan, math.nan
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


# -- fused per-xi queries on packed scenario data ------------------------------------
# ``data`` is the tuple built by :meth:`automaton.engine.CompiledFacesEngine.kernel_data`:
# (length, tx_breaks, tx_coef, c_breaks, c_coef, mass, g0, g1,        -- the path
#  H, h, offsets, counts,                                              -- face rows
#  E, e, e_offsets, e_counts, e_tols,                                  -- equality rows
#  iv_lo, iv_hi, iv_stance,                                            -- validity
#  eps, u_box, cap, tol, g2,                                           -- g2: 3-D gravity
#  eq_plain)                                      -- equality products' rounding
# Every function below returns a status first: 0 answered, 1 the one-xi Python
# path must answer (a stance valid there whose equality rows are neither trivial nor
# one line: ``_EQ_OTHER`` below).

_ANSWERED = 0
_FALLBACK = 1


# The compiled loops evaluate a point into buffers made once per top-level call
# (:func:`_workspace`), not into fresh arrays: a dozen small allocations per point
# cost more than the point's arithmetic. ``pt`` = (M, L, C, active, blo, bhi) holds
# the point a caller works on, ``sl`` = (lo, hi, no_mask) its exact slices, and the
# neighbours of a finite difference go through ``sc`` = (M, one stance's L, C, 4
# floats of dense-output scratch) and compute only the stances they need. The small
# helpers are inlined (``inline="always"``): numba reference-counts every array a call
# passes, which costs more than these helpers' arithmetic.


@njit(cache=True)
def _point_buffers(n: int, width: int, rows: int):
    """``(M, L, C, active, blo, bhi)`` for ``n`` stances of up to ``width`` lines and a
    wrench map of ``rows`` rows."""
    L, C = _line_buffers(n, width)
    return (np.empty((rows, 3)), L, C, np.zeros(n, np.bool_), np.full(n, EMPTY_LO),
            np.full(n, EMPTY_HI))


@njit(cache=True, inline="always")
def _wrench_rows(data) -> int:
    """Rows of the wrench map ``M``: 3 planar, 6 in 3-D (the faces' columns). Inlined:
    as a function of its own it was one more cache entry every process loads."""
    return 3 if data[8].ndim == 2 else 6


@njit(cache=True)
def _workspace(data):
    """The buffers ``(pt, sl, sc)`` of one top-level kernel call (see above)."""
    cnt = data[11]
    n = cnt.shape[0]
    width = _line_width(cnt)
    rows = _wrench_rows(data)
    pt = _point_buffers(n, width, rows)
    sl = (np.empty(n), np.empty(n), np.zeros(n, np.bool_))
    L1, C1 = _line_buffers(np.int64(1), width)
    sc = (np.empty((rows, 3)), L1, C1, np.empty(4))
    return pt, sl, sc


@njit(cache=True, inline="always")
def _active_into(active, xi: float, iv_lo, iv_hi, iv_stance) -> None:
    """Stances valid at ``xi`` into ``active``: inside one of their closed validity
    intervals."""
    for k in range(active.shape[0]):
        active[k] = False
    for i in range(iv_lo.shape[0]):
        if iv_lo[i] <= xi <= iv_hi[i]:
            active[iv_stance[i]] = True


# Equality rows E w = e of a lower-dimensional wrench set (a point foot): at ``M`` they
# read ``(m_u, m_b) . (u, b) = r`` with ``(m_u, m_b) = E A``, ``r = e - E c``, sorted as
# :meth:`automaton.engine.FacesEngine._xi_data` sorts them (``tol = 1e-9 scale``):
_EQ_NONE = 0   # no row, or every row trivial (|m| <= tol, |r| <= tol): the face rows
_EQ_LINE = 1   # one row with |m_u| > tol: the polygon is the line m_u u + m_b b = r
_EQ_OTHER = 2  # anything else: the Python path answers (the oracle's own queries)
_EQ_EMPTY = 3  # every |m| <= tol but some |r| > tol: the stance is empty


@njit(cache=True, _nrt=False)
def _equality_kind(E, e, e_off, e_cnt, e_tol, M, k: int, plain: bool):
    """``(kind, m_u, m_b, r)`` of stance ``k``'s equality rows at ``M`` (the kinds
    above; the coefficients are the first row's, the line's where ``kind`` is
    ``_EQ_LINE``).

    ``E A`` and ``E c`` are rounded as numpy rounds the numpy path's ``E[k] @ A`` and
    ``E[k] @ c`` (one row: BLAS's matrix-vector product, measured a plain sequence of
    products and sums on an AMD EPYC; ``plain`` is
    :func:`automaton.engine.equality_rounding`, else :func:`_dot3`'s fused chain), so
    that the line, its slices ``(r - m_b b) / m_u`` and an ODE's steps on it are the
    numpy path's to the bit."""
    tol = e_tol[k]
    r0, r1 = e_off[k], e_off[k] + e_cnt[k]
    trivial, r_off = True, False
    mu, mb, r = 0.0, 0.0, 0.0
    for row in range(r0, r1):
        if not plain:
            cu, cb, cc = _dot3(E, row, M, _C0), _dot3(E, row, M, _C1), _dot3(E, row, M, _C2)
        elif E.ndim == 2:  # planar: E (rows, 3); the same terms, products then sums
            cu = (E[row, 0] * M[0, 0] + E[row, 1] * M[1, 0]) + E[row, 2] * M[2, 0]
            cb = (E[row, 0] * M[0, 1] + E[row, 1] * M[1, 1]) + E[row, 2] * M[2, 1]
            cc = (E[row, 0] * M[0, 2] + E[row, 1] * M[1, 2]) + E[row, 2] * M[2, 2]
        else:  # 3-D: E (rows, 2, 3), force then moment coefficients (as _dot3)
            cu, cb, cc = E[row, 0, 0] * M[0, 0], E[row, 0, 0] * M[0, 1], E[row, 0, 0] * M[0, 2]
            for j in range(1, 6):
                w = E[row, j // 3, j % 3]
                cu, cb, cc = cu + w * M[j, 0], cb + w * M[j, 1], cc + w * M[j, 2]
        rr = e[row] - cc
        if row == r0:
            mu, mb, r = cu, cb, rr
        if not (abs(cu) <= tol and abs(cb) <= tol):
            trivial = False
        if not abs(rr) <= tol:
            r_off = True
    if trivial:
        return (_EQ_EMPTY if r_off else _EQ_NONE), mu, mb, r
    if r1 - r0 == 1 and abs(mu) > tol:
        return _EQ_LINE, mu, mb, r
    return _EQ_OTHER, mu, mb, r


# Not inlined: inlined into _point and _curve_only it added 20-45 s to a cold compile
# (measured 168 s and 197 s against 148 s here, 152 s before the point feet), for one
# call per point foot and point.
@njit(cache=True, _nrt=False)
def _line_range(M, H, h, off, cnt, k: int, mu: float, mb: float, r: float, u_box: float,
                cap: float):
    """``(b_min, b_max)`` of a stance whose polygon is the line ``mu u + mb b = r``
    (``_EQ_LINE``): the interval of ``t`` on ``z = (r / mu, 0) + t (-mb / mu, 1)`` (``t``
    is ``b`` itself) where its face rows and the four box rows hold, then
    ``b_min >= 0``. The operations of the numpy path
    (:func:`formulations.oracle.faces._interval_on_line` on ``G = H A``,
    ``g = h - H c`` and the box, then :meth:`automaton.engine.FacesEngine._b_data`'s
    clip): per row ``G d`` and the slack ``g - G z0``, a bound ``slack / (G d)`` where
    ``|G d| > 1e-12``, the row itself otherwise (``slack >= -1e-9 max(1, |g|)``)."""
    d0, z0 = -mb / mu, r / mu
    t_lo, t_hi, ok = -math.inf, math.inf, True
    n_rows = cnt[k]
    for i in range(n_rows + 4):
        if i < n_rows:
            q = off[k] + i
            a, gb = _dot3(H, q, M, _C0), _dot3(H, q, M, _C1)
            g = h[q] - _dot3(H, q, M, _C2)
        else:  # the box rows u <= u_box, -u <= u_box, b <= cap, -b <= 0
            j = i - n_rows
            a = 1.0 if j == 0 else (-1.0 if j == 1 else 0.0)
            gb = 1.0 if j == 2 else (-1.0 if j == 3 else 0.0)
            g = u_box if j < 2 else (cap if j == 2 else 0.0)
        gd = a * d0 + gb * 1.0
        slack = g - (a * z0 + gb * 0.0)
        if gd > 1e-12:
            v = slack / gd
            if v < t_hi:
                t_hi = v
        elif gd < -1e-12:
            v = slack / gd
            if v > t_lo:
                t_lo = v
        elif not slack >= -(1e-9 * max(1.0, abs(g))):
            ok = False
    if not (ok and t_lo <= t_hi):
        return EMPTY_LO, EMPTY_HI
    t_lo = t_lo if t_lo >= 0.0 else 0.0  # np.maximum(b_lo, 0.0)
    if t_lo > t_hi:
        return EMPTY_LO, EMPTY_HI
    return t_lo, t_hi


@njit(cache=True, _nrt=False)
def _point(data, xi: float, pt) -> int:
    """:func:`point_2d` into the buffers ``pt`` = (M, L, C, active, blo, bhi); returns
    the status."""
    (length, txb, txc, cb, cc, mass, g0, g1, H, h, off, cnt, E, e, e_off, e_cnt, e_tol,
     iv_lo, iv_hi, iv_k, eps, u_box, cap, tol, g2, eq_plain) = data
    M, L, C, active, blo, bhi = pt
    n = cnt.shape[0]
    _wrench_of(M, H, xi, length, txb, txc, cb, cc, mass, g0, g1, g2)
    _active_into(active, xi, iv_lo, iv_hi, iv_k)
    status = _ANSWERED
    b_b = ballistic_2d(M, mass, cap, tol)[1]
    for k in range(n):
        kind, mu, mb, r = _EQ_NONE, 0.0, 0.0, 0.0
        if active[k] and e_cnt[k] > 0:  # only a valid stance can need the Python path
            kind, mu, mb, r = _equality_kind(E, e, e_off, e_cnt, e_tol, M, k, eq_plain)
            if kind == _EQ_EMPTY:
                active[k] = False
            elif kind == _EQ_OTHER:
                status = _FALLBACK
        if not active[k]:
            C[_N_UP, k], C[_N_LW, k], C[_N_Z, k] = 0, 0, 0
            blo[k], bhi[k] = EMPTY_LO, EMPTY_HI
        elif kind == _EQ_LINE:
            _line_into(L, C, k, mu, mb, r)
            blo[k], bhi[k] = _line_range(M, H, h, off, cnt, k, mu, mb, r, u_box, cap)
        else:
            _stance_lines(M, H, h, off, cnt, k, L, C, k, eps, u_box, cap)
            blo[k], bhi[k] = _stance_range(L, C, k, tol, b_b)
    return status


@njit(cache=True)
def point_2d(data, xi: float):
    """``(status, M, L, C, active, blo, bhi)`` at ``xi``: the wrench map, every valid
    stance's envelope lines (the buffers ``L``, ``C`` of :func:`_line_buffers`) and
    exact b-range (the ballistic point kept), in new arrays (the Python path keeps
    them)."""
    cnt = data[11]
    pt = _point_buffers(cnt.shape[0], _line_width(cnt), _wrench_rows(data))
    status = _point(data, xi, pt)
    return status, pt[0], pt[1], pt[2], pt[3], pt[4], pt[5]


@njit(cache=True, inline="always")
def _stance_b(data, M, k: int, xi: float, L1, C1, b_b: float):
    """Stance ``k``'s ``(b_min, b_max)`` at ``xi`` alone (``M`` its wrench map, ``b_b``
    the ballistic ``b``), its lines formed in the one-stance buffers ``L1``, ``C1``: what
    :func:`_point` gives that stance, without the others."""
    (length, txb, txc, cb, cc, mass, g0, g1, H, h, off, cnt, E, e, e_off, e_cnt, e_tol,
     iv_lo, iv_hi, iv_k, eps, u_box, cap, tol, g2, eq_plain) = data
    valid = False
    for i in range(iv_lo.shape[0]):
        if iv_k[i] == k and iv_lo[i] <= xi <= iv_hi[i]:
            valid = True
            break
    if not valid:
        return EMPTY_LO, EMPTY_HI
    kind, mu, mb, r = _EQ_NONE, 0.0, 0.0, 0.0
    if e_cnt[k] > 0:
        kind, mu, mb, r = _equality_kind(E, e, e_off, e_cnt, e_tol, M, k, eq_plain)
    if kind == _EQ_EMPTY:
        return EMPTY_LO, EMPTY_HI
    if kind == _EQ_LINE:
        return _line_range(M, H, h, off, cnt, k, mu, mb, r, u_box, cap)
    _stance_lines(M, H, h, off, cnt, k, L1, C1, 0, eps, u_box, cap)
    return _stance_range(L1, C1, 0, tol, b_b)


@njit(cache=True, inline="always")
def _exact_slices(pt, b: float, tol: float, out_mask, lo, hi) -> None:
    """Exact ``(u_min, u_max)`` per stance at ``b`` into ``lo``, ``hi``: the line slice
    of the point ``pt`` where ``b`` is in the stance's range (to ``tol max(1, |b|)``),
    else empty; stances in ``out_mask`` empty."""
    L, C, active, blo, bhi = pt[1], pt[2], pt[3], pt[4], pt[5]
    for k in range(lo.shape[0]):
        if active[k]:
            lo[k], hi[k] = _slice_one(L, C, k, b)
        else:
            lo[k], hi[k] = EMPTY_LO, EMPTY_HI
    t = tol * max(1.0, abs(b))
    for k in range(lo.shape[0]):
        if blo[k] - t <= b <= bhi[k] + t:
            if lo[k] > hi[k]:
                hi[k] = lo[k]
        else:
            lo[k], hi[k] = EMPTY_LO, EMPTY_HI
        if out_mask[k]:
            lo[k], hi[k] = EMPTY_LO, EMPTY_HI


# Curve kinds of :func:`curve_at`: the MVC of a window, a stance's b_max or b_min.
CURVE_MVC = 0
CURVE_MAX = 1
CURVE_MIN = 2
# The same and the other integers the compiled callers pass as constants, as int64
# values: numba compiles a callee once per literal argument (``Literal[int](0)`` is a
# type of its own), which tripled the compile of the curve helpers.
_MVC = np.int64(CURVE_MVC)
_MAX = np.int64(CURVE_MAX)
_NO_K = np.int64(-1)
_I0 = np.int64(0)
_YES, _NO = np.bool_(True), np.bool_(False)


@njit(cache=True, _nrt=False)
def _curve_value(blo, bhi, kind: int, k: int, stances, cap: float) -> float:
    if kind == CURVE_MVC:
        if stances.shape[0] == 0:
            return -math.inf
        best = bhi[stances[0]]
        for i in range(1, stances.shape[0]):
            v = bhi[stances[i]]
            if v > best:
                best = v
        return min(cap, best)
    return bhi[k] if kind == CURVE_MAX else blo[k]


@njit(cache=True, _nrt=False)
def _curve_only(data, x: float, kind: int, k: int, stances, sc):
    """``(status, curve at x)`` (the rule of :func:`_curve_value` on :func:`_point`'s
    b-ranges): only the stances the curve reads are formed, in the scratch ``sc``."""
    (length, txb, txc, cb, cc, mass, g0, g1, H, h, off, cnt, E, e, e_off, e_cnt, e_tol,
     iv_lo, iv_hi, iv_k, eps, u_box, cap, tol, g2, eq_plain) = data
    M, L1, C1 = sc[0], sc[1], sc[2]
    _wrench_of(M, H, x, length, txb, txc, cb, cc, mass, g0, g1, g2)
    status = _ANSWERED
    if E.shape[0] > 0:  # the status of _point: a stance valid at x the kernels cannot answer
        for i in range(iv_lo.shape[0]):
            q = iv_k[i]
            if e_cnt[q] > 0 and iv_lo[i] <= x <= iv_hi[i] and _equality_kind(
                    E, e, e_off, e_cnt, e_tol, M, q, eq_plain)[0] == _EQ_OTHER:
                status = _FALLBACK
    b_b = ballistic_2d(M, mass, cap, tol)[1]
    mvc = kind == CURVE_MVC
    if mvc and stances.shape[0] == 0:
        return status, -math.inf
    # one loop over the stances read (the MVC's, or k alone): _stance_b is inlined
    # once, not once per case (each inlined copy is compiled again)
    best = -math.inf
    for i in range(stances.shape[0] if mvc else 1):
        lo, hi = _stance_b(data, M, stances[i] if mvc else k, x, L1, C1, b_b)
        if not mvc:
            return status, (hi if kind == CURVE_MAX else lo)
        if i == 0 or hi > best:
            best = hi
    return status, min(cap, best)


# Constants of the planner's curve rules (automaton.planner: _FD_STEP, _B_TOL, _TIE,
# _KINK), passed in so they stay defined in one place.
@njit(cache=True, _nrt=False)
def _own_slope(data, x: float, kind: int, k: int, stances, x_lo: float, x_hi: float,
               sigma: int, fd: float, kink: float, sc):
    """Central difference of a curve inside ``[x_lo, x_hi]`` with the planner's rules
    (one-sided at a kink on the travel side, where the curve ends one-sided)."""
    a = max(x - fd, x_lo)
    c = min(x + fd, x_hi)
    s_a, f_a = _curve_only(data, a, kind, k, stances, sc)
    s_c, f_c = _curve_only(data, c, kind, k, stances, sc)
    status = max(s_a, s_c)
    if sigma != 0 and kind != CURVE_MVC and math.isfinite(f_a) and math.isfinite(f_c) \
            and a < x < c:
        s_x, f_x = _curve_only(data, x, kind, k, stances, sc)
        status = max(status, s_x)
        left, right = (f_x - f_a) / (x - a), (f_c - f_x) / (c - x)
        if abs(left - right) > kink * (1.0 + abs(left) + abs(right)):
            return status, (right if sigma > 0 else left)
    if not math.isfinite(f_c) or not math.isfinite(f_a):
        s_x, f_x = _curve_only(data, x, kind, k, stances, sc)
        status = max(status, s_x)
        if math.isfinite(f_x) and math.isfinite(f_a) and a < x:
            return status, (f_x - f_a) / (x - a)
        if math.isfinite(f_x) and math.isfinite(f_c) and c > x:
            return status, (f_c - f_x) / (c - x)
        return status, 0.0
    return status, (f_c - f_a) / (c - a)


@njit(cache=True, _nrt=False)
def _slope(data, x: float, bhi, kind: int, k: int, stances, x_lo: float, x_hi: float,
           sigma: int, fd: float, b_tol: float, tie: float, kink: float, sc):
    """``d beta / d xi`` of a curve at ``x`` (``bhi``: the b-range tops at ``x``), the
    rules of :meth:`automaton.planner._Automaton.slope`: below the cap the MVC's slope
    is the steepest of the stance curves achieving it, on the cap 0."""
    cap = data[22]
    if kind == CURVE_MVC:
        if stances.shape[0] == 0:
            return _ANSWERED, 0.0
        beta = _curve_value(bhi, bhi, _MVC, _NO_K, stances, cap)
        if beta < cap * (1 - b_tol):
            best = bhi[stances[0]]
            for i in range(1, stances.shape[0]):
                if bhi[stances[i]] > best:
                    best = bhi[stances[i]]
            t = tie * max(1.0, abs(best))
            status, out = _ANSWERED, -math.inf
            for i in range(stances.shape[0]):
                kk = stances[i]
                if bhi[kk] >= best - t:
                    s, v = _own_slope(data, x, _MAX, kk, stances, x_lo, x_hi, _I0, fd,
                                      kink, sc)
                    status = max(status, s)
                    if v > out:
                        out = v
            return status, out
        s_a, f_a = _curve_only(data, max(x - fd, x_lo), _MVC, _NO_K, stances, sc)
        s_c, f_c = _curve_only(data, min(x + fd, x_hi), _MVC, _NO_K, stances, sc)
        if f_a >= cap * (1 - b_tol) and f_c >= cap * (1 - b_tol):
            return max(s_a, s_c), 0.0
    return _own_slope(data, x, kind, k, stances, x_lo, x_hi, sigma, fd, kink, sc)


# Label kinds of :func:`ff_2d`: none (no admissible slice), one stance holding the
# MVC alone, or the chatter pair (largest u_max, smallest u_min).
LABEL_NONE = 0
LABEL_ONE = 1
LABEL_PAIR = 2


@njit(cache=True, _nrt=False)
def _ff_point(data, x: float, stances, out_mask, x_lo: float, x_hi: float, side: float,
              m_tol: float, fd: float, b_tol: float, tie: float, kink: float, holds, ws):
    """FF at one ``x`` (see :func:`ff_2d`): ``(status, m0, m1, beta, d_beta, label_kind,
    label_a, label_b, min_speed)``, ``holds`` (one row per stance) filled in; ``ws``
    the buffers of :func:`_workspace`."""
    n = out_mask.shape[0]
    tol = data[23]
    pt, sl, sc = ws
    lo, hi = sl[0], sl[1]
    s = _point(data, x, pt)
    blo, bhi = pt[4], pt[5]
    beta = _curve_value(blo, bhi, _MVC, _NO_K, stances, data[22])
    ms = math.inf
    for q in range(stances.shape[0]):
        kk = stances[q]
        if blo[kk] <= bhi[kk] and blo[kk] < ms:
            ms = blo[kk]
    for kk in range(n):
        holds[kk] = False
    if not math.isfinite(beta) or beta <= 0:
        return s, -1.0, -1.0, beta, 0.0, LABEL_NONE, -1, -1, ms
    s2, d_beta = _slope(data, x, bhi, _MVC, _NO_K, stances, x_lo, x_hi, _I0, fd, b_tol, tie,
                        kink, sc)
    status = max(s, s2)
    n_ok = 0
    for attempt in range(2):  # just below the curve, else on it (one inlined copy)
        b_at = beta - side * max(1.0, beta) if attempt == 0 else beta
        _exact_slices(pt, b_at, tol, out_mask, lo, hi)
        for kk in range(n):
            if math.isfinite(hi[kk]):
                n_ok += 1
        if n_ok > 0:
            break
    if n_ok == 0:
        return status, -1.0, -1.0, beta, d_beta, LABEL_NONE, -1, -1, ms
    for kk in range(n):
        if lo[kk] != lo[kk] or hi[kk] != hi[kk]:
            return _FALLBACK, -1.0, -1.0, beta, d_beta, LABEL_NONE, -1, -1, ms
    need = 0.5 * d_beta
    t = m_tol * (1 + abs(need))
    top, bot = -math.inf, math.inf
    for kk in range(n):
        if math.isfinite(hi[kk]):
            if hi[kk] > top:
                top = hi[kk]
            if lo[kk] < bot:
                bot = lo[kk]
    m0 = top - need + t
    m1 = need - bot + t
    m0 = -1.0 if m0 != m0 else m0
    m1 = -1.0 if m1 != m1 else m1
    up, down = need + t, need - t
    best = -1
    for kk in range(n):
        if math.isfinite(hi[kk]) and lo[kk] <= up and hi[kk] >= down:
            holds[kk] = True
            if best < 0 or hi[kk] > hi[best]:
                best = kk
    if best >= 0:
        return status, m0, m1, beta, d_beta, LABEL_ONE, best, -1, ms
    i_hi, i_lo = 0, 0
    for kk in range(1, n):
        if hi[kk] > hi[i_hi]:
            i_hi = kk
        if lo[kk] < lo[i_lo]:
            i_lo = kk
    return status, m0, m1, beta, d_beta, LABEL_PAIR, i_hi, i_lo, ms


@njit(cache=True)
def ff_2d(data, xs, stances, out_mask, x_lo: float, x_hi: float, side: float, m_tol: float,
          fd: float, b_tol: float, tie: float, kink: float):
    """FF's margins on the MVC at every ``x`` of ``xs`` (one window), compiled.

    The rules of :meth:`automaton.follow.FollowSearch.ff_margins` and
    :meth:`automaton.context.Context.min_speed`: ``beta`` the MVC, ``need = beta' / 2``
    with ``tol = m_tol (1 + |need|)``, the exact slices of the window's stances just
    below the curve (``side`` relative; on it where nothing is admissible below),
    margins ``max u_max - need + tol`` (not forced to decelerate) and
    ``need - min u_min + tol`` (not forced to accelerate), NaN as -1; ``holds[i, k]``
    where stance ``k``'s slice contains ``need``.

    Returns ``(status, margins (N, 2), beta, d_beta, label_kind, label_a, label_b,
    holds (N, n), min_speed)``; status 1 (Python path) also where a slice is NaN.
    """
    N = xs.shape[0]
    n = out_mask.shape[0]
    status = np.zeros(N, np.int64)
    margins = np.full((N, 2), -1.0)
    beta = np.empty(N)
    d_beta = np.zeros(N)
    kind = np.zeros(N, np.int64)
    la = np.full(N, -1, np.int64)
    lb = np.full(N, -1, np.int64)
    holds = np.zeros((N, n), np.bool_)
    min_speed = np.full(N, math.inf)
    ws = _workspace(data)
    for i in range(N):
        (status[i], margins[i, 0], margins[i, 1], beta[i], d_beta[i], kind[i], la[i], lb[i],
         min_speed[i]) = _ff_point(data, xs[i], stances, out_mask, x_lo, x_hi, side, m_tol,
                                   fd, b_tol, tie, kink, holds[i], ws)
    return status, margins, beta, d_beta, kind, la, lb, holds, min_speed


# Scans of :func:`scan_mvc_2d`: FF along the MVC, or SA searching it.
SCAN_FF = 0
SCAN_SA = 1


@njit(cache=True, _nrt=False)
def _scan_margin(data, mode: int, x: float, stances, out_mask, x_lo, x_hi, rules, holds,
                 ws):
    """The scan's two margins at ``x`` (FF: not forced to decelerate / accelerate; SA:
    forced acceleration goes on / the MVC stays above the minimum speed), its sample
    ``(beta, d_beta, label)`` and status."""
    (s, m0, m1, beta, d_beta, kind, la, lb, ms) = _ff_point(
        data, x, stances, out_mask, x_lo, x_hi, rules[0], rules[1], rules[2], rules[3],
        rules[4], rules[5], holds, ws)
    if mode == SCAN_SA:
        if not math.isfinite(beta) or beta <= ms * (1 - 1e-9) - 1e-12 or beta <= 0:
            m0, m1 = 1.0, -1.0
        else:
            m0, m1 = -m1, 1.0
        d_beta, kind, la, lb = 0.0, LABEL_NONE, -1, -1
    return s, m0, m1, beta, d_beta, kind, la, lb


@njit(cache=True)
def _first_failing(data, mode: int, a: float, c: float, f_a: float, c0: float, c1: float,
                   sub_step: float, stances, out_mask, x_lo: float, x_hi: float, rules, holds,
                   ws):
    """The first sub-sample of the grid step ``[a, c]`` (``sub_step`` apart at most)
    whose scan margin fails: ``(status, z_ok, f_ok, z_no, margins at z_no)``, ``z_ok``
    the one before it (``a``, margin ``f_a``, for the first); where none fails, ``z_no``
    is ``c`` with its margins ``c0``, ``c1`` (the rule of
    :meth:`automaton.scans.Scans.first_bracket`)."""
    status = _ANSWERED
    n_sub = int(math.ceil(abs(c - a) / sub_step))
    z_ok, f_ok = a, f_a
    for r in range(1, n_sub):
        z = a + (c - a) * r / n_sub
        s, h0, h1 = _scan_margin(data, mode, z, stances, out_mask, x_lo, x_hi, rules, holds,
                                 ws)[:3]
        status = max(status, s)
        if min(h0, h1) <= 0:
            return status, z_ok, f_ok, z, h0, h1
        z_ok, f_ok = z, min(h0, h1)
    return status, z_ok, f_ok, c, c0, c1


@njit(cache=True)
def scan_mvc_2d(data, mode: int, xs, skip_start: bool, probe: float, stances, out_mask,
                x_lo: float, x_hi: float, rules, sub_step: float):
    """FF or SA along the MVC of one window over the grid ``xs``, compiled: the rules of
    :meth:`automaton.scans.Scans.scan` (a root between grid points by brentq with
    xtol 1e-13, rtol 1e-15, classified by the margin failing just past it).

    ``probe``: the point just past the start where a ``skip_start`` scan decides.
    ``rules``: (side, m_tol, fd_step, b_tol, tie, kink) of the planner. ``sub_step``:
    the step of the bracket's sub-samples (the first root of a grid step, see
    :meth:`automaton.scans.Scans.first_bracket`), and in SA of every grid step's
    (``sub_sample`` there).
    Returns ``(status, x_stop, failed margin or -1, samples x, beta, d_beta, label
    kind, label a, label b)``; status 1: the Python scan must answer.
    """
    n = out_mask.shape[0]
    holds = np.zeros(n, np.bool_)
    ws = _workspace(data)
    sx, sb, sd = [0.0], [0.0], [0.0]
    sk, sa, sl = [0], [0], [0]
    status = _ANSWERED
    m_count = xs.shape[0]
    x0 = xs[0]
    span = abs(xs[m_count - 1] - x0)
    sigma = 1.0 if xs[m_count - 1] >= x0 else -1.0
    s, a0, a1, b_, d_, k_, p_, q_ = _scan_margin(data, mode, x0, stances, out_mask, x_lo,
                                                 x_hi, rules, holds, ws)
    status = max(status, s)
    sx.append(x0)
    sb.append(b_)
    sd.append(d_)
    sk.append(k_)
    sa.append(p_)
    sl.append(q_)
    x_left = x0
    stop, failed = x0, -2
    if skip_start and span > 0:
        s, a0, a1 = _scan_margin(data, mode, probe, stances, out_mask, x_lo, x_hi, rules,
                                 holds, ws)[:3]
        status = max(status, s)
        if min(a0, a1) > 0:
            x_left = probe
        else:
            failed = 0 if a0 <= a1 else 1
    elif min(a0, a1) <= 0:
        failed = 0 if a0 <= a1 else 1
    if failed == -2:
        failed = -1
        stop = xs[m_count - 1]
        for i in range(1, m_count):
            x = xs[i]
            s, c0, c1, b_, d_, k_, p_, q_ = _scan_margin(data, mode, x, stances, out_mask, x_lo,
                                                         x_hi, rules, holds, ws)
            status = max(status, s)
            if mode == SCAN_SA and min(c0, c1) > 0:
                # SA: a forced stretch can end and start again inside one grid step
                # (Scans.scan's ``sub_sample``): the first sub-sample that fails ends
                # the step, bracketed from the one before it
                s, z_ok, _, z, h0, h1 = _first_failing(data, mode, x_left, x, 1.0, c0, c1,
                                                       sub_step, stances, out_mask, x_lo,
                                                       x_hi, rules, holds, ws)
                status = max(status, s)
                if min(h0, h1) <= 0:
                    x_left, x, c0, c1 = z_ok, z, h0, h1
            if min(c0, c1) <= 0:
                root = x_left
                s, e0, e1 = _scan_margin(data, mode, x_left, stances, out_mask, x_lo, x_hi,
                                         rules, holds, ws)[:3]
                status = max(status, s)
                f_left = min(e0, e1)
                if f_left > 0:
                    # The step's first root: its sub-samples bracket it (the first that
                    # fails and the one before); brentq on the whole step, and again on
                    # that bracket if it converged to a later root of the step.
                    s, z_ok, f_ok, z_no, n0, n1 = _first_failing(
                        data, mode, x_left, x, f_left, c0, c1, sub_step, stances, out_mask,
                        x_lo, x_hi, rules, holds, ws)
                    status = max(status, s)
                    for attempt in range(2):
                        f_x = min(c0, c1)
                        if f_x == 0:
                            root = x
                        else:
                            st = _brent_start(x_left, x, f_left, f_x, 1e-13, 1e-15)
                            root = x
                            for _ in range(BRENT_MAXITER):
                                done, z = _brent_next(st)
                                if done:
                                    root = z
                                    break
                                s, g0, g1 = _scan_margin(data, mode, z, stances, out_mask,
                                                         x_lo, x_hi, rules, holds, ws)[:3]
                                status = max(status, s)
                                st[_BR_FCUR] = min(g0, g1)
                                root = st[_BR_XCUR]
                        if attempt == 1 or min(z_ok, z_no) <= root <= max(z_ok, z_no):
                            break
                        x_left, f_left, x, c0, c1 = z_ok, f_ok, z_no, n0, n1
                s, r0, r1, b_, d_, k_, p_, q_ = _scan_margin(data, mode, root, stances,
                                                             out_mask, x_lo, x_hi, rules, holds,
                                                             ws)
                status = max(status, s)
                sx.append(root)
                sb.append(b_)
                sd.append(d_)
                sk.append(k_)
                sa.append(p_)
                sl.append(q_)
                if min(r0, r1) > 0:
                    z = root + sigma * 1e-12 * max(1.0, abs(root))
                    if (z - x) * sigma < 0:
                        s, z0, z1 = _scan_margin(data, mode, z, stances, out_mask, x_lo,
                                                 x_hi, rules, holds, ws)[:3]
                        status = max(status, s)
                    else:
                        z0, z1 = c0, c1
                    if min(z0, z1) <= 0:
                        r0, r1 = z0, z1
                    else:
                        r0, r1 = c0, c1
                stop, failed = root, (0 if r0 <= r1 else 1)
                break
            sx.append(x)
            sb.append(b_)
            sd.append(d_)
            sk.append(k_)
            sa.append(p_)
            sl.append(q_)
            x_left = x
    return (status, stop, failed, np.array(sx[1:]), np.array(sb[1:]), np.array(sd[1:]),
            np.array(sk[1:]), np.array(sa[1:]), np.array(sl[1:]))


@njit(cache=True, _nrt=False)
def _sample_curve(data, x: float, kind: int, k: int, stances, x_lo: float, x_hi: float,
                  fd: float, b_tol: float, tie: float, kink: float, ws):
    pt, sc = ws[0], ws[2]
    s = _point(data, x, pt)
    blo, bhi = pt[4], pt[5]
    c = _curve_value(blo, bhi, kind, k, stances, data[22])
    s2, d = _slope(data, x, bhi, kind, k, stances, x_lo, x_hi, _I0, fd, b_tol, tie, kink,
                   sc)
    return max(s, s2), c, d


@njit(cache=True)
def curve_fill_2d(data, kind: int, k: int, stances, x_lo: float, x_hi: float, xa, ca, da,
                  xb, cb, db, sample_step: float, min_h: float, kappa: float, u_tol: float,
                  fd: float, b_tol: float, tie: float, kink: float):
    """Points on a sliding curve or the MVC inside each sample interval, compiled.

    Interval ``i`` runs from ``(xa, ca, da)`` to ``(xb, cb, db)`` (abscissa, curve,
    slope ``d/dxi``): it gets ``ceil(|xb - xa| / sample_step) - 1`` evenly spaced points
    on the exact curve, and then, up to 8 times, the midpoint of every sub-interval
    longer than ``min_h`` whose chord misses the curve by more than ``u_tol``
    (``|chord slope - beta'(mid)| / 2 + kappa |chord mean - beta(mid)|``, the rule of
    the planner's ``_refine_curve``). Returns ``(status, z, beta, slope, counts)``: the
    interior points of all intervals in order, ``counts[i]`` of them in interval ``i``.
    """
    m_int = xa.shape[0]
    counts = np.zeros(m_int, np.int64)
    ws = _workspace(data)
    zs, cs, ds = [0.0], [0.0], [0.0]
    status = _ANSWERED
    for i in range(m_int):
        n = max(1, int(math.ceil(abs(xb[i] - xa[i]) / sample_step)))
        X = np.empty(n + 1)
        C = np.empty(n + 1)
        D = np.empty(n + 1)
        X[0], C[0], D[0] = xa[i], ca[i], da[i]
        for m in range(1, n):
            z = xa[i] + (xb[i] - xa[i]) * m / n
            s, c, d = _sample_curve(data, z, kind, k, stances, x_lo, x_hi, fd, b_tol, tie,
                                    kink, ws)
            status = max(status, s)
            X[m], C[m], D[m] = z, c, d
        X[n], C[n], D[n] = xb[i], cb[i], db[i]
        for _ in range(8):
            size = X.shape[0]
            X2 = np.empty(2 * size - 1)
            C2 = np.empty(2 * size - 1)
            D2 = np.empty(2 * size - 1)
            X2[0], C2[0], D2[0] = X[0], C[0], D[0]
            w = 1
            split = False
            for q in range(size - 1):
                h = X[q + 1] - X[q]
                if abs(h) > min_h:
                    zm = 0.5 * (X[q] + X[q + 1])
                    s, cm, dm = _sample_curve(data, zm, kind, k, stances, x_lo, x_hi, fd,
                                              b_tol, tie, kink, ws)
                    status = max(status, s)
                    miss = 0.5 * abs((C[q + 1] - C[q]) / h - dm) \
                        + kappa * abs(0.5 * (C[q] + C[q + 1]) - cm)
                    if math.isfinite(cm) and miss > u_tol:
                        X2[w], C2[w], D2[w] = zm, cm, dm
                        w += 1
                        split = True
                X2[w], C2[w], D2[w] = X[q + 1], C[q + 1], D[q + 1]
                w += 1
            X, C, D = X2[:w], C2[:w], D2[:w]
            if not split:
                break
        order = np.argsort(X, kind="mergesort")
        if X[0] > X[X.shape[0] - 1]:
            order = order[::-1]
        for q in range(1, X.shape[0] - 1):
            zs.append(X[order[q]])
            cs.append(C[order[q]])
            ds.append(D[order[q]])
        counts[i] = X.shape[0] - 2
    return status, np.array(zs[1:]), np.array(cs[1:]), np.array(ds[1:]), counts


# -- AF / DB extremal arcs: RK45 with dense output and terminal events ---------------
# The Dormand-Prince 5(4) pair with the step control, error norm, initial step and
# quartic dense output of scipy.integrate's RK45, and scipy's rule for events
# (a sign change g <= 0 -> g >= 0 between step ends, the root by Brent's method on
# the dense output to 4 eps): the same steps and event points as
# ``solve_ivp(method="RK45", dense_output=True)`` to rounding, without a Python
# call per step.
_RK_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
_RK_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]])
_RK_B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
_RK_E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525,
                  1 / 40])
_RK_P = np.array([
    [1.0, -8048581381 / 2820520608, 8663915743 / 2820520608,
     -12715105075 / 11282082432],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 131558114200 / 32700410799, -68118460800 / 10900136933,
     87487479700 / 32700410799],
    [0.0, -1754552775 / 470086768, 14199869525 / 1410260304,
     -10690763975 / 1880347072],
    [0.0, 127303824393 / 49829197408, -318862633887 / 49829197408,
     701980252875 / 199316789632],
    [0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423]])
_EPS = np.finfo(np.float64).eps
# Event slots of an arc (the planner's names in this order): own top, own floor,
# speed cap, best-stance change, zero speed, back over a curve left, intersection
# with the forward trajectory.
N_EVENTS = 7
E_TOP, E_BOT, E_CAP, E_BETTER, E_ZERO, E_BACK, E_INT = 0, 1, 2, 3, 4, 5, 6
# Run outcomes besides the solver's 0 (end reached) / 1 (event): the Python path
# must redo the arc (an equality row, or a stiff stretch for LSODA).
RUN_FALLBACK = 2
RUN_STIFF = 3
RUN_FAILED = -1


@njit(cache=True, _nrt=False)
def _hermite_eval(xk, ck, x: float) -> float:
    """A piecewise cubic (scipy PPoly layout: ``ck`` (4, m), highest power first) at x."""
    i = np.searchsorted(xk, x, side="right") - 1
    i = min(max(i, 0), xk.shape[0] - 2)
    d = x - xk[i]
    return ((ck[0, i] * d + ck[1, i]) * d + ck[2, i]) * d + ck[3, i]


@njit(cache=True, _nrt=False)
def _quartic(seg_t, seg_h, seg_y, seg_q, s: int, t: float, p, fused: bool) -> float:
    """Step ``s``'s dense output at ``t``, rounded as scipy's ``h Q . p + y_old`` (the
    ``Q . p`` a ddot); ``p``: scratch of 4 floats (no allocation per point)."""
    x = (t - seg_t[s]) / seg_h[s]
    p[0] = x
    p[1] = p[0] * x
    p[2] = p[1] * x
    p[3] = p[2] * x
    return seg_h[s] * _ddot(seg_q[s], p, np.int64(4), fused) + seg_y[s]


@njit(cache=True, _nrt=False)
def _dense_eval(seg_t, seg_h, seg_y, seg_q, ts, t: float, p, fused: bool) -> float:
    """One RK45 run's dense output at ``t`` (scipy's OdeSolution segment rule)."""
    nseg = seg_t.shape[0]
    s = np.searchsorted(ts, t, side="left") - 1
    return _quartic(seg_t, seg_h, seg_y, seg_q, min(max(s, 0), nseg - 1), t, p, fused)


@njit(cache=True, _nrt=False)
def _composite_step(r0: int, r1: int, run_start, seg_lo, seg_hi, ts_lo, ts_all,
                    eta: float) -> int:
    """The step (global segment index) of runs ``r0 .. r1 - 1`` of consecutive RK45 runs
    (each: its start in ``eta``, its segments ``seg_lo[r]:seg_hi[r]`` and step ends from
    ``ts_lo[r]``) that answers ``eta``: the run by its start (the last one starting at
    or before ``eta``), then scipy's OdeSolution rule in that run; binary searches in
    place of array views (evaluated inside event root finding and per sample)."""
    lo, hi = r0, r1
    while lo < hi:
        mid = (lo + hi) // 2
        if run_start[mid] <= eta:
            lo = mid + 1
        else:
            hi = mid
    r = min(max(lo - 1, r0), r1 - 1)
    a, nseg, t0 = seg_lo[r], seg_hi[r] - seg_lo[r], ts_lo[r]
    lo, hi = 0, nseg + 1  # searchsorted(ts, eta, side="left") in the run's step ends
    while lo < hi:
        mid = (lo + hi) // 2
        if ts_all[t0 + mid] < eta:
            lo = mid + 1
        else:
            hi = mid
    return a + min(max(lo - 1, 0), nseg - 1)


@njit(cache=True, _nrt=False)
def _composite_at(r0: int, r1: int, run_start, seg_lo, seg_hi, ts_lo, seg_t, seg_h, seg_y,
                  seg_q, ts_all, eta: float, p, fused: bool) -> float:
    """Runs ``r0 .. r1 - 1`` of consecutive RK45 runs at ``eta`` (:func:`_composite_step`,
    then the arithmetic of :func:`_dense_eval`)."""
    s = _composite_step(r0, r1, run_start, seg_lo, seg_hi, ts_lo, ts_all, eta)
    return _quartic(seg_t, seg_h, seg_y, seg_q, s, eta, p, fused)


@njit(cache=True)
def composite_many(run_start, seg_lo, seg_hi, ts_lo, seg_t, seg_h, seg_y, seg_q, ts_all,
                   etas, fused: bool):
    """:func:`_composite_at` of all runs at every ``eta`` of ``etas``."""
    out = np.empty(etas.shape[0])
    p = np.empty(4)
    n = run_start.shape[0]
    for i in range(etas.shape[0]):
        out[i] = _composite_at(_I0, n, run_start, seg_lo, seg_hi, ts_lo, seg_t, seg_h, seg_y,
                               seg_q, ts_all, etas[i], p, fused)
    return out


@njit(cache=True, _nrt=False)
def _reference(ref, x: float, p) -> float:
    """The forward trajectory ``b(xi)`` of DB's intersection event, capped at ``cap``.

    One part per forward piece (chosen by its start in ``xi``): a cubic Hermite of
    its samples (``kind`` 1, scipy's PPoly layout) or the dense output of its RK45
    runs (``kind`` 0) in the piece's own ``eta = sigma (xi - x0)`` clipped to
    ``[0, span]``, the run chosen by its start in ``eta``; ``p``: 4 floats of scratch.
    """
    (starts, kinds, sigmas, x0s, spans, run_lo, run_hi, run_start, seg_lo, seg_hi,
     ts_lo, seg_t, seg_h, seg_y, seg_q, ts_all, herm_lo, herm_hi, herm_x, herm_c,
     cap, fused) = ref
    i = max(np.searchsorted(starts, x, side="right") - 1, 0)
    if kinds[i] == 0:
        eta = min(max(sigmas[i] * (x - x0s[i]), 0.0), spans[i])
        v = _composite_at(run_lo[i], run_hi[i], run_start, seg_lo, seg_hi, ts_lo, seg_t,
                          seg_h, seg_y, seg_q, ts_all, eta, p, fused)
    else:
        a, c = herm_lo[i], herm_hi[i]
        v = _hermite_eval(herm_x[a:c + 1], herm_c[:, a:c], x)
    return min(v, cap)


@njit(cache=True)
def u_extended_one_2d(data, x: float, b: float, k: int):
    """``(status, u_min, u_max)`` of stance ``k`` at ``(x, b)`` from its own rows, the
    continuous extension of :func:`u_one_2d` (empty where an equality row is
    trivially infeasible; status 1 where one is a real line)."""
    return _u_extended_one(data, x, b, k, np.empty((_wrench_rows(data), 3)))


@njit(cache=True, inline="always")
def _u_extended_one(data, x: float, b: float, k: int, M):
    """:func:`u_extended_one_2d` with ``M`` (3 x 3) the buffer of the wrench map."""
    (length, txb, txc, cb, cc, mass, g0, g1, H, h, off, cnt, E, e, e_off, e_cnt, e_tol,
     iv_lo, iv_hi, iv_k, eps, u_box, cap, tol, g2, eq_plain) = data
    _wrench_of(M, H, x, length, txb, txc, cb, cc, mass, g0, g1, g2)
    if e_cnt[k] > 0:
        kind, mu, mb, r = _equality_kind(E, e, e_off, e_cnt, e_tol, M, k, eq_plain)
        if kind == _EQ_OTHER:
            return _FALLBACK, EMPTY_LO, EMPTY_HI
        if kind == _EQ_EMPTY:
            return _ANSWERED, EMPTY_LO, EMPTY_HI
        if kind == _EQ_LINE:  # on the line, continued in b (FacesEngine._on_line)
            v = (r - mb * b) / mu
            return _ANSWERED, v, v
    lo, hi = u_one_2d(M, H, h, off[k], cnt[k], eps, u_box, b)
    return _ANSWERED, lo, hi


@njit(cache=True, inline="always")
def _rhs(data, k: int, sigma: int, x: float, b: float, M):
    """``(status, 2 p)``: the extremal's ``db/deta`` with ``p = u_max,k`` forward,
    ``-u_min,k`` backward (the continuous extension of the stance's rows; 0 where
    the stance is empty); ``M``: a 3 x 3 buffer."""
    status, lo, hi = _u_extended_one(data, x, b, k, M)
    v = hi if sigma > 0 else -lo
    if not math.isfinite(v):
        v = 0.0
    return status, 2.0 * v


@njit(cache=True, _nrt=False)
def _rhs_once(data, k: int, sigma: int, x: float, b: float, M):
    """:func:`_rhs`, not inlined (and without reference counting): every caller's
    right-hand side, compiled once; in the RK45 stage loop this call costs less than
    the inlined copy's counting of the arrays it unpacks from ``data``."""
    return _rhs(data, k, sigma, x, b, M)


@njit(cache=True, _nrt=False)
def _events(data, arc, ref, eta: float, b: float, out, ws):
    """The arc's event values at ``(eta, b)`` into ``out`` (armed: ``-1`` before
    ``arm[i]``, less ``offset[i]`` after; slots not in use ``-1``); returns the status.
    ``ws``: the buffers of :func:`_workspace`."""
    (k, sigma, x0, b_floor, m_tol, others, ending, soon, k_left, kind_left, use_ref,
     r_lo, r_hi, arm, offset, used, _) = arc
    x = x0 + sigma * eta
    pt, sl, sc = ws
    status = _point(data, x, pt)
    L, C, active, blo, bhi = pt[1], pt[2], pt[3], pt[4], pt[5]
    cap, tol = data[22], data[23]
    for i in range(N_EVENTS):
        out[i] = -1.0
    out[E_TOP] = b - bhi[k] if math.isfinite(bhi[k]) else 1.0
    out[E_BOT] = blo[k] - b if math.isfinite(blo[k]) else 1.0
    out[E_CAP] = b - cap
    out[E_ZERO] = b_floor - b
    if others.shape[0] > 0:
        lo, hi, no_mask = sl
        _exact_slices(pt, b, tol, no_mask, lo, hi)
        if active[k]:
            lo_k, hi_k = _slice_one(L, C, k, b)
        else:
            lo_k, hi_k = EMPTY_LO, EMPTY_HI
        pk = hi_k if sigma > 0 else -lo_k
        best = -math.inf
        first = True
        for q in range(others.shape[0]):
            i = others[q]
            if eta > soon or not ending[i]:
                v = hi[i] if sigma > 0 else -lo[i]
                if first or v > best:
                    best = v
                    first = False
        if not math.isfinite(best):
            out[E_BETTER] = -1.0
        elif not math.isfinite(pk):
            out[E_BETTER] = 1.0 if pk < 0 else -1.0
        else:
            out[E_BETTER] = best - pk - m_tol * (1 + abs(pk))
    if kind_left != 0:
        v = bhi[k_left] - b if kind_left == CURVE_MAX else b - blo[k_left]
        out[E_BACK] = v if math.isfinite(v) else -1.0
    if use_ref:
        out[E_INT] = -1.0 if (x < r_lo or x > r_hi) else b - _reference(ref, x, sc[3])
    for i in range(N_EVENTS):
        if not used[i]:
            out[i] = -1.0
        elif eta >= arm[i]:
            out[i] = out[i] - offset[i]
        else:
            out[i] = -1.0
    return status


@njit(cache=True)
def arc_values(data, arc, ref, eta: float, b: float):
    """``(status, db/deta, event values)`` of an arc at one point (for the arming rule)."""
    out = np.empty(N_EVENTS)
    ws = _workspace(data)
    s1 = _events(data, arc, ref, eta, b, out, ws)
    s2, f = _rhs_once(data, arc[0], arc[1], arc[2] + arc[1] * eta, b, ws[2][0])
    return max(s1, s2), f, out


# Brent's method as scipy's brentq iterates it (its C core, step for step), as a state
# machine so that every compiled caller evaluates its own function: ``st`` holds
# (xpre, xcur, xblk, fpre, fcur, fblk, spre, scur, xtol, rtol).
_BR_XPRE, _BR_XCUR, _BR_XBLK, _BR_FPRE, _BR_FCUR, _BR_FBLK, _BR_SPRE, _BR_SCUR = range(8)
BRENT_MAXITER = 100


@njit(cache=True)
def _brent_start(xa: float, xb: float, fa: float, fb: float, xtol: float, rtol: float):
    """The state for a root in ``[xa, xb]`` (``f(xa) = fa``, ``f(xb) = fb``)."""
    st = np.zeros(10)
    st[_BR_XPRE], st[_BR_XCUR], st[_BR_FPRE], st[_BR_FCUR] = xa, xb, fa, fb
    st[8], st[9] = xtol, rtol
    return st


@njit(cache=True, _nrt=False)
def _brent_next(st):
    """One iteration: ``(True, root)`` when converged, else ``(False, x)`` with the
    next abscissa, whose value the caller stores in ``st[_BR_FCUR]``."""
    xpre, xcur, xblk = st[_BR_XPRE], st[_BR_XCUR], st[_BR_XBLK]
    fpre, fcur, fblk = st[_BR_FPRE], st[_BR_FCUR], st[_BR_FBLK]
    spre, scur = st[_BR_SPRE], st[_BR_SCUR]
    xtol, rtol = st[8], st[9]
    if fpre != 0 and fcur != 0 and (fpre < 0) != (fcur < 0):
        xblk, fblk = xpre, fpre
        spre = scur = xcur - xpre
    if abs(fblk) < abs(fcur):
        xpre, xcur, xblk = xcur, xblk, xcur
        fpre, fcur, fblk = fcur, fblk, fcur
    delta = (xtol + rtol * abs(xcur)) / 2
    sbis = (xblk - xcur) / 2
    if fcur == 0 or abs(sbis) < delta:
        return True, xcur
    if abs(spre) > delta and abs(fcur) < abs(fpre):
        if xpre == xblk:
            stry = -fcur * (xcur - xpre) / (fcur - fpre)
        else:
            dpre = (fpre - fcur) / (xpre - xcur)
            dblk = (fblk - fcur) / (xblk - xcur)
            stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
        if 2 * abs(stry) < min(abs(spre), 3 * abs(sbis) - delta):
            spre, scur = scur, stry
        else:
            spre, scur = sbis, sbis
    else:
        spre, scur = sbis, sbis
    xpre, fpre = xcur, fcur
    if abs(scur) > delta:
        xcur += scur
    else:
        xcur += delta if sbis > 0 else -delta
    st[_BR_XPRE], st[_BR_XCUR], st[_BR_XBLK] = xpre, xcur, xblk
    st[_BR_FPRE], st[_BR_FBLK] = fpre, fblk
    st[_BR_SPRE], st[_BR_SCUR] = spre, scur
    return False, xcur


@njit(cache=True)
def _brent_event(data, arc, ref, i: int, seg_t, seg_h, seg_y, seg_q, ts, xa: float,
                 xb: float, buf, ws):
    """Root of event ``i`` on the dense output in ``[xa, xb]`` (solve_ivp's rule:
    brentq with xtol = rtol = 4 eps).

    The event is evaluated at one call site (``xa``, ``xb``, then Brent's abscissae),
    so its compiled code appears once here."""
    st = _brent_start(xa, xb, 0.0, 0.0, 4 * _EPS, 4 * _EPS)
    x, fa = xb, 0.0
    for j in range(BRENT_MAXITER + 2):
        z = xa if j == 0 else (xb if j == 1 else x)
        b = _dense_eval(seg_t, seg_h, seg_y, seg_q, ts, z, buf[N_EVENTS:], arc[16])
        _events(data, arc, ref, z, b, buf, ws)
        if j == 0:
            fa = buf[i]
            continue
        if j == 1:
            if fa == 0:
                return xa
            if buf[i] == 0:
                return xb
            st[_BR_FPRE], st[_BR_FCUR] = fa, buf[i]
        else:
            st[_BR_FCUR] = buf[i]
            if j == BRENT_MAXITER + 1:
                break
        done, x = _brent_next(st)
        if done:
            return x
    return st[_BR_XCUR]


@njit(cache=True)
def _rk45_run(data, arc, ref, t0: float, t_bound: float, y0: float, first_step: float,
              max_step: float, rtol: float, atol: float, max_steps: int):
    """One solve_ivp(RK45) run from ``(t0, y0)`` to ``t_bound`` with the arc's events
    (all terminal, direction +1). ``first_step`` <= 0: scipy's initial step rule.

    Returns ``(status, fired event or -1, ts, ys, seg_t, seg_h, seg_y, seg_q)``: the
    step ends (the last one the event root), the per-step dense output; status
    ``RUN_STIFF`` as soon as the run has more than ``max_steps`` points.
    """
    k, sigma, x0, fused = arc[0], arc[1], arc[2], arc[16]
    ts = [t0]
    ys = [y0]
    st_t = [0.0]
    st_h = [0.0]
    st_y = [0.0]
    st_q = [np.zeros(4)]
    empty = np.zeros(0)
    K = np.empty(7)
    ws = _workspace(data)
    M = ws[2][0]  # the right-hand side's wrench map (never nested in an event)
    s, f = _rhs_once(data, k, sigma, x0 + sigma * t0, y0, M)
    if s != _ANSWERED:
        return RUN_FALLBACK, -1, empty, empty, empty, empty, empty, np.zeros((0, 4))
    interval = abs(t_bound - t0)
    if first_step > 0:
        h_abs = first_step
    elif interval == 0.0:
        h_abs = 0.0
    else:
        scale = atol + abs(y0) * rtol
        d0 = math.sqrt((y0 / scale) * (y0 / scale))
        d1 = math.sqrt((f / scale) * (f / scale))
        h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
        h0 = min(h0, interval)
        s, f1 = _rhs_once(data, k, sigma, x0 + sigma * (t0 + h0), y0 + h0 * f, M)
        if s != _ANSWERED:
            return RUN_FALLBACK, -1, empty, empty, empty, empty, empty, np.zeros((0, 4))
        d2 = math.sqrt(((f1 - f) / scale) * ((f1 - f) / scale)) / h0
        if d1 <= 1e-15 and d2 <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / max(d1, d2)) ** (1 / 5)
        h_abs = min(100 * h0, h1, interval, max_step)
    g = np.empty(N_EVENTS)
    g_new = np.empty(N_EVENTS)
    buf = np.empty(N_EVENTS + 4)  # event values, then the dense output's scratch
    if _events(data, arc, ref, t0, y0, g, ws) != _ANSWERED:
        return RUN_FALLBACK, -1, empty, empty, empty, empty, empty, np.zeros((0, 4))
    t, y = t0, y0
    status, fired = -5, -1
    n_steps = 0
    while status == -5:
        if t == t_bound:
            status = 0
            break
        min_step = 10 * abs(np.nextafter(t, np.inf) - t)
        if h_abs > max_step:
            h_abs = max_step
        elif h_abs < min_step:
            h_abs = min_step
        rejected = False
        while True:
            if h_abs < min_step:
                status = RUN_FAILED
                break
            t_new = t + h_abs
            if t_new - t_bound > 0:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            K[0] = f
            bad = False
            # The stage sums round as the dot products of scipy's rk_step (ddot): a
            # plain loop rounds differently, and the step control turns that into a
            # different step sequence.
            # Stages 1-5, then (st = 6) the step's end, its value the next step's f:
            # one call site of the right-hand side.
            y_new = y
            for st in range(1, 7):
                if st < 6:
                    t_st = t + _RK_C[st] * h
                    y_st = y + _ddot(K, _RK_A[st], st, fused) * h
                else:
                    t_st = t + h
                    y_new = y + h * _ddot(K, _RK_B, np.int64(6), fused)
                    y_st = y_new
                s, K[st] = _rhs_once(data, k, sigma, x0 + sigma * t_st, y_st, M)
                bad = bad or s != _ANSWERED
            if bad:
                return RUN_FALLBACK, -1, empty, empty, empty, empty, empty, np.zeros((0, 4))
            f_new = K[6]
            scale = atol + max(abs(y), abs(y_new)) * rtol
            e_n = _ddot(K, _RK_E, np.int64(7), fused) * h / scale
            error_norm = math.sqrt(e_n * e_n)  # scipy's RMS norm of one component
            if error_norm < 1:
                if error_norm == 0:
                    factor = 10.0
                else:
                    factor = min(10.0, 0.9 * error_norm ** (-1 / 5))
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            h_abs *= max(0.2, 0.9 * error_norm ** (-1 / 5))
            rejected = True
        if status == RUN_FAILED:
            break
        q4 = np.dot(K, _RK_P)  # BLAS gemv, as numpy's K.T . P
        st_t.append(t)
        st_h.append(h)
        st_y.append(y)
        st_q.append(q4)
        t_old = t
        t, y, f = t_new, y_new, f_new
        n_steps += 1
        if t - t_bound >= 0:
            status = 0
        if _events(data, arc, ref, t, y, g_new, ws) != _ANSWERED:
            return RUN_FALLBACK, -1, empty, empty, empty, empty, empty, np.zeros((0, 4))
        # events that changed sign upwards in this step: the earliest root ends the run
        crossed = False
        for i in range(N_EVENTS):
            if g[i] <= 0 and g_new[i] >= 0:
                crossed = True
        if crossed:
            n_seg = len(st_t) - 1
            seg_t = np.array(st_t[1:])
            seg_h = np.array(st_h[1:])
            seg_y = np.array(st_y[1:])
            seg_q = np.empty((n_seg, 4))
            for r in range(n_seg):
                seg_q[r] = st_q[r + 1]
            ts_arr = np.array(ts + [t])
            root, which = math.inf, -1
            for i in range(N_EVENTS):
                if g[i] <= 0 and g_new[i] >= 0:
                    r_i = _brent_event(data, arc, ref, i, seg_t, seg_h, seg_y, seg_q, ts_arr,
                                       t_old, t, buf, ws)
                    if r_i < root:
                        root, which = r_i, i
            status, fired = 1, which
            t = root
            y = _dense_eval(seg_t, seg_h, seg_y, seg_q, ts_arr, t, buf[N_EVENTS:], fused)
        for i in range(N_EVENTS):
            g[i] = g_new[i]
        if len(ts) > 1 and ts[len(ts) - 1] == t:
            st_t.pop()
            st_h.pop()
            st_y.pop()
            st_q.pop()
        else:
            ts.append(t)
            ys.append(y)
        if len(ts) > max_steps:
            status = RUN_STIFF  # the caller retries with LSODA
    n_seg = len(st_t) - 1
    seg_q = np.empty((n_seg, 4))
    for r in range(n_seg):
        seg_q[r] = st_q[r + 1]
    return (status, fired, np.array(ts), np.array(ys), np.array(st_t[1:]),
            np.array(st_h[1:]), np.array(st_y[1:]), seg_q)


# The defect test's central difference of the dense output, at most this fraction of
# the step (the probes sit at 0.25-0.75 of it): the slope of the step's own quartic,
# also on steps shorter than the difference's 1e-7 (m, scaled by the run's length).
DEFECT_FD = 0.2


@njit(cache=True)
def defect_2d(data, arc, ref, seg_t, seg_h, seg_y, seg_q, ts, probes_at, u_tol: float,
              floor: float, probe_events: bool) -> int:
    """First step of a run longer than ``floor`` whose dense output misses the ODE by
    more than ``u_tol`` (m/s^2) at a probe (fractions ``probes_at`` of the step), or
    -1: ``|db/deta / 2 - p|`` with the slope a central difference of the output
    (the planner's defect control, see its ``_solve``). -2: an equality row.
    ``probe_events``: also a step where an event below zero at the step's start is
    at or above it at a probe (a crossing and its return inside one step, which the
    step ends do not see: :func:`automaton.integration.first_defective_step`)."""
    n = ts.shape[0]
    if n < 2:
        return -1
    d_run = 1e-7 * max(1.0, ts[n - 1])
    k, sigma, x0, fused = arc[0], arc[1], arc[2], arc[16]
    p = np.empty(4)
    M = np.empty((_wrench_rows(data), 3))
    g0 = np.empty(N_EVENTS)
    g = np.empty(N_EVENTS)
    ws = _workspace(data)
    for i in range(n - 1):
        h = ts[i + 1] - ts[i]
        # inside the step: its own quartic's slope (a step of no length is never tested)
        d = min(d_run, DEFECT_FD * h) if h > 0.0 else d_run
        worst = 0.0
        for q in range(probes_at.shape[0]):
            e = ts[i] + h * probes_at[q]
            v = _dense_eval(seg_t, seg_h, seg_y, seg_q, ts, e, p, fused)
            slope = (_dense_eval(seg_t, seg_h, seg_y, seg_q, ts, e + d, p, fused)
                     - _dense_eval(seg_t, seg_h, seg_y, seg_q, ts, e - d, p, fused)) / (2 * d)
            s, f = _rhs_once(data, k, sigma, x0 + sigma * e, v, M)
            if s != _ANSWERED:
                return -2
            dev = abs(0.5 * slope - 0.5 * f)
            if dev > worst:
                worst = dev
        if worst > u_tol and h > floor:
            return i
        if probe_events and h > floor:
            y_i = _dense_eval(seg_t, seg_h, seg_y, seg_q, ts, ts[i], p, fused)
            if _events(data, arc, ref, ts[i], y_i, g0, ws) != _ANSWERED:
                return -2
            for q in range(probes_at.shape[0]):
                e = ts[i] + h * probes_at[q]
                v = _dense_eval(seg_t, seg_h, seg_y, seg_q, ts, e, p, fused)
                if _events(data, arc, ref, e, v, g, ws) != _ANSWERED:
                    return -2
                for j in range(N_EVENTS):
                    if g0[j] < 0 and g[j] >= 0:
                        return i
    return -1


@njit(cache=True)
def dense_many(seg_t, seg_h, seg_y, seg_q, ts, etas):
    """A run's dense output at every ``eta`` of ``etas`` (the segment rule of
    :func:`_dense_eval`; the quartic by Horner, within an ulp of the ddot form: the
    output samples, which no step control or root depends on)."""
    out = np.empty(etas.shape[0])
    nseg = seg_t.shape[0]
    for i in range(etas.shape[0]):
        t = etas[i]
        s = np.searchsorted(ts, t, side="left") - 1
        s = min(max(s, 0), nseg - 1)
        x = (t - seg_t[s]) / seg_h[s]
        q = seg_q[s]
        out[i] = seg_h[s] * ((((q[3] * x + q[2]) * x + q[1]) * x + q[0]) * x) + seg_y[s]
    return out


@njit(cache=True)
def resolvable_keep(etas, h_min):
    """Indices of the samples to keep so that no interval is shorter than ``h_min``
    (per sample; the first and last always kept): the planner's ``_resolvable``."""
    n = etas.shape[0]
    keep = np.empty(n, np.int64)
    keep[0] = 0
    m = 1
    for i in range(1, n - 1):
        if etas[i] - etas[keep[m - 1]] >= h_min[i]:
            keep[m] = i
            m += 1
    last = n - 1
    if m > 1 and etas[last] - etas[keep[m - 1]] < h_min[last]:
        m -= 1
    keep[m] = last
    return keep[:m + 1]


@njit(cache=True)
def query_sweep_2d(data, xs, frac: float) -> float:
    """One automaton query per ``x`` of ``xs`` inside compiled code (what the compiled
    scans and arcs pay per point, for the benchmarks): every valid stance's b-range
    (:func:`point_2d`) and its exact slice at ``frac`` of the largest ``b_max``.
    Returns a checksum of the slices (so the work is not optimised away)."""
    n = data[11].shape[0]
    pt, sl, _ = _workspace(data)
    lo, hi, none = sl
    bhi = pt[5]
    acc = 0.0
    for i in range(xs.shape[0]):
        _point(data, xs[i], pt)
        top = 0.0
        for k in range(n):
            if math.isfinite(bhi[k]) and bhi[k] > top:
                top = bhi[k]
        _exact_slices(pt, frac * top, data[23], none, lo, hi)
        for k in range(n):
            if math.isfinite(hi[k]):
                acc += hi[k] - lo[k]
    return acc


@njit(cache=True, _nrt=False)
def _sample_at(packed, eta: float) -> float:
    """The runs' dense output at ``eta`` for the output samples: the step of
    :func:`_composite_step` and the quartic by Horner (within an ulp of the ddot form;
    no step control or root depends on samples)."""
    run_start, seg_lo, seg_hi, ts_lo, seg_t, seg_h, seg_y, seg_q, ts_all = packed
    s = _composite_step(_I0, run_start.shape[0], run_start, seg_lo, seg_hi, ts_lo, ts_all, eta)
    x = (eta - seg_t[s]) / seg_h[s]
    q = seg_q[s]
    return seg_h[s] * ((((q[3] * x + q[2]) * x + q[1]) * x + q[0]) * x) + seg_y[s]


@njit(cache=True)
def _arc_into(packed, etas, span: float, h: float, bs, ds, need_b, with_d: bool) -> None:
    """``b`` (where ``need_b``) and, ``with_d``, its central difference (step ``h``,
    clipped to ``[0, span]``) of an arc's runs at every ``eta`` into ``bs``, ``ds`` (the
    rule of the planner's ``arc_samples``)."""
    for i in range(etas.shape[0]):
        e = etas[i]
        if need_b[i]:
            bs[i] = _sample_at(packed, e)
        if with_d:
            e_hi = min(max(e + h, 0.0), span)
            e_lo = min(max(e - h, 0.0), span)
            ds[i] = (_sample_at(packed, e_hi) - _sample_at(packed, e_lo)) / (e_hi - e_lo)


@njit(cache=True)
def _arc_sample(packed, etas, span: float, h: float):
    """``(b, db/deta)`` of :func:`_arc_into` at every ``eta``, in new arrays."""
    m = etas.shape[0]
    bs = np.empty(m)
    ds = np.empty(m)
    _arc_into(packed, etas, span, h, bs, ds, np.ones(m, np.bool_), _YES)
    return bs, ds


@njit(cache=True)
def _kept_values(old, b_old, etas, bs):
    """Into ``bs``, the values ``b_old`` at the sorted ``old`` for the points of the
    sorted ``etas`` that are among them (the same float point gives the same value);
    returns where ``etas`` needs a value evaluated."""
    need = np.ones(etas.shape[0], np.bool_)
    p = 0
    for i in range(etas.shape[0]):
        e = etas[i]
        while p < old.shape[0] and old[p] < e:
            p += 1
        if p < old.shape[0] and old[p] == e \
                and math.copysign(1.0, old[p]) == math.copysign(1.0, e):
            bs[i] = b_old[p]
            need[i] = False
    return need


@njit(cache=True, _nrt=False)
def _h_acc(b: float, rtol: float, u_tol: float, floor: float) -> float:
    return max(4.0 * rtol * abs(b) / u_tol, floor)


@njit(cache=True)
def _runs_sorted(packed) -> bool:
    """Whether the runs' starts and each run's step ends are non-decreasing (then the
    step of a point is found by a cursor, :func:`_dense_sorted`)."""
    run_start, seg_lo, seg_hi, ts_lo, seg_t, seg_h, seg_y, seg_q, ts_all = packed
    n = run_start.shape[0]
    for r in range(n - 1):
        if not run_start[r] <= run_start[r + 1]:
            return False
    for r in range(n):
        t0 = ts_lo[r]
        for j in range(seg_hi[r] - seg_lo[r]):
            if not ts_all[t0 + j] <= ts_all[t0 + j + 1]:
                return False
    return True


@njit(cache=True)
def _dense_sorted(packed, etas, out, need, sorted_runs: bool) -> None:
    """:func:`_sample_at` at every ``eta`` of ``etas`` where ``need``, into ``out``.

    The steps first, then the quartics (a loop with no search in it). On runs whose
    starts and step ends are non-decreasing (``sorted_runs``) the step of each point
    comes from a cursor that moves forward with ``etas``: on sorted arrays the count
    of entries ``<= eta`` (starts) and ``< eta`` (a run's step ends) that the binary
    searches of :func:`_composite_step` find is the count the cursor reaches, so the
    step is the same one; where ``etas`` goes back (or is NaN) the cursor starts
    again from the first run. Other runs take the binary searches.
    """
    run_start, seg_lo, seg_hi, ts_lo, seg_t, seg_h, seg_y, seg_q, ts_all = packed
    m = etas.shape[0]
    seg = np.empty(m, np.int64)
    n = run_start.shape[0]
    if sorted_runs:
        lo, r, j, a, nseg, t0 = 0, -1, 0, 0, 0, 0
        prev = -math.inf
        for i in range(m):
            eta = etas[i]
            if not eta >= prev:
                lo, r, j = 0, -1, 0
            prev = eta
            while lo < n and run_start[lo] <= eta:
                lo += 1
            rr = min(max(lo - 1, 0), n - 1)
            if rr != r:
                r = rr
                a, nseg, t0 = seg_lo[r], seg_hi[r] - seg_lo[r], ts_lo[r]
                j = 0
            while j < nseg + 1 and ts_all[t0 + j] < eta:
                j += 1
            seg[i] = a + min(max(j - 1, 0), nseg - 1)
    else:
        for i in range(m):
            seg[i] = _composite_step(_I0, n, run_start, seg_lo, seg_hi, ts_lo, ts_all, etas[i])
    # one step's points at a time: its constants held, the loop over its points free of
    # loads from the step arrays (it vectorises; the same operations per point)
    every = True
    for i in range(m):
        if not need[i]:
            every = False
            break
    i = 0
    while i < m:
        s = seg[i]
        stop = i + 1
        while stop < m and seg[stop] == s:
            stop += 1
        t_s, h_s, y_s = seg_t[s], seg_h[s], seg_y[s]
        q0, q1, q2, q3 = seg_q[s, 0], seg_q[s, 1], seg_q[s, 2], seg_q[s, 3]
        if every:
            for p in range(i, stop):
                x = (etas[p] - t_s) / h_s
                out[p] = h_s * ((((q3 * x + q2) * x + q1) * x + q0) * x) + y_s
        else:
            for p in range(i, stop):
                if need[p]:
                    x = (etas[p] - t_s) / h_s
                    out[p] = h_s * ((((q3 * x + q2) * x + q1) * x + q0) * x) + y_s
        i = stop


@njit(cache=True)
def _slopes_sorted(packed, etas, span: float, h: float, ds, sorted_runs: bool) -> None:
    """The central differences of :func:`_arc_into` (step ``h``, ends clipped to ``[0,
    span]``) at every ``eta`` into ``ds``, the upper and the lower ends each a
    non-decreasing sequence for :func:`_dense_sorted`."""
    m = etas.shape[0]
    e_hi = np.empty(m)
    e_lo = np.empty(m)
    for i in range(m):
        e = etas[i]
        e_hi[i] = min(max(e + h, 0.0), span)
        e_lo[i] = min(max(e - h, 0.0), span)
    v_hi = np.empty(m)
    v_lo = np.empty(m)
    all_ = np.ones(m, np.bool_)
    _dense_sorted(packed, e_hi, v_hi, all_, sorted_runs)
    _dense_sorted(packed, e_lo, v_lo, all_, sorted_runs)
    for i in range(m):
        ds[i] = (v_hi[i] - v_lo[i]) / (e_hi[i] - e_lo[i])


@njit(cache=True)
def _graded(etas, bs, n_extra: int, span: float, near: bool):
    """The samples and the levels graded by 5 % in ``b`` inside every interval where
    ``b`` changes by a larger factor, each clipped to ``[0, span]``: the samples first,
    then the levels interval by interval (``near`` False: the order of the rule as
    written), or (``near``) each interval's levels after its left end in increasing
    ``eta`` (sorted but for rounding at the interval ends)."""
    n = etas.shape[0]
    ratio = 1.05
    out = np.empty(n + n_extra)
    buf = np.empty(max(n_extra, 1))
    q = 0
    if not near:
        out[:n] = etas
        q = n
    for i in range(n):
        if near:
            out[q] = etas[i]
            q += 1
        if i == n - 1:
            break
        b_a, b_c = bs[i], bs[i + 1]
        lo_b, hi_b = min(b_a, b_c), max(b_a, b_c)
        if hi_b > ratio * lo_b:
            lo_v = max(lo_b, hi_b * 2.0 ** -20)
            count = int(np.log(hi_b / lo_v) / np.log(ratio))
            c = 0
            for r in range(1, count + 1):
                level = lo_v * ratio ** r
                if level < hi_b:
                    buf[c] = etas[i] + (level - b_a) / (b_c - b_a) * (etas[i + 1] - etas[i])
                    c += 1
            if near and not b_c >= b_a:  # b falls: the levels come in decreasing eta
                for r in range(c):
                    out[q + r] = buf[c - 1 - r]
            else:
                out[q:q + c] = buf[:c]
            q += c
    out = out[:q]
    for i in range(q):
        out[i] = min(max(out[i], 0.0), span)
    return out


@njit(cache=True)
def _sort_unique(a):
    """``(True, np.unique(a))`` by another route, or ``(False, a)`` (``a`` then in some
    order) where that is not certain to be ``np.unique``'s answer bit for bit.

    An insertion sort, linear on nearly sorted points (:func:`_graded`); then repeats
    dropped as ``np.unique`` drops them (a point equal to its predecessor). Without NaN
    and without zeros of both signs, points that compare equal are the same float, so
    the sorted points without repeats are one sequence of floats whatever sorted them;
    otherwise, or after more shifts than ``8 n``, it gives up.
    """
    m = a.shape[0]
    pos_zero = neg_zero = False
    for i in range(m):
        x = a[i]
        if x != x:
            return False, a
        if x == 0.0:
            if math.copysign(1.0, x) > 0:
                pos_zero = True
            else:
                neg_zero = True
    if pos_zero and neg_zero:
        return False, a
    shifts = 0
    for i in range(1, m):
        x = a[i]
        j = i - 1
        while j >= 0 and a[j] > x:
            a[j + 1] = a[j]
            j -= 1
            shifts += 1
        a[j + 1] = x
        if shifts > 8 * m:
            return False, a
    out = np.empty(m)
    k = 0
    for i in range(m):
        if i == 0 or a[i - 1] != a[i]:
            out[k] = a[i]
            k += 1
    return True, out[:k]


@njit(cache=True)
def arc_samples_2d(packed, steps, span: float, sample_step: float, rtol: float,
                   u_tol: float, length: float, kappa: float):
    """Output samples ``(eta, b, db/deta)`` of one compiled arc: the rules of the
    planner's :func:`automaton.integration.arc_samples` (the steps filled to
    ``sample_step``; graded by 5 % in ``b`` where ``b`` changes by a larger factor, down
    to 2^-20 of an interval next to rest; chords bisected up to 8 times where they miss
    the profile by more than ``u_tol``; thinned to what the integration resolves)."""
    h = 1e-7 * max(1.0, span)
    floor = 1e-9 * max(1.0, length)
    srt = _runs_sorted(packed)
    m = 1
    for i in range(steps.shape[0] - 1):
        count = int(math.ceil((steps[i + 1] - steps[i]) / sample_step))
        m += max(count, 1)
    etas = np.empty(m)
    etas[0] = steps[0]
    q = 1
    for i in range(steps.shape[0] - 1):
        width = steps[i + 1] - steps[i]
        count = int(math.ceil(width / sample_step))
        for r in range(1, count):
            etas[q] = steps[i] + r * (width / count)
            q += 1
        etas[q] = steps[i + 1]
        q += 1
    for i in range(etas.shape[0] - 1):
        if not etas[i] < etas[i + 1]:
            etas = np.sort(etas)
            break
    n = etas.shape[0]
    bs = np.empty(n)
    _dense_sorted(packed, etas, bs, np.ones(n, np.bool_), srt)
    ratio = 1.05
    # graded levels: at most `count` per coarse interval (counted first, no powers)
    n_extra = -1
    for i in range(n - 1):
        b_a, b_c = bs[i], bs[i + 1]
        lo_b, hi_b = min(b_a, b_c), max(b_a, b_c)
        if hi_b > ratio * lo_b:
            lo_v = max(lo_b, hi_b * 2.0 ** -20)
            count = int(np.log(hi_b / lo_v) / np.log(ratio))
            n_extra = max(n_extra, 0) + max(count, 0)
    if n_extra >= 0:
        # np.unique of the graded points, sorted from their near order where that is
        # certain to be the same floats (numba's np.sort of them cost 50 us an arc)
        done, graded = _sort_unique(_graded(etas, bs, n_extra, span, True))
        if not done:
            graded = np.unique(_graded(etas, bs, n_extra, span, False))
        b_graded = np.empty(graded.shape[0])
        need = _kept_values(etas, bs, graded, b_graded)
        _dense_sorted(packed, graded, b_graded, need, srt)
        etas, bs = graded, b_graded
        n = etas.shape[0]
    ds = np.empty(n)
    _slopes_sorted(packed, etas, span, h, ds, srt)
    # chord refinement: an interval not bisected keeps its midpoint, its values and its
    # verdict, so each pass after the first tests only the halves of the last pass's
    mids = np.empty(n - 1)
    for i in range(n - 1):
        mids[i] = etas[i] + 0.5 * (etas[i + 1] - etas[i])
    b_mid = np.empty(n - 1)
    d_mid = np.empty(n - 1)
    fresh = np.ones(n - 1, np.bool_)
    _dense_sorted(packed, mids, b_mid, fresh, srt)
    _slopes_sorted(packed, mids, span, h, d_mid, srt)
    for it in range(8):
        n = etas.shape[0]
        added = np.zeros(n - 1, np.bool_)
        n_add = 0
        for i in range(n - 1):
            if not fresh[i]:
                continue
            hh = etas[i + 1] - etas[i]
            if not hh > 0.0:
                # an arc that ended where it started (an event root at its first step's
                # start): no chord to test (numpy's 0/0 of the Python path is False here)
                continue
            b_mean = 0.5 * (bs[i] + bs[i + 1])
            miss = 0.5 * abs((bs[i + 1] - bs[i]) / hh - d_mid[i]) \
                + kappa * abs(b_mean - b_mid[i])
            if miss > u_tol and hh > 2.0 * _h_acc(b_mean, rtol, u_tol, floor):
                added[i] = True
                n_add += 1
        if n_add == 0:
            break
        nn = n + n_add
        e_new, b_new, d_new = np.empty(nn), np.empty(nn), np.empty(nn)
        j = 0
        for i in range(n):
            e_new[j], b_new[j], d_new[j] = etas[i], bs[i], ds[i]
            j += 1
            if i < n - 1 and added[i]:
                e_new[j], b_new[j], d_new[j] = mids[i], b_mid[i], d_mid[i]
                j += 1
        if it == 7:
            etas, bs, ds = e_new, b_new, d_new
            break
        # the next pass's midpoints: new ones in the two halves of each bisected chord
        m_new, bm_new, dm_new = np.empty(nn - 1), np.empty(nn - 1), np.empty(nn - 1)
        f_new = np.zeros(nn - 1, np.bool_)
        j = 0
        for i in range(n - 1):
            if added[i]:
                f_new[j] = True
                f_new[j + 1] = True
                j += 2
            else:
                m_new[j], bm_new[j], dm_new[j] = mids[i], b_mid[i], d_mid[i]
                j += 1
        for i in range(nn - 1):
            if f_new[i]:
                m_new[i] = e_new[i] + 0.5 * (e_new[i + 1] - e_new[i])
        # values at the new midpoints only
        k = 0
        for i in range(nn - 1):
            if f_new[i]:
                k += 1
        sub = np.empty(k)
        k = 0
        for i in range(nn - 1):
            if f_new[i]:
                sub[k] = m_new[i]
                k += 1
        sb = np.empty(k)
        sd = np.empty(k)
        _dense_sorted(packed, sub, sb, np.ones(k, np.bool_), srt)
        _slopes_sorted(packed, sub, span, h, sd, srt)
        k = 0
        for i in range(nn - 1):
            if f_new[i]:
                bm_new[i], dm_new[i] = sb[k], sd[k]
                k += 1
        etas, bs, ds = e_new, b_new, d_new
        mids, b_mid, d_mid, fresh = m_new, bm_new, dm_new, f_new
    n = etas.shape[0]
    h_min = np.empty(n)
    for i in range(n):
        h_min[i] = _h_acc(bs[i], rtol, u_tol, floor)
    for i in range(1, n):
        if not etas[i] - etas[i - 1] >= h_min[i]:
            keep = resolvable_keep(etas, h_min)
            return etas[keep], bs[keep], ds[keep]
    return etas, bs, ds


@njit(cache=True)
def arc_probes_2d(data, arc, ref, b0: float, delta: float):
    """The two probes of the planner's arming rule in one call: ``(status, db/deta,
    event values)`` at ``(0, b0)`` (:func:`arc_values`), then the status and the event
    values at ``(delta, b0 + f0 delta)``, a step along the initial slope (not formed
    where the first status is not 0)."""
    s0, f0, g0 = arc_values(data, arc, ref, 0.0, b0)
    if s0 != _ANSWERED:
        return s0, f0, g0, s0, g0
    s1, _, g1 = arc_values(data, arc, ref, delta, b0 + f0 * delta)
    return s0, f0, g0, s1, g1


@njit(cache=True)
def arc_solve_2d(data, arc, ref, span: float, b0: float, first_step: float,
                 max_step: float, rtol: float, atol: float, u_tol: float, floor: float,
                 defect_runs: int, stiff_steps: int, probes_at, sample_step: float,
                 length: float, kappa: float, probe_events: bool):
    """:func:`automaton.compiled.solve`'s loop in one call: :func:`_rk45_run` runs
    under the defect control of :func:`defect_2d` (from the first defective step the
    run is redone across it with a quarter of its length as ``max_step``, then free
    steps again; after ``defect_runs`` runs the last is kept as it stands and free
    steps without the test go on to the event or ``span``), the kept runs returned
    packed.

    ``first_step`` <= 0: scipy's initial step rule. Returns ``(code, status, fired,
    t, y_end, t_end, (starts, seg_lo, seg_hi, ts_lo, seg_t, seg_h, seg_y, seg_q,
    ts_all), (etas, b, db/deta))``: code 0 the solution (``t`` the kept step ends,
    ``y_end`` and ``t_end`` the last run's last value and step end, the runs as
    :attr:`automaton.compiled.ArcSolution.packed` lays them out, and the output
    samples of :func:`arc_samples_2d` on ``[0, span]`` with ``sample_step``, ``rtol``,
    ``u_tol``, ``length``, ``kappa``), 1 hand the arc back (an equality row, a stiff
    stretch), 2 the integrator failed. ``probe_events``: the defect control also
    redoes a step whose events cross inside it and back (:func:`defect_2d`).
    """
    z, zi = np.zeros(0), np.zeros(0, np.int64)
    runs = []
    keep = []
    t_a, b_a, fs, ms, until = 0.0, b0, first_step, max_step, span
    status, fired = 0, -1
    n_done = 0
    controlled = True  # the defect control is on (off for the last run, out of runs)
    while True:
        limit = stiff_steps if ms == max_step else np.int64(2**62)
        out = _rk45_run(data, arc, ref, t_a, until, b_a, fs, ms, rtol, atol, limit)
        n_done += 1
        status, fired = out[0], out[1]
        if status == RUN_FALLBACK or status == RUN_STIFF:
            return 1, status, fired, z, 0.0, 0.0, (z, zi, zi, zi, z, z, z, np.zeros((0, 4)), z), \
                (z, z, z)
        if status < 0:
            return 2, status, fired, z, 0.0, 0.0, (z, zi, zi, zi, z, z, z, np.zeros((0, 4)), z), \
                (z, z, z)
        ts, ys = out[2], out[3]
        bad = defect_2d(data, arc, ref, out[4], out[5], out[6], out[7], ts, probes_at, u_tol,
                        floor, probe_events) if controlled else -1
        if bad == -2:
            return 1, status, fired, z, 0.0, 0.0, (z, zi, zi, zi, z, z, z, np.zeros((0, 4)), z), \
                (z, z, z)
        # Out of runs: the last one as it stands, and then (a redone stretch ends short of
        # the arc's end) free steps without defect control to its event or the span's end.
        exhausted = controlled and n_done >= defect_runs
        if bad < 0 or exhausted:
            runs.append(out)
            keep.append(ts.shape[0])
            if status == 1 or ts[ts.shape[0] - 1] >= span:
                break
            # the redone stretch is behind: free steps again
            t_a, b_a, fs, ms, until = ts[ts.shape[0] - 1], ys[ys.shape[0] - 1], 0.0, \
                max_step, span
            if exhausted:
                controlled = False
        else:
            if bad > 0:
                runs.append(out)
                keep.append(bad + 1)
            t_a, b_a = ts[bad], ys[bad]
            quarter = 0.25 * (ts[bad + 1] - ts[bad])
            ms = quarter if quarter < max_step else max_step  # Python's min(max_step, quarter)
            until, fs = ts[bad + 1], 0.0
    n_runs = len(runs)
    n_seg = n_ts = n_t = 0
    for r in range(n_runs):
        n_seg += runs[r][4].shape[0]
        n_ts += runs[r][2].shape[0]
        n_t += keep[r] if r == 0 else max(keep[r] - 1, 0)
    starts = np.empty(n_runs)
    seg_lo = np.empty(n_runs, np.int64)
    seg_hi = np.empty(n_runs, np.int64)
    ts_lo = np.empty(n_runs, np.int64)
    seg_t, seg_h, seg_y = np.empty(n_seg), np.empty(n_seg), np.empty(n_seg)
    seg_q = np.empty((n_seg, 4))
    ts_all = np.empty(n_ts)
    t = np.empty(n_t)
    a = c = q = 0
    for r in range(n_runs):
        ts = runs[r][2]
        m = runs[r][4].shape[0]
        starts[r] = ts[0]
        seg_lo[r] = a
        seg_hi[r] = a + m
        ts_lo[r] = c
        seg_t[a:a + m] = runs[r][4]
        seg_h[a:a + m] = runs[r][5]
        seg_y[a:a + m] = runs[r][6]
        seg_q[a:a + m] = runs[r][7]
        ts_all[c:c + ts.shape[0]] = ts
        a += m
        c += ts.shape[0]
        lo, hi = (0, keep[r]) if r == 0 else (1, keep[r])
        for i in range(lo, hi):
            t[q] = ts[i]
            q += 1
    ys, ts = runs[n_runs - 1][3], runs[n_runs - 1][2]
    packed = (starts, seg_lo, seg_hi, ts_lo, seg_t, seg_h, seg_y, seg_q, ts_all)
    samples = arc_samples_2d(packed, t, span, sample_step, rtol, u_tol, length, kappa)
    return 0, status, fired, t, ys[ys.shape[0] - 1], ts[ts.shape[0] - 1], packed, samples


# -- the duration integral (automaton.assembly.duration) -----------------------------
@njit(cache=True)
def duration_nodes(xi, b, d_left, d_right, fid, nodes, basis):
    """The smooth intervals of :func:`automaton.assembly.duration` and their Gauss nodes.

    An interval is smooth where ``0 < min b``, ``max b <= 1.05 min b``, it has length
    and it is not a gap between pieces (``fid != -1``). Returns ``(idx, x_nodes, bb)``:
    the smooth intervals, their nodes ``xi_i + h_i nodes`` and the cubic Hermite of
    ``(b, db/dxi)`` there (``basis``: the four Hermite functions at the nodes, rows
    ``h00, h10, h01, h11``), computed in the order of the numpy form it replaced.
    """
    n = xi.shape[0] - 1
    q_n = nodes.shape[0]
    idx = np.empty(n, np.int64)
    count = 0
    for i in range(n):
        h = xi[i + 1] - xi[i]
        lo_b, hi_b = min(b[i], b[i + 1]), max(b[i], b[i + 1])
        if lo_b > 0 and hi_b <= 1.05 * lo_b and h > 0 and fid[i] != -1:
            idx[count] = i
            count += 1
    idx = idx[:count]
    x_nodes = np.empty((count, q_n))
    bb = np.empty((count, q_n))
    for r in range(count):
        i = idx[r]
        h = xi[i + 1] - xi[i]
        h_left, h_right = h * d_left[i], h * d_right[i]
        for q in range(q_n):
            x_nodes[r, q] = xi[i] + h * nodes[q]
            bb[r, q] = (basis[0, q] * b[i] + basis[1, q] * h_left + basis[2, q] * b[i + 1]
                        + basis[3, q] * h_right)
    return idx, x_nodes, bb


@njit(cache=True)
def duration_terms(xi, chord, idx, bb, weights):
    """Per-interval times: ``h/2 sum_q w_q / sqrt(b_q)`` on the smooth intervals
    ``idx`` (Gauss-Legendre on ``bb``), the chord rule's ``chord`` elsewhere."""
    T = chord.copy()
    for r in range(idx.shape[0]):
        i = idx[r]
        acc = 0.0
        for q in range(weights.shape[0]):
            v = bb[r, q]
            v = 1e-300 if v < 1e-300 else v  # NaN stays NaN, as np.maximum
            t = weights[q] / math.sqrt(v)
            acc = t if q == 0 else acc + t
        T[i] = 0.5 * (xi[i + 1] - xi[i]) * acc
    return T


@njit(cache=True)
def arc_nodes_into(bb, x_nodes, f_idx, g: int, sigma: float, x0: float, span: float,
                   run_start, seg_lo, seg_hi, ts_lo, seg_t, seg_h, seg_y, seg_q, ts_all,
                   horner: bool, fused: bool) -> None:
    """Into the rows ``r`` of ``bb`` with ``f_idx[r] == g``, one integrated piece's exact
    ``b`` at its Gauss nodes ``x_nodes[r]``: the piece's dense output (its runs packed as
    :attr:`automaton.compiled.ArcSolution.packed`) at ``eta = sigma (xi - x0)`` clipped
    to ``[0, span]`` -- the arithmetic of ``DenseArc``: one run's quartic by Horner
    (:func:`dense_many`), several runs' as scipy's ddot (:func:`composite_many`)."""
    p = np.empty(4)
    n = run_start.shape[0]
    for r in range(f_idx.shape[0]):
        if f_idx[r] != g:
            continue
        for q in range(x_nodes.shape[1]):
            eta = min(max(sigma * (x_nodes[r, q] - x0), 0.0), span)
            s = _composite_step(_I0, n, run_start, seg_lo, seg_hi, ts_lo, ts_all, eta)
            if horner:
                x = (eta - seg_t[s]) / seg_h[s]
                c = seg_q[s]
                bb[r, q] = seg_h[s] * ((((c[3] * x + c[2]) * x + c[1]) * x + c[0]) * x) \
                    + seg_y[s]
            else:
                bb[r, q] = _quartic(seg_t, seg_h, seg_y, seg_q, s, eta, p, fused)
