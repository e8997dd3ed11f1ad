"""The one statement of the dynamics (formulations/dynamics.py) and its conversions,
pinned against each other; the time law (formulations/timelaw.py); the validity rule.

Tolerances:

* ``REL = 1e-10`` (relative to the rows' force scale, sum of force limits plus
  m |g| plus m |x''| s_max^2): two conversions of the same rows differ only by
  the order of floating-point sums of O(10) terms of that size (1e-16 each);
  1e-10 leaves six orders for that and still catches any wrong coefficient.
* ``LP_TOL``: HiGHS' primal feasibility tolerance (1e-7) on rows of the force
  scale: a point inside the polygon has residual below it, one outside a
  margin of 2 % of the polygon's size is far above it.
* Time law: closed forms hold to rounding (1e-13 relative over <= 1000 sums).
"""

from __future__ import annotations

import dataclasses

import cvxpy as cp
import numpy as np
import pytest

from formulations import builtin_names, load_scenario
from formulations.discretize import validity_ends, validity_grid
from formulations.dynamics import (
    cvxpy_constraints,
    halfplanes,
    path_dynamics,
    residual_lp,
    residual_lp_batch,
    sparse_rows,
    stack_sparse,
    stance_rows,
    wrench_map,
)
from formulations.model import VALIDITY_RTOL, validity_slack
from formulations.oracle.faces import FacesOracle, WrenchFaces
from formulations.oracle.lp import admissible_residual
from formulations.plan import Plan, PlanStatus
from formulations.scenario_io import parse_scenario
from formulations.timelaw import (
    gauss_legendre_time,
    interval_times,
    sample_times,
    traversal_time,
    traversal_time_b,
)

REL = 1e-10
LP_TOL = 1e-7


def _force_scale(sc) -> float:
    return (sum(c.max_force for c in sc.contacts) + sc.mass * float(np.linalg.norm(sc.gravity))
            + sc.mass * sc.b_cap * 10.0 + 1.0)


def _stances_with_contacts(name):
    sc = load_scenario(name)
    return sc, [s for s in sc.stances if s.contacts]


@pytest.mark.parametrize("name", builtin_names())
def test_origin_form_is_com_form_plus_moment_of_newton_rows(name):
    """(4) about the origin = (4) about the CoM + x x (5): the row operation that makes
    the two forms equivalent, at random (u, b, phi)."""
    sc, stances = _stances_with_contacts(name)
    rng = np.random.default_rng(1)
    xi = rng.uniform(0.0, sc.length, 12)
    pd = path_dynamics(sc, xi)
    A, c = wrench_map(pd)
    d = sc.dim
    for st in stances:
        rows = stance_rows(sc, st, xi, path=pd)
        phi = rng.uniform(0.0, 1.0, (len(xi), rows.n_generators))
        u, b = rng.normal(size=len(xi)), rng.uniform(0.0, sc.b_cap, len(xi))
        # residuals of the CoM form: (5) and (4)
        newton = rows.tangent * u[:, None] + rows.normal * b[:, None] - phi @ rows.B.T - rows.rhs
        com_moment = np.einsum("kjn,kn->kj", rows.arm, phi)
        # residual of the origin form: required wrench minus the generators' wrench
        from formulations.dynamics import moment

        gen_wrench = np.concatenate([rows.B.T, moment(st.generator_positions, rows.B.T)], axis=1)
        origin = np.einsum("kwj,kj->kw", A, np.c_[u, b]) + c - phi @ gen_wrench
        scale = _force_scale(sc) * max(1.0, float(np.abs(pd.x).max()))
        np.testing.assert_allclose(origin[:, :d], newton, atol=REL * scale)
        # origin moment residual = x x (Newton residual) - CoM moment residual
        np.testing.assert_allclose(origin[:, d:], moment(pd.x, newton) - com_moment,
                                   atol=REL * scale, err_msg=st.name)


@pytest.mark.parametrize("name", ["complex", "gap_hop", "tripod_3d", "lipm"])
def test_half_planes_of_the_statement_agree_with_the_residual_lp(name):
    """The origin form (half-planes, faces oracle) and the CoM form (residual LP) give
    the same polygon: its vertices shrunk towards the centre have zero residual,
    points 2 % beyond a vertex do not, and the half-planes say the same."""
    sc, stances = _stances_with_contacts(name)
    rng = np.random.default_rng(2)
    tol = LP_TOL * _force_scale(sc)
    for st in stances[:3]:
        oracle = FacesOracle(sc, st)
        faces = WrenchFaces(st, sc.dim)
        for x in rng.uniform(*st.valid[0], 3):
            verts = oracle.polygon(float(x))
            if len(verts) < 3:
                continue
            A, c = wrench_map(path_dynamics(sc, np.array([x])))
            G, g, M, r = halfplanes(A, c, faces.H, faces.h, faces.E, faces.e)
            centre = verts.mean(axis=0)
            size = float(np.max(np.abs(verts - centre)))
            for v in verts:
                inside = centre + 0.98 * (v - centre)
                outside = centre + (v - centre) * (1.0 + 0.02 * size / np.linalg.norm(v - centre))
                res_in, _ = admissible_residual(sc, [st], float(x), *map(float, inside))
                res_out, _ = admissible_residual(sc, [st], float(x), *map(float, outside))
                assert res_in <= tol, (st.name, x, inside, res_in)
                assert res_out > 10 * tol, (st.name, x, outside, res_out)
                slack_in = G[0] @ inside - g[0]
                assert slack_in.max() <= 1e-9 * _force_scale(sc), (st.name, x)
                assert (G[0] @ outside - g[0]).max() > 0.0, (st.name, x)
                if M.shape[1]:
                    assert np.abs(M[0] @ inside - r[0]).max() <= 1e-6 * _force_scale(sc)


@pytest.mark.parametrize("name", ["complex", "tripod_3d", "gap_hop"])
def test_cvxpy_and_sparse_forms_have_the_same_residuals(name):
    """At random (a, b, phi) the CVXPY constraints and the COO rows of the same
    stance give the same residuals, row by row (equalities and (2))."""
    sc, stances = _stances_with_contacts(name)
    rng = np.random.default_rng(3)
    K = 7
    xi = np.sort(rng.uniform(0.0, sc.length, K))
    for st in stances[:3]:
        rows = stance_rows(sc, st, xi)
        n = rows.n_generators
        a = cp.Variable(K)
        b = cp.Variable(K)
        phi = cp.Variable((K, n))
        a.value, b.value = rng.normal(size=K), rng.uniform(0.0, sc.b_cap, K)
        phi.value = rng.uniform(0.0, 0.6, (K, n))
        cons = cvxpy_constraints(rows, phi, a, b)
        d, nm = rows.B.shape[0], rows.arm.shape[1]
        eq_cvx = np.concatenate([np.ravel(cons[i].args[0].value - cons[i].args[1].value)
                                 for i in range(d + nm)])
        incid_cvx = (cons[d + nm].args[0].value - cons[d + nm].args[1].value)  # (K, contacts)
        # columns: a (K), b (K), phi (K n, row-major)
        pts = np.arange(K)
        blk = sparse_rows(rows, u=[(pts, 1.0)], b=[(K + pts, 1.0)],
                          phi_cols=2 * K + pts[:, None] * n + np.arange(n)[None, :])
        A, lower, upper = stack_sparse([blk], 2 * K + K * n)
        x = np.concatenate([a.value, b.value, phi.value.ravel()])
        Ax = A @ x
        ne = blk.n_equalities
        scale = _force_scale(sc)
        np.testing.assert_allclose(Ax[:ne] - lower[:ne], eq_cvx, atol=REL * scale, err_msg=st.name)
        np.testing.assert_array_equal(lower[:ne], upper[:ne])
        np.testing.assert_allclose((Ax[ne:] - upper[ne:]).reshape(-1, K).T, incid_cvx,
                                   atol=1e-12, err_msg=st.name)


def test_residual_lp_rows_are_the_homogenised_statement():
    """With theta = 1 and v = u the residual LP's stance rows are the plain rows at
    (u, b): same A x - rhs as sparse_rows without z."""
    sc, stances = _stances_with_contacts("complex")
    st = stances[0]
    rng = np.random.default_rng(4)
    x = float(rng.uniform(*st.valid[0]))
    rows = stance_rows(sc, st, np.array([x]))
    u, b = 0.3, 0.7 * sc.b_cap
    lp = residual_lp([rows], u, b)
    n = rows.n_generators
    phi = rng.uniform(0.0, 0.5, n)
    z = np.zeros(lp.A.shape[1])
    z[:n], z[n], z[n + 1] = phi, u, 1.0
    plain = sparse_rows(rows, u=[(np.array([n]), 1.0)], b=[(np.array([n + 1]), b)],
                        phi_cols=np.arange(n)[None, :])
    A_plain, lo_plain, _ = stack_sparse([plain], lp.A.shape[1])
    ne = lp.n_equalities
    np.testing.assert_allclose((lp.A @ z)[:ne], (A_plain @ z - lo_plain)[:ne],
                               atol=REL * _force_scale(sc))


@pytest.mark.parametrize("name", ["complex", "tripod_3d", "gap_hop", "double_integrator"])
def test_residual_lp_batch_is_residual_lp_entry_for_entry(name):
    """residual_lp_batch at K points is residual_lp at each point: the same CSR arrays
    HiGHS reads (bit for bit, zeros' signs included), bounds, columns and cost; for
    each stance alone, a chattering pair, and a stance without contacts if any."""
    sc = load_scenario(name)
    rng = np.random.default_rng(11)
    K = 300  # more than one dense chunk
    xi = rng.uniform(0.0, sc.length, K)
    u = rng.uniform(-3.0, 3.0, K)
    b = rng.uniform(0.0, sc.b_cap, K)
    b[:5] = 0.0  # b normal = -0.0 and exact cancellations
    u[5:10] = 0.0
    bare = dataclasses.replace(sc.stances[0], contacts=())  # (4) reads 0 = 0, no (2) rows
    combos = [[s] for s in sc.stances] + [list(sc.stances[:2])] * (len(sc.stances) > 1) \
        + [[bare], [bare, sc.stances[-1]]]
    for stances in combos:
        dyns = [stance_rows(sc, s, xi) for s in stances]
        batch = residual_lp_batch(dyns, u, b)
        for k in range(K):
            lp = residual_lp([dyn.take(k) for dyn in dyns], float(u[k]), float(b[k]))
            starts, index, value = batch.point(k)
            np.testing.assert_array_equal(starts, lp.A.indptr[:-1])
            np.testing.assert_array_equal(index, lp.A.indices)
            np.testing.assert_array_equal(value.view(np.int64), lp.A.data.view(np.int64))
            np.testing.assert_array_equal(batch.lower[k], lp.lower)
            np.testing.assert_array_equal(batch.upper[k], lp.upper)
        for field in ("col_lower", "col_upper", "cost"):
            np.testing.assert_array_equal(getattr(batch, field), getattr(lp, field))
        assert (batch.phi_slices, batch.slack0, batch.n_equalities) == \
            (lp.phi_slices, lp.slack0, lp.n_equalities)


@pytest.mark.parametrize("name", ["arc_single", "tripod_3d"])
def test_residual_lp_is_zero_on_socp_plans_and_matches_plan_check(name):
    """Plan.check() of a SOCP plan reads the residual LP of the same statement: zero."""
    from comparisons.methods import run_method  # resolves the auto schedule

    sc = load_scenario(name)
    plan = run_method(sc, "socp", schedule=f"single:{sc.stances[0].name}"
                      if name == "arc_single" else "auto", grid=40)
    assert plan.ok
    report = plan.check()
    assert report.dynamics_residual <= 1e-6 * _force_scale(sc)


# -- the time law ---------------------------------------------------------------
def test_time_law_constant_speed_is_length_over_speed():
    xi = np.sort(np.concatenate([[0.0, 2.5], np.random.default_rng(5).uniform(0, 2.5, 40)]))
    b = 1.7
    T = traversal_time(xi, np.full(len(xi), np.sqrt(b)))
    assert T == pytest.approx(2.5 / np.sqrt(b), rel=1e-13)
    assert traversal_time_b(xi, np.full(len(xi), b)) == pytest.approx(2.5 / np.sqrt(b), rel=1e-13)


@pytest.mark.parametrize("b0, b1", [(0.0, 4.0), (1.0, 9.0), (3.0, 0.5)])
def test_time_law_linear_b_is_the_closed_form(b0, b1):
    """b linear in xi: T = 2 L / (sqrt(b0) + sqrt(b1)), on any sampling (the chord rule is
    exact for piecewise-linear b), and Gauss-Legendre on the smooth b agrees."""
    L = 1.3
    exact = 2.0 * L / (np.sqrt(b0) + np.sqrt(b1))
    for n in (1, 7, 500):
        xi = np.linspace(0.0, L, n + 1)
        b = b0 + (b1 - b0) * xi / L
        assert traversal_time_b(xi, b) == pytest.approx(exact, rel=1e-13), n
    if b0 > 0:  # Gauss-Legendre: the integrand 1/sqrt(b) is smooth away from b = 0
        xi = np.linspace(0.0, L, 51)
        gl = gauss_legendre_time(xi, lambda x: b0 + (b1 - b0) * x / L)
        assert gl.sum() == pytest.approx(exact, rel=1e-12)


def test_time_law_rest_and_samples():
    """A zero-speed interval takes infinite time; sample_times is the running sum, the
    last sample's time is the duration, and Plan uses the same function."""
    assert np.isinf(interval_times(np.array([0.0, 1.0]), np.array([0.0, 0.0]))[0])
    xi = np.array([0.0, 0.5, 1.0])
    s = np.array([0.0, 1.0, 2.0])
    t = sample_times(xi, s)
    assert t[0] == 0.0 and t[-1] == traversal_time(xi, s)
    np.testing.assert_allclose(np.diff(t), [1.0, 1.0 / 3.0], rtol=1e-15)
    sc = load_scenario("double_integrator")
    plan = Plan(sc, "test", PlanStatus.SUCCESS, xi=xi, speed=s, stance=["a", "a"])
    assert plan.duration == traversal_time(xi, s)
    np.testing.assert_array_equal(plan.times(), t)


def test_mi_duration_is_the_time_law():
    from formulations.mixed_integer import solve_relaxation

    sc = load_scenario("complex")
    plan = solve_relaxation(sc, grid=20, check=False)
    assert plan.ok
    assert plan.duration == traversal_time(plan.xi, plan.speed)


# -- the validity rule ------------------------------------------------------------
TWO_WINDOWS = """
name = "two_windows"
mass = 10.0
gravity = [0.0, -9.81]
max_speed = 2.0
[path]
points = [[0.0, 1.0], [%(L)s, 1.0]]
[[contacts]]
name = "p"
position = [0.5, 0.0]
normal = [0.0, 1.0]
friction = 0.8
max_force = 400.0
[[stances]]
name = "A"
contacts = ["p"]
valid = [[0.0, %(e1)s]]
[[stances]]
name = "B"
contacts = ["p"]
valid = [[%(e2)s, %(L)s]]
"""


@pytest.mark.parametrize("L", [0.5, 4.0])
def test_one_validity_rule_merges_what_the_grids_merge(L):
    """Ends closer than the slack are one point for Scenario.is_valid and for the
    grids' validity_ends; ends further apart are two, with a gap between them."""
    slack = validity_slack(L)
    assert slack == VALIDITY_RTOL * max(1.0, L)
    e1 = 0.4 * L
    near = parse_scenario(TWO_WINDOWS % {"L": L, "e1": e1, "e2": e1 + 0.5 * slack})
    assert len(validity_ends(near)) == 1
    gap_point = e1 + 0.25 * slack
    assert near.is_valid("A", gap_point) and near.is_valid("B", gap_point)
    assert near.valid_mask(np.array([gap_point])).all()
    assert not near.is_valid("A", e1 + 2 * slack) and not near.is_valid("B", e1 - 2 * slack)
    far = parse_scenario(TWO_WINDOWS % {"L": L, "e1": e1, "e2": e1 + 4 * slack})
    assert len(validity_ends(far)) == 2
    mid_gap = e1 + 2 * slack
    assert not far.valid_mask(np.array([mid_gap])).any()
    # the grid's midpoints read the same rule: every interval has its stance
    g = validity_grid(near, 10)
    assert near.valid_mask(g.mid).any(axis=0).all()


def test_engine_windows_are_the_rule():
    """The automaton's engines widen the windows by the same slack (bit for bit)."""
    from automaton.engine import Engine
    from formulations.oracle import Oracle

    sc = load_scenario("gap_hop")
    eng = Engine(Oracle(sc, "faces"))
    assert eng.valid_iv == [sc.validity_windows(s) for s in sc.stances]
    for k, st in enumerate(sc.stances):
        for lo, hi in st.valid:
            for x in (lo - 0.5 * sc.validity_slack, hi + 0.5 * sc.validity_slack):
                assert bool(sc.is_valid(st, x)) == (k in eng.valid_at(x))
