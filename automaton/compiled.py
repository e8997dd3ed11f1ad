"""Python side of the compiled AF / DB arcs (:mod:`automaton.kernels`).

An extremal arc of the planner (``db/deta = 2 p(xi, b)`` in one stance, with
its terminal events; see the planner's ``_integrate``) is integrated by
:func:`automaton.kernels._rk45_run` -- scipy's RK45 step control, dense output
and event rule, compiled -- under the planner's a posteriori defect control
(:func:`solve`, one kernel call: :func:`automaton.kernels.arc_solve_2d`, which also
forms the output samples). The result, :class:`ArcSolution`, answers like the
``solve_ivp`` solution it replaces (``t``, ``y``, ``t_events``, ``status``,
``sol``), so sampling, chords and durations downstream are unchanged.

The compiled path applies where the engine has packed data
(:attr:`automaton.engine.CompiledFacesEngine.kernel_data`); it hands an arc back to
scipy (``None``) where the kernels cannot answer: equality rows of a valid
stance that are neither trivial nor one line (a point foot's line they answer), a
stiff stretch (more than ``stiff_steps``
steps: the planner retries it with LSODA), or a DB whose forward trajectory
contains a piece integrated by scipy (its dense output is not packed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np

from . import kernels


def plain_dot(x, y) -> float:
    """``sum(x[i] * y[i])`` as a plain sequence in floats: each product rounded, then
    added in order (the reference the rounding probes compare numpy against)."""
    acc = float(x[0]) * float(y[0])
    for i in range(1, len(x)):
        acc = acc + float(x[i]) * float(y[i])
    return acc


@cache
def dot_rounding(trials: int = 64) -> bool:
    """Whether numpy's BLAS rounds the small dot products of scipy's RK45 (its stage
    sums ``np.dot(K[:s].T, a[:s])``, error estimate and dense output ``Q . p``, 1 to
    7 terms) as a fused multiply-add chain (``True``) or as a plain sequence of
    products and sums (``False``).

    The compiled arcs round them the same way, so that they take scipy's steps
    exactly (RK45's step control turns one ulp into other step sequences, and
    durations 1e-9 apart). Which one depends on the BLAS kernel the CPU selects:
    measured a fused chain on an Intel Xeon and a plain sequence on an AMD EPYC
    (OpenBLAS 0.3.31, both). Decided on seeded random probes of each length in the
    stage-sum shape; a BLAS that rounds neither way leaves the fused form (the
    arcs are then scipy's to the integration tolerance, not to rounding).
    """
    rng = np.random.default_rng(20261219)
    plain = True
    for n in range(2, 8):
        for _ in range(trials):
            K = rng.normal(size=(7, 1))
            a = rng.normal(size=7)
            ref = float(np.dot(K[:n].T, a[:n])[0])
            if plain_dot(K[:n, 0], a[:n]) != ref:
                plain = False
                break
        if not plain:
            break
    return not plain

# The planner's event names, in the kernels' slot order.
EVENT_NAMES = ("e_top", "e_bot", "e_cap", "e_better", "e_zero", "e_back", "e_int")


@dataclass
class Run:
    """One compiled RK45 run: step ends ``ts`` (the last one an event root), values
    ``ys`` and the per-step dense output (start, length, start value, quartic
    coefficients)."""

    ts: np.ndarray
    ys: np.ndarray
    seg_t: np.ndarray
    seg_h: np.ndarray
    seg_y: np.ndarray
    seg_q: np.ndarray

    def __call__(self, eta: np.ndarray) -> np.ndarray:
        """The dense output at ``eta`` (scipy's OdeSolution segment rule; the quartic by
        Horner here, scipy's a row of a matrix product: equal to an ulp)."""
        eta = np.ascontiguousarray(np.atleast_1d(np.asarray(eta, dtype=float)))
        return kernels.dense_many(self.seg_t, self.seg_h, self.seg_y, self.seg_q, self.ts, eta)


class ArcSolution:
    """Consecutive compiled runs as one solution (the interface of ``solve_ivp``'s).

    Each run keeps its first ``n`` steps (the defect control redoes a step with
    shorter ones); the last run decides how the integration ended. ``y`` holds the
    end value only (``y[0, -1]``, all the planner reads of it).
    """

    def __init__(self, parts: list[tuple[Run, int]], status: int, fired: int):
        ts = [parts[0][0].ts[:parts[0][1]]]
        for run, n in parts[1:]:
            ts.append(run.ts[1:n])
        runs = [run for run, _ in parts]
        seg_lo, seg_hi, ts_lo, n_seg, n_ts = [], [], [], 0, 0
        for run in runs:
            seg_lo.append(n_seg)
            n_seg += len(run.seg_t)
            seg_hi.append(n_seg)
            ts_lo.append(n_ts)
            n_ts += len(run.ts)
        packed = (np.array([float(run.ts[0]) for run in runs]), np.array(seg_lo, np.int64),
                  np.array(seg_hi, np.int64), np.array(ts_lo, np.int64),
                  np.concatenate([r.seg_t for r in runs]),
                  np.concatenate([r.seg_h for r in runs]),
                  np.concatenate([r.seg_y for r in runs]),
                  np.concatenate([r.seg_q for r in runs]).reshape(-1, 4),
                  np.concatenate([r.ts for r in runs]))
        last = parts[-1][0]
        self._set(np.concatenate(ts), float(last.ys[-1]), float(last.ts[-1]), status, fired,
                  packed)

    @classmethod
    def from_packed(cls, t: np.ndarray, y_end: float, t_end: float, status: int, fired: int,
                    packed: tuple) -> ArcSolution:
        """The solution of :func:`automaton.kernels.arc_solve_2d`: the kept step ends
        ``t``, the last run's end value and end (the event root if one fired), the
        runs already packed."""
        self = cls.__new__(cls)
        self._set(t, y_end, t_end, status, fired, packed)
        return self

    def _set(self, t, y_end: float, t_end: float, status: int, fired: int,
             packed: tuple) -> None:
        self.t = t
        self.y = np.array([[y_end]])
        self.status = status
        none = np.zeros(0)
        self.t_events = [np.array([t_end]) if i == fired else none
                         for i in range(len(EVENT_NAMES))]
        self._packed = packed
        self.starts = packed[0]
        # the output samples (eta, b, db/deta) on [0, span], where the kernel formed them
        self.samples: tuple | None = None

    @property
    def packed(self) -> tuple:
        """The runs concatenated (the kernels' layout of consecutive runs: start,
        segment range and first step end of each, then the segments' arrays)."""
        return self._packed

    def sol(self, eta):
        flat = np.atleast_1d(np.asarray(eta, dtype=float))
        p = self._packed
        if len(p[0]) == 1:  # one run: its own arrays (Run.__call__)
            out = kernels.dense_many(p[4], p[5], p[6], p[7], p[8],
                                     np.ascontiguousarray(flat))
        else:
            out = kernels.composite_many(*p, np.ascontiguousarray(flat), dot_rounding())
        return out.reshape((1,) + np.shape(eta))


class DenseArc:
    """``b(xi)`` on an integrated piece: the arc's solution in ``eta = sigma (xi - x0)``
    clipped to ``[0, span]`` (the piece's ``fn``, packable into a DB's reference)."""

    def __init__(self, solution: ArcSolution, x0: float, sigma: int, span: float):
        self.solution, self.x0, self.sigma, self.span = solution, x0, sigma, span

    def __call__(self, x):
        eta = self.sigma * (np.asarray(x) - self.x0)
        if eta.size == 1:  # one point (a splice, the reference's b_forward)
            eta = np.full(eta.shape, clip_one(float(eta.reshape(-1)[0]), self.span))
        else:
            eta = np.clip(eta, 0.0, self.span)
        return self.solution.sol(eta)[0]


def clip_one(e: float, hi: float) -> float:
    """``np.clip(e, 0.0, hi)`` of one float without numpy's array wrappers: NaN stays,
    else ``max`` then ``min`` keeping ``e`` on ties (so ``-0.0`` stays ``-0.0``, as
    numpy's clip keeps it; ``tests/test_kernels.py`` checks the special values)."""
    if math.isnan(e):
        return e
    e = e if e >= 0.0 else 0.0
    return e if e <= hi else hi


def arc_data(k: int, sigma: int, x0: float, b_floor: float, m_tol: float, others, ending,
             soon: float, left, use_ref: bool, r_lo: float, r_hi: float, n: int,
             arm=None, offset=None, used=None) -> tuple:
    """The arc tuple of the kernels (see :func:`automaton.kernels._events`).

    The default ``arm``, ``offset`` and ``used`` arrays are shared by every arc (the
    kernels only read an arc; :func:`armed` makes new ones)."""
    ending_mask = np.zeros(n, np.bool_)
    for i in ending:
        ending_mask[int(i)] = True
    k_left, kind_left = -1, 0
    if left is not None:  # a Left(k, kind): the curve the profile has left outward
        k_left = int(left.k)
        kind_left = kernels.CURVE_MAX if left.kind == "max" else kernels.CURVE_MIN
    if used is None:
        used = _USED[left is not None, bool(use_ref)]
    return (int(k), int(sigma), float(x0), float(b_floor), float(m_tol),
            np.array(others, np.int64), ending_mask, float(soon), k_left, kind_left,
            bool(use_ref), float(r_lo), float(r_hi),
            _NO_ARM if arm is None else arm,
            _NO_OFFSET if offset is None else offset, used, dot_rounding())


# arc_data's shared defaults: every event armed from the start, no offset; the slots in
# use by (has a curve left outward, has a forward reference)
_NO_ARM = np.full(len(EVENT_NAMES), -math.inf)
_NO_OFFSET = np.zeros(len(EVENT_NAMES))
_USED = {(back, ref): np.array([True] * 5 + [back, ref])
         for back in (False, True) for ref in (False, True)}
_SLOT = {name: i for i, name in enumerate(EVENT_NAMES)}


def armed(arc: tuple, arming: dict[str, tuple[float, float]]) -> tuple:
    """``arc`` (from :func:`arc_data` with its default arming) with the arming decisions
    of the planner's ``_arm_rule``: event ``name`` from distance ``arm`` on, less
    ``offset`` (the other events fire on any crossing)."""
    if not arming:  # arc_data's own: every event armed from the start, no offset
        return arc
    arm = _NO_ARM.copy()
    offset = _NO_OFFSET.copy()
    for name, (a, off) in arming.items():
        arm[_SLOT[name]] = a
        offset[_SLOT[name]] = off
    return arc[:13] + (arm, offset) + arc[15:]


def pack_reference(parts: list[tuple[float, float, object]], cap: float):
    """The forward reference of a DB (the planner's ``reference`` parts ``(xi_lo,
    xi_hi, fn)``) as the kernels' tuple, or ``None`` if a part is not packable."""
    starts, kinds, sigmas, x0s, spans = [], [], [], [], []
    run_lo, run_hi, run_start, seg_lo, seg_hi, ts_lo = [], [], [], [], [], []
    seg_t, seg_h, seg_y, seg_q, ts_all = [], [], [], [], []
    herm_lo, herm_hi, herm_x, herm_c = [], [], [], []
    n_seg = n_ts = n_knots = 0
    for a, _, fn in parts:
        starts.append(a)
        if isinstance(fn, DenseArc):
            kinds.append(0)
            sigmas.append(fn.sigma)
            x0s.append(fn.x0)
            spans.append(fn.span)
            run_lo.append(len(run_start))
            p_start, p_lo, p_hi, p_ts, p_t, p_h, p_y, p_q, p_all = fn.solution.packed
            run_start.extend(p_start.tolist())
            seg_lo.extend((p_lo + n_seg).tolist())
            seg_hi.extend((p_hi + n_seg).tolist())
            ts_lo.extend((p_ts + n_ts).tolist())
            n_seg += len(p_t)
            n_ts += len(p_all)
            seg_t.append(p_t)
            seg_h.append(p_h)
            seg_y.append(p_y)
            seg_q.append(p_q)
            ts_all.append(p_all)
            run_hi.append(len(run_start))
            herm_lo.append(0)
            herm_hi.append(0)
        elif (c_fn := getattr(fn, "c", None)) is not None and hasattr(fn, "x") \
                and c_fn.shape[0] == 4:  # (scipy's PPoly.c wraps its array on every read)
            kinds.append(1)
            sigmas.append(1)
            x0s.append(0.0)
            spans.append(0.0)
            run_lo.append(0)
            run_hi.append(0)
            herm_lo.append(n_knots)
            m = c_fn.shape[1]
            herm_hi.append(n_knots + m)
            herm_x.append(np.asarray(fn.x, float)[:m + 1])
            herm_c.append(np.asarray(c_fn, float).reshape(4, m))
            n_knots += m + 1
        else:
            return None

    def cat(arrs, shape=(0,)):
        return np.ascontiguousarray(np.concatenate(arrs)) if arrs else np.zeros(shape)

    # Hermite pieces are indexed by knot offsets: pad each piece's coefficients with
    # one unused column so knots and columns share offsets.
    herm_cols = [np.concatenate([c, np.zeros((4, 1))], axis=1) for c in herm_c]
    return (np.array(starts, float), np.array(kinds, np.int64), np.array(sigmas, np.int64),
            np.array(x0s, float), np.array(spans, float), np.array(run_lo, np.int64),
            np.array(run_hi, np.int64), np.array(run_start, float),
            np.array(seg_lo, np.int64), np.array(seg_hi, np.int64),
            np.array(ts_lo, np.int64), cat(seg_t), cat(seg_h), cat(seg_y),
            cat(seg_q, (0, 4)).reshape(-1, 4), cat(ts_all), np.array(herm_lo, np.int64),
            np.array(herm_hi, np.int64), cat(herm_x),
            np.ascontiguousarray(np.concatenate(herm_cols, axis=1)) if herm_cols
            else np.zeros((4, 1)), float(cap), dot_rounding())


@cache
def empty_reference(cap: float):
    """A reference tuple for arcs without one (keeps the kernels' types fixed); one per
    cap, shared (the kernels only read it)."""
    z, zi = np.zeros(0), np.zeros(0, np.int64)
    return (z, zi, zi, z, z, zi, zi, z, zi, zi, zi, z, z, z, np.zeros((0, 4)), z, zi, zi, z,
            np.zeros((4, 1)), float(cap), dot_rounding())


def values(data, arc, ref, eta: float, b: float) -> tuple[int, float, np.ndarray]:
    """``(status, db/deta, event values)`` at one point of an arc."""
    return kernels.arc_values(data, arc, ref, eta, b)


def solve(data, arc, ref, span: float, b0: float, first_step: float | None, max_step: float,
          rtol: float, atol: float, u_tol: float, floor: float, defect_runs: int,
          stiff_steps: int, probes_at: np.ndarray, sample_step: float, length: float,
          kappa: float, probe_events: bool = False) -> ArcSolution | None:
    """RK45 runs under defect control (the planner's ``_solve`` rule), compiled.

    From the first step whose dense output misses the ODE by more than ``u_tol``
    the run is redone across that step with a quarter of its length as
    ``max_step``, then continues with free steps. ``None``: hand the arc to scipy
    (equality rows neither trivial nor one line, or a run of more than
    ``stiff_steps`` points at the free ``max_step``, which the planner retries with
    LSODA). The loop runs in one kernel call (:func:`automaton.kernels.arc_solve_2d`),
    which returns the kept runs packed and the output samples on ``[0, span]``
    (:attr:`ArcSolution.samples`, the rules of :func:`automaton.integration.arc_samples`
    with ``sample_step``, ``rtol``, ``u_tol``, the path ``length`` and curvature
    ``kappa``); a failed integration is a solution with a negative status and no steps.
    ``probe_events``: a step whose events cross inside it and back is redone too
    (:class:`automaton.context.Context`'s, on by default).
    """
    out = kernels.arc_solve_2d(data, arc, ref, span, b0, first_step or 0.0, max_step, rtol,
                               atol, u_tol, floor, defect_runs, stiff_steps, probes_at,
                               sample_step, length, kappa, bool(probe_events))
    code = out[0]
    if code == 1:
        return None
    if code == 2:
        z = np.zeros(0)
        return ArcSolution.from_packed(z, math.nan, math.nan, int(out[1]), -1, (z,) * 9)
    sol = ArcSolution.from_packed(out[3], out[4], out[5], int(out[1]), int(out[2]), out[6])
    sol.samples = out[7]
    return sol


def probes(data, arc, ref, b0: float, delta: float):
    """The arming rule's two probes, ``(status, db/deta, values)`` at ``(0, b0)`` and
    ``(status, values)`` at ``(delta, b0 + f0 delta)``, in one kernel call
    (:func:`automaton.kernels.arc_probes_2d`)."""
    return kernels.arc_probes_2d(data, arc, ref, b0, delta)


def warm_up() -> float:
    """Load (or, on a cold cache, compile) every kernel now: one untimed plan of a
    built-in that reaches all of them (AF, FF, SA, DB with its forward reference).

    numba compiles a kernel on its first call and keeps it in its on-disk cache
    (``cache=True``: ``automaton/__pycache__``, or ``NUMBA_CACHE_DIR``); a process
    that calls this before timing anything, and a parent that calls it before
    starting its workers (so that one process compiles and the others load), keeps
    the compile out of every measured plan. Returns the seconds it took.
    """
    import time

    from formulations.scenario_io import load_scenario

    from .planner import plan_automaton

    t0 = time.perf_counter()
    plan_automaton(load_scenario("gap_hop"), verify=False)
    return time.perf_counter() - t0
