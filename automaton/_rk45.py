"""Scalar Dormand-Prince RK45 with dense output and terminal events (plain floats).

A line-by-line port of ``scipy.integrate.solve_ivp(method="RK45",
dense_output=True, events=...)`` restricted to one state variable, the case
of the automaton's AF/DB extremals ``db/deta = 2 p(xi, b)``: same Butcher
tableau, error estimator and dense-output matrix (read from
:class:`scipy.integrate.RK45`), same initial-step rule (Hairer, Norsett and
Wanner, Sec. II.4), same step-size control (safety 0.9, factors in
[0.2, 10], no growth right after a rejection), same event detection (sign
change in the requested direction between accepted steps) and location
(``brentq`` on the step's dense output, ``xtol = rtol = 4 eps``). On a
1-vector numpy's per-call overhead dominates scipy's solver (~100 µs per
step); plain floats remove it. Results agree with scipy's to rounding
(sums in a different order), i.e. far below the integration tolerance.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import RK45
from scipy.optimize import brentq

_EPS = float(np.finfo(float).eps)
_SAFETY = 0.9
_MIN_FACTOR = 0.2
_MAX_FACTOR = 10.0
_C = [float(v) for v in RK45.C]
_A = [[float(v) for v in row] for row in RK45.A]
_B = [float(v) for v in RK45.B]
_E = [float(v) for v in RK45.E]
_P = np.asarray(RK45.P, float)  # (7, 4)
_EXPONENT = -1.0 / (RK45.error_estimator_order + 1)
_ORDER = RK45.error_estimator_order


class DenseSolution:
    """Piecewise quartic dense output, vectorised like scipy's ``OdeSolution``."""

    def __init__(self, ts: list[float], t_old: list[float], h: list[float], y_old: list[float],
                 Q: list[np.ndarray]):
        self.ts = np.asarray(ts)
        self.t_old = np.asarray(t_old)
        self.h = np.asarray(h)
        self.y_old = np.asarray(y_old)
        self.Q = np.asarray(Q).reshape(-1, 4)
        self.n = len(t_old)

    def __call__(self, t) -> np.ndarray:
        """``y(t)`` of shape ``(1,) + t.shape`` (as ``OdeSolution`` for one state)."""
        t = np.asarray(t, float)
        seg = np.clip(np.searchsorted(self.ts, t, side="left") - 1, 0, self.n - 1)
        h = self.h[seg]
        x = (t - self.t_old[seg]) / h
        Q = self.Q[seg]
        poly = x * (Q[..., 0] + x * (Q[..., 1] + x * (Q[..., 2] + x * Q[..., 3])))
        return (self.y_old[seg] + h * poly)[None]


class Result:
    def __init__(self):
        self.t = None
        self.y = None
        self.sol = None
        self.t_events = None
        self.status = 0
        self.message = ""


def _step_poly(K: list[float]) -> np.ndarray:
    return np.asarray(K) @ _P


def solve(fun, span: float, y0: float, rtol: float, atol: float, events: list) -> Result:
    """Integrate ``y' = fun(t, y)`` (floats) on ``[0, span]`` with terminal events.

    ``events[i](t, [y])`` with attribute ``direction`` (sign change sought);
    every event is terminal (the automaton's use). Returns ``t`` (accepted
    step ends, the last one replaced by the first event root), ``y`` (shape
    ``(1, n)``), ``sol`` (dense output), ``t_events`` and ``status`` (0: end
    reached, 1: terminal event, -1: step size too small).
    """
    t, y = 0.0, float(y0)
    f = fun(t, y)
    t_bound = float(span)
    # Initial step (scipy.integrate._ivp.common.select_initial_step, one state).
    if t_bound == 0.0:
        h_abs = 0.0
    else:
        scale = atol + abs(y) * rtol
        d0, d1 = abs(y / scale), abs(f / scale)
        h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
        h0 = min(h0, t_bound)
        f1 = fun(t + h0, y + h0 * f)
        d2 = abs((f1 - f) / scale) / h0
        if d1 <= 1e-15 and d2 <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / max(d1, d2)) ** (1.0 / (_ORDER + 1))
        h_abs = min(100 * h0, h1, t_bound)
    dirs = [getattr(ev, "direction", 0) for ev in events]
    g = [ev(t, [y]) for ev in events]
    ts, ys = [t], [y]
    seg_t, seg_h, seg_y, seg_q = [], [], [], []
    t_events = [[] for _ in events]
    res = Result()
    status = None
    C, A, B, E = _C, _A, _B, _E
    while status is None:
        if t == t_bound:
            status = 0
            break
        min_step = 10 * abs(math.nextafter(t, math.inf) - t)
        if h_abs < min_step:
            h_abs = min_step
        accepted = rejected = False
        while not accepted:
            if h_abs < min_step:
                res.message = "Required step size is less than spacing between numbers."
                status = -1
                break
            t_new = t + h_abs
            if t_new - t_bound > 0:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            K = [f, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            for s in range(1, 6):
                a = A[s]
                dy = 0.0
                for q in range(s):
                    dy += a[q] * K[q]
                K[s] = fun(t + C[s] * h, y + dy * h)
            acc = 0.0
            for q in range(6):
                acc += B[q] * K[q]
            y_new = y + h * acc
            f_new = fun(t + h, y_new)
            K[6] = f_new
            err = 0.0
            for q in range(7):
                err += K[q] * E[q]
            scale = atol + max(abs(y), abs(y_new)) * rtol
            error_norm = abs(err * h / scale)
            if error_norm < 1:
                factor = _MAX_FACTOR if error_norm == 0 else min(
                    _MAX_FACTOR, _SAFETY * error_norm ** _EXPONENT)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                h_abs *= max(_MIN_FACTOR, _SAFETY * error_norm ** _EXPONENT)
                rejected = True
        if status == -1:
            break
        t_old, y_old = t, y
        t, y, f = t_new, y_new, f_new
        if t == t_bound:
            status = 0
        Q = _step_poly(K)
        seg_t.append(t_old)
        seg_h.append(h)
        seg_y.append(y_old)
        seg_q.append(Q)
        q0, q1, q2, q3 = (float(v) for v in Q)

        def dense(tt, t_old=t_old, h=h, y_old=y_old, q0=q0, q1=q1, q2=q2, q3=q3):
            x = (tt - t_old) / h
            return y_old + h * (x * (q0 + x * (q1 + x * (q2 + x * q3))))

        g_new = [ev(t, [y]) for ev in events]
        active = [i for i in range(len(events))
                  if (dirs[i] > 0 and g[i] <= 0 <= g_new[i])
                  or (dirs[i] < 0 and g[i] >= 0 >= g_new[i])
                  or (dirs[i] == 0 and ((g[i] <= 0 <= g_new[i]) or (g[i] >= 0 >= g_new[i])))]
        if active:
            roots = [brentq(lambda tt, ev=events[i]: ev(tt, [dense(tt)]), t_old, t,
                            xtol=4 * _EPS, rtol=4 * _EPS) for i in active]
            # All events are terminal: the first root (lowest index on ties, as
            # scipy's argsort on so few entries) ends the integration and is the
            # only one recorded, as in scipy's handle_events.
            first = min(range(len(active)), key=lambda r: roots[r])
            t_events[active[first]].append(roots[first])
            status = 1
            t = roots[first]
            y = dense(t)
        g = g_new
        if len(ts) > 1 and ts[-1] == t:
            seg_t.pop()
            seg_h.pop()
            seg_y.pop()
            seg_q.pop()
        else:
            ts.append(t)
            ys.append(y)
    res.status = status
    res.t = np.asarray(ts)
    res.y = np.asarray(ys)[None]
    res.t_events = [np.asarray(te) for te in t_events]
    if seg_t:
        res.sol = DenseSolution(ts, seg_t, seg_h, seg_y, seg_q)
    else:
        res.sol = DenseSolution([0.0, 0.0], [0.0], [1.0], [float(y0)], [np.zeros(4)])
    return res
