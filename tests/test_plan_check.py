"""Plan.check() detects what it should: a known dynamics violation, exactly sized."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import automaton_plan

A_MAX = 2.0  # max_force / mass of the built-in double integrator (m/s^2)


def _expected_residual(plan) -> float:
    """Smallest force residual of eq. (5) over the plan's intervals: the contacts
    give |m u| <= m A_MAX, so an interval with |u_k| > A_MAX leaves m (|u_k| - A_MAX)."""
    excess = np.max(np.abs(plan.accelerations()) - A_MAX)
    return plan.scenario.mass * max(float(excess), 0.0)


def test_check_passes_the_double_integrator_plan():
    plan = automaton_plan("double_integrator")
    report = plan.check()
    # u_k = diff(b) / (2 dxi) differences the integrator's b (rtol 1e-8) over the
    # plan's shortest intervals (next to events), so |u_k| may exceed A_MAX by
    # ~1e-5: check() must report exactly that, to HiGHS' tolerance (1e-7 relative).
    assert report.dynamics_residual == pytest.approx(_expected_residual(plan), rel=1e-6, abs=1e-6)
    assert report.dynamics_residual < 1e-3  # and it is small: m * 1e-4 m/s^2
    assert report.cone_violation < 1e-6
    assert report.invalid_stance == 0


@pytest.mark.parametrize("factor", [1.5, 2.0])
def test_check_sizes_the_violation_of_a_too_fast_profile(factor):
    """Scaling b by ``factor`` scales every acceleration: |u| = 2 factor m/s^2 where
    the contacts give at most a = max_force / mass = 2 m/s^2, so the smallest
    force residual of eq. (5) is m (2 factor - 2) N (mass 10 kg) on the
    intervals of pure acceleration or deceleration."""
    plan = automaton_plan("double_integrator")
    fast = dataclasses.replace(plan, speed=plan.speed * np.sqrt(factor))
    report = fast.check()
    # HiGHS' tolerance (1e-7 relative) on the known answer; the differencing
    # error of u above (1e-5 m/s^2) is scaled by factor as well.
    assert report.dynamics_residual == pytest.approx(_expected_residual(fast), rel=1e-6)
    assert report.dynamics_residual == pytest.approx(
        plan.scenario.mass * A_MAX * (factor - 1.0), rel=1e-4)
    assert report.cone_violation < 1e-6
