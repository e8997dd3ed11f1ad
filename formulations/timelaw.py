"""The time law ``T = int_0^L dxi / xi_dot = int_0^L dxi / sqrt(b(xi))`` on sampled profiles.

A profile is sampled at ``xi_0 < ... < xi_N`` (m) with speeds ``s_k =
sqrt(b_k)`` (m/s). Every plan of the toolkit reads its samples the same way:
the path acceleration is constant on each interval, ``u_k = (b_{k+1} - b_k) /
(2 dxi_k)``, i.e. ``b`` is *linear* in ``xi`` between samples (exactly the
Lipp-Boyd discretisation's kinematics ``b_{k+1} - b_k = 2 a_k dxi_k``). Then
the integral over one interval is, in closed form,

    dt_k = int dxi / sqrt(b_k + (b_{k+1} - b_k) t / dxi_k) = 2 dxi_k / (s_k + s_{k+1})

(the *chord rule*; the SOCP's objective is the same expression in ``c_k``).
It is exact for piecewise-linear ``b``: constant ``b`` gives ``dxi / s``,
and a profile at rest at an end (``s_0 = 0``) has the finite time of uniform
acceleration from rest. A zero-speed interval (``s_k = s_{k+1} = 0``) takes
infinite time.

:func:`interval_times`, :func:`traversal_time` and :func:`sample_times` are
that rule; :meth:`formulations.plan.Plan.times` and the ``duration`` of the
discretised methods (SOCP, toppra, mixed-integer, relaxation) use it.
:func:`gauss_legendre_time` integrates a known smooth ``b(xi)`` (an ODE's
dense output) by Gauss-Legendre quadrature per interval instead: exact for
``1 / sqrt(b)`` polynomial of degree ``2 n - 1``, with an error that falls
like ``dxi^(2 n)`` otherwise (not for an interval touching ``b = 0``, where
the integrand is singular: keep the chord rule there).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def interval_times(xi: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """``dt_k = 2 dxi_k / (s_k + s_{k+1})`` per interval (s); ``inf`` at zero speed."""
    s = np.asarray(speed, float)
    with np.errstate(divide="ignore"):
        return 2.0 * np.diff(np.asarray(xi, float)) / (s[:-1] + s[1:])


def sample_times(xi: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """Time at each sample, ``t_0 = 0`` (s): the cumulative :func:`interval_times`."""
    return np.concatenate([[0.0], np.cumsum(interval_times(xi, speed))])


def traversal_time(xi: np.ndarray, speed: np.ndarray) -> float:
    """``T`` of the samples by the chord rule (exact for ``b`` linear between samples).

    The last of :func:`sample_times` (a running sum, so ``T`` is the time of the
    last sample to the last bit).
    """
    if len(xi) < 2:
        return 0.0
    return float(sample_times(xi, speed)[-1])


def traversal_time_b(xi: np.ndarray, b: np.ndarray) -> float:
    """:func:`traversal_time` from ``b`` (m^2/s^2; negative rounding noise read as 0)."""
    return traversal_time(xi, np.sqrt(np.maximum(np.asarray(b, float), 0.0)))


def gauss_legendre_time(xi: np.ndarray, b_of_xi: Callable[[np.ndarray], np.ndarray],
                        nodes: int = 5) -> np.ndarray:
    """Per-interval ``int dxi / sqrt(b)`` with ``nodes``-point Gauss-Legendre (s).

    ``b_of_xi`` evaluates the smooth profile ``b(xi)`` (m^2/s^2) on an array
    of arc lengths; intervals touching ``b = 0`` need :func:`interval_times`.
    """
    x_gl, w_gl = np.polynomial.legendre.leggauss(int(nodes))
    xi = np.asarray(xi, float)
    h = np.diff(xi)
    at = xi[:-1, None] + h[:, None] * (0.5 * (x_gl + 1.0))[None, :]
    bb = np.asarray(b_of_xi(at.ravel()), float).reshape(at.shape)
    with np.errstate(divide="ignore"):
        return 0.5 * h * np.sum(w_gl[None, :] / np.sqrt(bb), axis=1)
