"""The dynamics of the model, stated once, and the conversions every formulation reads.

A point mass ``m`` (kg) follows the CoM path ``x(xi)`` (m), ``xi`` arc length
(m), with path acceleration ``u = xi_ddot`` (m/s^2) and ``b = xi_dot^2``
(m^2/s^2), so ``x_ddot = x'(xi) u + x''(xi) b``. A stance ``S`` has contacts
``i`` at fixed points ``p_i`` (m) with friction-cone generators ``b_ji``
(columns of ``B``, each of length ``f_max,i``, N) and multipliers ``phi_ji``.
Paper (Thomas & Sentis) eqs. (1), (2), (4), (5)::

    phi_ji >= 0,  sum_j phi_ji <= 1                       (1), (2)  per contact i
    m x' u + m x'' b - sum_ji b_ji phi_ji = m g            (5)       d rows (N)
    sum_ji (p_i - x) x b_ji phi_ji = 0                    (4)       1 (2-D) or 3 rows (N m)

(5) is Newton's law for the CoM (the contact forces ``f_i = B_i phi_i``
balance the inertial force and the weight); (4) is zero moment of the
contact forces about the CoM (a point mass has no rotational inertia).

**The statement** (the only place these coefficients are computed):

* :func:`path_dynamics` -- the stance-independent part at points ``xi_k``:
  ``x_k`` (m), ``tangent_k = m x'(xi_k)`` (kg), ``normal_k = m x''(xi_k)``
  (kg/m) and ``weight = m g`` (N);
* :func:`stance_rows` -- one stance's rows (1), (2), (4), (5) at those points
  (:class:`StanceRows`): ``B``, the moment arms ``arm_k[:, j] = (p_j - x_k) x
  b_j`` (N m) and the generator-to-contact incidence.

**Two equivalent forms of (4).** Moments about the CoM, as above, or about
the origin: given (5), ``sum p_i x f_i = x x sum f_i = x x m (x_ddot - g)``,
so (4) holds iff the contact wrench about the origin equals

    w(xi; u, b) = (F, x x F),   F = m (x' u + x'' b - g),
    i.e. w = A(xi) (u, b) + c(xi)          (:func:`wrench_map`)

The two are related by the invertible row operation ``(4)_origin = (4)_CoM +
x x (5)``, so they have the same solutions. They differ in what depends on
``xi`` and in conditioning:

* about the origin the generator wrenches ``(b_j, p_j x b_j)`` are constant,
  so a stance's wrench set ``W_S`` is one polytope, converted once to
  half-spaces ``H w <= h`` (``formulations.oracle.faces``); only the affine
  map ``A(xi), c(xi)`` moves. The faces and LP oracles and the automaton use
  this form (:func:`wrench_map`, :class:`ScalarWrenchMap`, :func:`halfplanes`);
* about the CoM the moment coefficients are ``(p_j - x) x b_j`` and the
  moment right-hand side is 0, while about the origin they are ``p_j x b_j``
  against ``x x F``: with the path far from the origin (``|x| >> |p - x|``) the
  origin rows carry large, cancelling terms. The discretised formulations
  (SOCP, mixed-integer, Plan.check()'s residual LP), whose matrices change
  with ``xi`` anyway, use the CoM form (:func:`cvxpy_constraints`,
  :func:`sparse_rows`, :func:`residual_lp`).

**Conversions** (pure functions of the statement; each tested against another):

* :func:`wrench_map` -- origin form ``A (u, b) + c`` (6 or 3 rows);
* :func:`halfplanes` -- with a wrench polytope ``H w <= h, E w = e``: the
  polygon ``G (u, b) <= g, M (u, b) = r`` at each point (eq. (6));
* :func:`cvxpy_constraints` -- CVXPY constraints of one stance on ``K``
  intervals, and its parts :func:`cvxpy_inertia`, :func:`cvxpy_force`,
  :func:`cvxpy_moment` (the mixed-integer "scaled" form sums them over stances);
* :func:`sparse_rows` -- the same rows as COO triplets over given variable
  columns (the CasADi SOCP, the residual LP);
* :func:`residual_lp` -- the residual LP of Plan.check() (chatter-aware);
  :func:`residual_lp_batch` -- the same LP at many points at once, in the row-wise
  arrays HiGHS reads (what Plan.check() solves; tested entry for entry against
  :func:`residual_lp`).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp

if TYPE_CHECKING:
    import cvxpy as cp

    from .model import Scenario, Stance


def cross2(r: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Planar cross product ``r_x f_y - r_y f_x`` over the last axis."""
    return r[..., 0] * f[..., 1] - r[..., 1] * f[..., 0]


def moment(r: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Moment ``r x f`` in 2-D (scalar, shape ``(..., 1)``) or 3-D (``(..., 3)``)."""
    if r.shape[-1] == 2:
        return cross2(r, f)[..., None]
    return np.cross(r, f)


def n_moment_rows(dim: int) -> int:
    """Rows of (4): 1 in 2-D (a scalar moment), 3 in 3-D."""
    return 1 if dim == 2 else 3


# ---------------------------------------------------------------------------
# the statement
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class PathDynamics:
    """The stance-independent coefficients of (5) at points ``xi`` (any shape ``s``)."""

    xi: np.ndarray       # s, m
    x: np.ndarray        # s + (d,), CoM position, m
    tangent: np.ndarray  # s + (d,), m x', kg
    normal: np.ndarray   # s + (d,), m x'', kg / m
    weight: np.ndarray   # (d,), m g, N


def path_dynamics(scenario: Scenario, xi: np.ndarray | float) -> PathDynamics:
    """``x``, ``m x'``, ``m x''`` at ``xi`` and ``m g`` (one path evaluation)."""
    xi = np.asarray(xi, float)
    x, x1, x2 = scenario.path.evaluate(xi)
    m = scenario.mass
    return PathDynamics(xi=xi, x=x, tangent=m * x1, normal=m * x2,
                        weight=m * np.asarray(scenario.gravity, float))


@dataclass(frozen=True)
class StanceRows:
    """Eqs. (1), (2), (4), (5) of one stance at ``K`` points, moments about the CoM.

    At point ``k``: ``tangent_k u + normal_k b - B phi = rhs`` (5, N),
    ``arm_k phi = 0`` (4, N m), ``incidence phi <= 1``, ``phi >= 0`` (1), (2).
    """

    stance: Stance
    B: np.ndarray          # (d, n) generator columns, N
    arm: np.ndarray        # (K, nm, n) moment of each generator about the CoM, N m
    tangent: np.ndarray    # (K, d) m x', kg
    normal: np.ndarray     # (K, d) m x'', kg / m
    rhs: np.ndarray        # (d,) m g, N
    incidence: np.ndarray  # (n_contacts, n) generator -> contact

    @property
    def n_generators(self) -> int:
        return int(self.B.shape[1])

    @property
    def n_points(self) -> int:
        return int(self.tangent.shape[0])

    def take(self, index: np.ndarray | Sequence[int] | int) -> StanceRows:
        """The rows at a subset of the points (``index`` into ``0..K-1``)."""
        idx = np.atleast_1d(np.asarray(index, int))
        return StanceRows(stance=self.stance, B=self.B, arm=self.arm[idx],
                          tangent=self.tangent[idx], normal=self.normal[idx], rhs=self.rhs,
                          incidence=self.incidence)


def stance_rows(scenario: Scenario, stance: Stance, xi: np.ndarray | float,
                path: PathDynamics | None = None) -> StanceRows:
    """:class:`StanceRows` of ``stance`` at the points ``xi`` (1-D).

    ``path``: :func:`path_dynamics` at the same points when the caller has it.
    """
    xi = np.atleast_1d(np.asarray(xi, float))
    pd = path if path is not None else path_dynamics(scenario, xi)
    x = np.reshape(pd.x, (len(xi), -1))
    d = scenario.dim
    nm = n_moment_rows(d)
    if stance.contacts:
        B = stance.generators
        P = stance.generator_positions
        arms = P[None, :, :] - x[:, None, :]
        arm = moment(arms, np.broadcast_to(B.T, arms.shape))
        arm = np.swapaxes(arm.reshape(len(xi), B.shape[1], nm), 1, 2)
        owner = stance.generator_contact
        incidence = (owner[None, :] == np.arange(len(stance.contacts))[:, None]).astype(float)
    else:
        B = np.zeros((d, 0))
        arm = np.zeros((len(xi), nm, 0))
        incidence = np.zeros((0, 0))
    return StanceRows(stance=stance, B=B, arm=arm, tangent=np.reshape(pd.tangent, x.shape),
                      normal=np.reshape(pd.normal, x.shape), rhs=pd.weight, incidence=incidence)


# ---------------------------------------------------------------------------
# the origin form: wrench map and polygon half-planes
# ---------------------------------------------------------------------------
def wrench_map(pd: PathDynamics) -> tuple[np.ndarray, np.ndarray]:
    """Affine map ``(u, b) -> required contact wrench about the origin`` (see module).

    ``w = A (u, b) + c`` with ``A`` of shape ``s + (w, 2)`` and ``c`` of shape
    ``s + (w,)``; ``w`` has 3 entries in 2-D (force, then moment), 6 in 3-D.
    Columns: ``A[..., 0] = (m x', x x m x')``, ``A[..., 1] = (m x'', x x m x'')``,
    ``c = (-m g, x x (-m g))``.
    """
    x = pd.x
    col_u = np.concatenate([pd.tangent, moment(x, pd.tangent)], axis=-1)
    col_b = np.concatenate([pd.normal, moment(x, pd.normal)], axis=-1)
    weight = -np.broadcast_to(pd.weight, x.shape)
    const = np.concatenate([weight, moment(x, weight)], axis=-1)
    return np.stack([col_u, col_b], axis=-1), const


def halfplanes(A: np.ndarray, c: np.ndarray, H: np.ndarray, h: np.ndarray,
               E: np.ndarray, e: np.ndarray, box_G: np.ndarray | None = None,
               box_g: Sequence[float] | np.ndarray | None = None,
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The polygon ``P_S(xi)`` (eq. (6)) from the wrench map and a wrench polytope.

    ``W_S = {w : H w <= h, E w = e}``; with ``w = A (u, b) + c`` at ``N`` points
    (``A (N, w, 2)``, ``c (N, w)``) the polygon is ``G (u, b) <= g``,
    ``M (u, b) = r`` with ``G = H A``, ``g = h - H c``, ``M = E A``, ``r = e - E c``.
    ``box_G (4, 2)``, ``box_g (4,)``: rows appended to every ``G``, ``g``
    (the faces oracle's finite box). Returns ``G (N, K, 2)``, ``g (N, K)``,
    ``M (N, J, 2)``, ``r (N, J)``.
    """
    n, k = len(A), H.shape[0]
    extra = 0 if box_G is None else len(box_G)
    # One gemm (2N, w) @ (w, K) into a (N, 2, K) buffer whose u- and b-
    # coefficient planes are contiguous: numpy's stacked matmul of (K, w)
    # against (N, w, 2) is ~4x slower for the K ~ 120 facets of a 3-D stance.
    planes = np.empty((n, 2, k + extra))
    planes[:, :, :k] = (np.swapaxes(A, 1, 2).reshape(-1, A.shape[1]) @ H.T).reshape(n, 2, k)
    g = np.empty((n, k + extra))
    g[:, :k] = h[None, :] - c @ H.T
    if box_G is not None and box_g is not None:
        planes[:, :, k:] = np.asarray(box_G).T
        g[:, k:] = box_g
    G = np.swapaxes(planes, 1, 2)  # (N, K + extra, 2) view
    M = np.matmul(E, A)
    r = e[None, :] - c @ E.T
    return G, g, M, r


class ScalarWrenchMap:
    """Scalar fast path of :func:`wrench_map`: the same maths on plain floats.

    The automaton queries one ``xi`` at a time, thousands of times per plan,
    where numpy's per-call overhead on 2- and 3-vectors dominates. This
    evaluates the arc-length spline's piecewise polynomials directly (Horner
    on the coefficient arrays of :class:`~formulations.model.Path`): ``t(xi)``,
    ``c(t)``, ``c'(t)``, ``c''(t)``, then ``x' = c'/|c'|``,
    ``x'' = (c'' - (c''.x') x') / |c'|^2`` and the wrench map ``A (u, b) + c``
    of eqs. (4), (5). Tested against :func:`wrench_map` to rounding.
    """

    def __init__(self, scenario: Scenario):
        path = scenario.path
        self.L = path.length
        self.m = scenario.mass
        self.g2 = tuple(float(v) for v in scenario.gravity)
        self.dim = scenario.dim
        tx, cu = path._t_of_xi, path._curve
        # The spline pieces as arrays: breaks, and coefficients highest first with
        # the piece index leading (what the compiled kernels read).
        self.tx_breaks = tx.x
        self.tx_coef_array = np.ascontiguousarray(tx.c.T)
        self.c_breaks = cu.x
        self.c_coef_array = np.ascontiguousarray(np.transpose(cu.c, (1, 0, 2)))

    @cached_property
    def _lists(self) -> tuple[list, list, list, list]:
        # Plain-Python copies for the scalar path (.tolist() converts in C: the
        # t(xi) spline has many sub-pieces per path piece); made on first use,
        # since the compiled engine never needs them.
        c_coef = [tuple(tuple(w) for w in piece) for piece in self.c_coef_array.tolist()]
        return (self.tx_breaks.tolist(), self.tx_coef_array.tolist(), self.c_breaks.tolist(),
                c_coef)

    def _piece(self, xi: float) -> tuple[Any, float]:
        """Coefficients of the spline piece at ``xi`` and the local parameter."""
        tx_list, tx_coef, c_list, c_coef = self._lists
        xi = min(max(float(xi), 0.0), self.L)
        i = min(max(bisect_right(tx_list, xi) - 1, 0), len(tx_list) - 2)
        d = xi - tx_list[i]
        c0, c1, c2, c3 = tx_coef[i]
        t = ((c0 * d + c1) * d + c2) * d + c3
        p = min(max(bisect_right(c_list, t) - 1, 0), len(c_list) - 2)
        return c_coef[p], t - c_list[p]

    def floats2d(self, xi: float) -> tuple[float, ...]:
        """2-D only: ``A`` (row-major, 6 floats) then ``c`` (3 floats), plain floats."""
        ((a0x, a0y), (a1x, a1y), (a2x, a2y), (a3x, a3y)), s = self._piece(xi)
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
        m, (g0, g1) = self.m, self.g2
        return (m * tx, m * kx, m * ty, m * ky, m * (x0 * ty - x1 * tx), m * (x0 * ky - x1 * kx),
                -m * g0, -m * g1, -m * (x0 * g1 - x1 * g0))

    def __call__(self, xi: float) -> tuple[np.ndarray, np.ndarray]:
        """``A (w, 2)`` and ``c (w,)`` at one ``xi``, as :func:`wrench_map`."""
        if self.dim == 2:
            a00, a01, a10, a11, a20, a21, c0, c1, c2 = self.floats2d(xi)
            return np.array([[a00, a01], [a10, a11], [a20, a21]]), np.array([c0, c1, c2])
        (a0, a1, a2, a3), s = self._piece(xi)
        x = [((a0[i] * s + a1[i]) * s + a2[i]) * s + a3[i] for i in range(3)]
        d1 = [(3.0 * a0[i] * s + 2.0 * a1[i]) * s + a2[i] for i in range(3)]
        d2 = [6.0 * a0[i] * s + 2.0 * a1[i] for i in range(3)]
        sp2 = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
        inv = 1.0 / math.sqrt(sp2)
        tangent = [v * inv for v in d1]
        dot = d2[0] * tangent[0] + d2[1] * tangent[1] + d2[2] * tangent[2]
        curv = [(d2[i] - dot * tangent[i]) / sp2 for i in range(3)]
        m = self.m
        mt = [m * v for v in tangent]
        mk = [m * v for v in curv]
        mg = [-m * v for v in self.g2]

        def cross(r: list[float], f: list[float]) -> list[float]:
            return [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2],
                    r[0] * f[1] - r[1] * f[0]]

        col_u = mt + cross(x, mt)
        col_b = mk + cross(x, mk)
        const = mg + cross(x, mg)
        return np.array([col_u, col_b]).T, np.array(const)


# ---------------------------------------------------------------------------
# the CoM form in CVXPY
# ---------------------------------------------------------------------------
def cvxpy_inertia(rows: StanceRows | PathDynamics, a: cp.Expression,
                  b: cp.Expression) -> list[cp.Expression]:
    """Per row ``r`` of (5): ``tangent[:, r] a + normal[:, r] b`` (length ``K``, N)."""
    import cvxpy as cp

    d = rows.tangent.shape[1]
    return [cp.multiply(rows.tangent[:, r], a) + cp.multiply(rows.normal[:, r], b)
            for r in range(d)]


def cvxpy_force(rows: StanceRows, phi: cp.Expression) -> list[cp.Expression]:
    """Per row ``r`` of (5): ``B[r] phi_k`` at each point (``phi`` is ``(K, n)``, N)."""
    return [phi @ rows.B[r] for r in range(rows.B.shape[0])]


def cvxpy_moment(rows: StanceRows, phi: cp.Expression) -> list[cp.Expression]:
    """Per row ``j`` of (4): ``arm_k[j] . phi_k`` at each point (N m)."""
    import cvxpy as cp

    return [cp.sum(cp.multiply(rows.arm[:, j, :], phi), axis=1) for j in range(rows.arm.shape[1])]


def cvxpy_constraints(
    rows: StanceRows,
    phi: cp.Expression | None,
    a: cp.Expression,
    b: cp.Expression,
    force_scale: cp.Expression | np.ndarray | float = 1.0,
    rhs_scale: cp.Expression | np.ndarray | float = 1.0,
) -> list[cp.Constraint]:
    """Eqs. (1), (2), (4), (5) of one stance on ``K`` intervals as CVXPY constraints.

    ``phi`` has shape ``(K, n_generators)`` (None without generators); ``a``
    and ``b`` (where ``u`` and ``b`` of the statement are taken) have length
    ``K``. ``force_scale`` (length ``K`` or scalar) replaces the 1 of (2):
    the mixed-integer model passes its selection binaries there so that an
    unselected stance carries no force. ``rhs_scale`` multiplies ``m g`` in
    (5): the disaggregated (Balas) hull of the mixed-integer model passes the
    binaries there too, giving the homogenised ``m x' a_S + m x'' b_S - B phi_S
    = m g z_S`` per stance.
    """
    import cvxpy as cp

    out: list[cp.Constraint] = []
    inertia = cvxpy_inertia(rows, a, b)
    forces = cvxpy_force(rows, phi) if rows.n_generators and phi is not None else None
    for r, lhs in enumerate(inertia):
        if forces is not None:
            lhs = lhs - forces[r]
        out.append(lhs == rows.rhs[r] * rhs_scale)
    if rows.n_generators and phi is not None:
        out += [expr == 0 for expr in cvxpy_moment(rows, phi)]
        scale = force_scale
        if not np.isscalar(scale):
            if isinstance(scale, cp.Expression):
                scale = cp.reshape(scale, (-1, 1), order="C")
            else:
                scale = np.reshape(scale, (-1, 1))
        out.append(phi @ rows.incidence.T <= scale)
        out.append(phi >= 0)
    return out


# ---------------------------------------------------------------------------
# the CoM form as sparse rows
# ---------------------------------------------------------------------------
# A linear combination of variables per point: terms (cols (K,), weights (K,) or scalar),
# meaning sum_terms weights * x[cols].
Terms = Sequence[tuple[np.ndarray, np.ndarray | float]]


@dataclass(frozen=True)
class SparseRows:
    """Rows ``lower <= A x <= upper`` as COO triplets (row numbers from 0)."""

    rows: np.ndarray
    cols: np.ndarray
    vals: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    n_equalities: int  # the first rows: (5) then (4); the rest are (2)

    @property
    def n_rows(self) -> int:
        return len(self.lower)


def sparse_rows(rows: StanceRows, u: Terms, b: Terms, phi_cols: np.ndarray,
                z: Terms | None = None) -> SparseRows:
    """(5), (4), (2) of one stance at ``K`` points over variable columns, as COO.

    ``u`` and ``b`` say which linear combination of variables stands for ``u``
    and ``b`` at each point (e.g. the SOCP's ``a_k`` and ``(b_k + b_k+1) / 2``);
    ``phi_cols (K, n)`` are the columns of the multipliers. ``z`` (optional)
    homogenises the rows as in :func:`cvxpy_constraints` with ``force_scale =
    rhs_scale = z``: ``tangent u + normal b - B phi - rhs z = 0`` and
    ``incidence phi - z <= 0``; without it ``rhs`` and the 1 of (2) are the
    bounds. Row order: the ``d`` rows of (5), then those of (4), then one per
    contact of (2), each block point by point; no (4), (2) rows without
    generators. Within a row the entries come in the order ``u``, ``b``, ``z``,
    ``phi`` (duplicated columns add up when the triplets are assembled).
    """
    K, ng = rows.n_points, rows.n_generators
    d = rows.B.shape[0]
    pts = np.arange(K)
    r_out: list[np.ndarray] = []
    c_out: list[np.ndarray] = []
    v_out: list[np.ndarray] = []
    lower: list[np.ndarray] = []
    upper: list[np.ndarray] = []
    row = 0

    def add(terms: Terms, coef: np.ndarray | float, rr: np.ndarray) -> None:
        for cols, w in terms:
            r_out.append(rr)
            c_out.append(np.asarray(cols))
            v_out.append(np.broadcast_to(coef * np.asarray(w, float), (K,)).astype(float))

    for r in range(d):  # (5)
        rr = row + pts
        add(u, rows.tangent[:, r], rr)
        add(b, rows.normal[:, r], rr)
        if z is not None:
            add(z, -rows.rhs[r], rr)
        if ng:
            r_out.append(np.repeat(rr, ng))
            c_out.append(phi_cols.ravel())
            v_out.append(np.tile(-rows.B[r], K))
        value = 0.0 if z is not None else rows.rhs[r]
        lower.append(np.full(K, value))
        upper.append(np.full(K, value))
        row += K
    if ng:
        for j in range(rows.arm.shape[1]):  # (4)
            rr = row + pts
            r_out.append(np.repeat(rr, ng))
            c_out.append(phi_cols.ravel())
            v_out.append(rows.arm[:, j, :].ravel())
            lower.append(np.zeros(K))
            upper.append(np.zeros(K))
            row += K
    n_eq = row
    if ng:
        for i in range(rows.incidence.shape[0]):  # (2)
            rr = row + pts
            mask = rows.incidence[i] > 0
            m = int(mask.sum())
            if z is not None:
                add(z, -1.0, rr)
            r_out.append(np.repeat(rr, m))
            c_out.append(phi_cols[:, mask].ravel())
            v_out.append(np.ones(K * m))
            lower.append(np.full(K, -np.inf))
            upper.append(np.zeros(K) if z is not None else np.ones(K))
            row += K
    def cat(parts: list[np.ndarray], dtype: type) -> np.ndarray:
        return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype)

    return SparseRows(rows=cat(r_out, int), cols=cat(c_out, int), vals=cat(v_out, float),
                      lower=cat(lower, float), upper=cat(upper, float), n_equalities=n_eq)


def stack_sparse(blocks: Sequence[SparseRows], n_cols: int,
                 ) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray]:
    """Blocks one below the other: ``(A, lower, upper)`` with ``A`` in CSR."""
    offsets = np.concatenate([[0], np.cumsum([blk.n_rows for blk in blocks])]).astype(int)
    if not blocks:
        return sp.csr_matrix((0, n_cols)), np.zeros(0), np.zeros(0)
    A = sp.csr_matrix((np.concatenate([blk.vals for blk in blocks]),
                       (np.concatenate([blk.rows + off for blk, off in zip(blocks, offsets,
                                                                            strict=False)]),
                        np.concatenate([blk.cols for blk in blocks]))),
                      shape=(int(offsets[-1]), n_cols))
    return (A, np.concatenate([blk.lower for blk in blocks]),
            np.concatenate([blk.upper for blk in blocks]))


# ---------------------------------------------------------------------------
# the residual LP of Plan.check()
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class ResidualLP:
    """``min sum(s+ + s-)`` s.t. ``lower <= A x <= upper``, ``col_lower <= x <= col_upper``."""

    A: sp.csr_matrix
    lower: np.ndarray
    upper: np.ndarray
    col_lower: np.ndarray
    col_upper: np.ndarray
    cost: np.ndarray
    phi_slices: list[slice]  # columns of each stance's phi
    slack0: int              # first slack column; slacks come in (+, -) pairs per row
    n_equalities: int


def residual_lp(dyns: Sequence[StanceRows], u: float, b: float) -> ResidualLP:
    """The LP of the smallest residual of (4), (5) at one point for stances ``dyns``.

    Columns per stance ``s``: ``phi_s`` (its generators), ``v_s`` (free),
    ``theta_s >= 0``; then a pair of slacks ``(s+, s-) >= 0`` per equality row.
    Rows per stance: :func:`sparse_rows` with ``u = v_s``, ``b = b theta_s``,
    ``z = theta_s`` (the homogenised chatter form: a convex combination of
    points each admissible for one stance), slack ``+ s+ - s-`` on each
    equality; then ``sum v_s = u`` and ``sum theta_s = 1``. With one stance
    this is ``min |r|_1`` over forces in the cones with residual ``r`` of
    (5), (4) at ``(u, b)``.
    """
    sizes = [dyn.n_generators + 2 for dyn in dyns]
    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(int).tolist()
    blocks: list[SparseRows] = []
    for dyn, start in zip(dyns, starts, strict=False):
        n = dyn.n_generators
        iv, it = np.array([start + n]), np.array([start + n + 1])
        blk = sparse_rows(dyn, u=[(iv, 1.0)], b=[(it, float(b))],
                          phi_cols=np.arange(start, start + n)[None, :], z=[(it, 1.0)])
        if not n:  # no generators: (4) reads 0 = 0, kept (with its slacks) as a row
            nm = dyn.arm.shape[1]
            blk = SparseRows(rows=blk.rows, cols=blk.cols, vals=blk.vals,
                             lower=np.concatenate([blk.lower, np.zeros(nm)]),
                             upper=np.concatenate([blk.upper, np.zeros(nm)]),
                             n_equalities=blk.n_equalities + nm)
        blocks.append(blk)
    slack0 = starts[-1]
    n_eq = sum(blk.n_equalities for blk in blocks)
    n_col = slack0 + 2 * n_eq
    # slacks on every equality row, in the order of the rows
    with_slack: list[SparseRows] = []
    eq = 0
    for blk in blocks:
        er = np.arange(blk.n_equalities)
        cols = slack0 + 2 * (eq + er)
        with_slack.append(SparseRows(
            rows=np.concatenate([blk.rows, er, er]),
            cols=np.concatenate([blk.cols, cols, cols + 1]),
            vals=np.concatenate([blk.vals, np.ones(len(er)), -np.ones(len(er))]),
            lower=blk.lower, upper=blk.upper, n_equalities=blk.n_equalities))
        eq += blk.n_equalities
    v_cols = np.array([start + dyn.n_generators for start, dyn in zip(starts, dyns,
                                                                      strict=False)], int)
    k = len(dyns)
    with_slack.append(SparseRows(  # sum v_s = u, sum theta_s = 1
        rows=np.concatenate([np.zeros(k, int), np.ones(k, int)]),
        cols=np.concatenate([v_cols, v_cols + 1]), vals=np.ones(2 * k),
        lower=np.array([u, 1.0]), upper=np.array([u, 1.0]), n_equalities=2))
    A, lower, upper = stack_sparse(with_slack, n_col)
    A.sum_duplicates()
    A.eliminate_zeros()
    A.sort_indices()
    col_lower = np.zeros(n_col)
    col_lower[v_cols] = -np.inf  # v_s free
    cost = np.zeros(n_col)
    cost[slack0:] = 1.0
    return ResidualLP(A=A, lower=lower, upper=upper, col_lower=col_lower,
                      col_upper=np.full(n_col, np.inf), cost=cost,
                      phi_slices=[slice(s, v) for s, v in zip(starts, v_cols.tolist(),
                                                                 strict=False)],
                      slack0=slack0, n_equalities=n_eq)


@dataclass(frozen=True)
class ResidualBatch:
    """:func:`residual_lp` of the same stances at ``K`` points, row-wise as HiGHS reads it.

    Point ``k``'s matrix is rows ``0..R-1`` with entries
    ``index[span[k]:span[k+1]]``, ``value[...]`` and row starts ``starts[k]``
    (relative to ``span[k]``); bounds ``lower[k], upper[k]``. The columns, their
    bounds and the cost are those of every point.
    """

    starts: np.ndarray     # (K, R) int32
    span: np.ndarray       # (K + 1,) offsets into index/value
    index: np.ndarray      # (nnz,) int32 column of each entry
    value: np.ndarray      # (nnz,)
    lower: np.ndarray      # (K, R)
    upper: np.ndarray      # (K, R)
    col_lower: np.ndarray
    col_upper: np.ndarray
    cost: np.ndarray
    phi_slices: list[slice]
    slack0: int
    n_equalities: int

    @property
    def n_points(self) -> int:
        return len(self.starts)

    def point(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(starts, index, value)`` of point ``k``'s CSR matrix."""
        lo, hi = int(self.span[k]), int(self.span[k + 1])
        return self.starts[k], self.index[lo:hi], self.value[lo:hi]


def residual_lp_batch(dyns: Sequence[StanceRows], u: np.ndarray, b: np.ndarray,
                      ) -> ResidualBatch:
    """:func:`residual_lp` at each of the ``K`` points of ``dyns`` (all with ``K`` points).

    Point ``k`` is ``residual_lp([dyn.take(k) for dyn in dyns], u[k], b[k])``
    entry for entry: the same rows, columns and bounds, and the same matrix in
    canonical CSR form (columns sorted within a row, duplicates summed, zeros
    dropped). The rows are :func:`sparse_rows` of each stance at all ``K``
    points at once (every point on the same columns; its rows come block by
    block, point by point: global row ``r K + k`` is row ``r`` of point ``k``),
    with the slacks and the two coupling rows of :func:`residual_lp`; the
    triplets of all points are sorted once (point, row, column) instead of a
    ``scipy.sparse`` matrix per point (thousands of tiny matrices were the
    check's cost). The only duplicated entries are the two terms
    ``b normal_r`` and ``- rhs_r`` on ``theta`` in the rows of (5), and a sum of
    two does not depend on their order, so the sums are those of
    ``sum_duplicates``.
    """
    u = np.asarray(u, float)
    b = np.asarray(b, float)
    K = len(u)
    if K == 0:  # the row counts below are read off the K-point blocks
        raise ValueError("residual_lp_batch needs at least one point")
    sizes = [dyn.n_generators + 2 for dyn in dyns]
    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(int).tolist()
    slack0 = starts[-1]
    v_cols = np.array([start + dyn.n_generators for start, dyn in zip(starts, dyns,
                                                                      strict=False)], int)
    pts = np.arange(K)
    point: list[np.ndarray] = []  # triplets (point, row of the point's LP, column, value)
    row_of: list[np.ndarray] = []
    col_of: list[np.ndarray] = []
    val_of: list[np.ndarray] = []
    lower: list[np.ndarray] = []  # (rows, K) per block
    upper: list[np.ndarray] = []
    row0 = eq = 0
    for dyn, start in zip(dyns, starts, strict=False):
        n = dyn.n_generators
        iv, it = np.full(K, start + n), np.full(K, start + n + 1)
        blk = sparse_rows(dyn, u=[(iv, 1.0)], b=[(it, b)],
                          phi_cols=np.broadcast_to(np.arange(start, start + n), (K, n)),
                          z=[(it, 1.0)])
        n_rows, n_eq_blk = blk.n_rows // K, blk.n_equalities // K
        point.append(blk.rows % K)
        row_of.append(row0 + blk.rows // K)
        col_of.append(blk.cols)
        val_of.append(blk.vals)
        lower.append(blk.lower.reshape(n_rows, K))
        upper.append(blk.upper.reshape(n_rows, K))
        if not n:  # no generators: (4) reads 0 = 0, kept (with its slacks) as a row
            nm = dyn.arm.shape[1]
            lower.append(np.zeros((nm, K)))
            upper.append(np.zeros((nm, K)))
            n_rows += nm
            n_eq_blk += nm
        er = np.repeat(np.arange(n_eq_blk), K)  # slacks +s+ - s- on every equality row
        for sign, off in ((1.0, 0), (-1.0, 1)):
            point.append(np.tile(pts, n_eq_blk))
            row_of.append(row0 + er)
            col_of.append(slack0 + 2 * (eq + er) + off)
            val_of.append(np.full(len(er), sign))
        row0 += n_rows
        eq += n_eq_blk
    for r, cols in ((row0, v_cols), (row0 + 1, v_cols + 1)):  # sum v_s = u, sum theta_s = 1
        point.append(np.repeat(pts, len(cols)))
        row_of.append(np.full(K * len(cols), r))
        col_of.append(np.tile(cols, K))
        val_of.append(np.ones(K * len(cols)))
    lower += [u[None, :], np.ones((1, K))]
    upper += [u[None, :], np.ones((1, K))]
    n_rows = row0 + 2
    n_col = slack0 + 2 * eq
    pk, rk, ck = (np.concatenate(a).astype(np.int64) for a in (point, row_of, col_of))
    vk = np.concatenate(val_of).astype(float)
    key = (pk * n_rows + rk) * n_col + ck
    order = np.argsort(key, kind="stable")
    key, vk = key[order], vk[order]
    first = np.flatnonzero(np.concatenate([[True], key[1:] != key[:-1]])) if len(key) \
        else np.zeros(0, int)
    value = np.add.reduceat(vk, first) if len(first) else np.zeros(0)
    key = key[first]
    keep = value != 0.0  # scipy's eliminate_zeros
    key, value = key[keep], value[keep]
    cell = key // n_col  # point * n_rows + row
    counts = np.bincount(cell, minlength=K * n_rows).reshape(K, n_rows)
    within = np.cumsum(counts, axis=1) - counts  # exclusive, per point
    span = np.concatenate([[0], np.cumsum(counts.sum(axis=1))])
    col_lower = np.zeros(n_col)
    col_lower[v_cols] = -np.inf  # v_s free
    cost = np.zeros(n_col)
    cost[slack0:] = 1.0
    return ResidualBatch(
        starts=within.astype(np.int32), span=span, index=(key % n_col).astype(np.int32),
        value=value, lower=np.concatenate(lower).T.copy(), upper=np.concatenate(upper).T.copy(),
        col_lower=col_lower, col_upper=np.full(n_col, np.inf), cost=cost,
        phi_slices=[slice(s, v) for s, v in zip(starts, v_cols.tolist(), strict=False)],
        slack0=slack0, n_equalities=eq)
