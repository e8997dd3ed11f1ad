"""The shared context of the automaton: windows, curve queries and the hand-over rules at a point.

The extremal arcs (:mod:`automaton.extremal`), the scans along curves
(:mod:`automaton.scans`, :mod:`automaton.follow`) and the state machine
(:mod:`automaton.machine`) all hold one :class:`Context` and ask it about
windows, curves and slices.

* **Validity-interval ends are known numbers**: the path is split at every
  stance validity end, each window ``[xi_j, xi_{j+1}]`` has a fixed stance set
  (validity at its midpoint), and every integration and scan stops exactly at
  the window end, where the MVC may jump.
* **Slopes** ``beta'`` are central finite differences of the exact curve
  (``FD_STEP``), one-sided at a kink of a stance's own curve (on the side the
  profile travels into) and where a polygon empties inside its validity window
  (the curve drops to ``-inf``); the MVC's slope below the cap is that of the
  stance curve achieving it, so critical points at V-kinks of the MVC are exact
  (a central difference across the kink moved them up to 1e-6 m).
* **Hand-over rules at one point** shared by arcs and slides: the best stance
  (:meth:`Context.pick_mode`, ties broken a little ahead), a polygon ending
  right ahead (:meth:`Context.ends_ahead`, :meth:`Context.vanished`), and
  stances whose own curve coincides with the one being left
  (:meth:`Context.drop_on_curve`).
"""

from __future__ import annotations

import math

import numpy as np

from formulations.model import Scenario
from formulations.plan import check_tolerances

from .engine import Engine
from .states import Abort, Outcome, Piece, StanceMode, TraceRun
from .tolerances import B_TOL, FD_STEP, KINK, M_TOL, PROBE, SIDE, TIE


class Context:
    """What every part of the automaton reads: the scenario, the slice engine, the validity
    windows, the tolerances of the output and the curve queries on a window.

    Windows: the path is split at every stance validity end (``bps``); window ``j``
    is ``[bps[j], bps[j + 1]]`` with the fixed stance set ``sets[j]`` (validity at its
    midpoint). Curves: a stance's own ``b_max,k`` / ``b_min,k`` (``kind`` ``"max"`` /
    ``"min"``) and the maximum velocity curve ``MVC = min(s_max^2, max_k b_max,k)``
    over the window's stances (``"mvc"``). ``trace`` collects the runs for the figures.
    """

    def __init__(self, scenario: Scenario, engine: Engine, scan_step: float, sample_step: float,
                 rtol: float, compiled: bool = True, probe_events: bool = True):
        self.sc = scenario
        # The arcs' defect control also redoes a step whose events cross inside it and
        # back (automaton.integration.first_defective_step; off: the rule before it).
        self.probe_events = probe_events
        self.eng = engine
        self.L = scenario.length
        self.cap = scenario.b_cap
        self.names = [s.name for s in scenario.stances]
        self.rtol = rtol
        self.trace: list[TraceRun] = []
        self.scan_step = scan_step
        self.sample_step = sample_step
        ends = {0.0, self.L}
        for s in scenario.stances:
            for lo, hi in s.valid:
                for v in (lo, hi):
                    if 0.0 < v < self.L:
                        ends.add(float(v))
        self.bps = np.array(sorted(ends))
        # validity at each window's midpoint, all midpoints of a stance at once (one
        # pass per stance: windows grow with the stances, so per-pair calls grew as n^2)
        mids = 0.5 * (self.bps[:-1] + self.bps[1:])
        valid = np.array([s.is_valid(mids) for s in scenario.stances], dtype=bool)
        valid = valid.reshape(len(scenario.stances), len(mids))
        self.sets = [np.flatnonzero(valid[:, w]) for w in range(len(mids))]
        self.set_lists = [[int(k) for k in st] for st in self.sets]
        self.masks = []  # stances outside each window
        for st in self.sets:
            out = np.ones(len(scenario.stances), bool)
            out[st] = False
            self.masks.append(out)
        self.b_floor = 1e-14 * max(1.0, self.cap)
        # Chord accuracy of the output samples (see automaton.integration.refine_chords):
        # a tenth of the check's force tolerance per unit mass, and the path's largest
        # curvature.
        self.u_tol = 0.1 * check_tolerances(scenario)[0] / scenario.mass
        self.kappa = scenario.path.sampled_max_curvature
        # Plain-float views of the engine's queries where it has them (same values).
        self.b_lists = getattr(engine, "b_lists", engine.b_ranges)
        # The compiled kernels' packed scenario data (automaton.kernels), where the
        # engine has them and they are wanted; None: every query through the engine.
        self.kernel_data = getattr(engine, "kernel_data", None) if compiled else None
        # The window stance sets as the kernels take them, and the scans' rules.
        self.st_arrays = [np.array(st, np.int64) for st in self.set_lists]
        self.scan_rules = np.array([SIDE, M_TOL, FD_STEP, B_TOL, TIE, KINK])

    # -- windows ------------------------------------------------------------
    def window(self, xi: float, sigma: int) -> int:
        """Index of the validity window entered from ``xi`` travelling in ``sigma``."""
        if sigma > 0:
            j = int(np.searchsorted(self.bps, xi, side="right")) - 1
        else:
            j = int(np.searchsorted(self.bps, xi, side="left")) - 1
        return min(max(j, 0), len(self.sets) - 1)

    def window_end(self, j: int, sigma: int) -> float:
        return float(self.bps[j + 1] if sigma > 0 else self.bps[j])

    def empty_stretch(self, j: int) -> tuple[float, float]:
        lo = hi = j
        while lo > 0 and len(self.sets[lo - 1]) == 0:
            lo -= 1
        while hi < len(self.sets) - 1 and len(self.sets[hi + 1]) == 0:
            hi += 1
        return float(self.bps[lo]), float(self.bps[hi + 1])

    def fail_no_stance(self, j: int) -> Abort:
        a, c = self.empty_stretch(j)
        return Abort(0.5 * (a + c), f"no valid stance on [{a:.6g}, {c:.6g}] m")

    # -- curve queries ------------------------------------------------------
    def mvc(self, xi: float, j: int) -> float:
        st = self.set_lists[j]
        if not st:
            return -math.inf
        bhi = self.b_lists(xi)[1]
        # Plain max over a handful of entries (numpy fancy indexing costs more).
        return min(self.cap, max([float(bhi[k]) for k in st]))

    def min_speed(self, xi: float, j: int) -> float:
        st = self.set_lists[j]
        if not st:
            return math.inf
        blo, bhi = self.b_lists(xi)
        vals = [float(blo[k]) for k in st if blo[k] <= bhi[k]]
        return min(vals) if vals else math.inf

    def curve(self, kind: str, k: int, xi: float, j: int) -> float:
        if kind == "mvc":
            return self.mvc(xi, j)
        blo, bhi = self.eng.b_ranges(xi)
        return float(bhi[k] if kind == "max" else blo[k])

    def slope(self, kind: str, k: int, xi: float, j: int, sigma: int = 0) -> float:
        """``d beta / d xi`` by central differences inside window ``j``.

        ``sigma`` (+1 / -1, travel direction; 0: central only): at a kink of a
        stance's own curve (its one-sided slopes differ by more than ``KINK``
        relative), the slope on the side the profile travels into. A central
        difference across a kink -- a stance's ``b_max`` meeting the speed cap,
        a polygon vertex changing its active rows -- mixes the two slopes within
        ``FD_STEP`` of it: DB started a sliding mode 0.4 um from where a
        ``b_max`` of slope 22.6 m/s^2 meets the cap, read the slope as ~11 that the
        other stance could follow, and the plan left its polygons by 77 N
        (terrain_s0_066).

        Below the cap the MVC's slope is that of the stance curve achieving it
        (of the steepest one where two tie: the MVC's right derivative at a
        kink), not a difference of the max itself: a central difference across a
        kink of the MVC mixes the two slopes within ``FD_STEP`` of it, which
        moved critical points at V-kinks up to 1e-6 m past the kink (where the
        DB from them cannot start below the MVC: random_s0_061).
        """
        if kind == "mvc":
            if self.mvc(xi, j) < self.cap * (1 - B_TOL):
                return self._active_slope(xi, j)
            # On the s_max^2 cap (the min with the cap makes the slope 0 there unless
            # a stance's own curve dips below the cap right next to xi).
            lo_ok = self.mvc(max(xi - FD_STEP, self.bps[j]), j) >= self.cap * (1 - B_TOL)
            hi_ok = self.mvc(min(xi + FD_STEP, self.bps[j + 1]), j) >= self.cap * (1 - B_TOL)
            if lo_ok and hi_ok:
                return 0.0
        a = max(xi - FD_STEP, self.bps[j])
        c = min(xi + FD_STEP, self.bps[j + 1])
        f_a, f_c = self.curve(kind, k, a, j), self.curve(kind, k, c, j)
        if sigma and kind != "mvc" and math.isfinite(f_a) and math.isfinite(f_c) \
                and a < xi < c:
            f_x = self.curve(kind, k, xi, j)
            left, right = (f_x - f_a) / (xi - a), (f_c - f_x) / (c - xi)
            if abs(left - right) > KINK * (1.0 + abs(left) + abs(right)):
                return right if sigma > 0 else left
        # A polygon can become empty inside its validity window (the curve drops to
        # -inf): take the one-sided difference on the side where the curve exists.
        if not math.isfinite(f_c) or not math.isfinite(f_a):
            f_x = self.curve(kind, k, xi, j)
            if math.isfinite(f_x) and math.isfinite(f_a) and a < xi:
                return (f_x - f_a) / (xi - a)
            if math.isfinite(f_x) and math.isfinite(f_c) and c > xi:
                return (f_c - f_x) / (c - xi)
            return 0.0
        return (f_c - f_a) / (c - a)

    def _active_slope(self, xi: float, j: int) -> float:
        """Slope of the stance curve ``b_max,k`` that achieves the MVC at ``xi`` (below the cap)."""
        bhi = self.b_lists(xi)[1]
        st = self.set_lists[j]
        best = max([float(bhi[k]) for k in st])
        tie = TIE * max(1.0, abs(best))
        return max(self.slope("max", k, xi, j) for k in st if bhi[k] >= best - tie)

    def slices(self, xi: float, b: float, j: int):
        """Per-stance exact slices restricted to window ``j``'s stances."""
        lo, hi = self.eng.u_ranges(xi, b)
        out = self.masks[j]
        if out.any():
            lo, hi = lo.copy(), hi.copy()
            lo[out], hi[out] = np.inf, -np.inf
        return lo, hi

    def below(self, b: float) -> float:
        return b - SIDE * max(1.0, b)

    def above(self, b: float) -> float:
        return b + SIDE * max(1.0, b)

    # -- logging ------------------------------------------------------------
    def record(self, pieces: list[Piece]) -> None:
        """Append pieces to the exploration trace (for the algorithm figures)."""
        for p in pieces:
            if len(p.xi) > 1:
                # copies: a piece's lists can still grow or be cut after this
                self.trace.append(TraceRun(str(p.state), p.xi[:], p.b[:], tuple(p.labels)))

    # -- best stance, polygons ending, curves coinciding -------------------------
    def push(self, lo: np.ndarray, hi: np.ndarray, sigma: int) -> np.ndarray:
        return hi if sigma > 0 else -lo

    def pick_mode(self, xi: float, b: float, j: int, sigma: int, exclude=()) -> int:
        """Best admissible stance at ``(xi, b)`` not in ``exclude`` (ties broken a little ahead)."""
        lo, hi = self.slices(xi, b, j)
        p = self.push(lo, hi, sigma)
        if exclude:
            p = p.copy()
            p[list(exclude)] = -np.inf
        if not np.isfinite(p).any():
            return -1
        best = float(p.max())
        ties = np.flatnonzero(p >= best - M_TOL * (1 + abs(best)))
        if len(ties) == 1:
            return int(ties[0])
        d = 1e-6 * max(self.L, 1.0)
        x2 = xi + sigma * d
        if not (self.bps[j] <= x2 <= self.bps[j + 1]):
            return int(ties[0])
        lo2, hi2 = self.eng.u_extended(x2, b + 2 * best * d)
        p2 = self.push(lo2, hi2, sigma)
        return int(ties[np.argmax(p2[ties])])

    def ends_ahead(self, xi: float, j: int, sigma: int, k: int) -> bool:
        """Stance ``k``'s polygon is empty a probe ``PROBE L`` past ``xi`` (in window ``j``),
        or a sliver: a b range no wider than ``SIDE max(1, b_max)``, which no profile
        runs inside (an LP's answer for 0.8 um before a polygon's edge, ``b_min =
        b_max``: terrain_s21_088 on lp-warm)."""
        x_p = xi + sigma * PROBE * max(1.0, self.L)
        if not self.bps[j] <= x_p <= self.bps[j + 1]:
            return False
        blo, bhi = self.eng.b_ranges(x_p)
        return not bhi[k] - blo[k] > SIDE * max(1.0, abs(float(bhi[k])))

    def vanished(self, xi: float, b: float, j: int, sigma: int, k: int):
        """Stance ``k``'s polygon ends at ``xi`` inside its window: hand over, or stop.

        A polygon can shrink to nothing inside its validity window (a contact
        whose cone can no longer balance the others). Its ``b_min`` / ``b_max``
        events then fire at the edge although the profile crosses neither curve
        (empty reads as ``b_min = +inf``, ``b_max = -inf``), and neither crossing
        nor sliding along a curve that ends is meaningful: an LP backend's
        degenerate answer at the edge itself sent DB sliding along a ``b_min``
        of 2.38 at a point where faces reads 0 (random_s0_518: 2.6e5 N residual).
        Returns ``None`` if ``k`` is non-empty a probe ``PROBE L`` past ``xi``;
        else the best other stance at ``b`` there, or ``mvc`` above every other
        stance's range, ``fail`` below.
        """
        if not self.ends_ahead(xi, j, sigma, k):
            return None
        x_p = xi + sigma * PROBE * max(1.0, self.L)
        blo, bhi = self.eng.b_ranges(x_p)
        new = self.pick_mode(x_p, b, j, sigma, {k})
        if new >= 0:
            return Outcome.MODE, StanceMode(new)
        top = max((float(bhi[i]) for i in self.sets[j] if i != k and blo[i] <= bhi[i]),
                  default=-math.inf)
        if b > top:
            return Outcome.MVC, None
        return Outcome.FAIL, "zero or min speed: below the minimum speed of every valid stance"

    def drop_on_curve(self, p_out: np.ndarray, xi: float, beta: float, kind: str) -> None:
        """Drop from ``p_out`` the stances whose own ``kind`` curve is on ``beta`` too.

        Beyond a curve ``beta`` (a probe ``SIDE`` past it) a stance whose own
        ``b_max`` (``b_min``) lies within two probe steps of ``beta`` is admissible
        by tolerance only: typically a stance and a superset of it whose extra
        contact carries no force there, their curves coinciding. Counting it as
        the outside's stance made the two hand the mode to each other at one
        point forever (random_s1_184 on lp-warm).
        """
        blo, bhi = self.eng.b_ranges(xi)
        if kind == "max":
            near = bhi < self.above(self.above(beta))
        else:
            near = blo > self.below(self.below(beta))
        p_out[near] = -np.inf

    def chord_miss(self, slope, d_mid, b_mean, b_mid):
        """How far a chord misses the profile, as an acceleration (m/s^2; arrays or floats):
        ``|slope - db/dxi(mid)| / 2 + kappa |b_mean - b(mid)|``, about the force residual
        per unit mass that :meth:`Plan.check` reads at the interval's midpoint."""
        return 0.5 * abs(slope - d_mid) + self.kappa * abs(b_mean - b_mid)

