"""The face form of the oracle: contact wrench polytope in half-space form.

Zero moment about the CoM (4) holds iff the contact wrench about the origin
``w = sum_i (f_i, p_i x f_i)`` equals ``w(xi; u, b) = A(xi) (u, b) + c(xi)``
(:meth:`~formulations.model.Scenario.wrench_map`). The wrenches a stance can
produce, ``W_S = sum_i conv{0, (b_ji, p_i x b_ji)}`` (Minkowski sum of the
generator simplices allowed by (1), (2)), do not depend on ``xi``. We convert
``W_S`` once to

* its affine hull ``{w0 + U y}`` with the equalities ``N^T (w - w0) = 0``
  (lower-dimensional sets: no friction, collinear contacts, one contact,
  flight), and
* half-spaces ``H w <= h`` of the full-dimensional polytope in hull
  coordinates, from qhull.

At each ``xi`` the polygon is then ``{(u, b) : G (u, b) <= g, M (u, b) = r}``
with ``G = H A``, ``g = h - H c``, ``M = N^T A``, ``r = N^T (w0 - c)``: a
matrix product per ``xi``, vectorised over arrays of ``xi``.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from ..dynamics import halfplanes, moment
from ..errors import SolverError
from ..model import Contact, Scenario, Stance
from .base import EMPTY_HI, EMPTY_LO, StanceOracle, order_ccw

# Relative rank tolerance of the wrench polytope's affine hull (singular values
# of the centred vertices below this fraction of the largest are dropped).
_HULL_RANK_TOL = 1e-10
# Relative feasibility tolerance of half-planes and equalities in (u, b).
# Three orders above double precision: the polygon data are products of
# O(1e3) forces and O(1) lever arms.
_FEAS_TOL = 1e-9
# Pairs of half-planes processed at once in the exact vectorised b-range.
_PAIR_CHUNK = 4_000_000
# Largest section coordinate (relative to s_max^2 and the u box) kept in the
# slice form: rounding then costs at most 1e6 eps ~ 1e-10 of the answer.
_SECTION_RANGE = 1e6
# The box rows |u| <= u_box, 0 <= b <= s_max^2 appended to every polygon.
_BOX_G = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


def contact_wrench_vertices(stance: Stance, dim: int) -> np.ndarray:
    """Points generating ``W_S`` (Minkowski sum of per-contact simplices).

    Each partial sum is reduced to its hull vertices before the next contact
    is added, which keeps the sums small; the last sum is returned unreduced
    because :class:`WrenchFaces` runs that hull itself (qhull in 6-D is most
    of a 3-D build).
    """
    wrench_dim = 3 if dim == 2 else 6
    total = np.zeros((1, wrench_dim))
    for i, contact in enumerate(stance.contacts):
        if i:  # the first partial sum is the origin alone: nothing to reduce
            total = _reduce_to_hull_vertices(total)
        simplex = _contact_simplex(contact, dim, wrench_dim)
        total = (total[:, None, :] + simplex[None, :, :]).reshape(-1, wrench_dim)
    return unique_rows(np.round(total, 12))


def _contact_simplex(contact: Contact, dim: int, wrench_dim: int) -> np.ndarray:
    """The contact's wrench simplex: the origin and ``(b_j, p x b_j)`` per generator."""
    forces = contact.generators.T  # (n, dim)
    simplex = np.zeros((len(forces) + 1, wrench_dim))
    simplex[1:, :dim] = forces
    simplex[1:, dim:] = moment(contact.position, forces)  # the position broadcasts
    return simplex


def unique_rows(rows: np.ndarray) -> np.ndarray:
    """``np.unique(rows, axis=0)`` of a 2-D array without NaN, by one ``lexsort``.

    ``np.unique`` over rows sorts a structured (one field per column) view,
    comparing rows field by field: the lexicographic order, which
    ``np.lexsort`` on the columns (first column as primary key) gives as
    well, at a fraction of the cost (1.3 ms against 19 ms for the ~8000 facet
    equations of a 3-D tripod stance, 0.04 ms against 0.12 ms for the few
    points of a 2-D stance). Rows equal as floats count as duplicates in both;
    the stable lexsort keeps the first of each run, and among rows that differ
    only in the sign of a zero so may ``np.unique``'s quicksort (its order of
    equal rows is not specified): the oracle data of the built-in and fuzz
    scenarios come out bitwise the same. Arrays with NaN (which the two sorts
    order differently) or no columns go to ``np.unique``.
    """
    if rows.ndim != 2 or rows.shape[1] == 0 or (rows.dtype.kind == "f"
                                                and np.isnan(rows).any()):
        return np.unique(rows, axis=0)
    if len(rows) < 2:
        return rows.copy()
    ordered = rows[np.lexsort(rows.T[::-1])]
    keep = np.empty(len(ordered), dtype=bool)
    keep[0] = True
    keep[1:] = (ordered[1:] != ordered[:-1]).any(axis=1)
    return ordered[keep]


def _reduce_to_hull_vertices(points: np.ndarray) -> np.ndarray:
    """Keep only the hull vertices (keeps the Minkowski sum small).

    At most three points are always returned as they are (rank < 2, or
    affinely independent): the affine hull is not computed for them.
    """
    points = unique_rows(np.round(points, 12))
    if len(points) <= 3:
        return points
    w0, basis, _ = _affine_hull(points)
    if basis.shape[1] < 2 or len(points) <= basis.shape[1] + 1:
        return points
    try:
        hull = ConvexHull((points - w0) @ basis)
    except QhullError:
        return points
    return points[np.sort(hull.vertices)]


def _affine_hull(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(w0, U, N)``: centre, orthonormal basis of the hull's span, complement."""
    w0 = np.add.reduce(points, axis=0) / len(points)  # points.mean(axis=0), bitwise
    centred = points - w0
    if len(points) == 1:
        return w0, np.zeros((points.shape[1], 0)), np.eye(points.shape[1])
    # Only the right singular vectors are used: with at least as many points as
    # coordinates the reduced SVD has all of them (the same LAPACK values as
    # the full one) without forming the (n, n) left factor.
    _, sing, vt = np.linalg.svd(centred, full_matrices=len(points) < points.shape[1])
    rank = int(np.count_nonzero(sing > _HULL_RANK_TOL * max(sing[0], 1e-300)))
    return w0, vt[:rank].T, vt[rank:].T


class WrenchFaces:
    """``W_S`` as ``{w : H w <= h, E w = e}`` (computed once per stance)."""

    def __init__(self, stance: Stance, dim: int):
        points = contact_wrench_vertices(stance, dim)
        w0, basis, complement = _affine_hull(points)
        rank = basis.shape[1]
        local = (points - w0) @ basis
        if rank >= 2:
            try:
                hull = ConvexHull(local)
            except QhullError as exc:  # pragma: no cover - rank was checked
                raise SolverError(f"qhull failed on stance {stance.name!r}: {exc}") from exc
            # Keep only the hull's vertices (the last partial sum was not reduced).
            keep = np.sort(hull.vertices)
            points = points[keep]
            simplices, n_points = hull.simplices, len(local)
            # qhull triangulates facets: merge duplicated hyperplanes (rows
            # (normal, offset) of its equations).
            eq = unique_rows(np.round(hull.equations, 10))
            normals, offsets = eq[:, :-1], eq[:, -1]
        elif rank == 1:
            normals = np.array([[1.0], [-1.0]])
            offsets = np.array([-local.max(), local.min()])
        else:
            normals, offsets = np.zeros((0, 0)), np.zeros(0)
        # n . U^T (w - w0) + offset <= 0  <=>  (n U^T) w <= n U^T w0 - offset
        self.H = normals @ basis.T if rank else np.zeros((0, points.shape[1]))
        self.h = self.H @ w0 - offsets if rank else np.zeros(0)
        self.E = complement.T
        self.e = self.E @ w0
        self.rank = rank
        self.scale = max(1.0, float(np.max(np.abs(points))))
        # 2-D scenarios, full-dimensional W_S (a 3-D polytope): its vertices and
        # the edges of qhull's triangulated facets, for the slice form of b_range
        # (a facet diagonal only adds points inside the slice, never outside).
        self.vertices = points if (points.shape[1] == 3 and rank == 3) else None
        # qhull's facets and the vertex numbering, for the edges (formed on first use:
        # the automaton's compiled engine reads only H, h, E, e).
        self._facets = (simplices, keep, n_points) if self.vertices is not None else None

    @cached_property
    def edges(self) -> np.ndarray | None:
        """Vertex index pairs ``(E, 2)`` of the edges of qhull's triangulated facets
        (2-D scenarios, full-dimensional ``W_S``; else ``None``), in :attr:`vertices`."""
        if self._facets is None:
            return None
        simplices, keep, n_points = self._facets
        renumber = np.full(n_points, -1)
        renumber[keep] = np.arange(len(keep))
        tri = np.sort(renumber[simplices], axis=1)
        pairs = np.concatenate([tri[:, [0, 1]], tri[:, [0, 2]], tri[:, [1, 2]]])
        return unique_rows(pairs)


class FacesOracle(StanceOracle):
    """Vectorised polygon queries from the precomputed wrench faces."""

    backend = "faces"

    def __init__(self, scenario: Scenario, stance: Stance):
        super().__init__(scenario, stance)
        self.faces = WrenchFaces(stance, scenario.dim)
        self.u_box = scenario.u_bound()
        self.b_cap = scenario.b_cap

    # -- per-xi data ------------------------------------------------------
    def halfplanes(self, xi: np.ndarray) -> tuple[np.ndarray, ...]:
        """``G (N,K,2)``, ``g (N,K)``, ``M (N,J,2)``, ``r (N,J)`` incl. the box rows.

        :func:`formulations.dynamics.halfplanes` of the wrench map and the
        stance's wrench faces. The box ``|u| <= u_box``, ``0 <= b <= s_max^2``
        is appended to the half-planes so every query sees a bounded set.
        """
        A, c = self.scenario.wrench_map(xi)
        f = self.faces
        return halfplanes(A, c, f.H, f.h, f.E, f.e, _BOX_G,
                          (self.u_box, self.u_box, self.b_cap, 0.0))

    def _equality_set(self, M: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, ...]:
        """Solve ``M z = r`` per ``xi``: rank (0, 1, 2), a point, a direction, ok flag."""
        n = len(M)
        tol = _FEAS_TOL * self.faces.scale
        if M.shape[1] == 0:
            return np.zeros(n, int), np.zeros((n, 2)), np.zeros((n, 2)), np.ones(n, bool)
        U, s, Vt = np.linalg.svd(M, full_matrices=True)  # U (n,J,J), s (n,q), Vt (n,2,2)
        q = s.shape[1]
        rank = np.sum(s > _FEAS_TOL * self.faces.scale, axis=1)
        # Least-squares point using the retained singular values only.
        proj = np.einsum("njk,nj->nk", U[:, :, :q], r)
        keep = np.arange(q)[None, :] < rank[:, None]
        coef = np.where(keep, proj / np.where(s > 0, s, 1.0), 0.0)
        z0 = np.einsum("nkj,nk->nj", Vt[:, :q, :], coef)
        residual = np.linalg.norm(np.einsum("njk,nk->nj", M, z0) - r, axis=1)
        ok = residual <= tol * np.sqrt(M.shape[1])
        direction = Vt[:, 1, :]  # spans the solution line when rank == 1
        return rank, z0, direction, ok

    # -- queries ------------------------------------------------------------
    def u_range(self, xi: np.ndarray | float,
                b: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        xi_arr, b_arr = np.broadcast_arrays(np.atleast_1d(np.asarray(xi, float)),
                                            np.atleast_1d(np.asarray(b, float)))
        shape = xi_arr.shape
        xi_arr, b_arr = xi_arr.ravel(), b_arr.ravel()
        G, g, M, r = self.halfplanes(xi_arr)
        tol = _FEAS_TOL * np.maximum(1.0, np.abs(g))
        rank, z0, d, ok = self._equality_set(M, r)
        lo = np.full(len(xi_arr), -np.inf)
        hi = np.full(len(xi_arr), np.inf)
        feasible = ok.copy()

        free = rank == 0
        line = rank == 1
        point = rank == 2
        # Free: slice the half-planes at b.
        rhs = g - G[:, :, 1] * b_arr[:, None]
        a = G[:, :, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = rhs / a
        rowmax = _rowmax(G)
        pos, neg = a > 1e-12 * rowmax, a < -1e-12 * rowmax
        zero = ~(pos | neg)
        hi_free = np.where(pos, bound, np.inf).min(axis=1)
        lo_free = np.where(neg, bound, -np.inf).max(axis=1)
        zero_ok = np.all(~zero | (rhs >= -tol), axis=1)
        lo[free], hi[free] = lo_free[free], hi_free[free]
        feasible[free] &= zero_ok[free]
        # Line: z = z0 + t d meets the row b = const at one t (or along it).
        b_scale = max(1.0, self.b_cap)
        crossing = line & (np.abs(d[:, 1]) > 1e-12)
        t = np.where(crossing, (b_arr - z0[:, 1]) / np.where(crossing, d[:, 1], 1.0), 0.0)
        zl = z0 + t[:, None] * d
        inside = _rows_hold(G, g, tol, zl, crossing)
        lo[crossing], hi[crossing] = zl[crossing, 0], zl[crossing, 0]
        feasible[crossing] &= inside[crossing]
        along = line & ~crossing  # the line is b = z0_b: only that b is admissible
        on = np.abs(b_arr - z0[:, 1]) <= _FEAS_TOL * b_scale
        lo[along], hi[along] = lo_free[along], hi_free[along]
        feasible[along] &= on[along] & zero_ok[along]
        # Point.
        at = np.abs(b_arr - z0[:, 1]) <= _FEAS_TOL * b_scale
        inside0 = _rows_hold(G, g, tol, z0, point)
        lo[point], hi[point] = z0[point, 0], z0[point, 0]
        feasible[point] &= at[point] & inside0[point]

        # A slice at b within rounding of the polygon's top (or bottom) vertex
        # comes out slightly inverted (lo > hi): the inversion is amplified by
        # the edges' slopes du/db. Accept it when the midpoint satisfies every
        # row to the same tolerance as the polygon clipping, so u_range agrees
        # with polygon() and with the LP backends at b = b_max.
        inverted = np.isfinite(lo) & np.isfinite(hi) & (lo > hi)
        mid = np.where(inverted, 0.5 * (lo + hi), 0.0)
        z_mid = np.stack([mid, b_arr], axis=-1)
        rows_ok = _rows_hold(G, g, tol, z_mid, inverted)
        feasible &= (lo <= hi + _FEAS_TOL * np.maximum(1.0, np.abs(hi))) | (inverted & rows_ok)
        lo = np.where(inverted, mid, lo)
        hi = np.maximum(hi, lo)  # absorb tolerance-sized inversions
        lo = np.where(feasible, lo, EMPTY_LO)
        hi = np.where(feasible, hi, EMPTY_HI)
        return lo.reshape(shape), hi.reshape(shape)

    def b_range(self, xi: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        xi_arr = np.atleast_1d(np.asarray(xi, float))
        shape = xi_arr.shape
        xi_arr = xi_arr.ravel()
        if self.faces.edges is None:
            lo, hi = self._b_range_from_halfplanes(xi_arr)
        else:
            lo, hi, flat = self._b_range_slice(xi_arr)
            if flat.any():
                lo[flat], hi[flat] = self._b_range_from_halfplanes(xi_arr[flat])
        return lo.reshape(shape), hi.reshape(shape)

    def _section(self, xi: np.ndarray, with_u: bool = False) -> tuple[np.ndarray, ...]:
        """Vertices of a 2-D scenario's polygon from the edges of ``W_S``.

        The polygon is the preimage of the plane section ``{A z + c} ∩ W_S`` of
        the 3-D polytope ``W_S``; the section's vertices are where the plane
        crosses edges of ``W_S``. With the plane normal ``n = A_u x A_b`` a
        vertex ``v`` lies at signed distance ``s = n . (v - c) / |n|`` and has
        plane coordinates ``zeta = A^+ (v - c)`` (its orthogonal projection);
        an edge with ``s_i s_j < 0`` crosses at ``t = s_i / (s_i - s_j)``,
        where ``z = zeta_i + t (zeta_j - zeta_i)`` (linear along the edge).
        Vertices within the feasibility tolerance of the plane count as on
        it: the zero-force vertex always is on a curved path (the ballistic
        point, which may be all that is admissible). Two gemms and O(edges)
        work per ``xi``. Returns ``(crossing (N, E), z_edge (N, E, 1 or 2),
        on (N, V), zeta (N, V, 1 or 2), flat (N,))`` with the ``b`` coordinate
        last; ``flat`` marks the ``xi`` where ``A`` has rank < 2 or nearly so
        (a straight path has ``x'' = 0``: ``b`` does not enter the dynamics
        there), which are left to the half-plane form.
        """
        f = self.faces
        assert f.vertices is not None and f.edges is not None  # callers check edges
        A, c = self.scenario.wrench_map(xi)
        au, ab = A[:, :, 0], A[:, :, 1]
        normal = np.cross(au, ab)

        def dot(p: np.ndarray, q: np.ndarray) -> np.ndarray:
            # row-wise dot of (N, 3) arrays (einsum is slower here)
            return p[:, 0] * q[:, 0] + p[:, 1] * q[:, 1] + p[:, 2] * q[:, 2]

        guu, gub, gbb = dot(au, au), dot(au, ab), dot(ab, ab)
        det = guu * gbb - gub * gub
        flat = det <= 1e-12 * guu * gbb
        det = np.where(flat, 1.0, det)
        pinv_rows = [(guu[:, None] * ab - gub[:, None] * au) / det[:, None]]  # b row of A^+
        if with_u:
            pinv_rows.insert(0, (gbb[:, None] * au - gub[:, None] * ab) / det[:, None])
        dist = normal @ f.vertices.T - dot(normal, c)[:, None]  # times |n|
        on = np.abs(dist) <= (_FEAS_TOL * f.scale) * np.sqrt(dot(normal, normal))[:, None]
        dist[on] = 0.0  # on the plane: counted as a vertex, not as an edge crossing
        i, j = f.edges[:, 0], f.edges[:, 1]
        di, dj = dist[:, i], dist[:, j]
        crossing = di * dj < 0.0
        t = (di / np.where(crossing, di - dj, 1.0))[:, :, None]
        zeta = np.stack([row @ f.vertices.T - dot(row, c)[:, None] for row in pinv_rows], axis=-1)
        # Nearly straight (x'' -> 0, e.g. at a natural spline's ends): the
        # section's b coordinates grow like 1/|x''| and the crossings lose
        # their digits to cancellation; past 1e6 s_max^2 the half-planes take over.
        flat |= np.abs(zeta).max(axis=(1, 2)) > _SECTION_RANGE * max(1.0, self.b_cap, self.u_box)
        z_edge = zeta[:, i] + t * (zeta[:, j] - zeta[:, i])
        return crossing, z_edge, on, zeta, flat

    def _b_range_slice(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``b_min, b_max`` from :meth:`_section`, cut to ``[0, s_max^2]`` (the ``u``
        box never touches a polygon, see ``Scenario.u_bound``), and ``flat``."""
        crossing, z_edge, on, zeta, flat = self._section(xi)
        b_edge, zeta_b = z_edge[:, :, 0], zeta[:, :, 0]
        hi = np.maximum(np.where(crossing, b_edge, -np.inf).max(axis=1),
                        np.where(on, zeta_b, -np.inf).max(axis=1))
        lo = np.minimum(np.where(crossing, b_edge, np.inf).min(axis=1),
                        np.where(on, zeta_b, np.inf).min(axis=1))
        lo, hi = np.maximum(lo, 0.0), np.minimum(hi, self.b_cap)
        empty = ~(lo <= hi + _FEAS_TOL * np.maximum(1.0, np.abs(hi)))
        hi = np.maximum(hi, lo)
        return np.where(empty, EMPTY_LO, lo), np.where(empty, EMPTY_HI, hi), flat

    def _b_range_from_halfplanes(self, xi_arr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``b_min, b_max`` from the half-planes (any dimension, any rank of ``W_S``)."""
        G, g, M, r = self.halfplanes(xi_arr)
        rank, z0, d, ok = self._equality_set(M, r)
        n = len(xi_arr)
        lo = np.full(n, EMPTY_LO)
        hi = np.full(n, EMPTY_HI)

        free = np.flatnonzero(rank == 0)
        if free.size:
            lo_f, hi_f = _b_range_newton(G[free], g[free])
            lo[free], hi[free] = lo_f, hi_f
        line = np.flatnonzero(rank == 1)
        if line.size:
            t_lo, t_hi = _interval_on_line(G[line], g[line], z0[line], d[line])
            bl = z0[line, 1] + t_lo * d[line, 1]
            bh = z0[line, 1] + t_hi * d[line, 1]
            good = t_lo <= t_hi
            lo[line] = np.where(good, np.minimum(bl, bh), EMPTY_LO)
            hi[line] = np.where(good, np.maximum(bl, bh), EMPTY_HI)
        point = np.flatnonzero(rank == 2)
        if point.size:
            tol = _FEAS_TOL * np.maximum(1.0, np.abs(g[point]))
            inside = np.all(np.einsum("nkj,nj->nk", G[point], z0[point]) <= g[point] + tol, axis=1)
            lo[point] = np.where(inside, z0[point, 1], EMPTY_LO)
            hi[point] = np.where(inside, z0[point, 1], EMPTY_HI)
        lo = np.where(ok, lo, EMPTY_LO)
        hi = np.where(ok, hi, EMPTY_HI)
        # Rounding may put a vertex a hair outside 0 <= b <= s_max^2; clip
        # non-empty ranges so that u_range(xi, b_max) never sees b < 0.
        nonempty = lo <= hi
        lo = np.where(nonempty, np.clip(lo, 0.0, self.b_cap), lo)
        hi = np.where(nonempty, np.clip(hi, 0.0, self.b_cap), hi)
        return lo, hi

    def polygon(self, xi: float) -> np.ndarray:
        if self.faces.edges is not None:
            crossing, z_edge, on, zeta, flat = self._section(np.atleast_1d(float(xi)), True)
            if not flat[0]:
                corners = np.vstack([z_edge[0, crossing[0]], zeta[0, on[0]]])
                # The b rows of the box (0 <= b <= s_max^2); the u rows never touch.
                return order_ccw(_clip_rows(order_ccw(corners), _BOX_G[2:],
                                            np.array([self.b_cap, 0.0])))
        G, g, M, r = self.halfplanes(np.atleast_1d(float(xi)))
        G, g = G[0], g[0]
        rank, z0, d, ok = self._equality_set(M, r)
        if not ok[0]:
            return np.zeros((0, 2))
        tol = _FEAS_TOL * np.maximum(1.0, np.abs(g))
        if rank[0] == 2:
            return z0[:1] if np.all(G @ z0[0] <= g + tol) else np.zeros((0, 2))
        if rank[0] == 1:
            t_lo, t_hi = _interval_on_line(G[None], g[None], z0, d)
            if t_lo[0] > t_hi[0]:
                return np.zeros((0, 2))
            return order_ccw(np.array([z0[0] + t_lo[0] * d[0], z0[0] + t_hi[0] * d[0]]))
        return order_ccw(_clip_box(G, g, self.u_box, self.b_cap))


def _rowmax(G: np.ndarray) -> np.ndarray:
    """``max(|G[..., 0]|, |G[..., 1]|)``; numpy reductions over a length-2 last
    axis are ~25x slower than this elementwise form."""
    return np.maximum(np.abs(G[..., 0]), np.abs(G[..., 1]))


def _rows_hold(G: np.ndarray, g: np.ndarray, tol: np.ndarray, z: np.ndarray,
               where: np.ndarray) -> np.ndarray:
    """``all(G z <= g + tol)`` per set, evaluated only where ``where`` (False elsewhere)."""
    out = np.zeros(len(z), dtype=bool)
    if where.any():
        idx = np.flatnonzero(where)
        lhs = np.matmul(G[idx], z[idx, :, None])[..., 0]
        out[idx] = np.all(lhs <= g[idx] + tol[idx], axis=1)
    return out


def _interval_on_line(G: np.ndarray, g: np.ndarray, z0: np.ndarray,
                      d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``t`` interval of ``G (z0 + t d) <= g`` per row-set (vectorised)."""
    gd = np.einsum("nkj,nj->nk", G, d)
    slack = g - np.einsum("nkj,nj->nk", G, z0)
    tol = _FEAS_TOL * np.maximum(1.0, np.abs(g))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = slack / gd
    pos = gd > 1e-12
    neg = gd < -1e-12
    t_hi = np.where(pos, ratio, np.inf).min(axis=1)
    t_lo = np.where(neg, ratio, -np.inf).max(axis=1)
    zero_ok = np.all(pos | neg | (slack >= -tol), axis=1)
    t_lo = np.where(zero_ok, t_lo, np.inf)
    t_hi = np.where(zero_ok, t_hi, -np.inf)
    return t_lo, t_hi


def _b_range_halfplanes(G: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact ``(b_min, b_max)`` of ``{G z <= g}`` for a stack of 2-D LPs.

    The slice at ``b`` is ``[max_{a_k<0} (g_k - G_kb b)/a_k, min_{a_j>0} ...]``
    with ``a = G[..., 0]``; it is non-empty iff every pair (j upper, k lower)
    has ``h_jk(b) >= 0``, an affine condition in ``b``, and every row with
    ``a = 0`` holds. Intersecting those half-lines gives the exact range,
    without iteration.
    """
    n, k, _ = G.shape
    a, gb = G[:, :, 0], G[:, :, 1]
    rowmax = _rowmax(G)
    pos, neg = a > 1e-12 * rowmax, a < -1e-12 * rowmax
    zero = ~(pos | neg)
    lo = np.zeros(n)
    hi = np.zeros(n)
    # Rows with a == 0 bound b directly: gb * b <= g.
    with np.errstate(divide="ignore", invalid="ignore"):
        direct = g / gb
    hi_zero = np.where(zero & (gb > 0), direct, np.inf).min(axis=1)
    lo_zero = np.where(zero & (gb < 0), direct, -np.inf).max(axis=1)
    violated = g < -_FEAS_TOL * np.maximum(1.0, np.abs(g))
    infeasible_zero = np.any(zero & (gb == 0) & violated, axis=1)
    # Upper bound of u from row j: (g_j - gb_j b) / a_j, lower from row k likewise.
    # h_jk(b) = alpha_jk + beta_jk * b >= 0.
    chunk = max(1, _PAIR_CHUNK // max(1, k * k))
    for start in range(0, n, chunk):
        sl = slice(start, start + chunk)
        with np.errstate(divide="ignore", invalid="ignore"):
            up_c = np.where(pos[sl], g[sl] / a[sl], np.nan)
            up_s = np.where(pos[sl], -gb[sl] / a[sl], np.nan)
            lw_c = np.where(neg[sl], g[sl] / a[sl], np.nan)
            lw_s = np.where(neg[sl], -gb[sl] / a[sl], np.nan)
        alpha = up_c[:, :, None] - lw_c[:, None, :]
        beta = up_s[:, :, None] - lw_s[:, None, :]
        valid = ~np.isnan(alpha)
        scale = np.maximum(1.0, np.abs(alpha))
        flat = valid & (np.abs(beta) <= 1e-15 * scale)
        with np.errstate(divide="ignore", invalid="ignore"):
            root = -alpha / beta
        hi[sl] = np.where(valid & ~flat & (beta < 0), root, np.inf).min(axis=(1, 2))
        lo[sl] = np.where(valid & ~flat & (beta > 0), root, -np.inf).max(axis=(1, 2))
        bad_flat = np.any(flat & (alpha < -_FEAS_TOL * scale), axis=(1, 2))
        hi[sl] = np.where(bad_flat, -np.inf, hi[sl])
    lo = np.maximum(lo, lo_zero)
    hi = np.minimum(hi, hi_zero)
    # hi = -inf (an infeasible flat pair) must read as empty: keep inf out of
    # the tolerance, or -inf + inf = nan would let the set through.
    finite_hi = np.where(np.isfinite(hi), np.abs(hi), 0.0)
    empty = infeasible_zero | (lo > hi + _FEAS_TOL * np.maximum(1.0, finite_hi))
    hi = np.maximum(hi, lo)
    return np.where(empty, EMPTY_LO, lo), np.where(empty, EMPTY_HI, hi)


def _b_range_newton(
    G: np.ndarray, g: np.ndarray, max_iter: int = 60
) -> tuple[np.ndarray, np.ndarray]:
    """``(b_min, b_max)`` of ``{G z <= g}`` per stacked 2-D set, in O(K) per step.

    The slice at ``b`` is ``[L(b), U(b)]`` with ``U(b) = min_{a_j > 0} (g_j -
    gb_j b) / a_j`` and ``L(b) = max_{a_k < 0} (...)``; rows with ``a = 0``
    (among them the box rows ``0 <= b <= s_max^2``) bound ``b`` directly. The
    width ``f(b) = U(b) - L(b)`` is concave and piecewise linear, and the
    admissible ``b`` are ``{f >= 0}`` within the direct bounds. Newton's method
    on such an ``f``, started at the direct upper bound and using the left
    derivative, lands on the root of an active piece's tangent, which lies
    above ``f``: it moves monotonically and stops after finitely many steps
    (one per polygon edge crossed, a handful in practice) exactly on the
    largest root. Likewise from the lower bound for ``b_min``. Same answer as
    :func:`_b_range_halfplanes` without its O(K^2) pairs (K ~ 120 rows for a
    3-D tripod); sets that have not converged after ``max_iter`` steps fall
    back to it.
    """
    a, gb = G[:, :, 0], G[:, :, 1]
    rowmax = _rowmax(G)
    pos, neg = a > 1e-12 * rowmax, a < -1e-12 * rowmax
    zero = ~(pos | neg)
    with np.errstate(divide="ignore", invalid="ignore"):
        direct = g / gb
        c = np.where(pos | neg, g / a, 0.0)      # u bound of row at b = 0
        s = np.where(pos | neg, -gb / a, 0.0)    # its slope du/db
    hi0 = np.where(zero & (gb > 0), direct, np.inf).min(axis=1)
    lo0 = np.where(zero & (gb < 0), direct, -np.inf).max(axis=1)
    bad_zero = np.any(zero & (gb == 0) & (g < -_FEAS_TOL * np.maximum(1.0, np.abs(g))), axis=1)
    empty = bad_zero | ~np.isfinite(hi0) | ~np.isfinite(lo0) | (lo0 > hi0)

    def width(idx: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, ...]:
        """``f(b)``, its left and right derivatives and a tolerance, per set."""
        ci, si, pi, ni = c[idx], s[idx], pos[idx], neg[idx]
        val = ci + si * b[:, None]
        up = np.where(pi, val, np.inf)
        lw = np.where(ni, val, -np.inf)
        ju, kl = up.argmin(axis=1), lw.argmax(axis=1)
        rows = np.arange(len(idx))
        umin, lmax = up[rows, ju], lw[rows, kl]
        # Row tolerances in u units (|g_j / a_j| = |c_j|) plus the rounding of
        # c + s b: a polygon that has shrunk to a point (parallel opposite
        # edges) has max f = O(1e-8) < 0 and must still count, as in the LP.
        mag = (np.abs(ci[rows, ju]) + np.abs(si[rows, ju] * b) + np.abs(ci[rows, kl])
               + np.abs(si[rows, kl] * b) + 2.0)
        tol = _FEAS_TOL * mag
        act_u = pi & (up <= umin[:, None] + tol[:, None])
        act_l = ni & (lw >= lmax[:, None] - tol[:, None])
        su_left = np.where(act_u, si, -np.inf).max(axis=1)   # min of lines: left slope
        su_right = np.where(act_u, si, np.inf).min(axis=1)
        sl_left = np.where(act_l, si, np.inf).min(axis=1)    # max of lines: left slope
        sl_right = np.where(act_l, si, -np.inf).max(axis=1)
        return umin - lmax, su_left - sl_left, su_right - sl_right, tol

    def solve(start: np.ndarray, side: float) -> tuple[np.ndarray, np.ndarray]:
        # Any line used below lies above f (concave), so a step never passes
        # the root; steps continue while f < 0 so the answer lands on the
        # root itself, and tol only rescues polygons shrunk to a point.
        b = start.copy()
        out = np.where(empty, np.nan, start)
        todo = ~empty
        for _ in range(max_iter):
            if not todo.any():
                break
            idx = np.flatnonzero(todo)
            bi = b[idx]
            f, d_left, d_right, tol = width(idx, bi)
            slope = d_left if side > 0 else d_right
            can_step = (slope < 0) if side > 0 else (slope > 0)
            with np.errstate(divide="ignore", invalid="ignore"):
                b_new = np.where(can_step, bi - f / np.where(can_step, slope, 1.0), bi)
            bound = (lo0 if side > 0 else hi0)[idx]
            beyond = (b_new < bound) if side > 0 else (b_new > bound)
            tiny = np.abs(b_new - bi) <= 4 * np.finfo(float).eps * np.maximum(1.0, np.abs(bi))
            exact = f >= 0.0
            stuck = ~exact & (~can_step | beyond | tiny)
            accept_now = exact | (stuck & (f >= -tol))
            out[idx[accept_now]] = bi[accept_now]
            out[idx[stuck & ~accept_now]] = np.nan
            keep = ~exact & ~stuck
            b[idx[keep]] = b_new[keep]
            todo[idx[~keep]] = False
        return out, todo

    hi, left_hi = solve(hi0, +1)
    lo, left_lo = solve(lo0, -1)
    unfinished = left_hi | left_lo
    if unfinished.any():  # pragma: no cover - safety net, not seen in practice
        lo[unfinished], hi[unfinished] = _b_range_halfplanes(G[unfinished], g[unfinished])
    bad = np.isnan(hi) | np.isnan(lo) | (lo > hi + _FEAS_TOL * np.maximum(1.0, np.abs(hi)))
    hi = np.maximum(hi, lo)
    return np.where(bad, EMPTY_LO, lo), np.where(bad, EMPTY_HI, hi)


def _clip_box(G: np.ndarray, g: np.ndarray, u_box: float, b_cap: float) -> np.ndarray:
    """Vertices of ``{G z <= g}`` by clipping the bounding box one row at a time."""
    box = np.array([[-u_box, 0.0], [u_box, 0.0], [u_box, b_cap], [-u_box, b_cap]])
    return _clip_rows(box, G, g)


def _clip_rows(poly: np.ndarray, G: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Clip a convex polygon (CCW vertices) by the half-planes ``G z <= g``."""
    tol = _FEAS_TOL * np.maximum(1.0, np.abs(g))
    for row, rhs, eps in zip(G, g, tol, strict=True):
        if len(poly) == 0:
            break
        side = poly @ row - rhs
        inside = side <= eps
        if inside.all():
            continue
        out = []
        nxt = np.roll(np.arange(len(poly)), -1)
        for i, j in zip(range(len(poly)), nxt, strict=True):
            if inside[i]:
                out.append(poly[i])
            if inside[i] != inside[j]:
                w = side[i] / (side[i] - side[j])
                out.append(poly[i] + w * (poly[j] - poly[i]))
        poly = np.array(out).reshape(-1, 2)
    return poly
