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
from scipy.integrate import solve_ivp

from automaton import compiled, kernels, plan_automaton
from automaton.engine import FacesEngine, FacesEngine2D, make_engine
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
    assert isinstance(eng, FacesEngine2D)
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
