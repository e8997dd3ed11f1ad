"""CVXPY core of the Lipp-Boyd minimum-time discretisation (docs/design.md, "Methods").

Shared by the fixed-schedule SOCP and the mixed-integer model so that the
grid variables, the time objective and the stance dynamics are written once.

Variables on nodes ``k = 0..N``: ``b_k >= 0`` (m^2/s^2) and ``c_k <= sqrt(b_k)``
(m/s, a hypograph that is tight at the optimum; ``c_0``, ``c_N`` are fixed to
the boundary speeds); on intervals ``a_k`` (m/s^2)
with ``b_{k+1} - b_k = 2 a_k dxi_k``. The traversal time (Lipp & Boyd 2014)::

    T = sum_k 2 dxi_k / (c_k + c_{k+1})

is convex and decreasing in ``c``; CVXPY writes ``inv_pos`` and ``sqrt`` as
second-order cones, so the model is an SOCP for Clarabel.
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from .discretize import Grid, IntervalDynamics
from .model import Scenario


@dataclass
class LippBoydCore:
    """Grid variables, their constraints and the time objective."""

    grid: Grid
    b: cp.Variable
    a: cp.Variable
    c: cp.Variable
    constraints: list
    time: cp.Expression

    @property
    def b_mid(self) -> cp.Expression:
        """``(b_k + b_{k+1}) / 2`` per interval: where (4), (5) are imposed."""
        return 0.5 * (self.b[:-1] + self.b[1:])


def lipp_boyd_core(scenario: Scenario, grid: Grid) -> LippBoydCore:
    """Variables, kinematics, speed bounds, boundary speeds and ``T``."""
    n = grid.n_intervals
    b = cp.Variable(n + 1, nonneg=True, name="b")
    a = cp.Variable(n, name="a")
    c = cp.Variable(n + 1, nonneg=True, name="c")
    dxi = grid.dxi
    constraints = [
        b[1:] - b[:-1] == 2.0 * cp.multiply(dxi, a),
        b <= scenario.b_cap,
        # The boundary speeds are data: fix c there instead of c <= sqrt(b).
        # With b_0 = 0 the cone c_0 <= sqrt(b_0) is met at its apex, where an
        # interior-point solver loses strict complementarity (Clarabel stalled
        # at ~1e-8 primal residual and reported AlmostSolved); equivalent at
        # the optimum because T decreases in c.
        c[1:-1] <= cp.sqrt(b[1:-1]),
        c[0] == scenario.start_speed,
        c[-1] == scenario.end_speed,
        b[0] == scenario.start_speed**2,
        b[-1] == scenario.end_speed**2,
    ]
    time = cp.sum(cp.multiply(2.0 * dxi, cp.inv_pos(c[:-1] + c[1:])))
    return LippBoydCore(grid=grid, b=b, a=a, c=c, constraints=constraints, time=time)


def stance_dynamics_constraints(
    dyn: IntervalDynamics,
    phi: cp.Variable | cp.Expression,
    a: cp.Expression,
    b_mid: cp.Expression,
    force_scale: cp.Expression | np.ndarray | float = 1.0,
    rhs_scale: cp.Expression | np.ndarray | float = 1.0,
) -> list:
    """Eqs. (1), (2), (4), (5) of one stance on ``K`` intervals, vectorised.

    ``phi`` has shape ``(K, n_generators)``; ``a`` and ``b_mid`` have length
    ``K``. ``force_scale`` (length ``K`` or scalar) replaces the 1 of (2):
    the mixed-integer model passes its selection binaries there so that an
    unselected stance carries no force. ``rhs_scale`` multiplies ``m g`` in
    (5): the disaggregated (Balas) hull of the mixed-integer model passes the
    binaries there too, giving the homogenised ``m x' a_S + m x'' b_S - B phi_S
    = m g z_S`` per stance.
    """
    out = []
    d = dyn.B.shape[0]
    for r in range(d):
        rows = cp.multiply(dyn.tangent[:, r], a) + cp.multiply(dyn.normal[:, r], b_mid)
        if dyn.n_generators:
            rows = rows - phi @ dyn.B[r]
        out.append(rows == dyn.rhs[r] * rhs_scale)
    if dyn.n_generators:
        for k in range(dyn.arm.shape[1]):
            out.append(cp.sum(cp.multiply(dyn.arm[:, k, :], phi), axis=1) == 0)
        scale = force_scale
        if not np.isscalar(scale):
            if isinstance(scale, cp.Expression):
                scale = cp.reshape(scale, (-1, 1), order="C")
            else:
                scale = np.reshape(scale, (-1, 1))
        out.append(phi @ dyn.incidence.T <= scale)
        out.append(phi >= 0)
    return out
