"""The mixed-integer model in CVXPY (one build, read by every solver front end).

See :mod:`formulations.mixed_integer` for the formulation (variables, the
"hull" and "scaled" forms, switching cost, minimum dwell). The stance rows
are the one statement of :mod:`formulations.dynamics`: the hull form uses
:func:`~formulations.dynamics.cvxpy_constraints` per stance with the binaries
as scales; the scaled form sums :func:`~formulations.dynamics.cvxpy_force` and
:func:`~formulations.dynamics.cvxpy_moment` over the stances against
:func:`~formulations.dynamics.cvxpy_inertia` of the shared ``(a_k, b_m,k)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from ..discretize import Grid, interval_dynamics
from ..dynamics import (
    cvxpy_constraints,
    cvxpy_force,
    cvxpy_inertia,
    cvxpy_moment,
    n_moment_rows,
    path_dynamics,
)
from ..errors import ScenarioError
from ..lipp_boyd import LippBoydCore, lipp_boyd_core
from ..model import Scenario
from ..plan import CHATTER_SEPARATOR

FORMULATIONS = ("hull", "scaled")
# A relaxed z above this counts as "used" when labelling relaxation plans;
# Clarabel's feasibility tolerance is 1e-8, so 1e-6 separates noise from use.
_Z_USED = 1e-6


@dataclass
class MIModel:
    """The CVXPY mixed-integer (or relaxed) model and its index maps."""

    scenario: Scenario
    grid: Grid
    core: LippBoydCore
    z: cp.Variable                  # one entry per valid (interval, stance) pair
    pair_k: np.ndarray              # interval of each pair
    pair_s: np.ndarray              # stance index of each pair
    w: cp.Variable | None           # switch indicators (k = 1..N-1), if any
    constraints: list
    switch_cost: float
    formulation: str
    relaxed: bool
    min_dwell: float = 0.0
    extra_vars: list = field(default_factory=list)
    z_lo: cp.Parameter | None = None  # relaxed bounds as parameters (re-solve with z fixed)
    z_hi: cp.Parameter | None = None

    @property
    def n_switches(self) -> cp.Expression | float:
        return cp.sum(self.w) if self.w is not None else 0.0

    @property
    def objective(self) -> cp.Expression:
        return self.core.time + self.switch_cost * self.n_switches if self.w is not None \
            else self.core.time

    def linear_constraints(self) -> list:
        """Every constraint but ``c <= sqrt(b)`` (the only nonlinear one)."""
        return [c for c in self.constraints if c.expr.is_affine()]

    def labels(self, z_value: np.ndarray) -> list[str]:
        """Per interval: the stance of largest ``z``."""
        best: dict[int, tuple[float, int]] = {}
        for zk, k, s in zip(z_value, self.pair_k, self.pair_s, strict=True):
            if k not in best or zk > best[k][0]:
                best[k] = (zk, s)
        return [self.scenario.stances[best[k][1]].name for k in range(self.grid.n_intervals)]

    def fractional_labels(self, z_value: np.ndarray) -> list[str]:
        """Per interval: ``"A|B"`` of every stance with ``z > 1e-6``, largest ``z`` first."""
        used: dict[int, list[tuple[float, int]]] = {k: [] for k in range(self.grid.n_intervals)}
        for zk, k, s in zip(z_value, self.pair_k, self.pair_s, strict=True):
            if zk > _Z_USED:
                used[int(k)].append((zk, int(s)))
        out = []
        for k in range(self.grid.n_intervals):
            order = sorted(used[k], key=lambda t: (-t[0], t[1]))
            out.append(CHATTER_SEPARATOR.join(self.scenario.stances[s].name for _, s in order))
        return out


def valid_pairs(scenario: Scenario, grid: Grid) -> tuple[np.ndarray, np.ndarray, int | None]:
    """``(pair_k, pair_s, first_empty_interval)`` from validity at the midpoints."""
    mask = scenario.valid_mask(grid.mid).T  # (N, n_stances)
    empty = np.flatnonzero(~mask.any(axis=1))
    k, s = np.nonzero(mask)
    return k, s, (int(empty[0]) if len(empty) else None)


def build_model(
    scenario: Scenario, grid: Grid, *, switch_cost: float = 0.0, min_dwell: float = 0.0,
    formulation: str = "hull", relaxed: bool = False, z_bounds: bool = False,
) -> MIModel:
    """Assemble the MI model (or its relaxation ``0 <= z <= 1``) in CVXPY.

    ``z_bounds`` (relaxed only): the bounds of ``z`` are CVXPY parameters
    ``z_lo``, ``z_hi`` (0 and 1), so that fixing ``z`` to a rounding and
    re-solving reuses the compiled problem.
    """
    if formulation not in FORMULATIONS:
        raise ScenarioError("formulation", f"unknown {formulation!r}; choose from {FORMULATIONS}")
    if not switch_cost >= 0.0 or not math.isfinite(switch_cost):
        raise ScenarioError("switch_cost", f"must be a finite number >= 0, got {switch_cost}")
    if not min_dwell >= 0.0 or not math.isfinite(min_dwell):
        raise ScenarioError("min_dwell", f"must be a finite number >= 0 m, got {min_dwell}")
    n = grid.n_intervals
    pair_k, pair_s, empty = valid_pairs(scenario, grid)
    if empty is not None:
        raise ScenarioError("stances", f"no stance valid at xi = {grid.mid[empty]:.6g}")
    n_pairs = len(pair_k)
    core = lipp_boyd_core(scenario, grid)
    z = cp.Variable(n_pairs, boolean=not relaxed, name="z")
    cons = list(core.constraints)
    z_lo = z_hi = None
    if relaxed and z_bounds:
        z_lo = cp.Parameter(n_pairs, name="z_lo", value=np.zeros(n_pairs))
        z_hi = cp.Parameter(n_pairs, name="z_hi", value=np.ones(n_pairs))
        cons += [z >= z_lo, z <= z_hi]
    elif relaxed:
        cons += [z >= 0, z <= 1]
    # exactly one stance per interval
    one = sp.csr_matrix((np.ones(n_pairs), (pair_k, np.arange(n_pairs))), shape=(n, n_pairs))
    cons.append(one @ z == 1)
    b_mid = core.b_mid
    a_parts, b_parts, force_parts, moment_parts = [], [], [], []
    extra = []
    for s_idx, stance in enumerate(scenario.stances):
        idx = np.flatnonzero(pair_s == s_idx)
        if not len(idx):
            continue
        ks = pair_k[idx]
        scatter = sp.csr_matrix((np.ones(len(ks)), (ks, np.arange(len(ks)))), shape=(n, len(ks)))
        dyn = interval_dynamics(scenario, stance, grid.mid[ks])
        zs = z[idx]
        phi = cp.Variable((len(ks), dyn.n_generators), name=f"phi_{stance.name}") \
            if dyn.n_generators else None
        if formulation == "hull":
            a_s = cp.Variable(len(ks), name=f"a_{stance.name}")
            b_s = cp.Variable(len(ks), name=f"bm_{stance.name}")
            extra += [a_s, b_s]
            cons += cvxpy_constraints(dyn, phi, a_s, b_s, force_scale=zs, rhs_scale=zs)
            cons += [b_s >= 0, b_s <= scenario.b_cap * zs]
            a_parts.append(scatter @ a_s)
            b_parts.append(scatter @ b_s)
        elif phi is not None:
            # (1), (2) with the binaries as force limits; (4), (5) are summed below.
            cons += [phi @ dyn.incidence.T <= cp.reshape(zs, (-1, 1), order="C"), phi >= 0]
            force_parts.append([scatter @ f for f in cvxpy_force(dyn, phi)])
            moment_parts.append([scatter @ mo for mo in cvxpy_moment(dyn, phi)])
        if phi is not None:
            extra.append(phi)
    if formulation == "hull":
        cons += [core.a == sum(a_parts), b_mid == sum(b_parts)]
    else:
        # (5) and (4) with the sum of every stance's forces (unselected ones are 0).
        pd = path_dynamics(scenario, grid.mid)
        for r, lhs in enumerate(cvxpy_inertia(pd, core.a, b_mid)):
            for parts in force_parts:
                lhs = lhs - parts[r]
            cons.append(lhs == pd.weight[r])
        for j in range(n_moment_rows(scenario.dim)):
            if moment_parts:
                cons.append(sum(parts[j] for parts in moment_parts) == 0)
    # switch indicators and minimum dwell, on a dense (N, S) view of z (0 where invalid)
    n_st = len(scenario.stances)
    dense_map = sp.csr_matrix((np.ones(n_pairs), (pair_k * n_st + pair_s, np.arange(n_pairs))),
                              shape=(n * n_st, n_pairs))
    zd = cp.reshape(dense_map @ z, (n, n_st), order="C")
    w = None
    if switch_cost > 0.0 and n > 1:
        w = cp.Variable(n - 1, name="w")
        cons += [w >= 0, w <= 1]
        for s_idx in range(n_st):
            cons.append(w >= zd[1:, s_idx] - zd[:-1, s_idx])
    if min_dwell > 0.0:
        cons += _dwell_constraints(grid, zd, n_st, min_dwell, pair_k, pair_s)
    return MIModel(scenario=scenario, grid=grid, core=core, z=z, pair_k=pair_k, pair_s=pair_s,
                   w=w, constraints=cons, switch_cost=float(switch_cost),
                   formulation=formulation, relaxed=relaxed, min_dwell=float(min_dwell),
                   extra_vars=extra, z_lo=z_lo, z_hi=z_hi)


def _dwell_constraints(grid: Grid, zd: cp.Expression, n_st: int, min_dwell: float,
                       pair_k: np.ndarray, pair_s: np.ndarray) -> list:
    """``z_{j,S} >= z_{k,S} - z_{k-1,S}`` for ``j > k`` with ``xi_j < xi_k + D``."""
    n = grid.n_intervals
    xi = grid.xi
    pairs_j: list[int] = []
    pairs_k: list[int] = []
    for k in range(n):
        # 1e-9 m: a window that ends exactly on a node does not claim the next interval.
        j_end = int(np.searchsorted(xi, xi[k] + min_dwell - 1e-9, side="left"))
        for j in range(k + 1, min(j_end, n)):
            pairs_j.append(j)
            pairs_k.append(k)
    if not pairs_j:
        return []
    rows_j = np.asarray(pairs_j)
    rows_k = np.asarray(pairs_k)
    out = []
    for s_idx in range(n_st):
        entered = zd[rows_k, s_idx] - cp.hstack([0.0, zd[:-1, s_idx]])[rows_k]
        out.append(zd[rows_j, s_idx] >= entered)
    return out


# --------------------------------------------------------------------------
# matrix form (for Bonmin and warm starts), via CVXPY's canonicalisation
# --------------------------------------------------------------------------
@dataclass
class LinearForm:
    """``A x = b, G x <= h, lb <= x <= ub`` with the column offset of each variable."""

    A: sp.csr_matrix
    b: np.ndarray
    G: sp.csr_matrix
    h: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    offsets: dict[int, int]
    n: int

    def cols(self, var: cp.Variable) -> np.ndarray:
        """Columns of ``var`` (CVXPY stacks entries in column-major order)."""
        return self.offsets[var.id] + np.arange(var.size)


def linear_form(model: MIModel) -> LinearForm:
    """The linear rows of ``model`` as matrices, from CVXPY's own reductions."""
    core = model.core
    # A linear objective touching every variable keeps them all in the stuffing.
    touch = cp.sum(core.b) + cp.sum(core.c) + cp.sum(core.a) + cp.sum(model.z)
    prob = cp.Problem(cp.Minimize(0 * touch), model.linear_constraints())
    data, _, inverse = prob.get_problem_data(cp.SCIPY)
    offsets = next(i.var_offsets for i in inverse if hasattr(i, "var_offsets"))
    n = data["c"].shape[0]
    empty = sp.csr_matrix((0, n))
    A = sp.csr_matrix(data["A"]) if data["A"] is not None else empty
    G = sp.csr_matrix(data["G"]) if data["G"] is not None else empty
    lb = data.get("lower_bounds")
    ub = data.get("upper_bounds")
    return LinearForm(
        A=A, b=np.asarray(data["b"]) if data["A"] is not None else np.zeros(0),
        G=G, h=np.asarray(data["h"]) if data["G"] is not None else np.zeros(0),
        lb=np.full(n, -np.inf) if lb is None else np.asarray(lb, float),
        ub=np.full(n, np.inf) if ub is None else np.asarray(ub, float),
        offsets=dict(offsets), n=n)
