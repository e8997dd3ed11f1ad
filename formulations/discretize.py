"""Grids of the discretised formulations (SOCP, mixed-integer, toppra).

The Lipp-Boyd discretisation (docs/design.md, "Methods") imposes (4), (5) at interval
midpoints ``xi_m,k`` with ``b = (b_k + b_{k+1}) / 2`` and ``u = a_k``. For one
stance the constraints on interval ``k`` are linear in ``(phi_k, a_k, b_m,k)``::

    tangent_k a_k + normal_k b_m,k - B phi_k = rhs        (5), d rows
    arm_k phi_k = 0                                       (4), 1 or 3 rows
    incidence phi_k <= 1,  phi_k >= 0                     (1), (2)

with ``tangent_k = m x'(xi_m,k)``, ``normal_k = m x''(xi_m,k)``,
``rhs = m g`` and ``arm_k[:, j] = (p_j - x(xi_m,k)) x b_j``: the rows of
:func:`formulations.dynamics.stance_rows` at the midpoints
(:func:`interval_dynamics`). This module builds the grids.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dynamics import StanceRows, stance_rows
from .errors import ScenarioError
from .model import VALIDITY_RTOL, Scenario, Stance, validity_slack


@dataclass(frozen=True)
class Grid:
    """Nodes ``xi_0 = 0 < ... < xi_N = L`` (m)."""

    xi: np.ndarray

    @property
    def n_intervals(self) -> int:
        return len(self.xi) - 1

    @property
    def dxi(self) -> np.ndarray:
        return np.diff(self.xi)

    @property
    def mid(self) -> np.ndarray:
        return 0.5 * (self.xi[:-1] + self.xi[1:])


def uniform_grid(scenario: Scenario, n_intervals: int) -> Grid:
    """``n_intervals`` equal intervals over the whole path."""
    if int(n_intervals) < 1:
        raise ScenarioError("grid", f"need at least 1 interval, got {n_intervals}")
    return Grid(np.linspace(0.0, scenario.length, int(n_intervals) + 1))


# Validity ends closer than the validity rule's slack (formulations.model.validity_slack,
# 1e-9 max(1, L)) are one point (floating-point noise in scenario arithmetic, not
# geometry): a node per end would create an interval of that length, badly scaled
# for the solvers, and the validity rule already reads them as one point.
VALIDITY_MERGE_RTOL = VALIDITY_RTOL


def validity_ends(scenario: Scenario, merge_tol: float | None = None) -> np.ndarray:
    """Sorted distinct ends ``lo``, ``hi`` of every stance validity interval inside ``(0, L)`` (m).

    Ends within ``merge_tol`` (default: the validity rule's slack,
    :func:`~formulations.model.validity_slack`) of each other, or of ``0`` or
    ``L``, count once (the first of a cluster is kept).
    """
    length = float(scenario.length)
    tol = validity_slack(length) if merge_tol is None else float(merge_tol)
    raw = sorted(float(v) for s in scenario.stances for iv in s.valid for v in iv)
    ends: list[float] = []
    for v in raw:
        if v <= tol or v >= length - tol:
            continue
        if ends and v - ends[-1] <= tol:
            continue
        ends.append(v)
    return np.asarray(ends, float)


def _monotone_nearest(nodes: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Strictly increasing indices ``j_i`` into ``nodes`` minimising ``sum |nodes[j_i] - t_i|``.

    Dynamic programme over (target, node), ``O(m n)``: without collisions every
    target gets its nearest node; where two targets share a nearest node, the
    cheapest order-preserving shift to a neighbour is taken.
    """
    m, n = len(targets), len(nodes)
    cost = np.abs(nodes[None, :] - targets[:, None])      # (m, n)
    best = np.empty((m, n))
    arg_prefix = np.empty((m, n), dtype=int)               # argmin of best[i, :j + 1]
    best[0] = cost[0]
    for i in range(m):
        if i:
            prev = np.concatenate([[np.inf], np.minimum.accumulate(best[i - 1])[:-1]])
            best[i] = cost[i] + prev
        arg_prefix[i] = _prefix_argmin(best[i])
    out = np.empty(m, dtype=int)
    out[-1] = arg_prefix[-1, -1]
    for i in range(m - 2, -1, -1):
        out[i] = arg_prefix[i, out[i + 1] - 1]
    return out


def _prefix_argmin(v: np.ndarray) -> np.ndarray:
    """``argmin(v[:j + 1])`` for every ``j`` (first index on ties)."""
    run = np.minimum.accumulate(v)
    is_new = np.concatenate([[True], v[1:] < run[:-1]])
    return np.maximum.accumulate(np.where(is_new, np.arange(len(v)), 0))


def validity_grid(scenario: Scenario, n_intervals: int, merge_tol: float | None = None) -> Grid:
    """``n_intervals`` intervals with a node on every stance validity end (default grid).

    The discretised formulations take a stance on interval ``k`` when it is
    valid at the midpoint ``xi_m,k``. On a uniform grid an interval that
    straddles a validity end ``e`` then uses the stance on up to half an
    interval where it is not valid (optimistic by ``O(dxi)``: a stretch
    where only a weak stance is valid can be skipped entirely). Here every
    end ``e`` of :func:`validity_ends` is a node, so the set of valid stances
    is constant on each open interval and, validity intervals being closed, a
    stance valid at ``xi_m,k`` is valid on all of ``[xi_k, xi_k+1]``.

    Construction: start from the uniform grid ``xi_j = j h``, ``h = L / N``,
    and move one interior node onto each end: the nearest node, unless two
    ends share it, in which case the order-preserving assignment of least
    total displacement (:func:`_monotone_nearest`) is taken -- so ends closer
    than a step sit on neighbouring nodes with a short interval between
    them, never on one node. Every other node stays where it was: the grid
    differs from the uniform one only at the pinned nodes (one per end), has
    exactly ``N`` intervals (so ``N`` vs ``2N`` still halves the step away
    from the pins) and is the uniform grid when no end lies inside the path.
    A pin at its nearest node moves by at most ``h / 2``, so (with free
    neighbours) its two intervals are ``(0.5 .. 1.5) h`` long. Strictly increasing: a pinned
    end ``e`` on node ``j`` with a free neighbour ``j - 1`` satisfies
    ``e > (j - 1) h`` (otherwise moving it to ``j - 1`` would cost less),
    likewise on the right, and the ends are distinct. Ends within
    ``merge_tol`` (m) are one node (:func:`validity_ends`).

    Alternative not taken: spreading the free nodes evenly between pins (a
    piecewise-uniform grid) moves every node by up to ``h / 2``, i.e. also
    changes the discretisation far from any validity end (e.g. which node
    lies next to a critical point of the automaton's profile).

    Raises :class:`ScenarioError` (field ``grid``) when there are more ends
    than interior nodes (``N - 1``).
    """
    n = int(n_intervals)
    if n < 1:
        raise ScenarioError("grid", f"need at least 1 interval, got {n_intervals}")
    length = float(scenario.length)
    uniform = np.linspace(0.0, length, n + 1)
    ends = validity_ends(scenario, merge_tol)
    if not len(ends):
        return Grid(uniform)
    if len(ends) > n - 1:
        raise ScenarioError("grid", f"{len(ends)} stance validity ends lie inside the path; "
                            f"a node on each needs at least {len(ends) + 1} intervals, "
                            f"got {n}")
    j = _monotone_nearest(uniform[1:-1], ends) + 1
    xi = uniform.copy()
    xi[j] = ends
    if not np.all(np.diff(xi) > 0.0):  # excluded by the argument above; never silently
        k = int(np.argmin(np.diff(xi)))
        raise ScenarioError("grid", f"validity grid not increasing at node {k} "
                            f"({xi[k]:.6g} >= {xi[k + 1]:.6g} m)")
    return Grid(xi)


def as_grid(scenario: Scenario, grid: int | Grid) -> Grid:
    """``grid`` as a :class:`Grid`: a :class:`Grid` is used as given; an int ``N`` is
    :func:`validity_grid` (``N`` intervals, a node on every stance validity end, so
    a stance valid at a midpoint is valid on the whole interval; the uniform grid
    when no end lies inside the path). The default grid of every discretised
    formulation."""
    return grid if isinstance(grid, Grid) else validity_grid(scenario, int(grid))


# The rows of eqs. (1), (2), (4), (5) at interval midpoints are the one statement of
# formulations.dynamics (moments about the CoM); the old names remain for callers.
IntervalDynamics = StanceRows


def interval_dynamics(scenario: Scenario, stance: Stance, xi_mid: np.ndarray) -> StanceRows:
    """:func:`formulations.dynamics.stance_rows` of ``stance`` at the midpoints ``xi_mid``."""
    return stance_rows(scenario, stance, xi_mid)
