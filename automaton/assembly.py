"""Plan assembly: the profile pieces as one sample sequence, and its duration.

Durations: ``T = int dxi / sqrt(b)`` per sample interval by 5-point
Gauss-Legendre on the exact dense output of the AF/DB pieces (on a cubic
Hermite of ``(b, db/dxi)`` for FF and sliding pieces), with the samples
graded geometrically where ``b`` changes fast (rest at a path end, where
the constant-``u`` rule ``dt = 2 dxi / (s_k + s_{k+1})`` of
:meth:`Plan.times` is used); about 1e-6 relative on the built-ins with the
defaults (``Plan.times()`` on the same samples agrees to ~1e-5).
"""

from __future__ import annotations

import numpy as np

from formulations.timelaw import interval_times

from . import kernels
from .compiled import DenseArc, dot_rounding
from .states import Piece


def increasing(xs, tol: float) -> bool:
    """Every ``xs[i + 1] > xs[i] + tol`` (the merge test of the sample loops, all at once)."""
    a = np.asarray(xs, dtype=float)
    return bool(np.all(a[1:] > a[:-1] + tol))


def assemble(pieces: list[Piece], L: float):
    """Concatenate the profile pieces into one sample sequence (xi increasing).

    A sample within ``1e-14 max(1, L)`` of the last kept one is dropped (a
    piece junction keeps the lower ``b`` of the two: a splice point). Per
    interval: ``db/dxi`` at both ends from its own piece, the stance label, the
    state and how its duration is integrated (``fid``: ``-1`` chord rule for a
    gap between pieces, ``-2`` cubic Hermite of a curve piece, else the index
    of the piece's exact ``b(xi)`` in ``fn_list``; pieces sharing one ``b(xi)``
    share the index). Returns arrays ``xi, b, d_left, d_right, fid``, then
    ``fn_list, labels, states``.

    Each piece's samples are taken as arrays and the kept runs concatenated once
    (a piece is usually kept whole from its first or second sample on).
    """
    tol = 1e-14 * max(1.0, L)
    xi: list[np.ndarray] = []  # chunks of kept samples and of intervals, in order
    b: list[np.ndarray] = []
    d_left: list[np.ndarray] = []
    d_right: list[np.ndarray] = []
    fid: list[np.ndarray] = []
    labels: list[str] = []
    states: list = []
    fn_list: list = []
    fn_index: dict[int, int] = {}
    last = None  # the last kept abscissa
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
        if m == 0:
            continue
        i0 = 0
        if last is not None:
            while i0 < m and px[i0] <= last + tol:
                i0 += 1
            if i0 > 0:  # piece junction: the lower of the two (a splice point)
                b[-1][-1] = min(b[-1][-1], p.b[0])
        if i0 == m:
            continue
        pxa = np.array(px, dtype=float)
        pba = np.array(p.b, dtype=float)
        pda = np.array(p.db, dtype=float)
        if m - i0 < 2 or increasing(pxa[i0:], tol):
            # Bulk: every sample from i0 on is kept (xi increases by more than tol).
            if last is not None and i0 == 0:
                # The interval ending at sample 0 is a gap between pieces.
                fid.append(np.array([-1]))
                d_left.append(np.zeros(1))
                d_right.append(pda[:1])
                labels.append(p.labels[0] if p.labels else (labels[-1] if labels else ""))
                states.append(p.state)
            start = i0 if last is not None and i0 > 0 else 1
            n = m - start
            if n > 0:
                fid.append(np.full(n, f))
                d_left.append(pda[start - 1:m - 1])
                d_right.append(pda[start:m])
                labels.extend(p.labels[start - 1:m - 1])
                states.extend([p.state] * n)
            xi.append(pxa[i0:])
            b.append(pba[i0:])
            last = px[-1]
            continue
        keep = []
        for i in range(i0, m):
            if last is not None and px[i] <= last + tol:
                continue
            if last is not None:
                # An interval inside one piece (its left sample may have been merged
                # with the previous piece's last one) uses that piece's exact b(xi);
                # a gap between pieces (a splice) keeps the chord rule.
                fid.append(np.array([f if i > 0 else -1]))
                d_left.append(pda[i - 1:i] if i > 0 else np.zeros(1))
                d_right.append(pda[i:i + 1])
                if i > 0:
                    labels.append(p.labels[i - 1])
                else:
                    labels.append(p.labels[0] if p.labels else (labels[-1] if labels else ""))
                states.append(p.state)
            keep.append(i)
            last = px[i]
        if keep:
            xi.append(pxa[keep])
            b.append(pba[keep])

    def joined(chunks: list[np.ndarray], dtype=float) -> np.ndarray:
        return np.concatenate(chunks) if chunks else np.zeros(0, dtype)

    return (joined(xi), joined(b), joined(d_left), joined(d_right),
            joined(fid, int).astype(int, copy=False), fn_list, labels, states)


_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)
_GL_NODES = 0.5 * (_GL_X + 1.0)  # on [0, 1]
# The cubic Hermite basis h00, h10, h01, h11 on [0, 1] at the nodes.
_T = _GL_NODES
_HERMITE_AT_NODES = np.array([2 * _T**3 - 3 * _T**2 + 1, _T**3 - 2 * _T**2 + _T,
                              -2 * _T**3 + 3 * _T**2, _T**3 - _T**2])
del _T


def duration(xi: np.ndarray, b: np.ndarray, d_left: np.ndarray, d_right: np.ndarray,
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
    chord = interval_times(xi, np.sqrt(b))  # the one time law's chord rule
    idx, x_nodes, bb = kernels.duration_nodes(xi, b, d_left, d_right,
                                              np.asarray(fid, np.int64), _GL_NODES,
                                              _HERMITE_AT_NODES)
    if idx.size:
        f_idx = fid[idx]
        for g in np.unique(f_idx[f_idx >= 0]).tolist():
            fn = fn_list[g]
            if isinstance(fn, DenseArc):  # a compiled arc: its rows in place, in one call
                sol = fn.solution
                kernels.arc_nodes_into(bb, x_nodes, f_idx, g, float(fn.sigma), float(fn.x0),
                                       float(fn.span), *sol.packed, len(sol.packed[0]) == 1,
                                       dot_rounding())
                continue
            rows = np.flatnonzero(f_idx == g)
            bb[rows] = np.asarray(fn(x_nodes[rows].ravel())).reshape(len(rows), -1)
    T = kernels.duration_terms(xi, np.asarray(chord, float), idx, bb, _GL_W)
    return float(np.sum(T))
