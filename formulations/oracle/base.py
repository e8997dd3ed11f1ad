"""The admissible-set oracle: interface shared by every backend.

For a stance ``S`` at arc length ``xi`` the admissible set
``P_S(xi) = {(u, b) : exists phi satisfying (1), (2), (4), (5), 0 <= b <= s_max^2}``
is a convex polygon (possibly a segment, a point or empty) in the plane of
path acceleration ``u = xi_ddot`` (m/s^2) and squared speed ``b = xi_dot^2``
(m^2/s^2). Backends answer, for one stance, vectorised over ``xi``:

* ``polygon(xi)`` -- counter-clockwise vertices ``(V, 2)``,
* ``u_range(xi, b)`` -- ``(u_min, u_max)`` of the slice at ``b`` (paper eq. (6)
  restricted to one stance),
* ``b_range(xi)`` -- ``(b_min, b_max)`` of the polygon (paper eq. (7)).

An empty set is encoded as the empty interval ``(+inf, -inf)``, never NaN:
``lo > hi`` reads as "nothing admissible" and ``max``/``min`` reductions over
stances then do the right thing.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..model import Scenario, Stance

EMPTY_LO = np.inf
EMPTY_HI = -np.inf


class StanceOracle(ABC):
    """Admissible polygon queries for one stance of one scenario."""

    backend: str = "abstract"

    def __init__(self, scenario: Scenario, stance: Stance):
        self.scenario = scenario
        self.stance = stance

    @abstractmethod
    def polygon(self, xi: float) -> np.ndarray:
        """Counter-clockwise vertices ``(V, 2)`` of ``P_S(xi)``; ``(0, 2)`` if empty."""

    @abstractmethod
    def u_range(
        self, xi: np.ndarray | float, b: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(u_min, u_max)`` over ``P_S(xi)`` at squared speed ``b``."""

    @abstractmethod
    def b_range(self, xi: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """``(b_min, b_max)`` over ``P_S(xi)``."""


def order_ccw(points: np.ndarray, rel_tol: float = 1e-9) -> np.ndarray:
    """Vertices of a convex polygon sorted counter-clockwise, cleaned.

    The input points are already in convex position (clipped polygon corners
    or LP support points), so sorting by angle about their centroid orders
    them. Near-duplicates (closer than ``rel_tol`` of the polygon's size) and
    vertices collinear with their neighbours are dropped, so a segment comes
    back as its two end points and a point as one row.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        return pts
    # Scale per axis: u (m/s^2) and b (m^2/s^2) have different magnitudes.
    magnitude = np.maximum(1.0, np.abs(pts).max(axis=0))
    spread = np.ptp(pts, axis=0)
    if np.all(spread <= rel_tol * magnitude):
        return pts.mean(axis=0, keepdims=True)
    # A degenerate axis (a vertical or horizontal segment) keeps a floor on
    # its scale so rounding noise along it is not blown up.
    scale = np.maximum(spread, 1e-3 * magnitude)
    normed = (pts - pts.mean(axis=0)) / scale
    angle = np.arctan2(normed[:, 1], normed[:, 0])
    normed, pts = normed[np.argsort(angle)], pts[np.argsort(angle)]
    keep = [0]
    for k in range(1, len(pts)):
        if np.max(np.abs(normed[k] - normed[keep[-1]])) > rel_tol:
            keep.append(k)
    if len(keep) > 1 and np.max(np.abs(normed[keep[0]] - normed[keep[-1]])) <= rel_tol:
        keep.pop()
    normed, pts = normed[keep], pts[keep]
    changed = True
    while changed and len(pts) > 2:
        changed = False
        for k in range(len(pts)):
            a, o, c = normed[k - 1], normed[k], normed[(k + 1) % len(pts)]
            turn = (o[0] - a[0]) * (c[1] - a[1]) - (o[1] - a[1]) * (c[0] - a[0])
            if abs(turn) <= rel_tol * max(1.0, np.hypot(*(c - a))):
                normed, pts = np.delete(normed, k, axis=0), np.delete(pts, k, axis=0)
                changed = True
                break
    return pts
