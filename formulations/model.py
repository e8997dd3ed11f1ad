"""The one model: path, contacts, stances and scenario (paper section III).

Every formulation imports this module; none re-derives the dynamics. The
dynamics of a stance ``S`` at arc length ``xi`` with ``u = xi_ddot`` and
``b = xi_dot**2`` are (paper eqs. (1)-(5))::

    m (x'(xi) u + x''(xi) b) = sum_i B_i phi_i + m g            (5)
    0 = sum_i [p_i - x(xi)]_x B_i phi_i                          (4)
    phi >= 0,  sum_j phi_ji <= 1 per contact,  0 <= b <= s_max^2 (1), (2)

Units: metres, seconds, kilograms, newtons. ``xi`` is arc length in metres.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline

from .errors import ScenarioError

# Gauss-Legendre nodes for the arc-length integral of each spline piece; the
# integrand |c'(t)| is smooth on a piece, so 16 nodes reach machine precision
# for any reasonable piece.
_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(16)
# Sub-samples per spline piece of the Hermite interpolant of t(xi); its error
# is O(h^4) in t and O(h^3) in dt/dxi with h = piece length / 256. The
# derivative error is what makes x(xi) drift from unit speed: with 64 samples
# it reached 1.5e-5 on a path whose spline speed |c'| varies by 2.5x within a
# piece; 256 samples bring it below 3e-7 there.
_INVERSE_SAMPLES_PER_PIECE = 256


def cross2(r: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Planar cross product ``r_x f_y - r_y f_x`` over the last axis."""
    return r[..., 0] * f[..., 1] - r[..., 1] * f[..., 0]


def moment(r: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Moment ``r x f`` in 2-D (scalar, shape ``(..., 1)``) or 3-D (``(..., 3)``)."""
    if r.shape[-1] == 2:
        return cross2(r, f)[..., None]
    return np.cross(r, f)


class Path:
    """Natural cubic spline through ``points`` re-parameterised by arc length.

    The spline ``c(t)`` interpolates the points at ``t_i = i/(n-1)``. Arc length
    ``xi(t) = int_0^t |c'|`` is integrated per piece by Gauss-Legendre
    quadrature and inverted with a cubic Hermite interpolant of ``t(xi)``
    (exact derivative ``dt/dxi = 1/|c'|`` at its knots). Derivatives in arc
    length follow from the chain rule, so ``|x'| = 1`` and ``x'' . x' = 0``
    hold to rounding::

        x'  = c' / |c'|
        x'' = (c'' - (c'' . x') x') / |c'|^2
    """

    def __init__(self, points: np.ndarray):
        points = np.asarray(points, dtype=float)
        self.points = points
        self.dim = points.shape[1]
        n = len(points)
        knots = np.linspace(0.0, 1.0, n)
        # With two points the natural spline is the straight segment.
        self._curve = CubicSpline(knots, points, bc_type="natural")
        self._d1 = self._curve.derivative(1)
        self._d2 = self._curve.derivative(2)

        # Dense samples of t and xi(t) for the inverse map t(xi).
        m = _INVERSE_SAMPLES_PER_PIECE
        t_samples = np.concatenate(
            [np.linspace(knots[i], knots[i + 1], m, endpoint=False) for i in range(n - 1)]
            + [[1.0]]
        )
        pieces = self._arc_lengths(t_samples[:-1], t_samples[1:])
        xi_samples = np.concatenate([[0.0], np.cumsum(pieces)])
        speed = np.linalg.norm(self._d1(t_samples), axis=-1)
        self._t_of_xi = CubicHermiteSpline(xi_samples, t_samples, 1.0 / speed)
        self.length = float(xi_samples[-1])

    def _arc_lengths(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Gauss-Legendre arc lengths of the sub-intervals ``[a_k, b_k]`` (vectorised)."""
        half = 0.5 * (b - a)[:, None]
        t = half * _GAUSS_NODES[None, :] + 0.5 * (a + b)[:, None]
        return (half[:, 0] * (np.linalg.norm(self._d1(t), axis=-1) @ _GAUSS_WEIGHTS))

    def _arc_length(self, a: float, b: float) -> float:
        t = 0.5 * (b - a) * _GAUSS_NODES + 0.5 * (a + b)
        return float(0.5 * (b - a) * np.sum(_GAUSS_WEIGHTS * np.linalg.norm(self._d1(t), axis=-1)))

    def parameter(self, xi: np.ndarray | float) -> np.ndarray:
        """Spline parameter ``t`` at arc length ``xi`` (clipped to ``[0, L]``)."""
        return self._t_of_xi(np.clip(xi, 0.0, self.length))

    def evaluate(self, xi: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``x(xi)``, ``x'(xi)``, ``x''(xi)``, each of shape ``xi.shape + (dim,)``."""
        t = self.parameter(xi)
        c1 = self._d1(t)
        c2 = self._d2(t)
        speed = np.linalg.norm(c1, axis=-1, keepdims=True)
        tangent = c1 / speed
        normal_part = c2 - np.sum(c2 * tangent, axis=-1, keepdims=True) * tangent
        return self._curve(t), tangent, normal_part / speed**2

    def position(self, xi: np.ndarray | float) -> np.ndarray:
        return self._curve(self.parameter(xi))

    def tangent(self, xi: np.ndarray | float) -> np.ndarray:
        return self.evaluate(xi)[1]

    def curvature(self, xi: np.ndarray | float) -> np.ndarray:
        return np.linalg.norm(self.evaluate(xi)[2], axis=-1)


def cone_generators(
    normal: np.ndarray, friction: float, max_force: float, count: int | None = None
) -> np.ndarray:
    """Friction-cone generators as columns of ``B`` (``dim x n``; docs/design.md, "Scenario files").

    2-D: ``f_max unit(n +- mu t)`` with ``t`` the unit normal rotated by +90 deg.
    3-D: ``f_max unit(n + mu (cos th_j t1 + sin th_j t2))``, ``th_j = 2 pi j / k``.
    """
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    if n.size == 2:
        t = np.array([-n[1], n[0]])
        dirs = [n + friction * t, n - friction * t]
    else:
        k = 4 if count is None else count
        axis = np.array([0.0, 1.0, 0.0]) if abs(n[0]) > 0.9 else np.array([1.0, 0.0, 0.0])
        t1 = axis - (axis @ n) * n
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        theta = 2.0 * np.pi * np.arange(k) / k
        dirs = [n + friction * (np.cos(th) * t1 + np.sin(th) * t2) for th in theta]
    generators = np.array([d / np.linalg.norm(d) for d in dirs]).T
    return max_force * generators


@dataclass(frozen=True)
class Contact:
    """A fixed contact point with a linearised friction cone (paper eqs. (1), (2))."""

    name: str
    position: np.ndarray
    normal: np.ndarray
    friction: float
    max_force: float
    generator_count: int | None = None

    @cached_property
    def generators(self) -> np.ndarray:
        """``B_i``: generator columns, each of length ``max_force`` (N)."""
        return cone_generators(self.normal, self.friction, self.max_force, self.generator_count)


@dataclass(frozen=True)
class Stance:
    """A set of contacts and the arc-length intervals where it is valid."""

    name: str
    contacts: tuple[Contact, ...]
    valid: tuple[tuple[float, float], ...]

    def is_valid(self, xi: np.ndarray | float) -> np.ndarray:
        """Boolean mask: ``xi`` lies in one of the closed validity intervals."""
        xi = np.asarray(xi, dtype=float)
        mask = np.zeros(xi.shape, dtype=bool)
        for lo, hi in self.valid:
            mask |= (xi >= lo) & (xi <= hi)
        return mask

    @property
    def generators(self) -> np.ndarray:
        """All generator columns of the stance side by side (``dim x n``)."""
        if not self.contacts:
            return np.zeros((0, 0))
        return np.hstack([c.generators for c in self.contacts])

    @property
    def generator_contact(self) -> np.ndarray:
        """Index of the owning contact for each generator column."""
        return np.concatenate(
            [np.full(c.generators.shape[1], i) for i, c in enumerate(self.contacts)]
        ).astype(int) if self.contacts else np.zeros(0, dtype=int)

    @property
    def generator_positions(self) -> np.ndarray:
        """Contact position of each generator column (``n x dim``)."""
        if not self.contacts:
            return np.zeros((0, 0))
        return np.vstack(
            [np.tile(c.position, (c.generators.shape[1], 1)) for c in self.contacts]
        )


@dataclass(frozen=True)
class Scenario:
    """Mass, gravity, speed limits, path, contacts and stances of one problem."""

    name: str
    mass: float
    gravity: np.ndarray
    max_speed: float
    path: Path
    contacts: tuple[Contact, ...]
    stances: tuple[Stance, ...]
    start_speed: float = 0.0
    end_speed: float = 0.0
    description: str = ""
    source: dict = field(default_factory=dict, repr=False, compare=False)
    # What formulations.terrain derived the contacts and stances from (limbs,
    # per-limb windows, body collision), or None for an explicit scenario.
    terrain: Any = field(default=None, repr=False, compare=False)

    @property
    def dim(self) -> int:
        return int(self.gravity.size)

    @property
    def length(self) -> float:
        return self.path.length

    @property
    def b_cap(self) -> float:
        """``s_max^2``: the speed cap in phase-space units (m^2/s^2)."""
        return self.max_speed**2

    def stance(self, name: str) -> Stance:
        for s in self.stances:
            if s.name == name:
                return s
        raise ScenarioError("stance", f"unknown stance {name!r}")

    def stance_index(self, name: str) -> int:
        return self.stances.index(self.stance(name))

    def valid_mask(self, xi: np.ndarray | float) -> np.ndarray:
        """``(n_stances,) + xi.shape`` boolean validity of every stance."""
        return np.array([s.is_valid(xi) for s in self.stances])

    def wrench_map(self, xi: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Affine map ``(u, b) -> required contact wrench about the origin``.

        Zero moment about the CoM (4) holds iff the contact wrench about the
        origin equals ``(m(x_ddot - g), x x m(x_ddot - g))`` with
        ``x_ddot = x' u + x'' b`` (5). Returns ``A`` of shape
        ``xi.shape + (w, 2)`` and ``c`` of shape ``xi.shape + (w,)`` with
        ``w = A @ (u, b) + c``; ``w`` has 3 entries in 2-D, 6 in 3-D.
        """
        x, x1, x2 = self.path.evaluate(xi)
        m = self.mass
        g = self.gravity
        col_u = np.concatenate([m * x1, moment(x, m * x1)], axis=-1)
        col_b = np.concatenate([m * x2, moment(x, m * x2)], axis=-1)
        weight = -m * np.broadcast_to(g, x.shape)
        const = np.concatenate([weight, moment(x, weight)], axis=-1)
        return np.stack([col_u, col_b], axis=-1), const

    def u_bound(self) -> float:
        """A bound on ``|u|`` (m/s^2) implied by the force limits.

        Since ``|x'| = 1`` and ``x' . x'' = 0``, (5) gives
        ``u = x' . (f / m + g)``, so ``|u| <= sum_i f_max,i / m + |g|``. Used as
        the finite box of polygon clipping (with 1 m/s^2 of margin so the box
        never touches the polygon).
        """
        total_force = sum(c.max_force for c in self.contacts)
        return total_force / self.mass + float(np.linalg.norm(self.gravity)) + 1.0


class ScalarWrenchMap:
    """Scalar fast path of :meth:`Scenario.wrench_map`: the same maths on plain floats.

    The automaton queries one ``xi`` at a time, thousands of times per plan,
    where numpy's per-call overhead on 2- and 3-vectors dominates. This
    evaluates the arc-length spline's piecewise polynomials directly (Horner
    on the coefficient arrays of :class:`Path`): ``t(xi)``, ``c(t)``, ``c'(t)``,
    ``c''(t)``, then ``x' = c'/|c'|``, ``x'' = (c'' - (c''.x') x') / |c'|^2`` and
    the wrench map ``A (u, b) + c`` of eqs. (4), (5). Tested against
    :meth:`Scenario.wrench_map` to rounding.
    """

    def __init__(self, scenario: Scenario):
        path = scenario.path
        self.L = path.length
        tx = path._t_of_xi
        cu = path._curve
        self.m = scenario.mass
        self.g2 = tuple(float(v) for v in scenario.gravity)
        self.dim = scenario.dim
        # Plain-Python copies (.tolist() converts in C: the t(xi) spline has
        # _INVERSE_SAMPLES_PER_PIECE pieces per path piece).
        self.tx_list = tx.x.tolist()
        self.tx_coef = tx.c.T.tolist()
        self.c_list = cu.x.tolist()
        self.c_coef = [tuple(tuple(w) for w in piece)
                       for piece in np.transpose(cu.c, (1, 0, 2)).tolist()]
        self.n_tx, self.n_c = len(self.tx_list), len(self.c_list)

    def _piece(self, xi: float) -> tuple[tuple, float]:
        """Coefficients of the spline piece at ``xi`` and the local parameter."""
        xi = min(max(float(xi), 0.0), self.L)
        i = min(max(bisect_right(self.tx_list, xi) - 1, 0), self.n_tx - 2)
        d = xi - self.tx_list[i]
        c0, c1, c2, c3 = self.tx_coef[i]
        t = ((c0 * d + c1) * d + c2) * d + c3
        p = min(max(bisect_right(self.c_list, t) - 1, 0), self.n_c - 2)
        return self.c_coef[p], t - self.c_list[p]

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
        """``A (w, 2)`` and ``c (w,)`` at one ``xi``, as :meth:`Scenario.wrench_map`."""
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

        def cross(r, f):
            return [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2],
                    r[0] * f[1] - r[1] * f[0]]

        col_u = mt + cross(x, mt)
        col_b = mk + cross(x, mk)
        const = mg + cross(x, mg)
        return np.array([col_u, col_b]).T, np.array(const)
