"""The numpy faces engine's many-xi (batched) queries agree with its one-xi queries.

The FF / SA scans evaluate their grid points in batches (on the compiled engine by
its kernels, see tests/test_kernels.py; on the numpy ``FacesEngine``, the engine of
stances with more rows than the compiled one takes, here on 2-D and 3-D scenarios,
by ``FacesEngine.many_b_ranges`` /
``many_u_ranges`` and
``FollowSearch._ff_many`` of :mod:`automaton.follow`) and root-find one point at a time
(``b_ranges`` / ``u_ranges`` / ``ff_margins``); both must give the same answer
or a scan could stop at a different place than its root finder. They perform
the same floating-point operations on the same per-xi floats, so they agree
to rounding (bit for bit on the machine this was written on); the tolerances
below allow only rounding: 1e-14 relative on b and u, and 1e-8 relative on
the MVC slope, a central difference with step 1e-6 m that amplifies a 1e-16
relative change of b by 1e6 / b.
"""

from __future__ import annotations

import numpy as np
import pytest

from automaton.engine import CompiledFacesEngine, FacesEngine, make_engine
from automaton.machine import Automaton
from formulations.oracle import Oracle
from formulations.scenario_io import load_scenario


def _close(a, b, rel):
    a, b = np.asarray(a, float), np.asarray(b, float)
    same_inf = (a == b) | (np.isinf(a) & np.isinf(b) & (np.sign(a) == np.sign(b)))
    finite = np.isfinite(a) & np.isfinite(b)
    with np.errstate(invalid="ignore"):  # inf - inf where both are the same infinity
        diff = np.abs(np.where(finite, a - b, 0.0))
    ok = same_inf | (finite & (diff <= rel * np.maximum(1.0, np.abs(np.where(finite, b, 0.0)))))
    return bool(ok.all())


@pytest.fixture(scope="module", params=["complex", "gap_hop", "triskelion",
                                        "tripod_3d"])
def setup(request):
    sc = load_scenario(request.param)
    return sc, FacesEngine(Oracle(sc, "faces"))


def test_engine_kind(setup):
    sc, _ = setup
    eng = make_engine(Oracle(sc, "faces"))
    # planar and 3-D alike: the compiled engine, which batches through its kernels,
    # not these queries
    assert isinstance(eng, CompiledFacesEngine) and eng.many_b_ranges is None


def test_many_b_and_u_ranges_match_one_xi(setup):
    sc, eng = setup
    xs = np.sort(np.random.default_rng(7).uniform(0.0, sc.length, 40))
    blo, bhi, rows = eng.many_b_ranges(xs)
    one = [eng.b_ranges(x) for x in xs.tolist()]
    assert _close(blo, [o[0] for o in one], 1e-14)
    assert _close(bhi, [o[1] for o in one], 1e-14)
    # Slices at a speed inside most polygons (70 % of the MVC) and at one above it.
    top = np.where(np.isfinite(bhi).any(axis=1), np.max(np.where(np.isfinite(bhi), bhi, 0), 1),
                   1.0)
    for b in (0.7 * top, 1.2 * top):
        lo, hi = eng.many_u_ranges(rows, blo, bhi, b)
        ref = [eng.u_ranges(x, bb) for x, bb in zip(xs.tolist(), b.tolist(), strict=True)]
        assert _close(lo, [r[0] for r in ref], 1e-14)
        assert _close(hi, [r[1] for r in ref], 1e-14)


def test_batched_ff_margins_match_one_point(setup):
    sc, eng = setup
    auto = Automaton(sc, eng, sc.length / 128, sc.length / 512, 1e-8)
    ctx, ff_sa = auto.ctx, auto.ff
    checked = 0
    for j, stances in enumerate(ctx.set_lists):
        if not stances:
            continue
        a, c = float(ctx.bps[j]), float(ctx.bps[j + 1])
        xs = np.linspace(a, c, 9)
        batch = ff_sa._ff_many(xs, j)
        assert batch is not None
        for x, (ff, ms) in zip(xs.tolist(), batch, strict=True):
            ref = ff_sa.ff_margins(x, j)
            assert _close(ff[1], ref[1], 1e-14)  # MVC
            assert _close(ff[2], ref[2], 1e-8)  # its slope
            assert _close(ff[0], ref[0], 1e-8)  # the two FF margins
            assert ff[3] == ref[3]  # stance label
            assert _close(ms, ctx.min_speed(x, j), 1e-14)
            checked += 1
    assert checked >= 9


def test_equality_rows_decline_the_batch():
    # The LIPM's point foot has a lower-dimensional wrench set whose equality is
    # not trivial: the batched query declines and the scans use one-xi queries.
    sc = load_scenario("lipm")
    eng = FacesEngine(Oracle(sc, "faces"))
    assert eng.many_b_ranges(np.linspace(0.0, sc.length, 5)) is None
