"""Grids and the discretised dynamics shared by the SOCP and MI formulations.

The Lipp-Boyd discretisation (DESIGN.md §2(b)) imposes (4), (5) at interval
midpoints ``xi_m,k`` with ``b = (b_k + b_{k+1}) / 2`` and ``u = a_k``. For one
stance the constraints on interval ``k`` are linear in ``(phi_k, a_k, b_m,k)``::

    tangent_k a_k + normal_k b_m,k - B phi_k = rhs        (5), d rows
    arm_k phi_k = 0                                       (4), 1 or 3 rows
    incidence phi_k <= 1,  phi_k >= 0                     (1), (2)

with ``tangent_k = m x'(xi_m,k)``, ``normal_k = m x''(xi_m,k)``,
``rhs = m g`` and ``arm_k[:, j] = (p_j - x(xi_m,k)) x b_j``. This module is
the only place those matrices are assembled; formulations read them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ScenarioError
from .model import Scenario, Stance, moment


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


@dataclass(frozen=True)
class IntervalDynamics:
    """Eqs. (4), (5) of one stance at a set of midpoints, as arrays."""

    stance: Stance
    B: np.ndarray          # (d, n) generator columns, N
    arm: np.ndarray        # (K, nm, n) moment of each generator about the CoM, N m
    tangent: np.ndarray    # (K, d) m x', kg
    normal: np.ndarray     # (K, d) m x'', kg / m
    rhs: np.ndarray        # (d,) m g, N
    incidence: np.ndarray  # (n_contacts, n) generator -> contact

    @property
    def n_generators(self) -> int:
        return self.B.shape[1]


def interval_dynamics(scenario: Scenario, stance: Stance, xi_mid: np.ndarray) -> IntervalDynamics:
    """Assemble :class:`IntervalDynamics` for ``stance`` at midpoints ``xi_mid``."""
    xi_mid = np.atleast_1d(np.asarray(xi_mid, float))
    x, x1, x2 = scenario.path.evaluate(xi_mid)
    d = scenario.dim
    nm = 1 if d == 2 else 3
    if stance.contacts:
        B = stance.generators
        P = stance.generator_positions
        arms = P[None, :, :] - x[:, None, :]
        arm = moment(arms, np.broadcast_to(B.T, arms.shape))
        arm = np.swapaxes(arm.reshape(len(xi_mid), B.shape[1], nm), 1, 2)
        owner = stance.generator_contact
        incidence = (owner[None, :] == np.arange(len(stance.contacts))[:, None]).astype(float)
    else:
        B = np.zeros((d, 0))
        arm = np.zeros((len(xi_mid), nm, 0))
        incidence = np.zeros((0, 0))
    return IntervalDynamics(
        stance=stance, B=B, arm=arm, tangent=scenario.mass * x1,
        normal=scenario.mass * x2, rhs=scenario.mass * scenario.gravity, incidence=incidence,
    )
