"""CVXPY core of the Lipp-Boyd minimum-time discretisation (docs/design.md, "Methods").

Shared by the fixed-schedule SOCP and the mixed-integer model so that the
grid variables and the time objective are written once (the stance dynamics
are :func:`formulations.dynamics.cvxpy_constraints`).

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

from .discretize import Grid
from .dynamics import cvxpy_constraints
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


# Eqs. (1), (2), (4), (5) of one stance on K intervals in CVXPY: the conversion of the
# one statement (formulations.dynamics), under the name its callers know.
stance_dynamics_constraints = cvxpy_constraints
