"""The one model: path, contacts, stances and scenario (paper section III).

Every formulation imports this module. The dynamics of a stance ``S`` at arc
length ``xi`` with ``u = xi_ddot`` and ``b = xi_dot**2`` are (paper eqs.
(1)-(5); their coefficients are computed in one place,
:mod:`formulations.dynamics`)::

    m (x'(xi) u + x''(xi) b) = sum_i B_i phi_i + m g            (5)
    0 = sum_i [p_i - x(xi)]_x B_i phi_i                          (4)
    phi >= 0,  sum_j phi_ji <= 1 per contact,  0 <= b <= s_max^2 (1), (2)

Units: metres, seconds, kilograms, newtons. ``xi`` is arc length in metres.
A stance is valid where :meth:`Scenario.is_valid` says (one rule for every
formulation: closed intervals with a ``1e-9 max(1, L)`` slack,
:func:`validity_slack`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline

from .dynamics import ScalarWrenchMap, cross2, moment, path_dynamics, wrench_map
from .errors import ScenarioError

# Re-exported: the cross products and the scalar wrench map live with the dynamics.
__all__ = ["Contact", "Path", "ScalarWrenchMap", "Scenario", "Stance", "cone_generators",
           "cross2", "moment"]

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

    @cached_property
    def sampled_max_curvature(self) -> float:
        """``max |x''|`` (1/m) at 513 equally spaced ``xi`` on ``[0, L]``, the ends included.

        The automaton's chord rule for its output samples reads it (a bound on the
        force residual of a chord, :mod:`automaton.integration`); a property of
        the path like :attr:`length`, computed once per path.
        """
        xs = np.linspace(0.0, self.length, 513)
        return float(np.max(np.linalg.norm(self.evaluate(xs)[2], axis=-1)))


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


# The validity rule (used by every formulation, the grids and the automaton's
# engines): a stance is valid at ``xi`` when ``xi`` lies in one of its closed
# validity intervals widened by ``VALIDITY_RTOL * max(1, L)`` on each side.
VALIDITY_RTOL = 1e-9


def validity_slack(length: float) -> float:
    """The validity rule's slack (m): ``1e-9 max(1, L)``.

    Why a slack, and why this one. Validity ends come from scenario arithmetic
    (terrain windows, stance offsets), so two ends meant to coincide (one
    window closing where the next opens) can differ by rounding, and an
    integrator's stage or event abscissa can round past an end: with bare
    closed intervals a stance then reads as not valid at its own end (the
    automaton's LP engine took that for crossing ``b_max``), and a rounding
    gap between two windows reads as a point where no stance is valid. Ends
    closer than the slack are therefore one point, in the grids too
    (:func:`formulations.discretize.validity_ends` merges them with the same
    number). ``1e-9`` relative is far above the rounding of ``xi`` (1e-16 L)
    and of the arithmetic producing the ends, and far below any geometric
    feature or grid step (a grid of 1e6 intervals has steps of 1e-6 L);
    ``max(1, L)`` keeps it absolute (1e-9 m) on paths shorter than a metre.
    """
    return VALIDITY_RTOL * max(1.0, float(length))


def validity_windows(valid: tuple[tuple[float, float], ...] | list[tuple[float, float]],
                     slack: float) -> list[tuple[float, float]]:
    """The closed intervals ``[lo - slack, hi + slack]`` of the validity rule (plain floats)."""
    return [(float(lo) - slack, float(hi) + slack) for lo, hi in valid]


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

    def is_valid(self, xi: np.ndarray | float, slack: float = 0.0) -> np.ndarray:
        """Boolean mask: ``xi`` lies in one of the validity intervals widened by ``slack`` (m).

        The toolkit's rule is :meth:`Scenario.is_valid` (``slack`` =
        :func:`validity_slack` of the path length); ``slack = 0`` is the bare
        closed intervals.
        """
        xi = np.asarray(xi, dtype=float)
        mask = np.zeros(xi.shape, dtype=bool)
        for lo, hi in validity_windows(self.valid, slack):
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

    @property
    def validity_slack(self) -> float:
        """The validity rule's slack for this path (m), :func:`validity_slack`."""
        return validity_slack(self.length)

    def validity_windows(self, stance: Stance | str) -> list[tuple[float, float]]:
        """``stance``'s validity intervals widened by the rule's slack (m)."""
        st = self.stance(stance) if isinstance(stance, str) else stance
        return validity_windows(st.valid, self.validity_slack)

    def is_valid(self, stance: Stance | str, xi: np.ndarray | float) -> np.ndarray:
        """Boolean mask: ``stance`` is valid at ``xi`` by the validity rule
        (:func:`validity_slack`)."""
        st = self.stance(stance) if isinstance(stance, str) else stance
        return st.is_valid(xi, self.validity_slack)

    def valid_mask(self, xi: np.ndarray | float) -> np.ndarray:
        """``(n_stances,) + xi.shape`` boolean validity of every stance (:meth:`is_valid`)."""
        return np.array([self.is_valid(s, xi) for s in self.stances])

    def wrench_map(self, xi: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Affine map ``(u, b) -> required contact wrench about the origin``.

        Zero moment about the CoM (4) holds iff the contact wrench about the
        origin equals ``(m(x_ddot - g), x x m(x_ddot - g))`` with
        ``x_ddot = x' u + x'' b`` (5). Returns ``A`` of shape
        ``xi.shape + (w, 2)`` and ``c`` of shape ``xi.shape + (w,)`` with
        ``w = A @ (u, b) + c``; ``w`` has 3 entries in 2-D, 6 in 3-D.
        :func:`formulations.dynamics.wrench_map` of the one statement.
        """
        return wrench_map(path_dynamics(self, xi))

    def u_bound(self) -> float:
        """A bound on ``|u|`` (m/s^2) implied by the force limits.

        Since ``|x'| = 1`` and ``x' . x'' = 0``, (5) gives
        ``u = x' . (f / m + g)``, so ``|u| <= sum_i f_max,i / m + |g|``. Used as
        the finite box of polygon clipping (with 1 m/s^2 of margin so the box
        never touches the polygon).
        """
        total_force = sum(c.max_force for c in self.contacts)
        return total_force / self.mass + float(np.linalg.norm(self.gravity)) + 1.0
