"""The compiled engine (automaton/kernels.py) against the paths it replaces.

The compiled AF/DB arcs repeat scipy's RK45 (Dormand-Prince step control, dense
output, event location by Brent's method) operation for operation, with the small
dot products rounded as this machine's BLAS rounds them (a fused multiply-add chain
or a plain sequence: ``automaton.compiled.dot_rounding``). So on the
built-ins a plan through the compiled arcs equals the one through ``solve_ivp`` to
rounding: same events, same samples, durations within 1e-12 relative (measured:
6e-15 on the built-ins and 60 fuzz scenarios). A looser agreement would mean the
step sequences differ, i.e. the compiled stepper is not scipy's.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import assert_same_plan
from scipy.integrate import solve_ivp

from automaton import compiled, kernels, plan_automaton
from automaton.engine import CompiledFacesEngine, FacesEngine, make_engine
from formulations import builtin_names, load_scenario
from formulations.oracle import Oracle

PLANAR = [n for n in builtin_names() if load_scenario(n).dim == 2]


@pytest.fixture(scope="module")
def planar_plans():
    """Each planar built-in planned with the compiled arcs and with scipy's."""
    out = {}
    for name in PLANAR:
        sc = load_scenario(name)
        out[name] = (plan_automaton(sc, verify=False),
                     plan_automaton(sc, verify=False, compiled=False))
    return out


@pytest.mark.parametrize("name", PLANAR)
def test_compiled_arcs_equal_scipy_arcs(planar_plans, name):
    fast, ref = planar_plans[name]
    assert fast.status == ref.status
    assert [(e.source, e.target) for e in fast.events] == \
        [(e.source, e.target) for e in ref.events]
    # event points and durations to rounding (the same steps; see the module doc)
    for a, b in zip(fast.events, ref.events, strict=True):
        assert abs(a.xi - b.xi) <= 1e-12 * max(1.0, fast.scenario.length)
    assert fast.duration == pytest.approx(ref.duration, rel=1e-12)
    assert len(fast.xi) == pytest.approx(len(ref.xi), rel=0.1)


def _rhs_and_run(name: str, k: int = 0, b0: float = 0.0):
    sc = load_scenario(name)
    eng = make_engine(Oracle(sc, "faces"))
    assert isinstance(eng, CompiledFacesEngine)
    data = eng.kernel_data
    span = sc.length

    def rhs(eta, y):
        lo, hi = eng.u_extended_one(eta, y[0], k)
        return [2.0 * (hi if math.isfinite(hi) else 0.0)]

    arc = compiled.arc_data(k, 1, 0.0, 1e-14, 1e-7, [], [], 1e-8, None, False, 0.0, 0.0,
                            eng.n, used=np.array([False, False, True, False, False, False,
                                                  False]))
    return sc, eng, data, span, rhs, arc


@pytest.mark.parametrize("name", ["hill_single", "arc_single"])
def test_rk45_run_repeats_scipy(name):
    """One run from rest, the speed cap as the terminal event: the compiled run has
    scipy's steps, values and event root (to rounding)."""
    sc, eng, data, span, rhs, arc = _rhs_and_run(name)
    cap = sc.b_cap

    def e_cap(eta, y):
        return y[0] - cap

    e_cap.terminal, e_cap.direction = True, 1
    ref = solve_ivp(rhs, (0.0, span), [0.0], method="RK45", rtol=1e-8, atol=1e-15 * cap,
                    events=[e_cap], dense_output=True)
    out = kernels._rk45_run(data, arc, compiled.empty_reference(cap), 0.0, span, 0.0, 0.0,
                            math.inf, 1e-8, 1e-15 * cap, 10**9)
    status, fired, ts, ys = out[:4]
    assert status == ref.status
    assert len(ts) == len(ref.t)
    np.testing.assert_allclose(ts, ref.t, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(ys, ref.y[0], rtol=1e-13, atol=1e-15)
    if ref.status == 1:
        assert fired == kernels.E_CAP
        assert ts[-1] == pytest.approx(ref.t_events[0][0], rel=1e-13)
    run = compiled.Run(*out[2:])
    etas = np.linspace(0.0, ts[-1], 257)
    np.testing.assert_allclose(run(etas), ref.sol(etas)[0], rtol=1e-13, atol=1e-15)


def test_dense_output_of_a_constant_push_is_exact():
    """The double integrator's u_max is constant: b = 2 a eta from rest, which the
    RK45 dense output (a quartic per step) must reproduce to rounding."""
    sc, eng, data, span, rhs, arc = _rhs_and_run("double_integrator")
    a = rhs(0.3, [0.0])[0] / 2
    out = kernels._rk45_run(data, arc, compiled.empty_reference(1e9), 0.0, 0.5 * span, 0.0,
                            0.0, math.inf, 1e-8, 1e-15, 10**9)
    run = compiled.Run(*out[2:])
    etas = np.linspace(0.0, 0.5 * span, 101)
    np.testing.assert_allclose(run(etas), 2 * a * etas, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("name", ["gap_hop", "triskelion", "complex"])
def test_ff_kernel_matches_the_generic_path(name):
    """FF's margins, MVC, slope, labels and holders by the compiled kernel against the
    numpy faces engine's generic path (the 3-D one) on the same scenario: to rounding
    (the two form the same half-planes with sums in another order)."""
    from automaton.context import Context

    sc = load_scenario(name)
    oracle = Oracle(sc, "faces")
    fast = Context(sc, make_engine(oracle), sc.length / 128, sc.length / 512, 1e-8)
    slow = Context(sc, FacesEngine(oracle), sc.length / 128, sc.length / 512, 1e-8)
    from automaton.follow import FollowSearch
    from automaton.scans import Scans

    ff_fast = FollowSearch(fast, Scans(fast))
    ff_slow = FollowSearch(slow, Scans(slow))
    for j in range(len(fast.sets)):
        if not fast.set_lists[j]:
            continue
        xs = np.linspace(fast.bps[j], fast.bps[j + 1], 23)
        got = ff_fast.compiled_ff(xs, j)
        for x, g in zip(xs.tolist(), got, strict=True):
            assert g is not None
            (m, beta, d_beta, label), ms, holds = g
            m0, beta0, d0, label0 = ff_slow.ff_margins(x, j)
            assert beta == pytest.approx(beta0, rel=1e-12, abs=1e-12)
            if math.isfinite(beta0) and beta0 > 0:
                assert d_beta == pytest.approx(d0, rel=1e-8, abs=1e-8)
                np.testing.assert_allclose(m, m0, rtol=1e-8, atol=1e-8)
                assert label == label0
                assert {sc.stances[i].name for i in np.flatnonzero(holds)} == \
                    ff_slow.ff_holders(x, j)
            assert ms == pytest.approx(slow.min_speed(x, j), rel=1e-12, abs=1e-12)


def test_every_kernel_is_cached_on_disk():
    """CI and the harness's worker processes load the compiled kernels from numba's
    on-disk cache instead of compiling them again: every compiled function of the
    module is declared ``cache=True``."""
    from numba.core.registry import CPUDispatcher

    dispatchers = [v for v in vars(kernels).values() if isinstance(v, CPUDispatcher)]
    assert len(dispatchers) > 10
    for d in dispatchers:
        assert d._cache.__class__.__name__ == "FunctionCache", d.__name__


@pytest.mark.parametrize("shape", ["stage", "dense"])
def test_dot_rounding_matches_numpy(shape):
    """The rounding the kernels chose is numpy's on fresh probes of both shapes scipy's
    RK45 uses (stage sums ``K[:s].T . a[:s]``, dense output ``Q . p``), every length
    1-8: the premise of the bitwise agreement above."""
    fused = compiled.dot_rounding()
    rng = np.random.default_rng(7)
    for n in range(1, 9):
        for _ in range(200):
            if shape == "stage":
                K, a = rng.normal(size=(8, 1)), rng.normal(size=8)
                ref, x, y = float(np.dot(K[:n].T, a[:n])[0]), K[:n, 0].copy(), a[:n].copy()
            else:
                Q, p = rng.normal(size=(1, n)), rng.normal(size=n)
                ref, x, y = float(np.dot(Q, p)[0]), Q[0].copy(), p
            assert kernels._ddot(x, y, n, fused) == ref


def test_kept_values_only_at_the_same_points():
    """arc_samples_2d's grading keeps a value only where the graded sample is the same
    float (zero's sign included) as an evaluated one."""
    old = np.array([-0.0, 0.25, 0.5, 1.0])
    b_old = np.array([10.0, 11.0, 12.0, 13.0])
    etas = np.array([0.0, 0.125, 0.25, 0.5, 0.75, 1.0, 2.0])
    bs = np.full(etas.shape[0], -1.0)
    need = kernels._kept_values(old, b_old, etas, bs)
    assert need.tolist() == [True, True, False, False, True, False, True]
    assert bs.tolist() == [-1.0, -1.0, 11.0, 12.0, -1.0, 13.0, -1.0]


@pytest.mark.parametrize("name", ["hill_single", "double_integrator"])
def test_arc_samples_are_the_dense_output_at_them(name):
    """Whatever arc_samples_2d keeps or evaluates, its samples are the dense output and
    its central difference at its abscissae, bit for bit."""
    sc, eng, data, span, rhs, arc = _rhs_and_run(name)
    cap = sc.b_cap
    out = kernels._rk45_run(data, arc, compiled.empty_reference(cap), 0.0, span, 0.0, 0.0,
                            math.inf, 1e-8, 1e-15 * cap, 10**9)
    run = compiled.Run(*out[2:])
    packed = compiled.ArcSolution([(run, len(run.ts))], int(out[0]), int(out[1])).packed
    end = float(run.ts[-1])
    etas, bs, ds = kernels.arc_samples_2d(packed, run.ts, end, span / 512, 1e-8, 1e-3,
                                          span, 1.0)
    assert etas[0] == 0.0 and etas[-1] == end and np.all(np.diff(etas) > 0)
    b_ref, d_ref = kernels._arc_sample(packed, etas, end, 1e-7 * max(1.0, end))
    assert bs.tobytes() == b_ref.tobytes()
    assert ds.tobytes() == d_ref.tobytes()


def test_sorted_evaluation_is_the_searched_one():
    """:func:`kernels._dense_sorted` (a cursor over sorted points) gives
    :func:`kernels._sample_at`'s value bit for bit on one run and on two consecutive
    runs, for sorted points, points that go back, repeat, leave the runs or are NaN,
    and with the binary searches it falls back to."""
    sc, eng, data, span, rhs, arc = _rhs_and_run("hill_single")
    cap = sc.b_cap
    ref = compiled.empty_reference(cap)
    first = kernels._rk45_run(data, arc, ref, 0.0, 0.5 * span, 0.0, 0.0, math.inf, 1e-8,
                              1e-15 * cap, 10**9)
    r1 = compiled.Run(*first[2:])
    second = kernels._rk45_run(data, arc, ref, float(r1.ts[2]), span, float(r1.ys[2]), 0.0,
                               math.inf, 1e-8, 1e-15 * cap, 10**9)
    r2 = compiled.Run(*second[2:])
    rng = np.random.default_rng(7)
    for parts in ([(r1, len(r1.ts))], [(r1, 3), (r2, len(r2.ts))]):
        packed = compiled.ArcSolution(parts, 0, -1).packed
        end = float(packed[8][-1])
        ordered = np.sort(rng.uniform(-0.1 * end, 1.1 * end, 300))
        ordered = np.concatenate([ordered, packed[8], [end, end]])
        ordered.sort()
        mixed = rng.permutation(ordered)
        mixed[::37] = np.nan
        for etas in (ordered, mixed):
            want = np.array([kernels._sample_at(packed, float(e)) for e in etas])
            for sorted_runs in (True, False):
                got = np.full(etas.shape[0], -1.0)
                kernels._dense_sorted(packed, etas, got, np.ones(etas.shape[0], np.bool_),
                                      sorted_runs)
                assert got.tobytes() == want.tobytes()
            some = rng.random(etas.shape[0]) < 0.5
            got = np.full(etas.shape[0], -1.0)
            kernels._dense_sorted(packed, etas, got, some, True)
            assert got[some].tobytes() == want[some].tobytes()
            assert np.all(got[~some] == -1.0)


def test_sort_unique_is_np_unique():
    """The graded samples' sort (:func:`kernels._sort_unique`) is ``np.unique`` bit for
    bit where it answers, and declines where the two could differ (NaN, zeros of both
    signs)."""
    rng = np.random.default_rng(11)
    for trial in range(200):
        n = int(rng.integers(1, 60))
        a = np.sort(rng.uniform(0.0, 1.0, n))
        a += rng.normal(0.0, 1e-16, n) * (rng.random(n) < 0.2)  # rounding out of order
        a[rng.random(n) < 0.2] = a[0]  # repeats
        if trial % 5 == 1:
            a[rng.integers(0, n)] = 0.0
        if trial % 5 == 2:
            a[rng.integers(0, n)], a[rng.integers(0, n)] = 0.0, -0.0
        if trial % 5 == 3:
            a[rng.integers(0, n)] = math.nan
        done, got = kernels._sort_unique(a.copy())
        ref = np.unique(a)
        if done:
            assert got.tobytes() == ref.tobytes()
        else:
            assert np.isnan(a).any() or (np.signbit(a[a == 0.0]).any()
                                         and (~np.signbit(a[a == 0.0])).any())


# -- point feet: one equality row, the polygon a segment of a line --------------------
# lipm (one point-foot stance) and terrain scenarios whose stances include point feet
# among full-dimensional ones (corpus indices).
POINT_FOOT = ["lipm", "terrain_7", "terrain_28", "terrain_74"]


def _point_foot_scenario(name: str):
    if name.startswith("terrain_"):
        from comparisons.random_terrain import corpus_dicts
        from formulations.scenario_io import scenario_from_dict

        return scenario_from_dict(corpus_dicts(1, 0, int(name.split("_")[1]), "terrain")[0])
    return load_scenario(name)


@pytest.mark.parametrize("name", POINT_FOOT)
def test_point_foot_queries_equal_the_numpy_engine(name):
    """The kernels answer a point foot (kind 1 of FacesEngine._xi_data) with the numpy
    path's operations: b-ranges, exact slices, the continued slices of all stances and
    of one (at a cached abscissa and a new one) equal FacesEngine's bit for bit (``==``:
    a zero's sign aside), at every stance valid there, and no point falls back."""
    sc = _point_foot_scenario(name)
    oracle = Oracle(sc, "faces")
    fast, ref = make_engine(oracle), FacesEngine(oracle)
    assert isinstance(fast, CompiledFacesEngine)
    feet = [k for k in range(fast.n) if fast.e_counts[k]]
    assert feet
    on_line = 0
    # a grid and the same shifted off its round numbers
    xs = np.concatenate([np.linspace(0.0, sc.length, 73), np.linspace(0.0, sc.length, 61)[1:-1]
                         + 0.37 * sc.length / 60])
    for x in xs.tolist():
        assert kernels.point_2d(fast.kernel_data, x)[0] == 0  # no fallback
        valid = fast.valid_at(x)
        (lo_f, hi_f), (lo_r, hi_r) = fast.b_ranges(x), ref.b_ranges(x)
        np.testing.assert_array_equal(lo_f[valid], lo_r[valid])
        np.testing.assert_array_equal(hi_f[valid], hi_r[valid])
        feet_here = [k for k in feet if k in valid and lo_r[k] <= hi_r[k]]
        on_line += len(feet_here)
        bs = [0.0, 1.0]
        for k in feet_here:  # each foot's range ends, inside and beyond
            bs += [lo_r[k], hi_r[k], 0.5 * (lo_r[k] + hi_r[k]), 1.2 * hi_r[k] + 1e-3]
        for b in bs:
            (ul_f, uh_f), (ul_r, uh_r) = fast.u_ranges(x, b), ref.u_ranges(x, b)
            np.testing.assert_array_equal(ul_f[valid], ul_r[valid])
            np.testing.assert_array_equal(uh_f[valid], uh_r[valid])
            (el_f, eh_f), (el_r, eh_r) = fast.u_extended(x, b), ref.u_extended(x, b)
            np.testing.assert_array_equal(el_f[valid], el_r[valid])
            np.testing.assert_array_equal(eh_f[valid], eh_r[valid])
            for k in feet:
                x_new = x + 1e-7 * sc.length  # an abscissa neither engine has cached
                assert fast.u_extended_one(x_new, b, k) == \
                    FacesEngine.u_extended_one(ref, x_new, b, k)
                if k in valid:
                    assert fast.u_extended_one(x, b, k) == (el_r[k], eh_r[k])
    assert on_line >= 5  # the feet were there, not only empty (terrain_7: 6 points)
    assert not fast._stacked  # the numpy path was never needed


def _data_with_two_rows(data, k: int):
    """``data`` with a second equality row for stance ``k`` (kind 2: several rows)."""
    E, e, e_off, e_cnt = data[12], data[13], data[14], data[15]
    r = int(e_off[k])
    row = E[r] + np.array([0.0, 0.0, 1.0])  # another row, not a multiple of the first
    E2 = np.ascontiguousarray(np.insert(E, r + 1, row, axis=0))
    e2 = np.insert(e, r + 1, e[r])
    off2 = e_off + (np.arange(len(e_off)) > k)
    cnt2 = e_cnt.copy()
    cnt2[k] += 1
    return data[:12] + (E2, e2, off2.astype(np.int64), cnt2) + data[16:]


def test_only_a_valid_stance_can_force_the_python_path():
    """Equality rows the kernels cannot answer (two rows: kind 2) hand a point to the
    Python path only where their stance is valid (the kernels once looked at every
    stance, so a stance of another window sent every point there); point feet never."""
    sc = _point_foot_scenario("terrain_28")
    fast = make_engine(Oracle(sc, "faces"))
    feet = [k for k in range(fast.n) if fast.e_counts[k]]
    xs = np.linspace(0.0, sc.length, 201).tolist()
    q = max(feet, key=lambda k: sum(k in fast.valid_at(x) for x in xs))  # the longest valid
    data = _data_with_two_rows(fast.kernel_data, q)
    other = [k for k in feet if k != q][0]
    seen = {True: 0, False: 0}
    for x in xs:
        valid = q in fast.valid_at(x)
        assert kernels.point_2d(fast.kernel_data, x)[0] == 0
        assert kernels.point_2d(data, x)[0] == (1 if valid else 0)
        # the arcs' right-hand side on stance q itself cannot answer it, on a foot can
        assert kernels.u_extended_one_2d(data, x, 0.5, q)[0] == 1
        assert kernels.u_extended_one_2d(data, x, 0.5, other)[0] == 0
        seen[valid] += 1
    assert seen[True] > 5 and seen[False] > 5


def test_equality_kinds_are_the_numpy_paths():
    """_equality_kind sorts rows as FacesEngine._xi_data does, and a line's coefficients
    are numpy's ``E @ A`` and ``e - E @ c`` to the bit."""
    from automaton.engine import equality_rounding

    plain = equality_rounding(3)
    rng = np.random.default_rng(3)
    tol = 1e-9
    M = rng.normal(size=(3, 3))
    A, c = M[:, :2].copy(), M[:, 2].copy()

    def kind(E, e):
        E = np.ascontiguousarray(E, dtype=float)
        return kernels._equality_kind(E, np.asarray(e, float), np.array([0], np.int64),
                                      np.array([E.shape[0]], np.int64), np.array([tol]), M,
                                      0, plain)

    for _ in range(50):
        E = rng.normal(size=(1, 3))
        e = rng.normal(size=1)
        got = kind(E, e)
        assert got == (1, float((E @ A)[0, 0]), float((E @ A)[0, 1]), float((e - E @ c)[0]))
    n = np.cross(A[:, 0], A[:, 1])[None]  # n . A = 0: the row constrains neither u nor b
    assert kind(n, n @ c)[0] == 0  # and holds: trivial
    assert kind(n, n @ c + 1.0)[0] == 3  # and fails: the stance is empty
    assert kind(rng.normal(size=(2, 3)), [0.0, 0.0])[0] == 2  # two rows
    only_b = np.cross(A[:, 0], n[0])[None]  # a row on b alone (m_u = 0): not a u-line
    assert kind(only_b, [0.0])[0] == 2


def test_lipm_plan_compiled_equals_the_numpy_engine(monkeypatch):
    """The LIPM (one point foot) planned on the compiled path -- scans and arcs in the
    kernels, no scipy arc -- equals its plan on the numpy engine, which the compiled
    engine answered it with before: the same events, durations to 1e-12 relative
    (measured: identical)."""
    from automaton import extremal

    calls = []
    scipy_solve = extremal.solve

    def counting(*args, **kwargs):
        calls.append(1)
        return scipy_solve(*args, **kwargs)

    sc = load_scenario("lipm")
    ref = plan_automaton(sc, verify=False, engine=FacesEngine(Oracle(sc, "faces")))
    monkeypatch.setattr(extremal, "solve", counting)
    fast = plan_automaton(sc)
    assert not calls  # every arc compiled
    assert_same_plan(fast, ref, sc, xi_tol=1e-12, t_rel=1e-12)


@pytest.mark.parametrize("name", ["double_integrator", "hill_single"])
def test_duration_nodes_of_an_arc_are_its_dense_output(name):
    """kernels.arc_nodes_into writes a compiled arc's exact b at its Gauss nodes, bit
    for bit what the piece's DenseArc gives there (one run: the quartic by Horner;
    several runs, hill_single's defect-controlled arcs: scipy's ddot form)."""
    from automaton.assembly import _GL_NODES, _HERMITE_AT_NODES, assemble
    from automaton.machine import Automaton

    sc = load_scenario(name)
    auto = Automaton(sc, make_engine(Oracle(sc, "faces")), sc.length / 128,
                     sc.length / 512, 1e-8, True)
    xi, b, d_left, d_right, fid, fn_list, _, _ = assemble(auto.run(), sc.length)
    idx, x_nodes, bb = kernels.duration_nodes(xi, np.maximum(b, 0.0), d_left, d_right,
                                              np.asarray(fid, np.int64), _GL_NODES,
                                              _HERMITE_AT_NODES)
    f_idx = fid[idx]
    arcs = [g for g in np.unique(f_idx[f_idx >= 0]).tolist()
            if isinstance(fn_list[g], compiled.DenseArc)]
    assert arcs
    runs = {len(fn_list[g].solution.packed[0]) for g in arcs}  # runs per arc
    assert (runs == {1}) == (name == "double_integrator")  # both branches are exercised
    for g in arcs:
        fn = fn_list[g]
        rows = np.flatnonzero(f_idx == g)
        got = bb.copy()
        kernels.arc_nodes_into(got, x_nodes, f_idx, g, float(fn.sigma), float(fn.x0),
                               float(fn.span), *fn.solution.packed,
                               len(fn.solution.packed[0]) == 1, compiled.dot_rounding())
        want = np.asarray(fn(x_nodes[rows].ravel())).reshape(len(rows), -1)
        assert got[rows].tobytes() == want.tobytes()
        others = np.setdiff1d(np.arange(len(idx)), rows)
        assert got[others].tobytes() == bb[others].tobytes()  # other rows untouched


def test_clip_one_is_numpys_clip():
    """The one-point clip of a compiled arc's ``b(xi)`` is ``np.clip``'s, signed zeros and
    NaN included."""
    vals = [-0.0, 0.0, math.nan, math.inf, -math.inf, 0.75, np.nextafter(0.75, 1.0),
            -1e-300, 1e-300, 0.3, -5.0, 2.0]
    for hi in (0.75, 0.0, -0.0):
        for v in vals:
            ref = float(np.clip(np.array([v]), 0.0, hi)[0])
            got = compiled.clip_one(v, hi)
            assert (math.isnan(ref) and math.isnan(got)) or \
                (ref == got and math.copysign(1.0, ref) == math.copysign(1.0, got))


def test_an_arc_ended_at_its_start_has_one_point():
    """An event root at the first step's start (arming left it at 0) gives the run
    ``ts = [0, 0]``: its samples are that point twice, as the Python path gives
    (numpy's 0 / 0 of its chord test is False), not a ZeroDivisionError
    (tripod_3d's last DB reached one with the defect floor at 1e-9 L)."""
    sc, eng, data, span, rhs, arc = _rhs_and_run("double_integrator")
    cap = sc.b_cap
    out = kernels._rk45_run(data, arc, compiled.empty_reference(cap), 0.0, span, 0.0, 0.0,
                            math.inf, 1e-8, 1e-15 * cap, 10**9)
    run = compiled.Run(*out[2:])
    packed = compiled.ArcSolution([(run, len(run.ts))], int(out[0]), int(out[1])).packed
    etas, bs, ds = kernels.arc_samples_2d(packed, np.zeros(2), span, span / 512, 1e-8, 1e-3,
                                          span, 1.0)
    assert etas.tolist() == [0.0, 0.0] and bs.tolist() == [0.0, 0.0]
    assert np.all(np.isfinite(ds))
