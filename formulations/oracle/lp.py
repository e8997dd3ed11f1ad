"""LP forms of the oracle (HiGHS): cold (paper baseline) and warm (active-set reuse).

Variables ``z = (phi_1 .. phi_n, u, b)``; rows::

    m x'(xi) u + m x''(xi) b - sum_j b_j phi_j = m g          (5)   d rows
    sum_j (p_j x b_j) phi_j - m (x x x') u - m (x x x'') b
                                               = -m x x g     (4)   1 or 3 rows
    sum_{j in contact i} phi_j                <= 1            (2)   per contact
    phi >= 0 (1),  0 <= b <= s_max^2

Row (4) is the zero moment about the CoM, ``sum_j (p_j - x) x b_j phi_j = 0``,
written about the origin with (5) substituted (the face form's observation,
docs/design.md, "Model"): the contact wrench about the origin must equal
``(F, x x F)`` with ``F = m (x' u + x'' b - g)``. Then only the coefficients of
``u`` and ``b`` (2 (d + 1 or 3) entries) and the right-hand side of (4) depend
on ``xi``; the generator columns are constant. ``lp-warm`` keeps one HiGHS
model per stance alive and changes just those entries (and the objective /
the bounds of ``b``) between queries,
so the simplex restarts from the previous basis -- the active set of the
neighbouring query (paper section V: 15 s -> 0.643 s per 1000 LPs).
``lp-cold`` builds and solves a fresh model for every query.
"""

from __future__ import annotations

import time

import highspy
import numpy as np

from ..dynamics import ResidualBatch, StanceRows, residual_lp, stance_rows
from ..errors import SolverError
from ..model import ScalarWrenchMap, Scenario, Stance, moment
from .base import EMPTY_HI, EMPTY_LO, StanceOracle, order_ccw

_INF = highspy.kHighsInf
_DEFINITE_STATUSES = (highspy.HighsModelStatus.kOptimal, highspy.HighsModelStatus.kInfeasible)
# Option changes tried, in order, when HiGHS ends an LP undecided. Presolve last: where a
# stance's polygon vanishes inside its validity window (max b exactly there) both simplex
# retries stay undecided and presolve decides it infeasible, as the face form reads it
# (terrain seed 15, scenarios 51, 91, 189, 192; seed 19, 78).
# Last, both simplex changes at once: at terrain seed 22, scenario 68 a polygon vanishes
# at the xi of a "max b" that stays undecided through each alone and presolve.
_UNDECIDED_RETRIES: tuple[dict[str, int | str], ...] = (
    {"simplex_scale_strategy": 0}, {"simplex_strategy": 4}, {"presolve": "on"},
    {"simplex_scale_strategy": 0, "simplex_strategy": 4})
# Relative improvement below which support-function expansion of the polygon
# stops; HiGHS' primal/dual feasibility tolerance is 1e-7 on O(1) scaled data.
_SUPPORT_TOL = 1e-9
_MAX_SUPPORT_QUERIES = 400


class _StanceLP:
    """The LP of one stance, with in-place updates for a new ``xi``."""

    def __init__(self, scenario: Scenario, stance: Stance):
        self.scenario = scenario
        self.stance = stance
        dim = scenario.dim
        self.dim = dim
        self.B = stance.generators if stance.contacts else np.zeros((dim, 0))
        self.P = stance.generator_positions if stance.contacts else np.zeros((0, dim))
        self.owner = stance.generator_contact
        self.n = self.B.shape[1]
        self.n_moment = 1 if dim == 2 else 3
        self.col_u, self.col_b = self.n, self.n + 1
        # Moments of the generators about the origin: constant in xi.
        self.W = moment(self.P, self.B.T) if self.n else np.zeros((0, self.n_moment))
        # Rows read "-B phi + (m x' u + m x'' b) = m g" (5) and "W phi - x x m(x' u + x'' b)
        # = -x x m g" (4 about the origin): the wrench map's coefficients with this sign.
        self.row_sign = np.concatenate([np.ones(dim), -np.ones(self.n_moment)])
        self._signs = self.row_sign.tolist()
        # One xi at a time: the plain-float wrench map skips numpy's per-call
        # overhead on 2- and 3-vectors (same maths as Scenario.wrench_map).
        self._wrench = ScalarWrenchMap(scenario)
        self._update_xi: float | None = None

    def lp(self, xi: float) -> highspy.HighsLp:
        """The full LP at ``xi`` (objective zero, b in [0, s_max^2])."""
        sc = self.scenario
        n, d, nm = self.n, self.dim, self.n_moment
        n_rows = d + nm + len(self.stance.contacts)
        dense = np.zeros((n_rows, n + 2))
        dense[:d, :n] = -self.B
        coefficients, rhs = self.xi_update(xi)
        for row, col, value in coefficients:
            dense[row, col] = value
        if n:
            dense[d:d + nm, :n] = self.W.T
        for i in range(len(self.stance.contacts)):
            dense[d + nm + i, :n] = (self.owner == i).astype(float)
        free = np.full(n_rows - d - nm, -_INF)
        lower = np.concatenate([sc.mass * sc.gravity, rhs, free])
        upper = np.concatenate([sc.mass * sc.gravity, rhs, np.ones(n_rows - d - nm)])
        lp = highspy.HighsLp()
        lp.num_col_ = n + 2
        lp.num_row_ = n_rows
        lp.col_cost_ = np.zeros(n + 2)
        lp.col_lower_ = np.concatenate([np.zeros(n), [-_INF, 0.0]])
        lp.col_upper_ = np.concatenate([np.full(n, _INF), [_INF, sc.b_cap]])
        lp.row_lower_ = lower
        lp.row_upper_ = upper
        cols = dense.T  # column-wise storage
        mask = cols != 0.0
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = np.concatenate([[0], np.cumsum(mask.sum(axis=1))]).astype(np.int32)
        lp.a_matrix_.index_ = np.nonzero(mask)[1].astype(np.int32)
        lp.a_matrix_.value_ = cols[mask]
        return lp

    def xi_update(self, xi: float) -> tuple[list[tuple[int, int, float]], list[float]]:
        """What changes with ``xi``: the (row, col, value) entries of the u and b
        columns and the right-hand sides of the moment rows, both from the model's
        :meth:`~formulations.model.Scenario.wrench_map`. Computed once per ``xi``
        and shared by the warm models of every query kind."""
        if self._update_xi != xi:
            A, c = self._wrench(xi)
            a = A.tolist()
            cu, cb, signs = self.col_u, self.col_b, self._signs
            coefficients = ([(r, cu, signs[r] * a[r][0]) for r in range(len(a))]
                            + [(r, cb, signs[r] * a[r][1]) for r in range(len(a))])
            self._update = (coefficients, c.tolist()[self.dim:])
            self._update_xi = xi
        return self._update


class _QuietHighs(highspy.Highs):
    """``highspy.Highs`` silent from its construction on.

    highspy's constructor calls :meth:`enableCallbacks`, whose first call into
    HiGHS prints the banner ("Running HiGHS ...") on the C stdout while
    ``output_flag`` still has its default (true); switching it off first keeps
    every instance silent (``mctopp plan`` and ``compare`` write nothing of it).
    """

    def enableCallbacks(self) -> object:  # noqa: N802 - highspy name
        self.setOptionValue("output_flag", False)
        return super().enableCallbacks()


def _new_highs() -> highspy.Highs:
    h = _QuietHighs()
    h.setOptionValue("output_flag", False)
    # Presolve would discard the basis between solves; the LPs are tiny anyway.
    h.setOptionValue("presolve", "off")
    h.setOptionValue("solver", "simplex")
    # One thread: the LPs have a handful of rows, and HiGHS' task pool costs
    # more per run() than the simplex itself (measured: a warm re-solve takes
    # ~100 us with the default pool and ~45 us with one thread).
    h.setOptionValue("threads", 1)
    return h


class LPStanceOracle(StanceOracle):
    """One LP per query; ``warm=True`` reuses the model and its basis."""

    def __init__(self, scenario: Scenario, stance: Stance, warm: bool):
        super().__init__(scenario, stance)
        self.model = _StanceLP(scenario, stance)
        self.warm = warm
        self.backend = "lp-warm" if warm else "lp-cold"
        # Warm: one live model per query kind (max/min u at fixed b, max/min b,
        # polygon support directions). Alternating objectives in one model would
        # throw the basis between the two ends of the polygon at every query;
        # per kind, consecutive queries are neighbours and the basis carries over.
        self._models: dict[tuple, list] = {}
        self.lp_count = 0
        self.run_seconds = 0.0  # CPU time inside HiGHS run() (benchmark diagnostics)
        self.undecided_retries = 0  # re-solves of LPs HiGHS left undecided

    # -- one LP ---------------------------------------------------------------
    def _prepare(self, xi: float, kind: tuple, cost: tuple[float, float],
                 b_bounds: tuple[float, float]) -> highspy.Highs:
        """The HiGHS model for this query: fresh (cold), or the live model of
        ``kind`` (warm) with only what differs from its previous query changed."""
        if not self.warm:
            h = _new_highs()
            h.passModel(self.model.lp(xi))
        else:
            entry = self._models.get(kind)
            if entry is None:
                h = _new_highs()
                h.passModel(self.model.lp(xi))
                self._models[kind] = entry = [h, xi, None, None]
            h = entry[0]
            if xi != entry[1]:
                coefficients, rhs = self.model.xi_update(xi)
                for row, col, value in coefficients:
                    h.changeCoeff(row, col, value)
                d = self.model.dim
                for k, value in enumerate(rhs):
                    h.changeRowBounds(d + k, value, value)
                entry[1] = xi
            # Re-setting an unchanged cost or bound still makes HiGHS re-check
            # the basis; consecutive queries of one kind mostly share them.
            if cost == entry[2] and b_bounds == entry[3]:
                return h
            entry[2], entry[3] = cost, b_bounds
        m = self.model
        h.changeColCost(m.col_u, cost[0])
        h.changeColCost(m.col_b, cost[1])
        h.changeColBounds(m.col_b, *b_bounds)
        return h

    def solve(
        self, xi: float, cost_u: float, cost_b: float, b_fixed: float | None = None
    ) -> np.ndarray | None:
        """Minimise ``cost_u u + cost_b b`` at ``xi``; the optimal ``z`` or None if infeasible."""
        z = self._run(xi, cost_u, cost_b, b_fixed)
        return None if z is None else np.asarray(z)

    def _run(self, xi: float, cost_u: float, cost_b: float,
             b_fixed: float | None) -> list[float] | None:
        """:meth:`solve` returning the solution as a plain list (no numpy per query)."""
        cost_u, cost_b = float(cost_u), float(cost_b)
        axis = (cost_u == 0.0) != (cost_b == 0.0)
        kind = ((cost_u > 0.0) - (cost_u < 0.0), (cost_b > 0.0) - (cost_b < 0.0),
                b_fixed is None) if axis else ("support",)
        b_bounds = (0.0, self.scenario.b_cap) if b_fixed is None else (b_fixed, b_fixed)
        h = self._prepare(float(xi), kind, (cost_u, cost_b), b_bounds)
        start = time.process_time()
        h.run()
        status = h.getModelStatus()
        if status not in _DEFINITE_STATUSES:
            status = self._retry_undecided(h)
        if status not in _DEFINITE_STATUSES and self.warm:
            # The live model itself is the trouble (its coefficients edited in place
            # over many queries): the same LP built afresh is decided (random_s0_647:
            # "Unknown" after both retries, infeasible from scratch). Replace it.
            self._models.pop(kind, None)
            h = self._prepare(float(xi), kind, (cost_u, cost_b), b_bounds)
            h.run()
            status = h.getModelStatus()
            if status not in _DEFINITE_STATUSES:
                status = self._retry_undecided(h)
            self.undecided_retries += 1
        self.run_seconds += time.process_time() - start
        self.lp_count += 1
        if status == highspy.HighsModelStatus.kOptimal:
            return h.getSolution().col_value
        if status == highspy.HighsModelStatus.kInfeasible:
            return None
        if b_fixed is not None and self._outside_b_range(float(xi), b_fixed):
            # A speed just above (below) the stance's range by about HiGHS' feasibility
            # tolerance leaves every retry undecided (terrain_s15_139: b 2.7e-7 above
            # b_max where six stances' curves cross): the b-range LPs decide it.
            return None
        raise SolverError(
            f"HiGHS returned {h.modelStatusToString(status)} for stance "
            f"{self.stance.name!r} at xi={xi:.6g}"
        )

    def _outside_b_range(self, xi: float, b: float) -> bool:
        """``b`` lies outside the stance's ``[b_min, b_max]`` at ``xi`` (two LPs)."""
        lo, hi = self._b_range_one(xi)
        return not lo <= b <= hi

    def _retry_undecided(self, h: highspy.Highs) -> highspy.HighsModelStatus:
        """Re-solve an LP that HiGHS left undecided ("Unknown").

        Seen on near-degenerate polygons (gap_hop's ``end`` stance where it
        thins to a point): HiGHS' default scaling stalls, while the same LP
        without scaling or with primal simplex solves cleanly. Each retry
        starts from scratch; the options are restored afterwards so the
        warm model keeps its normal behaviour.
        """
        for options in _UNDECIDED_RETRIES:
            defaults = {option: h.getOptionValue(option)[1] for option in options}
            for option, value in options.items():
                h.setOptionValue(option, value)
            h.clearSolver()
            h.run()
            for option, default in defaults.items():
                h.setOptionValue(option, default)
            self.undecided_retries += 1
            status = h.getModelStatus()
            if status in _DEFINITE_STATUSES:
                return status
        return status

    # -- queries --------------------------------------------------------------
    def u_range(self, xi: np.ndarray | float,
                b: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        xi_arr, b_arr = np.broadcast_arrays(np.atleast_1d(np.asarray(xi, float)),
                                            np.atleast_1d(np.asarray(b, float)))
        pairs = [self._u_range_one(x, bq) for x, bq in zip(xi_arr.ravel().tolist(),
                                                           b_arr.ravel().tolist(), strict=True)]
        lo, hi = np.array(pairs, dtype=float).reshape(-1, 2).T
        return lo.reshape(xi_arr.shape), hi.reshape(xi_arr.shape)

    def _u_range_one(self, xi: float, b: float) -> tuple[float, float]:
        if b < 0.0 or b > self.scenario.b_cap:
            return EMPTY_LO, EMPTY_HI
        top = self._run(xi, -1.0, 0.0, b)
        if top is None:
            return EMPTY_LO, EMPTY_HI
        bottom = self._run(xi, 1.0, 0.0, b)
        col = self.model.col_u
        hi = top[col]
        lo = bottom[col] if bottom is not None else hi
        return lo, max(hi, lo)  # a point slice may come out inverted by rounding

    def b_range(self, xi: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        xi_arr = np.atleast_1d(np.asarray(xi, float))
        pairs = [self._b_range_one(x) for x in xi_arr.ravel().tolist()]
        lo, hi = np.array(pairs, dtype=float).reshape(-1, 2).T
        return lo.reshape(xi_arr.shape), hi.reshape(xi_arr.shape)

    def _b_range_one(self, xi: float) -> tuple[float, float]:
        try:
            top = self._run(xi, 0.0, -1.0, None)
        except SolverError:
            # max b undecided through every retry: the polygon is at the verge of
            # emptiness, where the face form reads it empty (terrain seed 37, scenario
            # 175: a polygon vanishing within 3e-6 m before; only HiGHS' first-order
            # PDLP answers, and its tolerance also answers slices outside polygons).
            # Empty loses a sliver of measure zero at most.
            top = None
        if top is None:
            return EMPTY_LO, EMPTY_HI
        try:
            bottom = self._run(xi, 0.0, 1.0, None)
        except SolverError:
            # max b is decided, so the polygon is not empty; min b stays undecided
            # through every retry where it is a sliver (terrain seed 15, scenario 189,
            # a one-contact stance): the range is taken as its top point (inside the
            # true one, to HiGHS' tolerance)
            bottom = None
        # HiGHS may leave b outside its bounds [0, s_max^2] by its feasibility
        # tolerance; clip so u_range(xi, b_max) (which rejects b outside) agrees.
        cap, col = self.scenario.b_cap, self.model.col_b
        hi = min(max(top[col], 0.0), cap)
        low = min(max(bottom[col], 0.0), cap) if bottom is not None else hi
        # Both are attained b; on a polygon shrunk to a point they can come out
        # inverted by rounding (1 ulp), which must not read as empty.
        return min(low, hi), max(low, hi)

    def polygon(self, xi: float) -> np.ndarray:
        """Support-function expansion: exact after finitely many LPs.

        Start from the four axis directions; for every edge of the current
        inner polygon query the LP in the edge's outward normal; a support
        point beyond the edge becomes a new vertex. Stops when no edge moves.
        """
        col = [self.model.col_u, self.model.col_b]
        # Scale directions so u (m/s^2) and b (m^2/s^2) count alike.
        scale = np.array([self.scenario.u_bound(), max(self.scenario.b_cap, 1e-12)])
        points = []
        for direction in ([1, 0], [0, 1], [-1, 0], [0, -1]):
            z = self.solve(xi, -direction[0] / scale[0], -direction[1] / scale[1])
            if z is None:
                return np.zeros((0, 2))
            points.append(z[col])
        verts = order_ccw(np.array(points))
        queries = 4
        done: set[tuple[float, float]] = set()
        while len(verts) >= 2 and queries < _MAX_SUPPORT_QUERIES:
            grew = False
            for k in range(len(verts)):
                a, c = verts[k] / scale, verts[(k + 1) % len(verts)] / scale
                edge = c - a
                normal = np.array([edge[1], -edge[0]])  # outward for CCW order
                norm = np.linalg.norm(normal)
                if norm == 0.0:
                    continue
                normal /= norm
                key = (round(normal[0], 12), round(normal[1], 12))
                if key in done:
                    continue
                done.add(key)
                z = self.solve(xi, -normal[0] / scale[0], -normal[1] / scale[1])
                queries += 1
                if z is None:  # the polygon was not empty at the axis queries
                    continue
                support = z[col] / scale
                if normal @ support > normal @ a + _SUPPORT_TOL:
                    verts = order_ccw(np.vstack([verts, z[col]]))
                    grew = True
                    break
            if not grew:
                break
        return verts


def residual_highs() -> highspy.Highs:
    """A HiGHS instance for :func:`admissible_residual`'s ``highs`` argument."""
    return _new_highs()


def admissible_residual(
    scenario: Scenario, stances: list[Stance], xi: float, u: float, b: float,
    dynamics: list[StanceRows] | None = None, highs: highspy.Highs | None = None,
) -> tuple[float, np.ndarray | None]:
    """Smallest dynamics residual of ``(u, b)`` at ``xi`` with the given stances.

    With one stance: minimise ``|r|_1`` over forces in the cones with
    ``m(x' u + x'' b) - sum B phi - m g = r_f`` and moment residual ``r_m``.
    With several (chatter) the point may be a convex combination: weights
    ``theta_s >= 0`` summing to 1, per-stance accelerations ``v_s`` with
    ``sum v_s = u`` and homogenised forces ``sum phi_i <= theta_s``
    (:func:`formulations.dynamics.residual_lp`, the conversion of the one statement). Returns
    ``(max |r|, phi_per_generator)`` where the forces are the sum over stances
    (N = newtons for force rows, N m for moment rows). ``dynamics``: the stances'
    :class:`~formulations.dynamics.StanceRows` at ``xi`` when the caller has
    them (Plan.check() assembles them for all midpoints at once); ``highs``: a
    :func:`residual_highs` instance to clear and reuse (creating one per call was a fifth
    of Plan.check()'s time).
    """
    dyns = dynamics or [stance_rows(scenario, s, np.array([xi])) for s in stances]
    lp = residual_lp(dyns, u, b)
    A = lp.A
    sol = _solve_residual(highs, xi, lp.cost, lp.col_lower, lp.col_upper, lp.lower, lp.upper,
                          A.indptr[:-1].astype(np.int32), A.indices.astype(np.int32), A.data)
    return _residual_answer(sol, lp.slack0, lp.n_equalities, lp.phi_slices)


def batch_residual(batch: ResidualBatch, k: int, xi: float, highs: highspy.Highs,
                   ) -> tuple[float, np.ndarray | None]:
    """:func:`admissible_residual` of point ``k`` of a :func:`~formulations.dynamics.
    residual_lp_batch` (the same LP, handed to HiGHS as the same arrays)."""
    starts, index, value = batch.point(k)
    sol = _solve_residual(highs, xi, batch.cost, batch.col_lower, batch.col_upper,
                          batch.lower[k], batch.upper[k], starts, index, value)
    return _residual_answer(sol, batch.slack0, batch.n_equalities, batch.phi_slices)


def _solve_residual(highs: highspy.Highs | None, xi: float, cost: np.ndarray,
                    col_lower: np.ndarray, col_upper: np.ndarray, lower: np.ndarray,
                    upper: np.ndarray, starts: np.ndarray, index: np.ndarray,
                    value: np.ndarray) -> np.ndarray:
    """Load the residual LP row-wise into ``highs`` (cleared; a new one if None), solve."""
    if highs is None:
        h = _new_highs()
    else:
        h = highs
        h.clearModel()
    n_col = len(cost)
    h.addVars(n_col, col_lower, col_upper)
    h.changeColsCost(n_col, np.arange(n_col, dtype=np.int32), cost)
    h.addRows(len(lower), lower, upper, len(value), starts, index, value)
    h.run()
    if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        raise SolverError(f"residual LP failed at xi={xi:.6g}: "
                          f"{h.modelStatusToString(h.getModelStatus())}")
    return np.asarray(h.getSolution().col_value)


def _residual_answer(sol: np.ndarray, slack0: int, n_equalities: int,
                     phi_slices: list[slice]) -> tuple[float, np.ndarray | None]:
    slack = sol[slack0:]
    residual = float(np.max(np.abs(slack[0::2] - slack[1::2]))) if n_equalities else 0.0
    phis = [sol[cols] for cols in phi_slices]
    return residual, np.concatenate(phis) if phis else None
