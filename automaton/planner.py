"""The hybrid bang-bang automaton of the paper (section IV, Fig. 7): the public entry.

States: AF (accelerate forward with ``u_max``), FF (follow the maximum
velocity curve), SA (search ahead along the MVC for the critical point that
ends a forced-acceleration stretch), DB (decelerate backward with ``u_min``
until the curve meets the forward trajectory, then splice), S, F.

Semantics: the answer is the pointwise-maximal solution of
the differential inclusion ``db/dxi = 2u``, ``u in conv U(xi, b)`` with
``U(xi, b) = union over valid S with b in [b_min,S, b_max,S] of
[u_min,S(xi, b), u_max,S(xi, b)]`` and ``0 < b <= MVC(xi)``.

The package, in reading order (each module's docstring carries its maths and
the robustness rules of the code it holds; every rule was once a loop, a stall
or an infeasible success on seeded random terrains, and the regression
scenarios in ``tests/regressions`` and the fuzz corpus of :mod:`comparisons.fuzz`
keep them):

* :mod:`automaton.machine` -- the state machine (run, reference, splice,
  finish), the revisit rule and why the automaton terminates;
* :mod:`automaton.context` -- validity windows, curve queries (MVC, slopes,
  slices) and the hand-over rules at one point, shared by all parts;
* :mod:`automaton.extremal` -- AF / DB arcs, their events and modes;
* :mod:`automaton.integration` -- RK45 under defect control, output samples
  under chord control;
* :mod:`automaton.scans` -- scans along a curve, sliding modes (chatter);
* :mod:`automaton.follow` -- FF on the MVC and SA's critical points;
* :mod:`automaton.assembly` -- the output samples and the duration;
* :mod:`automaton.states`, :mod:`automaton.tolerances` -- the vocabulary and
  every tolerance with its reason.

Every ``success`` passes :meth:`Plan.check` (``verify=True``, the default),
otherwise it is reported as ``solver_error``.
"""

from __future__ import annotations

import math
import time
from itertools import groupby

import numpy as np

from formulations.errors import MctoppError
from formulations.model import Scenario
from formulations.oracle import Oracle
from formulations.plan import Event, Failure, Plan, PlanStatus, Segment

from .assembly import assemble, duration
from .engine import Engine, make_engine
from .machine import Automaton
from .states import Abort, State

__all__ = ["REFINE", "REFINEMENTS", "RTOL", "plan_automaton"]

# A verified plan that fails is planned again with both steps this many times finer,
# at most this many times (4x and 16x: terrain_s23_082 and 188 pass at 4x), and at an
# RK45 rtol no looser than the default (a looser one samples the arcs only as finely
# as it resolves them: hill_single at rtol 1e-6 failed the check at every step size).
REFINE = 4
REFINEMENTS = 2
RTOL = 1e-8


def plan_automaton(scenario: Scenario, backend: str = "faces", *, scan_step: float | None = None,
                   sample_step: float | None = None, rtol: float = RTOL,
                   oracle: Oracle | None = None, engine: Engine | None = None,
                   verify: bool = True, compiled: bool = True) -> Plan:
    """Minimum-time speed profile by the hybrid bang-bang automaton (paper §IV, Fig. 7).

    Parameters
    ----------
    scenario : the problem.
    backend : oracle backend name (``formulations.oracle.available_backends()``).
    scan_step : step (m) of the scans along sliding curves (FF, SA, chatter in
        AF/DB); default ``L / 128``. Events are located by Brent's method
        inside a step; features narrower than a step can be missed, except
        where FF's or a sliding mode's margins fail at an output sample
        inside a step with a kink or a change of holding stances
        (:meth:`automaton.scans.Scans.dip` ends the piece there), and SA's, which
        are read at ``sample_step`` inside every step.
    sample_step : largest spacing (m) of the output samples; default ``L / 512``.
    rtol : relative tolerance of the RK45 integration of AF and DB.
    oracle : reuse an already-built :class:`Oracle` (its build time is then not counted).
    engine : a custom slice engine (:class:`automaton.engine.Engine`: analytic
        polygons in tests); by default the fast path of the oracle's backend.
    verify : run :meth:`Plan.check` on a success (one LP per output interval,
        ~0.3-1 s; its report is kept on the plan) and return ``solver_error``
        instead if it does not pass the standard tolerances
        (:func:`formulations.plan.check_tolerances`): the automaton is the
        reference of every bound, so it never reports an infeasible profile as
        a success. With ``verify``, a ``solver_error`` (a failed check, or a
        failure of the automaton itself) is planned again with both steps
        ``REFINE`` times finer, up to ``REFINEMENTS`` times, and at an ``rtol``
        no looser than ``RTOL``: a feature narrower than the steps (a margin's
        dip between two samples, terrain_s23_082) is resolved there;
        ``extras["refinement"]`` is the factor of the plan returned (1: the steps
        given), ``extras["rtol"]`` its rtol, and ``solve_time`` counts every attempt.
        ``False`` for timing the planner alone (the benchmarks): one attempt.
    compiled : use the compiled kernels (:mod:`automaton.kernels`) where the engine
        has them (the planar ``faces`` engine): FF / SA / sliding queries and the
        AF / DB arcs (scipy's RK45, compiled). ``False``: every query through the
        engine's Python methods and every arc through ``scipy.integrate.solve_ivp``
        -- the same plan to rounding (``tests/test_kernels.py``), for cross-checks.

    Returns
    -------
    Plan with method ``"automaton"``: dense samples ``xi``, ``speed``, one stance
    label per interval (``"A|B"`` for chatter), segments with the automaton
    state, the transition log, ``failure`` when infeasible, ``solve_time``
    (s, including building the oracle unless one was passed in) and ``backend``.
    """
    t0 = time.perf_counter()
    L = scenario.length
    scan, sample = scan_step or L / 128, sample_step or L / 512
    factor = 1
    first = None  # the attempt at the steps given
    while True:
        rtol_now = rtol if factor == 1 else min(rtol, RTOL)
        plan, oracle = _plan_once(scenario, backend, scan / factor, sample / factor, rtol_now,
                                  oracle, engine, verify, compiled)
        if first is None:
            first = plan
        if plan.status is not PlanStatus.SOLVER_ERROR or not verify \
                or factor >= REFINE**REFINEMENTS:
            break
        factor *= REFINE  # the next attempt reuses this one's oracle
    if plan.status is PlanStatus.SOLVER_ERROR and plan is not first:
        reason = f"{first.failure.reason}; at {factor}x finer steps: {plan.failure.reason}"
        first.failure = Failure(first.failure.xi, reason)
        plan = first
    plan.extras["refinement"] = factor
    plan.extras["rtol"] = rtol if plan is first else rtol_now
    plan.build_time = first.build_time
    plan.solve_time = time.perf_counter() - t0
    return plan


def _plan_once(scenario: Scenario, backend: str, scan_step: float, sample_step: float,
               rtol: float, oracle: Oracle | None, engine: Engine | None, verify: bool,
               compiled: bool, probe_events: bool = True) -> tuple[Plan, Oracle]:
    """One attempt of :func:`plan_automaton` at the steps given: the plan, and the
    oracle it built or was given (for the next attempt). ``probe_events``: the arcs'
    defect control also redoes steps whose events cross inside them and back (off:
    the rule before it, for comparisons)."""
    t0 = time.perf_counter()
    L = scenario.length
    if engine is None:
        if oracle is None:
            oracle = Oracle(scenario, backend)
        engine = make_engine(oracle)
    else:
        oracle = engine.oracle
    t_build = time.perf_counter() - t0
    auto = Automaton(scenario, engine, scan_step, sample_step, rtol, compiled, probe_events)
    try:
        try:
            pieces = auto.run()
        except MctoppError as exc:  # an oracle/LP failure: a status, never an exception
            raise Abort(auto.events[-1].xi if auto.events else 0.0, f"oracle failed: {exc}",
                        PlanStatus.SOLVER_ERROR) from exc
    except Abort as exc:
        if not auto.events or auto.events[-1].target != State.F:
            source = auto.events[-1].target if auto.events else str(State.AF)
            auto.events.append(Event(float(exc.xi), 0.0, source, str(State.F),
                                     "zero or min speed"))
        return Plan(scenario=scenario, method="automaton", status=exc.status,
                    failure=Failure(float(exc.xi), exc.reason), events=auto.events,
                    solve_time=time.perf_counter() - t0, build_time=t_build,
                    backend=getattr(oracle, "backend", None),
                    extras={"oracle_evaluations": engine.evaluations,
                            "trace": auto.trace}), oracle
    xi_a, b_a, d_left, d_right, fid, fn_list, labels, states = assemble(pieces, L)
    T = duration(xi_a, np.maximum(b_a, 0.0), d_left, d_right, fid, fn_list)
    speed = np.sqrt(np.maximum(b_a, 0.0))
    segments = []
    k = 0
    for (st, lab), run in groupby(zip(states, labels, strict=True)):
        n = len(list(run))
        segments.append((str(st), xi_a[k], xi_a[k + n], lab))
        k += n
    plan = Plan(scenario=scenario, method="automaton", status=PlanStatus.SUCCESS, xi=xi_a,
                speed=speed, stance=labels, events=auto.events, duration=T,
                segments=[Segment(s, float(a), float(c), lab) for s, a, c, lab in segments],
                solve_time=time.perf_counter() - t0, build_time=t_build,
                backend=getattr(oracle, "backend", None),
                extras={"oracle_evaluations": engine.evaluations, "trace": auto.trace})
    if verify:
        report = plan.check()
        if not report.passes(scenario):
            reason = (f"plan fails Plan.check(): dynamics residual {report.dynamics_residual:.3g}"
                      f", cone violation {report.cone_violation:.3g}, speed excess "
                      f"{report.speed_excess:.3g} m/s, {report.invalid_stance} invalid stance "
                      f"intervals (worst at xi = {report.worst_xi:.6g} m)")
            xi_bad = report.worst_xi if math.isfinite(report.worst_xi) else 0.0
            return Plan(scenario=scenario, method="automaton", status=PlanStatus.SOLVER_ERROR,
                        failure=Failure(float(xi_bad), reason), events=auto.events,
                        solve_time=time.perf_counter() - t0, build_time=t_build,
                        backend=getattr(oracle, "backend", None),
                        extras={"oracle_evaluations": engine.evaluations, "trace": auto.trace,
                                "rejected": plan}), oracle
    return plan, oracle


