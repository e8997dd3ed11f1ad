"""Integration of one extremal arc: RK45 under defect control, and its output samples.

:func:`solve` runs ``scipy.integrate.solve_ivp`` (RK45, dense output, terminal
events located by scipy's Brent root finder on the dense output) and redoes the
steps whose dense output misses the ODE; :func:`arc_samples` turns the accepted
runs into output samples whose chords stay on the profile (:func:`refine_chords`).
An adaptive Runge-Kutta method with event location was chosen over an exact
piecewise solution because ``xi`` enters through the spline path nonlinearly: it
is accurate (rtol 1e-8 on b) and needs few right-hand sides (RK45 beats DOP853
here: ``u_max`` has kinks in ``b`` where the active half-plane changes, which
make high-order steps fail).

On the planar ``faces`` engine the same method runs compiled
(:mod:`automaton.compiled`, :func:`automaton.kernels._rk45_run`: scipy's step
control, dense output and event rule, the right-hand side and the events in the
same compiled call, no Python call per step), under the same defect control;
:func:`solve` here is the path of every other engine, of ``compiled=False``, and
of the arcs the kernels hand back (equality rows neither trivial nor one line,
stiff stretches for LSODA).
Measured before the compiled path: scipy's ``solve_ivp`` spent 50-125 us per step
attempt on this 1-vector, a plain-Python right-hand side ~9 us per call.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from formulations.plan import PlanStatus

from . import compiled, kernels
from .context import Context
from .states import Abort
from .tolerances import DEFECT_AT, DEFECT_FLOOR, DEFECT_RUNS, STIFF_STEPS


class Composite:
    """Consecutive solve_ivp runs as one solution (``t``, ``sol``, ``t_events``,
    ``status``, ``y``): each run keeps its first ``n`` steps; the last one decides
    how the integration ended."""

    def __init__(self, parts: list[tuple]):
        ts = [parts[0][0].t[:parts[0][1]]]
        for sol, n in parts[1:]:
            ts.append(sol.t[1:n])
        self.t = np.concatenate(ts)
        self._starts = np.array([float(sol.t[0]) for sol, _ in parts])
        self._dense = [sol.sol for sol, _ in parts]
        last = parts[-1][0]
        self.t_events, self.status, self.y = last.t_events, last.status, last.y

    def sol(self, eta):
        if len(self._dense) == 1:
            return self._dense[0](eta)
        flat = np.atleast_1d(np.asarray(eta, dtype=float))
        idx = np.clip(np.searchsorted(self._starts, flat, side="right") - 1, 0,
                      len(self._dense) - 1)
        out = np.empty(flat.shape)
        for i in np.unique(idx).tolist():
            sel = idx == i
            out[sel] = self._dense[i](flat[sel])[0]
        return out.reshape((1,) + np.shape(eta))


def solve(ctx: Context, rhs, span, b0, events, first_step, x0, max_step=math.inf):
    """solve_ivp (RK45, dense output, terminal events) with a posteriori defect control.

    RK45's error estimate assumes a smooth right-hand side; ``u_max`` and
    ``u_min`` have kinks in ``xi`` where the active half-planes of a polygon
    change, and across a cluster of them a long step can pass the estimate
    with ``b`` wrong by 4e-5 relative (random_s0_237: a DB 1e-4 m^2/s^2 above
    the true one, a 0.9 N residual). After each run the defect
    ``|db/deta / 2 - p|`` is measured at three points inside every step
    longer than ``DEFECT_FLOOR L`` (m/s^2); from the first step where it
    exceeds the output's chord tolerance the run is redone across that step
    with a quarter of its length as ``max_step``, then continues with free
    steps (at most ``max_step``); with ``Context.probe_events`` (the default) a
    step whose events cross inside it and back is redone the same way
    (:func:`first_defective_step`). After ``DEFECT_RUNS`` runs the last one is
    kept as it stands and free steps without the test carry the arc on to its
    event or ``span`` (a redone stretch ends short of them: the arc must not
    end there as if it had reached ``span``). Returns a :class:`Composite` of
    the accepted runs.
    """
    cap = ctx.cap
    parts: list[tuple] = []
    t_a, b_a, fs, ms, until = 0.0, b0, first_step, max_step, span
    floor = DEFECT_FLOOR * max(1.0, ctx.L)
    controlled = True  # the defect control is on (off for the last run, out of runs)
    n_done = 0
    while True:
        sol = solve_ivp(rhs, (t_a, until), [b_a], method="RK45", rtol=ctx.rtol,
                        atol=1e-15 * max(1.0, cap), events=events, dense_output=True,
                        first_step=fs, max_step=ms)
        n_done += 1
        if len(sol.t) > STIFF_STEPS and ms == max_step:
            # Stiff: near a sharp vertex of a polygon u_min (u_max) changes by
            # ~1e5 m/s^2 per m^2/s^2 of b, RK45 creeps with steps of ~1e-9 m
            # and can still leave the polygon (random_s1_087: a 13 N residual).
            # LSODA switches to BDF there.
            stiff = solve_ivp(rhs, (t_a, until), [b_a], method="LSODA", rtol=ctx.rtol,
                              atol=1e-15 * max(1.0, cap), events=events,
                              dense_output=True, max_step=ms)
            if stiff.status >= 0 and len(stiff.t) < len(sol.t):
                sol = stiff
        if sol.status < 0:
            raise Abort(x0, f"integrator failed: {sol.message}", PlanStatus.SOLVER_ERROR)
        bad = first_defective_step(ctx, sol, rhs, floor,
                                   events if ctx.probe_events else None) if controlled else None
        # Out of runs: the last one as it stands, and then (a redone stretch ends short
        # of the arc's end) free steps without defect control to its event or the end.
        exhausted = controlled and n_done >= DEFECT_RUNS
        if bad is None or exhausted:
            parts.append((sol, len(sol.t)))
            if sol.status == 1 or sol.t[-1] >= span:
                break
            # the redone stretch is behind: free steps again
            t_a, b_a, fs, ms, until = float(sol.t[-1]), float(sol.y[0, -1]), None, \
                max_step, span
            if exhausted:
                controlled = False
            continue
        if bad > 0:
            parts.append((sol, bad + 1))
        t_a, b_a = float(sol.t[bad]), float(sol.y[0, bad])
        ms = min(max_step, 0.25 * float(sol.t[bad + 1] - sol.t[bad]))
        until, fs = float(sol.t[bad + 1]), None
    return Composite(parts)

def first_defective_step(ctx: Context, sol, rhs, floor: float, events=None) -> int | None:
    """Index of the first step of ``sol`` longer than ``floor`` whose dense output
    misses the ODE by more than ``u_tol`` (see :func:`solve`), else ``None``.

    ``events`` (the run's, ``Context.probe_events``): also a step where an event below
    zero at its start is at or above zero at a probe. Events are found where they
    change sign between step ends; one that crosses and returns inside a step goes
    unseen (terrain_s41_068 on lp-warm: AF 4.9 mm above its stance's ``b_max`` inside
    one 6.7 mm step, 5 N in the check at every step size), and the redone step's ends
    land inside it."""
    t = sol.t
    if len(t) < 2:
        return None
    h = np.diff(t)
    probes = (t[:-1, None] + h[:, None] * DEFECT_AT[None, :]).ravel()
    # the central difference stays inside the step (its own interpolant's slope; a
    # step of no length, never tested, keeps the run's)
    d_run = 1e-7 * max(1.0, float(t[-1]))
    d = np.repeat(np.where(h > 0.0, np.minimum(d_run, kernels.DEFECT_FD * h), d_run),
                  len(DEFECT_AT))
    v = sol.sol(np.concatenate([probes, probes + d, probes - d]))[0]
    m = len(probes)
    slope = (v[m:2 * m] - v[2 * m:]) / (2 * d)
    defect = np.array([abs(0.5 * g - 0.5 * rhs(e, [bb])[0])
                       for e, bb, g in zip(probes.tolist(), v[:m].tolist(), slope.tolist(),
                                           strict=True)]).reshape(len(h), -1).max(axis=1)
    bad = np.flatnonzero((defect > ctx.u_tol) & (h > floor))
    first = int(bad[0]) if bad.size else None
    if events:
        # the steps before the first defective one, in order (an event is an LP query
        # on the LP backends): the first whose events cross inside it and back
        t_start, b_start = t[:-1].tolist(), sol.sol(t[:-1])[0].tolist()
        for i in np.flatnonzero(h[:first] > floor).tolist():
            g0 = [ev(t_start[i], [b_start[i]]) for ev in events]
            at = range(i * len(DEFECT_AT), (i + 1) * len(DEFECT_AT))
            if any(g0[j] < 0 <= ev(probes[q], [v[q]]) for q in at
                   for j, ev in enumerate(events)):
                return i
    return first

def h_acc(ctx: Context, b):
    """Shortest sample interval (m) whose chord ``u`` the integration resolves.

    RK45 keeps ``b`` to ``rtol b`` (its local error per step, and the dense
    output's between steps), so a chord over ``h`` carries a ``u`` error up to
    ``rtol b / h``; below ``4 rtol b / u_tol`` that exceeds the output's
    chord tolerance (random_s1_282: samples 1e-9 m apart after a short first
    step read u 0.4 m/s^2 off the profile, a 13 N residual). Not less than
    ``1e-9 L`` (rounding of ``xi``).
    """
    return np.maximum(4.0 * ctx.rtol * np.abs(b) / ctx.u_tol, 1e-9 * max(1.0, ctx.L))

def resolvable(ctx: Context, etas, bs):
    """Indices of the samples to keep so that no interval is shorter than
    :func:`h_acc` (the first and last always kept), or ``None`` if all are."""
    h_min = h_acc(ctx, bs)
    if np.all(np.diff(etas) >= h_min[1:]):
        return None
    return kernels.resolvable_keep(np.ascontiguousarray(etas, dtype=float),
                                   np.ascontiguousarray(h_min, dtype=float))

def refine_chords(ctx: Context, etas, bs, d_eta, sample):
    """Bisect sample intervals whose chord misses the exact profile.

    A plan is read as constant ``u`` per interval (the chord) and checked at
    the interval midpoint with the mean ``b``; an extremal rides its polygon's
    boundary (``u = u_max`` or ``u_min``), so any chord error shows up as a
    force residual of about ``m (|du| + kappa |db|)`` (``kappa`` the path's
    largest curvature). Intervals where that exceeds a tenth of the check's
    tolerance (:func:`formulations.plan.check_tolerances`) are bisected, up to
    8 times (where ``u`` has a kink inside a step, e.g. an active half-plane
    changing, or ``b`` varies fast).
    """
    for _ in range(8):
        h = np.diff(etas)
        mids = etas[:-1] + 0.5 * h
        b_mid, d_mid = sample(mids)
        b_mean = 0.5 * (bs[:-1] + bs[1:])
        with np.errstate(divide="ignore", invalid="ignore"):
            miss = ctx.chord_miss(np.diff(bs) / h, d_mid, b_mean, b_mid)
        bad = (miss > ctx.u_tol) & (h > 2.0 * h_acc(ctx, b_mean))
        if not bad.any():
            break
        etas = np.sort(np.concatenate([etas, mids[bad]]))
        bs, d_eta = sample(etas)
    return etas, bs, d_eta


def arc_samples(ctx: Context, sol: Composite, span: float):
    """Output samples ``(eta, b, db/deta)`` of one integrated arc on ``[0, span]``.

    The solver steps, filled so the spacing stays below ``sample_step``, graded
    where ``b`` changes fast, chord-refined (:func:`refine_chords`) and thinned to
    what the integration resolves (:func:`resolvable`); ``b`` and its central
    difference from the dense output. A compiled arc's samples come from
    :func:`automaton.kernels.arc_samples_2d`, the same rules compiled.
    """
    if isinstance(sol, compiled.ArcSolution):
        if sol.samples is not None:  # formed with the run (compiled.solve)
            return sol.samples
        return kernels.arc_samples_2d(sol.packed, np.ascontiguousarray(sol.t, dtype=float),
                                      float(span), ctx.sample_step, ctx.rtol, ctx.u_tol,
                                      ctx.L, ctx.kappa)
    # Samples: solver steps plus a fill so the spacing stays below sample_step
    # (the points of np.linspace(a, c, n + 1)[1:-1] per step, a + i (c - a) / n,
    # formed for all steps at once).
    steps = sol.t
    widths = np.diff(steps)
    counts = np.ceil(widths / ctx.sample_step).astype(int)
    many = counts > 1
    if many.any():
        reps = counts[many] - 1
        rows = np.repeat(np.flatnonzero(many), reps)
        ramp = np.arange(rows.size) - np.repeat(np.cumsum(reps) - reps, reps) + 1
        fill = steps[rows] + ramp * (widths[rows] / counts[rows])
        etas = np.sort(np.concatenate([steps, fill]))
    else:
        etas = steps
    h = 1e-7 * max(1.0, span)

    def sample(etas):
        # b and the central difference of the dense output, in one evaluation.
        e_hi, e_lo = np.clip(etas + h, 0, span), np.clip(etas - h, 0, span)
        m = len(etas)
        v = sol.sol(np.concatenate([etas, e_hi, e_lo]))[0]
        return v[:m], (v[m:2 * m] - v[2 * m:]) / (e_hi - e_lo)

    bs, d_eta = sample(etas)
    # Grade the samples where b changes by a large factor within an interval
    # (near rest at a path end: b ~ distance): the piecewise-constant-u time law
    # of Plan.times() is accurate when b varies by <= 5% per interval, so
    # insert points with geometrically spaced b (b is near-linear in eta there),
    # down to 2^-20 of the interval next to a zero of b (below that the
    # integrator's absolute error would dominate b).
    ratio = 1.05
    lo_b = np.minimum(bs[:-1], bs[1:])
    hi_b = np.maximum(bs[:-1], bs[1:])
    coarse = np.flatnonzero(hi_b > ratio * lo_b)
    if coarse.size:
        extra = []
        for i in coarse:
            b_a, b_c = bs[i], bs[i + 1]
            lo_v = max(lo_b[i], hi_b[i] * 2.0 ** -20)
            count = int(np.log(hi_b[i] / lo_v) / np.log(ratio))
            levels = lo_v * ratio ** np.arange(1, count + 1)
            levels = levels[levels < hi_b[i]]
            extra.append(etas[i] + (levels - b_a) / (b_c - b_a) * (etas[i + 1] - etas[i]))
        etas = np.unique(np.clip(np.concatenate([etas] + extra), 0.0, span))
        bs, d_eta = sample(etas)
    etas, bs, d_eta = refine_chords(ctx, etas, bs, d_eta, sample)
    keep = resolvable(ctx, etas, bs)
    if keep is not None:
        etas, bs, d_eta = etas[keep], bs[keep], d_eta[keep]
    return etas, bs, d_eta
