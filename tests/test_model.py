"""The model: arc-length path, cone generators (docs/design.md, "Scenario files"), wrench map."""

from __future__ import annotations

import numpy as np
import pytest

from formulations import builtin_names, cone_generators, load_scenario
from formulations.model import Contact, Path, Stance, moment

# |x'| = 1 and x'' . x' = 0 hold by construction (x' = c'/|c'|, x'' has its
# tangential part removed), so only rounding remains: 1e-9 is the contract.
UNIT_TOL = 1e-9


def _random_path(dim: int, n: int, seed: int) -> Path:
    rng = np.random.default_rng(seed)
    steps = rng.normal(size=(n - 1, dim)) * 0.3 + np.eye(dim)[0] * 0.4
    return Path(np.vstack([np.zeros(dim), np.cumsum(steps, axis=0)]))


PATHS = {
    **{name: load_scenario(name).path for name in builtin_names()},
    "random_2d": _random_path(2, 7, 0),
    "random_3d": _random_path(3, 9, 1),
}


@pytest.mark.parametrize("name", sorted(PATHS))
def test_unit_tangent_and_orthogonal_curvature(name):
    path = PATHS[name]
    xi = np.linspace(0.0, path.length, 1001)
    _, x1, x2 = path.evaluate(xi)
    assert x1.shape == (1001, path.dim) and x2.shape == (1001, path.dim)
    np.testing.assert_allclose(np.linalg.norm(x1, axis=-1), 1.0, rtol=0, atol=UNIT_TOL)
    scale = np.maximum(1.0, np.linalg.norm(x2, axis=-1))
    assert np.all(np.abs(np.sum(x1 * x2, axis=-1)) <= UNIT_TOL * scale)


@pytest.mark.parametrize("name", ["complex", "tripod_3d", "random_2d", "random_3d"])
def test_derivatives_match_central_differences(name):
    """x' and x'' against central differences of x and x'.

    The central difference error is h^2/6 |f'''| (truncation) plus
    eps |f| / h (rounding); |f'''| is estimated by differencing the next
    derivative, with a factor 4 of margin for its variation within +-h.
    """
    path = PATHS[name]
    h = 1e-4
    xi = np.linspace(2 * h, path.length - 2 * h, 301)
    x, x1, x2 = path.evaluate(xi)
    xp, x1p, x2p = path.evaluate(xi + h)
    xm, x1m, x2m = path.evaluate(xi - h)
    eps = np.finfo(float).eps
    # f = x: f''' = x'' ' estimated from x''
    x3 = np.abs(x2p - x2m) / (2 * h)
    tol1 = 4 * (h**2 / 6 * x3.max() + eps * np.abs(x).max() / h) + 1e-12
    np.testing.assert_allclose((xp - xm) / (2 * h), x1, rtol=0, atol=tol1)
    # f = x': its third derivative needs x'''' which we bound by differencing x'' twice.
    x4 = np.abs(x2p - 2 * x2 + x2m) / h**2
    tol2 = 4 * (h**2 / 6 * x4.max() + eps / h) + 1e-9
    np.testing.assert_allclose((x1p - x1m) / (2 * h), x2, rtol=0, atol=tol2)


@pytest.mark.parametrize("dim", [2, 3])
def test_two_point_path_is_a_segment(dim):
    rng = np.random.default_rng(dim)
    a, b = rng.normal(size=dim), rng.normal(size=dim)
    path = Path(np.array([a, b]))
    assert path.length == pytest.approx(np.linalg.norm(b - a), rel=1e-12)
    xi = np.linspace(0.0, path.length, 51)
    x, x1, x2 = path.evaluate(xi)
    unit = (b - a) / np.linalg.norm(b - a)
    np.testing.assert_allclose(x, a + xi[:, None] * unit, atol=1e-12)
    np.testing.assert_allclose(x1, np.broadcast_to(unit, x1.shape), atol=1e-12)
    np.testing.assert_allclose(x2, 0.0, atol=1e-9)


def test_collinear_points_give_a_straight_segment():
    """Unevenly spaced collinear points: the spline stays on the line (exactly)."""
    t = np.array([0.0, 0.3, 0.65, 1.0, 1.3])  # uneven but monotone in t
    direction = np.array([3.0, 4.0]) / 5.0
    path = Path(t[:, None] * direction + np.array([1.0, -2.0]))
    assert path.length == pytest.approx(1.3, rel=1e-12)
    xi = np.linspace(0.0, path.length, 101)
    x, x1, x2 = path.evaluate(xi)
    np.testing.assert_allclose(x, np.array([1.0, -2.0]) + xi[:, None] * direction, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(x2, axis=-1), 0.0, atol=1e-9)


def _circle_errors(n: int, radius: float = 0.9, span: float = np.pi / 2):
    th = np.linspace(0.0, span, n)
    path = Path(np.c_[radius * np.cos(th), radius * np.sin(th)])
    xi = np.linspace(0.0, path.length, 2001)
    # Interior: the natural end condition c'' = 0 spoils curvature near the
    # ends (an O(h^2) boundary layer), so curvature is checked on the middle half.
    inner = (xi > 0.25 * path.length) & (xi < 0.75 * path.length)
    kappa = path.curvature(xi[inner])
    return abs(path.length - radius * span), np.abs(kappa - 1.0 / radius).max(), path


def test_circle_arc_length_and_curvature_converge():
    """Spline through n points on a circle: length and curvature errors shrink.

    Interpolating cubic splines have O(h^4) position error in the interior
    and O(h^2) in curvature; the natural end condition adds O(h^2) position
    error near the ends, which integrates to O(h^3) in length. Measured rates
    per doubling of n are about 8 (length) and >= 4 (curvature); we require
    6 and 3.5, and absolute errors consistent with those rates at n = 129.
    """
    errors = [_circle_errors(n) for n in (17, 33, 65, 129)]
    for (len_a, kap_a, _), (len_b, kap_b, _) in zip(errors[:-1], errors[1:], strict=True):
        assert len_b < len_a / 6.0
        assert kap_b < kap_a / 3.5
    len_err, kap_err, path = errors[-1]
    # h = span / 128 ~ 0.012 rad: R h^3 ~ 1.6e-6, kappa h^2 ~ 1.7e-4.
    assert len_err < 1e-6 * 0.9 * np.pi / 2
    assert kap_err < 1e-4 / 0.9
    # and the unit-tangent contract holds on the circle as everywhere
    xi = np.linspace(0.0, path.length, 501)
    _, x1, x2 = path.evaluate(xi)
    np.testing.assert_allclose(np.linalg.norm(x1, axis=-1), 1.0, atol=UNIT_TOL)
    assert np.all(np.abs(np.sum(x1 * x2, axis=-1)) <= UNIT_TOL)


# -- cone generators, docs/design.md -------------------------------------------


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def test_cone_generators_2d_exact():
    n = _unit([1.0, 2.0])
    t = np.array([-n[1], n[0]])  # n rotated by +90 deg
    mu, f = 0.5, 300.0
    expected = f * np.column_stack([_unit(n + mu * t), _unit(n - mu * t)])
    np.testing.assert_allclose(cone_generators([1.0, 2.0], mu, f), expected, atol=1e-12)
    # Floor contact: the generators lean +-atan(mu) about +y, first towards -x.
    g = cone_generators([0.0, 5.0], 1.0, 2.0)
    np.testing.assert_allclose(g, np.sqrt(2.0) * np.array([[-1.0, 1.0], [1.0, 1.0]]), atol=1e-12)


@pytest.mark.parametrize(
    "normal, axis",
    [
        ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]),      # t1 from the x axis
        ([0.3, -0.2, 1.0], [1.0, 0.0, 0.0]),
        ([1.0, 0.1, 0.2], [0.0, 1.0, 0.0]),      # |n . x| > 0.9: t1 from the y axis
        ([-2.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
    ],
)
@pytest.mark.parametrize("count", [None, 3, 5])
def test_cone_generators_3d_exact(normal, axis, count):
    n = _unit(normal)
    axis = np.array(axis)
    assert (abs(n[0]) > 0.9) == (axis[1] == 1.0)
    t1 = _unit(axis - (axis @ n) * n)
    t2 = np.cross(n, t1)
    k = 4 if count is None else count
    mu, f = 0.7, 250.0
    theta = 2 * np.pi * np.arange(k) / k
    expected = f * np.column_stack(
        [_unit(n + mu * (np.cos(a) * t1 + np.sin(a) * t2)) for a in theta]
    )
    got = cone_generators(normal, mu, f, count)
    np.testing.assert_allclose(got, expected, atol=1e-12)
    # every generator has length f and half-angle atan(mu) about n
    np.testing.assert_allclose(np.linalg.norm(got, axis=0), f, rtol=1e-12)
    np.testing.assert_allclose(got.T @ n / f, np.cos(np.arctan(mu)), rtol=1e-12)


def test_frictionless_cone_is_the_normal():
    np.testing.assert_allclose(cone_generators([0, 0, 3.0], 0.0, 10.0),
                               np.tile([[0.0], [0.0], [10.0]], (1, 4)), atol=1e-12)
    np.testing.assert_allclose(cone_generators([0, 3.0], 0.0, 10.0),
                               [[0.0, 0.0], [10.0, 10.0]], atol=1e-12)


# -- contacts, stances, scenario ---------------------------------------------


def test_stance_generators_and_validity():
    c1 = Contact("a", np.array([0.0, 0.0]), np.array([0.0, 1.0]), 0.5, 100.0)
    c2 = Contact("b", np.array([1.0, 0.0]), np.array([0.0, 1.0]), 0.5, 100.0)
    s = Stance("s", (c1, c2), ((0.0, 0.3), (0.5, 0.6)))
    assert s.generators.shape == (2, 4)
    np.testing.assert_array_equal(s.generator_contact, [0, 0, 1, 1])
    np.testing.assert_array_equal(s.generator_positions, [[0, 0], [0, 0], [1, 0], [1, 0]])
    np.testing.assert_array_equal(s.is_valid(np.array([0.0, 0.3, 0.4, 0.55, 0.61])),
                                  [True, True, False, True, False])
    flight = Stance("fly", (), ((0.0, 1.0),))
    assert flight.generators.size == 0 and flight.generator_contact.size == 0


@pytest.mark.parametrize("name", ["gap_hop", "tripod_3d"])
def test_wrench_map_is_the_required_contact_wrench(name):
    """w = A (u, b) + c equals (m (x' u + x'' b - g), x x m (x' u + x'' b - g))."""
    sc = load_scenario(name)
    rng = np.random.default_rng(3)
    xi = rng.uniform(0.0, sc.length, 20)
    u, b = rng.normal(size=20), rng.uniform(0.0, 4.0, 20)
    A, c = sc.wrench_map(xi)
    w = np.einsum("nwj,nj->nw", A, np.c_[u, b]) + c
    x, x1, x2 = sc.path.evaluate(xi)
    force = sc.mass * (x1 * u[:, None] + x2 * b[:, None] - sc.gravity)
    np.testing.assert_allclose(w, np.concatenate([force, moment(x, force)], axis=-1),
                               rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("name", builtin_names())
def test_scalar_wrench_map_matches_vectorised(name):
    """The automaton's scalar fast path is the model's wrench map, to rounding."""
    from formulations.model import ScalarWrenchMap

    sc = load_scenario(name)
    fast = ScalarWrenchMap(sc)
    xi = np.linspace(0.0, sc.length, 97)
    A, c = sc.wrench_map(xi)
    for k, x in enumerate(xi):
        A_k, c_k = fast(float(x))
        # 1e-12 relative of the largest entry: the same formulas, evaluated in a
        # different order (Horner on plain floats vs PPoly).
        scale = max(1.0, float(np.abs(A[k]).max()), float(np.abs(c[k]).max()))
        np.testing.assert_allclose(A_k, A[k], atol=1e-12 * scale, err_msg=f"A at xi={x}")
        np.testing.assert_allclose(c_k, c[k], atol=1e-12 * scale, err_msg=f"c at xi={x}")


def test_sampled_max_curvature():
    """``Path.sampled_max_curvature``: 0 on a straight path; on a circle of radius R at
    least the interior curvature 1/R (to the spline's interior error; the natural end
    condition bends the spline more sharply next to the ends, so the maximum can lie
    there); the maximum of :meth:`Path.curvature` on its 513 points, computed once."""
    line = Path(np.array([[0.0, 0.0], [0.5, 0.1], [1.0, 0.2]]))
    assert line.sampled_max_curvature <= 1e-9
    _, _, circle = _circle_errors(129)
    kappa = circle.sampled_max_curvature
    # interior curvature error at n = 129 is below 1e-4 / R (previous test)
    assert kappa >= (1.0 - 1e-4) / 0.9
    xs = np.linspace(0.0, circle.length, 513)
    assert kappa == float(np.max(circle.curvature(xs)))
    assert circle.sampled_max_curvature is kappa  # cached on the path
