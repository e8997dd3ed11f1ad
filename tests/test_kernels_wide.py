"""The compiled faces engine against the numpy engine it replaced where their rules differ.

Those are the scenarios with wide stances: every 3-D one, and planar ones with a
stance of more than 20 face rows (the terrain and gait fuzz corpora have such
scenarios: two long contact segments, each face edge a row). There the numpy
:class:`~automaton.engine.FacesEngine` takes its b-range by Newton's iteration on the
concave width (it stops where the width is within ``1e-9 max(1, |u|)`` of zero), the
kernels by the exact pairwise rule, so b-ranges agree to ~1e-9 and slices (the same
rows, summed in another order in 3-D, where the wrench map is 6 x 3 and the face rows
have 6 columns) to rounding.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import assert_same_plan

from automaton import plan_automaton
from automaton.engine import CompiledFacesEngine, FacesEngine, make_engine
from comparisons.random_terrain import corpus_dicts
from formulations import load_scenario
from formulations.oracle import Oracle
from formulations.scenario_io import scenario_from_dict

THREE_D = ["tripod_3d", "tripod_terrain_3d"]
# Planar fuzz scenarios whose widest stance has 21 rows (gait 65) and 27 rows
# (terrain 51; both plans have 9 events): the two the numpy engine's Newton stopping
# rule moves most of the 22 such scenarios among 100 of each corpus.
PLANAR_WIDE = [("gait", 65), ("terrain", 51)]
WIDE = THREE_D + [f"{corpus}_{i}" for corpus, i in PLANAR_WIDE]


def _scenario(name: str):
    if name in THREE_D:
        return load_scenario(name)
    corpus, i = name.rsplit("_", 1)
    return scenario_from_dict(corpus_dicts(1, 0, int(i), corpus)[0])


@pytest.mark.parametrize("name", WIDE)
def test_compiled_wide_queries_match_the_numpy_engine(name):
    sc = _scenario(name)
    oracle = Oracle(sc, "faces")
    fast, ref = make_engine(oracle), FacesEngine(oracle)
    assert isinstance(fast, CompiledFacesEngine) and fast.kernel_data is not None
    assert ref.kmax > 24  # the numpy engine's Newton iteration
    compared = 0
    for x in np.linspace(0.0, sc.length, 61).tolist():
        # the wrench map: the same operations as the scalar one (rounding only)
        np.testing.assert_allclose(fast._M(x), np.column_stack(ref.wmap(x)), rtol=1e-14,
                                   atol=1e-12)
        (lo_f, hi_f), (lo_r, hi_r) = fast.b_ranges(x), ref.b_ranges(x)
        np.testing.assert_array_equal(lo_f <= hi_f, lo_r <= hi_r)  # the same stances
        held = lo_r <= hi_r
        # 1e-8: Newton's stopping rule (measured 1.0e-9)
        np.testing.assert_allclose(lo_f[held], lo_r[held], rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(hi_f[held], hi_r[held], rtol=1e-8, atol=1e-8)
        # three fixed speeds and the middle of every stance's range
        middles = (0.5 * (lo_r[held] + np.minimum(hi_r[held], sc.b_cap))).tolist()
        for b in [0.25, 1.0, 3.0, *middles]:
            (ul_f, uh_f), (ul_r, uh_r) = fast.u_ranges(x, b), ref.u_ranges(x, b)
            np.testing.assert_array_equal(np.isfinite(ul_f), np.isfinite(ul_r))
            inside = np.isfinite(ul_r)
            # 1e-12: rounding of the same rows (measured 2e-15)
            np.testing.assert_allclose(ul_f[inside], ul_r[inside], rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(uh_f[inside], uh_r[inside], rtol=1e-12, atol=1e-12)
            compared += int(inside.sum())
    assert compared > 100


@pytest.mark.parametrize("name", WIDE)
def test_compiled_wide_plan_matches_the_numpy_engine(name):
    """The same transitions, event points to the b-ranges' 1e-9 and durations to
    1e-9 relative (measured: identical events, 7.8e-13 in T on tripod_3d, 3.8e-12 on
    gait 65, events within 2e-11 m)."""
    sc = _scenario(name)
    fast = plan_automaton(sc, verify=False)
    ref = plan_automaton(sc, verify=False, engine=FacesEngine(Oracle(sc, "faces")))
    assert_same_plan(fast, ref, sc, xi_tol=1e-8, t_rel=1e-9)


def _polygon_lines(points: np.ndarray, cap: float):
    """The line buffers (one stance) of the convex hull of ``points`` in the (u, b) plane
    with the box ``|u| <= 100``, ``0 <= b <= cap``: each facet ``a u + c b <= g`` as an
    upper (``a > 0``) or lower (``a < 0``) line ``u <= / >= g / a - (c / a) b``, or a pure
    ``b`` row; the layout of :func:`automaton.kernels._stance_lines`."""
    from scipy.spatial import ConvexHull

    eq = ConvexHull(points).equations  # rows (a, c, -g): a u + c b - g <= 0
    up = [(100.0, 0.0)] + [(-e[2] / e[0], e[1] / e[0]) for e in eq if e[0] > 1e-12]
    lw = [(-100.0, 0.0)] + [(-e[2] / e[0], e[1] / e[0]) for e in eq if e[0] < -1e-12]
    z = [(1.0, cap), (-1.0, 0.0)] + [(e[1], -e[2]) for e in eq if abs(e[0]) <= 1e-12]
    width = max(len(up), len(lw), len(z))
    L = np.zeros((6, 1, width))
    C = np.zeros((3, 1), np.int64)
    for plane, rows in ((0, up), (2, lw), (4, z)):
        for i, (a, b) in enumerate(rows):
            L[plane, 0, i], L[plane + 1, 0, i] = a, b
        C[plane // 2, 0] = len(rows)
    return L, C


def test_walked_b_range_is_the_hull_range():
    """A wide stance's b-range by walking the width's pieces (:func:`_range_walk`, used
    above ``_WALK_PAIRS`` line pairs) is the polygon's: the extreme ``b`` of its
    vertices (scipy's qhull), on random polygons of 40-100 vertices (random points of an
    ellipse, every one a vertex). 1e-12 relative: the
    walk's last step is one pair's intersection, rounded once, qhull's vertices are the
    input points themselves."""
    from automaton.kernels import _WALK_PAIRS, _range_walk, _stance_range

    rng = np.random.default_rng(7)
    walked = 0
    for _ in range(40):
        m = int(rng.integers(40, 100))
        angle = np.sort(rng.uniform(0.0, 2.0 * np.pi, m))
        points = np.column_stack((rng.normal(0.0, 3.0) + 4.0 * np.cos(angle),
                                  5.0 + 3.0 * np.sin(angle)))
        L, C = _polygon_lines(points, cap=100.0)
        if C[0, 0] * C[1, 0] <= _WALK_PAIRS:
            continue
        walked += 1
        found, lo, hi = _range_walk(L, C, 0, 0.0, 100.0)
        assert found
        assert lo == pytest.approx(points[:, 1].min(), rel=1e-12)
        assert hi == pytest.approx(points[:, 1].max(), rel=1e-12)
        assert _stance_range(L, C, 0, 1e-9, np.nan) == (lo, hi)
    assert walked >= 20


def test_walk_hands_an_empty_wide_polygon_to_the_pair_rule():
    """Every upper line below every lower one (an empty slice at every b): the walk
    reports no range, and the pair rule then empties the stance."""
    from automaton.kernels import _WALK_PAIRS, EMPTY_HI, EMPTY_LO, _range_walk, _stance_range

    n = 20
    L = np.zeros((6, 1, n))
    C = np.array([[n], [n], [2]], np.int64)
    s = np.linspace(-1.0, 1.0, n)
    L[0, 0], L[1, 0] = -1.0 - s ** 2, s  # u <= -1 - s^2 - s b
    L[2, 0], L[3, 0] = 1.0 + s ** 2, s  # u >= 1 + s^2 - s b
    L[4, 0, :2], L[5, 0, :2] = (1.0, -1.0), (10.0, 0.0)  # 0 <= b <= 10
    assert n * n > _WALK_PAIRS
    assert not _range_walk(L, C, 0, 0.0, 10.0)[0]
    assert _stance_range(L, C, 0, 1e-9, np.nan) == (EMPTY_LO, EMPTY_HI)
