"""The admissible-set oracle: backends agree, degenerate wrench sets, known answers.

Agreement tolerance: 1e-6 relative (per coordinate, relative to max(1, |value|)),
the contract of issue 2. HiGHS solves to a primal/dual feasibility tolerance of
1e-7 on data of order 1e2..1e3 (forces), and the face form is exact up to
rounding, so 1e-6 leaves an order of magnitude of margin.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from formulations import builtin_names, load_scenario
from formulations.oracle import Oracle, available_backends, make_stance_oracle
from formulations.scenario_io import scenario_from_dict

REL_TOL = 1e-6
BACKEND_PAIRS = list(itertools.combinations(available_backends(), 2))


def test_all_three_backends_available():
    assert set(available_backends()) == {"lp-cold", "lp-warm", "faces"}


def _rel_err(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.maximum(np.abs(a), np.abs(b)))))


def assert_same_polygon(p, q, what=""):
    """Same vertex count and the same vertices in the same CCW cyclic order."""
    assert p.shape == q.shape, f"{what}: {p} vs {q}"
    if len(p) == 0:
        return
    k = int(np.argmin(np.linalg.norm(p - q[0], axis=1)))
    assert _rel_err(np.roll(p, -k, axis=0), q) <= REL_TOL, f"{what}: {p} vs {q}"


def assert_same_interval(a, b, what=""):
    """Equal intervals, including the empty encoding (+inf, -inf)."""
    for x, y in zip(a, b, strict=True):
        x, y = np.asarray(x, float), np.asarray(y, float)
        np.testing.assert_array_equal(np.isfinite(x), np.isfinite(y), err_msg=what)
        np.testing.assert_array_equal(x[~np.isfinite(x)], y[~np.isfinite(y)], err_msg=what)
        if np.isfinite(x).any():
            assert _rel_err(x[np.isfinite(x)], y[np.isfinite(y)]) <= REL_TOL, f"{what}: {a} {b}"


def signed_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _sample_xi(stance, count=3):
    """Interior points of each validity interval (the oracle's working set)."""
    out = []
    for lo, hi in stance.valid:
        out += list(np.linspace(lo, hi, count + 2)[1:-1])
    return out


CASES = [(name, st.name) for name in builtin_names() for st in load_scenario(name).stances]


def _check_agreement(sc, stance, xis, pair):
    a, b = (make_stance_oracle(sc, stance, k) for k in pair)
    what = f"{sc.name}/{stance.name} {pair}"
    for xi in xis:
        pa, pb = a.polygon(xi), b.polygon(xi)
        assert_same_polygon(pa, pb, f"{what} polygon at xi={xi}")
        if len(pa) >= 3:
            assert signed_area(pa) > 0 and signed_area(pb) > 0  # counter-clockwise
        ra, rb = a.b_range(xi), b.b_range(xi)
        assert_same_interval(ra, rb, f"{what} b_range at xi={xi}")
        # Each backend's own slice at its own b_max (the automaton's query on the
        # MVC) is non-empty; across backends b_max differs by ~1e-10 relative,
        # and at a boundary the answer may flip, so the shared level is the smaller.
        for orc, rng in ((a, ra), (b, rb)):
            if np.isfinite(rng[1][0]):
                lo, hi = orc.u_range(xi, rng[1][0])
                assert lo[0] <= hi[0], f"{what} {orc.backend}: empty slice at its own b_max"
        b_hi = min(ra[1][0], rb[1][0])
        # Slices inside, at the top (the MVC of the stance) and above it.
        levels = [0.0, 0.37 * b_hi, 0.81 * b_hi, b_hi, b_hi * 1.05 + 0.1] if np.isfinite(b_hi) \
            else [0.0, 1.0]
        for level in levels:
            assert_same_interval(a.u_range(xi, level), b.u_range(xi, level),
                                 f"{what} u_range at xi={xi}, b={level}")


@pytest.mark.parametrize("pair", BACKEND_PAIRS, ids=["|".join(p) for p in BACKEND_PAIRS])
@pytest.mark.parametrize("name, stance", CASES)
def test_backends_agree_on_builtins(name, stance, pair):
    sc = load_scenario(name)
    st = sc.stance(stance)
    _check_agreement(sc, st, _sample_xi(st), pair)


@pytest.mark.parametrize("backend", available_backends())
def test_vectorised_queries_match_scalar(backend):
    """Array queries give the same answer as one query per element."""
    sc = load_scenario("gap_hop")
    orc = make_stance_oracle(sc, sc.stance("bridge"), backend)
    xi = np.linspace(0.4, 0.9, 6)
    b = np.linspace(0.0, 3.0, 6)
    lo, hi = orc.u_range(xi, b)
    blo, bhi = orc.b_range(xi)
    assert lo.shape == hi.shape == blo.shape == (6,)
    for k in range(6):
        assert_same_interval((lo[k:k + 1], hi[k:k + 1]), orc.u_range(xi[k], b[k]))
        assert_same_interval((blo[k:k + 1], bhi[k:k + 1]), orc.b_range(xi[k]))


# -- degenerate wrench sets ---------------------------------------------------


def _scenario(dim, contacts, points, max_speed=3.0, gravity=None):
    g = gravity if gravity is not None else ([0.0, -9.81] if dim == 2 else [0.0, 0.0, -9.81])
    return scenario_from_dict({
        "name": "degenerate", "mass": 20.0, "gravity": g, "max_speed": max_speed,
        "path": {"points": points},
        "contacts": [
            {"name": f"c{i}", "position": p, "normal": n, "friction": mu, "max_force": f}
            for i, (p, n, mu, f) in enumerate(contacts)
        ],
        "stances": [{"name": "s", "contacts": [f"c{i}" for i in range(len(contacts))]}],
    })


ARC_2D = [[0.0, 0.7], [0.3, 0.78], [0.6, 0.8], [0.9, 0.78], [1.2, 0.7]]
ARC_3D = [[0.0, 0.0, 0.7], [0.3, 0.05, 0.78], [0.6, 0.0, 0.8], [0.9, -0.05, 0.78],
          [1.2, 0.0, 0.7]]
UP2, UP3 = [0.0, 1.0], [0.0, 0.0, 1.0]

DEGENERATE = {
    # frictionless feet: forces vertical only, the wrench set is 2-D in R^3
    "friction0_2d": (2, [([-0.2, 0.0], UP2, 0.0, 300.0), ([1.4, 0.0], UP2, 0.0, 300.0)], ARC_2D),
    "friction0_3d": (3, [([-0.2, 0.3, 0.0], UP3, 0.0, 300.0), ([1.4, 0.3, 0.0], UP3, 0.0, 300.0),
                         ([0.6, -0.4, 0.0], UP3, 0.0, 300.0)], ARC_3D),
    # collinear feet in 3-D: no moment about their common line beyond what friction gives
    "collinear_3d": (3, [([-0.2, 0.0, 0.0], UP3, 0.5, 300.0), ([0.6, 0.0, 0.0], UP3, 0.5, 300.0),
                         ([1.4, 0.0, 0.0], UP3, 0.5, 300.0)], ARC_3D),
    # collinear frictionless pushers along a straight 2-D path (the double integrator's kind)
    "collinear_push_2d": (2, [([-1.0, 0.5], [1.0, 0.0], 0.0, 50.0),
                              ([2.0, 0.5], [-1.0, 0.0], 0.0, 50.0)],
                          [[0.0, 0.5], [1.0, 0.5]]),
    "one_contact_2d": (2, [([0.6, 0.0], UP2, 0.8, 400.0)], ARC_2D),
    "one_contact_3d": (3, [([0.6, 0.0, 0.0], UP3, 0.8, 400.0)], ARC_3D),
    "one_frictionless_3d": (3, [([0.6, 0.0, 0.0], UP3, 0.0, 400.0)], ARC_3D),
    "flight_2d": (2, [], ARC_2D),
    "flight_3d": (3, [], ARC_3D),
}


@pytest.mark.parametrize("pair", BACKEND_PAIRS, ids=["|".join(p) for p in BACKEND_PAIRS])
@pytest.mark.parametrize("case", sorted(DEGENERATE))
def test_degenerate_wrench_sets_agree(case, pair):
    sc = _scenario(*DEGENERATE[case])
    st = sc.stances[0]
    xis = list(np.linspace(0.0, sc.length, 7))
    _check_agreement(sc, st, xis, pair)


@pytest.mark.parametrize("backend", available_backends())
@pytest.mark.parametrize("dim", [2, 3])
def test_flight_polygon_is_the_ballistic_point(dim, backend):
    """No contacts: x_ddot = g, i.e. u = x' . g and b = (x'' . g) / |x''|^2 (a point).

    Over the arched part of the path x'' . g > 0 and the point is admissible
    when b <= s_max^2; nearer the ends b exceeds the cap and the set is empty.
    """
    sc = _scenario(dim, [], ARC_2D if dim == 2 else ARC_3D, max_speed=10.0)
    orc = make_stance_oracle(sc, sc.stances[0], backend)
    xi = np.linspace(0.05, sc.length - 0.05, 9)
    _, x1, x2 = sc.path.evaluate(xi)
    u_star = x1 @ sc.gravity
    b_star = (x2 @ sc.gravity) / np.sum(x2 * x2, axis=-1)
    # The planar-in-gravity arc: g lies in span(x', x'') only in 2-D; in 3-D the
    # sway takes it out of the plane, and then the point exists only if the
    # residual g - (x' u + x'' b) vanishes.
    resid = np.linalg.norm(sc.gravity - x1 * u_star[:, None] - x2 * b_star[:, None], axis=-1)
    for k in range(len(xi)):
        poly = orc.polygon(xi[k])
        expect_point = resid[k] <= 1e-9 * 9.81 and 0.0 <= b_star[k] <= sc.b_cap
        if expect_point:
            assert poly.shape == (1, 2)
            assert _rel_err(poly[0], [u_star[k], b_star[k]]) <= REL_TOL
            lo, hi = orc.u_range(xi[k], b_star[k])
            assert _rel_err([lo[0], hi[0]], [u_star[k], u_star[k]]) <= REL_TOL
        else:
            assert poly.shape == (0, 2)
            lo, hi = orc.b_range(xi[k])
            assert lo[0] == np.inf and hi[0] == -np.inf
    if dim == 2:  # the 2-D arc is high enough in the middle to stay under the cap
        assert np.any((b_star >= 0) & (b_star <= sc.b_cap))


# -- known answers --------------------------------------------------------------


@pytest.mark.parametrize("backend", available_backends())
@pytest.mark.parametrize("name", ["double_integrator", "double_integrator_capped"])
def test_double_integrator_polygon_is_the_box(name, backend):
    """m u = f_push - f_pull with f in [0, 20 N], m = 10 kg: u in [-2, 2], any b <= s_max^2."""
    sc = load_scenario(name)
    cap = sc.b_cap
    orc = make_stance_oracle(sc, sc.stances[0], backend)
    box = np.array([[-2.0, 0.0], [2.0, 0.0], [2.0, cap], [-2.0, cap]])
    for xi in (0.0, 0.3, 1.0):
        poly = orc.polygon(xi)
        assert_same_polygon(poly, box, f"{backend} xi={xi}")
        assert signed_area(poly) == pytest.approx(4.0 * cap, rel=1e-9)
        assert_same_interval(orc.b_range(xi), ([0.0], [cap]))
        for b in (0.0, 0.5 * cap, cap):
            assert_same_interval(orc.u_range(xi, b), ([-2.0], [2.0]))
        assert_same_interval(orc.u_range(xi, cap * 1.01), ([np.inf], [-np.inf]))


@pytest.mark.parametrize("backend", available_backends())
def test_lipm_slice(backend):
    """One point foot at p = 0 under a straight path at h = 1: u = (g / h)(x - p)."""
    sc = load_scenario("lipm")
    orc = make_stance_oracle(sc, sc.stances[0], backend)
    for xi in (0.0, 0.1, 0.3, 0.45, 0.6):
        x = sc.path.position(xi)[0]
        u_star = 9.81 * (x - 0.0) / 1.0
        for b in (0.0, 1.44, 4.0):
            lo, hi = orc.u_range(xi, b)
            assert _rel_err([lo[0], hi[0]], [u_star, u_star]) <= REL_TOL
        poly = orc.polygon(xi)  # the vertical segment u = u_star, b in [0, s_max^2]
        assert_same_polygon(poly, np.array([[u_star, 0.0], [u_star, 4.0]]), f"xi={xi}")
        assert_same_interval(orc.b_range(xi), ([0.0], [4.0]))


# -- over all stances -------------------------------------------------------------


@pytest.mark.parametrize("name", builtin_names())
def test_mvc_positive_inside_every_builtin(name):
    sc = load_scenario(name)
    orc = Oracle(sc)
    xi = np.linspace(0.0, sc.length, 401)[1:-1]
    mvc = orc.mvc(xi)
    assert np.all(mvc > 0.0), xi[mvc <= 0.0]
    assert np.all(mvc <= sc.b_cap)


@pytest.mark.parametrize("name", builtin_names())
def test_builtins_traversable_by_forward_backward_pass(name):
    """A crude TOPP on a grid of the oracle: forward with u_max (clipped to the
    MVC), backward with u_min; the built-in must pass both ways without the
    speed collapsing inside the path. Uses the differential-inclusion
    semantics (best stance at each step), an O(dxi) approximation of the
    automaton's answer, good enough to reject untraversable designs."""
    sc = load_scenario(name)
    orc = Oracle(sc)
    n = 400
    xi = np.linspace(0.0, sc.length, n + 1)
    h = xi[1] - xi[0]
    mvc = orc.mvc(xi)
    fwd = np.empty(n + 1)
    fwd[0] = sc.start_speed**2
    for k in range(n):
        u, _ = orc.u_max(xi[k], fwd[k])
        assert np.isfinite(u[0]), f"forward pass stuck at xi={xi[k]:.3f}"
        fwd[k + 1] = min(fwd[k] + 2 * h * u[0], mvc[k + 1])
        assert fwd[k + 1] > 0 or k + 1 == n, f"forward pass stops at xi={xi[k + 1]:.3f}"
    bwd = np.empty(n + 1)
    bwd[-1] = sc.end_speed**2
    for k in range(n, 0, -1):
        u, _ = orc.u_min(xi[k], bwd[k])
        assert np.isfinite(u[0]), f"backward pass stuck at xi={xi[k]:.3f}"
        bwd[k - 1] = min(bwd[k] - 2 * h * u[0], mvc[k - 1])
        assert bwd[k - 1] > 0 or k - 1 == 0, f"backward pass stops at xi={xi[k - 1]:.3f}"
    assert np.all(np.minimum(fwd, bwd)[1:-1] > 0)


def test_oracle_picks_best_stance_and_ignores_invalid():
    sc = load_scenario("gap_hop")
    orc = Oracle(sc)
    xi = np.array([0.2, 0.5, 0.8, 1.2])
    lo, hi = orc.stance_u_ranges(xi, np.zeros(4))
    valid = sc.valid_mask(xi)
    assert np.all(lo[~valid] == np.inf) and np.all(hi[~valid] == -np.inf)
    umax, kmax = orc.u_max(xi, np.zeros(4))
    umin, kmin = orc.u_min(xi, np.zeros(4))
    np.testing.assert_array_equal(umax, hi.max(axis=0))
    np.testing.assert_array_equal(umin, lo.min(axis=0))
    np.testing.assert_array_equal(hi[kmax, np.arange(4)], umax)
    np.testing.assert_array_equal(lo[kmin, np.arange(4)], umin)
    # the MVC is min(cap, best b_max over valid stances)
    _, bhi = orc.stance_b_ranges(xi)
    np.testing.assert_array_equal(orc.mvc(xi), np.minimum(sc.b_cap, bhi.max(axis=0)))


def test_no_valid_stance_is_empty_not_nan():
    sc = scenario_from_dict({
        "mass": 10.0, "gravity": [0.0, -9.81], "max_speed": 1.0,
        "path": {"points": [[0.0, 1.0], [1.0, 1.0]]},
        "contacts": [{"name": "f", "position": [0.5, 0.0], "normal": [0.0, 1.0],
                      "friction": 0.5, "max_force": 500.0}],
        "stances": [{"name": "s", "contacts": ["f"], "valid": [[0.0, 0.4]]}],
    })
    orc = Oracle(sc)
    u, k = orc.u_max(0.7, 0.5)
    assert u[0] == -np.inf and k[0] == -1
    u, k = orc.u_min(0.7, 0.5)
    assert u[0] == np.inf and k[0] == -1
    assert orc.mvc(0.7)[0] == -np.inf
    assert orc.min_speed_curve(0.7)[0] == np.inf


@pytest.mark.parametrize("backend", available_backends())
def test_oracle_mvc_agrees_across_backends(backend):
    sc = load_scenario("complex")
    xi = np.linspace(0.0, sc.length, 13)
    ref = Oracle(sc, "faces").mvc(xi)
    assert _rel_err(Oracle(sc, backend).mvc(xi), ref) <= REL_TOL


# -- the built-in designs --------------------------------------------------------


def test_gap_hop_cannot_be_crossed_quasi_statically():
    """Above the gap (0.45 < x < 0.95) no valid stance admits u = 0 at b = 0."""
    sc = load_scenario("gap_hop")
    orc = Oracle(sc)
    xi = np.linspace(0.0, sc.length, 1401)
    x = sc.path.position(xi)[:, 0]
    over_gap = (x > 0.45 + 1e-3) & (x < 0.95 - 1e-3)
    lo, hi = orc.stance_u_ranges(xi[over_gap], np.zeros(over_gap.sum()))
    holds_zero = (lo <= 0.0) & (hi >= 0.0)
    assert not holds_zero.any()
    # ... while on either side of the gap some stance can stand still
    for side in (x < 0.4, x > 1.0):
        lo, hi = orc.stance_u_ranges(xi[side], np.zeros(side.sum()))
        assert np.all(np.any((lo <= 0.0) & (hi >= 0.0), axis=0))


def test_complex_exhibits_forced_acceleration_and_chatter():
    """The features documented in complex.toml, checked at the MVC.

    Forced acceleration: u_min(xi, MVC) > MVC'/2 on xi 1.30 .. 1.41; chatter on
    the cap in xi 2.40 .. 2.85: 'rear' only accelerates, 'front' only
    decelerates, and no valid stance admits u = 0 at b = s_max^2.
    """
    sc = load_scenario("complex")
    orc = Oracle(sc)
    xi = np.linspace(1.30, 1.41, 23)
    h = 1e-5
    slope = (orc.mvc(xi + h) - orc.mvc(xi - h)) / (2 * h)
    u_min, _ = orc.u_min(xi, orc.mvc(xi))
    assert np.all(u_min > 0.5 * slope)
    assert orc.mvc(np.array([1.415]))[0] < 0.6 * sc.b_cap  # the MVC dips over the crest
    xi = np.linspace(2.40, 2.85, 19)
    cap = np.full(xi.shape, sc.b_cap)
    np.testing.assert_array_equal(orc.mvc(xi), cap)
    lo, hi = orc.stance_u_ranges(xi, cap)
    rear, front = sc.stance_index("rear"), sc.stance_index("front")
    assert np.all(lo[rear] > 0.0) and np.all(np.isfinite(hi[rear]))
    assert np.all(hi[front] < 0.0) and np.all(np.isfinite(lo[front]))
    assert not np.any((lo <= 0.0) & (hi >= 0.0))


@pytest.mark.parametrize("seed", [0, 1])
def test_newton_b_range_matches_pairwise(seed):
    """faces.b_range's Newton search against the exact O(K^2) pairwise method,
    on random polygons (half-planes around a centre, some sets empty) plus the
    box rows the oracle always appends. Both are exact up to rounding: 1e-9."""
    from formulations.oracle.faces import _b_range_halfplanes, _b_range_newton

    rng = np.random.default_rng(seed)
    n, k = 3000, 25
    ang = rng.uniform(0.0, 2 * np.pi, (n, k))
    G = np.stack([np.cos(ang), np.sin(ang)], -1) * rng.uniform(0.5, 2.0, (n, k, 1))
    centre = rng.normal(size=(n, 1, 2)) + np.array([0.0, 1.5])
    g = np.einsum("nkj,nkj->nk", G, np.broadcast_to(centre, G.shape))
    g = g + rng.uniform(-0.05, 1.0, (n, k))  # negative offsets can empty the set
    box = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    G = np.concatenate([G, np.broadcast_to(box, (n, 4, 2))], axis=1)
    g = np.concatenate([g, np.broadcast_to([10.0, 10.0, 3.0, 0.0], (n, 4))], axis=1)
    lo_p, hi_p = _b_range_halfplanes(G, g)
    lo_n, hi_n = _b_range_newton(G, g)
    nonempty = lo_p <= hi_p
    assert 0.2 < nonempty.mean() < 0.9  # both kinds are exercised
    np.testing.assert_array_equal(lo_n <= hi_n, nonempty)
    np.testing.assert_allclose(lo_n[nonempty], lo_p[nonempty], rtol=0, atol=1e-9)
    np.testing.assert_allclose(hi_n[nonempty], hi_p[nonempty], rtol=0, atol=1e-9)
    assert np.all(lo_n[~nonempty] == np.inf) and np.all(hi_n[~nonempty] == -np.inf)


def test_b_range_outside_validity_is_consistent():
    """Far outside a stance's window its polygon is often empty: b_range must say
    so (regression: the pairwise method once returned b = 9.6e14 there)."""
    sc = load_scenario("tripod_3d")
    st = sc.stance("s1")
    xi = np.linspace(0.0, sc.length, 41)
    faces = make_stance_oracle(sc, st, "faces")
    lp = make_stance_oracle(sc, st, "lp-warm")
    for x in xi:
        assert_same_interval(faces.b_range(x), lp.b_range(x), f"xi={x}")
        lo, hi = faces.b_range(x)
        assert (lo[0] == np.inf and hi[0] == -np.inf) or 0.0 <= lo[0] <= hi[0] <= sc.b_cap


def _random_stance_2d(rng):
    """2 to 4 random contacts (wall, floor, slanted) around a random curved 2-D path."""
    contacts = []
    for _ in range(rng.integers(2, 5)):
        angle = rng.uniform(-0.9 * np.pi, -0.1 * np.pi)  # normals point up-ish, either side
        normal = [-np.cos(angle), -np.sin(angle)]
        contacts.append(([rng.uniform(-0.5, 1.7), rng.uniform(-0.2, 0.4)], normal,
                         rng.uniform(0.0, 1.0), rng.uniform(100.0, 600.0)))
    points = [[0.3 * k, 0.8 + rng.uniform(-0.15, 0.15)] for k in range(5)]
    return _scenario(2, contacts, points)


def test_slice_b_range_matches_the_lp():
    """2-D b_range and polygon from the edges of W_S (the plane section) against
    the LP (lp-warm), on random stances and along every 2-D built-in: the same
    empty sets and the same b (vertices) to REL_TOL. Random contacts often leave only the
    ballistic point (no force can pass through the CoM): the slice form must
    keep that single point, as the LP does (the half-plane form's width search
    lost some of them)."""
    from formulations.oracle.faces import FacesOracle

    rng = np.random.default_rng(0)
    cases = [_random_stance_2d(rng) for _ in range(16)]
    cases += [load_scenario(n) for n in builtin_names() if load_scenario(n).dim == 2]
    sliced = points = 0
    for sc in cases:
        xi = np.linspace(0.0, sc.length, 151)
        for st in sc.stances:
            oracle = FacesOracle(sc, st)
            if oracle.faces.edges is None:  # lower-dimensional W_S: half-planes only
                continue
            lo, hi = oracle.b_range(xi)
            lo_l, hi_l = make_stance_oracle(sc, st, "lp-warm").b_range(xi)
            nonempty = lo_l <= hi_l
            np.testing.assert_array_equal(lo <= hi, nonempty)
            for a, b in ((lo, lo_l), (hi, hi_l)):
                assert _rel_err(a[nonempty], b[nonempty]) <= REL_TOL
            sliced += int(nonempty.sum())
            points += int(np.sum(nonempty & (hi_l - lo_l <= 1e-9 * np.maximum(1.0, hi_l))))
            lp = make_stance_oracle(sc, st, "lp-warm")
            for x in xi[::10]:  # the whole polygon, also from the section
                assert_same_polygon(oracle.polygon(x), lp.polygon(x), f"{st.name} xi={x}")
    assert sliced > 1000 and points > 10  # both kinds of polygon were exercised


def test_automaton_engine_b_ranges_keep_the_ballistic_point():
    """The automaton's compiled engine (``CompiledFacesEngine``) gives the LP's
    b ranges on the random stances above, point polygons included: with zero
    contact force the ballistic point ``(x'.g, x''.g / |x''|^2)`` is in every
    stance's polygon whenever its b lies in [0, s_max^2], and the engine keeps it
    (the pairwise widths of a point polygon come out negative by rounding: 12 of
    1957 queries disagreed before). Tolerance REL_TOL (the oracle agreement of this module)."""
    from automaton.engine import CompiledFacesEngine, make_engine

    rng = np.random.default_rng(0)
    cases = [_random_stance_2d(rng) for _ in range(16)]
    points = queries = plain = 0
    for sc in cases:
        engine = make_engine(Oracle(sc, "faces"))
        # CompiledFacesEngine: no lower-dimensional wrench set (those take the numpy path)
        plain += isinstance(engine, CompiledFacesEngine)
        lp = make_engine(Oracle(sc, "lp-warm"))
        xs = np.linspace(0.0, sc.length, 151)
        for x in xs:
            lo, hi = engine.b_ranges(x)
            lo_l, hi_l = lp.b_ranges(x)
            nonempty = lo_l <= hi_l
            np.testing.assert_array_equal(lo <= hi, nonempty)
            for a, b in ((lo, lo_l), (hi, hi_l)):
                if nonempty.any():
                    assert _rel_err(a[nonempty], b[nonempty]) <= REL_TOL, (x, a, b)
            queries += int(nonempty.sum())
            points += int(np.sum(nonempty & (hi_l - lo_l <= 1e-9 * np.maximum(1.0, hi_l))))
    assert plain >= 8 and queries > 1000 and points > 10  # point polygons were exercised


def test_unique_rows_matches_np_unique():
    """``faces.unique_rows`` (one lexsort) returns ``np.unique(axis=0)``'s rows in its
    order: rounded float rows with many duplicates, exact ties (the signed zeros
    a rounding leaves compare equal), integer pairs, and the edge cases with
    fewer than two rows, no columns, or NaN (handed to ``np.unique``)."""
    from formulations.oracle.faces import unique_rows

    rng = np.random.default_rng(3)
    cases = [np.round(rng.normal(size=(n, d)), 1) for n in (2, 7, 40, 300) for d in (1, 3, 7)]
    cases += [rng.integers(0, 5, size=(200, 2)), np.zeros((0, 3)), np.ones((1, 4)),
              np.zeros((5, 0)), np.array([[0.0, 1.0], [np.nan, 0.0], [0.0, 1.0]]),
              np.array([[1.0, 1e-17], [1.0, -1e-17], [0.5, 2.0]]).round(12)]
    for rows in cases:
        ours, ref = unique_rows(rows), np.unique(rows, axis=0)
        assert ours.shape == ref.shape and ours.dtype == ref.dtype
        np.testing.assert_array_equal(ours, ref)
