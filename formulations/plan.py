"""The Plan: the one result type every formulation returns.

A plan is a phase-space profile sampled at arc lengths ``xi_0 = 0 < ... <
xi_N = L`` with speeds ``s_k = xi_dot(xi_k)`` and one stance label per
interval (``"A|B"`` for a chattering interval, ``""`` where no plan exists).
Between samples the path acceleration is taken constant,
``u_k = (s_{k+1}^2 - s_k^2) / (2 dxi_k)``, which is exact for the Lipp-Boyd
discretisation and second-order accurate for a dense automaton profile; the
time law follows as ``dt_k = 2 dxi_k / (s_k + s_{k+1})`` (:mod:`formulations.timelaw`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np

from .dynamics import stance_rows
from .model import Scenario, Stance
from .timelaw import sample_times, traversal_time

CHATTER_SEPARATOR = "|"


class PlanStatus(StrEnum):
    """Outcome of a planning run (cf. toppra's ParameterizationReturnCode)."""

    SUCCESS = "success"
    INFEASIBLE = "infeasible"
    TIME_LIMIT = "time_limit"
    SOLVER_ERROR = "solver_error"


@dataclass(frozen=True)
class Event:
    """One automaton transition (paper Fig. 7): where, at what speed, why."""

    xi: float
    speed: float
    source: str
    target: str
    reason: str

    def to_dict(self) -> dict[str, Any]:
        return {"xi": self.xi, "speed": self.speed, "from": self.source,
                "to": self.target, "reason": self.reason}


@dataclass(frozen=True)
class Segment:
    """A labelled piece of the final profile: automaton state and stance label."""

    state: str
    xi_start: float
    xi_end: float
    stance: str


@dataclass(frozen=True)
class Failure:
    """Where and why a path is untraversable."""

    xi: float
    reason: str

    def to_dict(self) -> dict[str, Any]:
        return {"xi": self.xi, "reason": self.reason}


@dataclass(frozen=True)
class FeasibilityReport:
    """Independent check of a plan against the model (forces re-derived by LP).

    ``dynamics_residual``: worst residual of (4), (5) in N or N m at interval
    midpoints; ``cone_violation``: worst violation of (1), (2) by the
    re-derived multipliers; ``speed_excess``: worst ``s - s_max`` (m/s);
    ``invalid_stance``: intervals whose label uses a stance outside its
    validity at the midpoint.
    """

    dynamics_residual: float
    cone_violation: float
    speed_excess: float
    invalid_stance: int
    worst_xi: float

    def ok(self, force_tol: float, speed_tol: float = 1e-9) -> bool:
        return (self.dynamics_residual <= force_tol and self.cone_violation <= force_tol
                and self.speed_excess <= speed_tol and self.invalid_stance == 0)

    def passes(self, scenario: Scenario) -> bool:
        """:meth:`ok` with the toolkit's standard tolerances (:func:`check_tolerances`)."""
        return self.ok(*check_tolerances(scenario))

    def to_dict(self, scenario: Scenario) -> dict[str, Any]:
        """The ``"check"`` object of ``mctopp plan --json`` (``ok`` by :meth:`passes`)."""
        return {"dynamics_residual": self.dynamics_residual,
                "cone_violation": self.cone_violation, "speed_excess": self.speed_excess,
                "invalid_stance": self.invalid_stance,
                "worst_xi": _finite_or_none(self.worst_xi), "ok": self.passes(scenario)}


# Standard tolerances of Plan.check() (the bar an automaton "success" must pass).
# Forces: 1e-3 of the weight m |g| (of m * 1 m/s^2 when g = 0). The check re-derives
# forces at interval midpoints with the interval's constant u and the mean b, so an
# exact profile sampled at spacing h leaves a residual O(m h^2 (|b''| + |u''|));
# at the automaton's default sample step L/512 the built-ins measure <= 8e-4 m|g|
# (hill_single, on its curved MVC) and the discretised methods <= 1e-5 N.
CHECK_FORCE_REL = 1e-3
# Speed: 1e-9 relative to s_max (profiles on the cap carry rounding of b = s_max^2).
CHECK_SPEED_REL = 1e-9


def check_tolerances(scenario: Scenario) -> tuple[float, float]:
    """``(force_tol, speed_tol)`` in N (N m) and m/s for :meth:`FeasibilityReport.ok`."""
    weight_scale = scenario.mass * max(float(np.linalg.norm(scenario.gravity)), 1.0)
    return CHECK_FORCE_REL * weight_scale, CHECK_SPEED_REL * max(1.0, scenario.max_speed)


@dataclass
class Plan:
    """A speed profile along the path with its stances, from any method."""

    scenario: Scenario
    method: str
    status: PlanStatus
    xi: np.ndarray = field(default_factory=lambda: np.zeros(0))
    speed: np.ndarray = field(default_factory=lambda: np.zeros(0))
    stance: list[str] = field(default_factory=list)
    duration: float | None = None
    events: list[Event] = field(default_factory=list)
    segments: list[Segment] = field(default_factory=list)
    failure: Failure | None = None
    solve_time: float = 0.0
    build_time: float = 0.0
    grid: int | None = None
    backend: str | None = None
    extras: dict[str, Any] = field(default_factory=dict)
    # Plan.check()'s report, computed once (a plan is not changed after it is made).
    _report: FeasibilityReport | None = field(default=None, init=False, repr=False,
                                              compare=False)

    def __post_init__(self) -> None:
        self.xi = np.asarray(self.xi, dtype=float)
        self.speed = np.asarray(self.speed, dtype=float)
        if self.status is PlanStatus.SUCCESS and self.duration is None and len(self.xi) > 1:
            self.duration = traversal_time(self.xi, self.speed)

    @property
    def ok(self) -> bool:
        return self.status is PlanStatus.SUCCESS

    # -- time law -----------------------------------------------------------
    @property
    def b(self) -> np.ndarray:
        """Squared speed ``b = xi_dot^2`` at the samples (m^2/s^2)."""
        return self.speed**2

    def accelerations(self) -> np.ndarray:
        """``u_k`` per interval (m/s^2), constant within an interval."""
        return np.diff(self.b) / (2.0 * np.diff(self.xi))

    def times(self) -> np.ndarray:
        """Time at each sample, ``t_0 = 0`` (s), by the chord rule of
        :mod:`formulations.timelaw` (exact for constant ``u_k``). Infinite past a
        zero-speed interval."""
        return sample_times(self.xi, self.speed)

    def time_at(self, xi: np.ndarray | float) -> np.ndarray:
        """``t(xi)``: exact inside an interval for constant ``u_k``."""
        xi = np.clip(np.asarray(xi, dtype=float), self.xi[0], self.xi[-1])
        k = np.clip(np.searchsorted(self.xi, xi, side="right") - 1, 0, len(self.xi) - 2)
        s0 = self.speed[k]
        b_here = np.maximum(self.b[k] + 2.0 * self.accelerations()[k] * (xi - self.xi[k]), 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = 2.0 * (xi - self.xi[k]) / (s0 + np.sqrt(b_here))
        return self.times()[k] + np.where(xi > self.xi[k], dt, 0.0)

    def state_at_time(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(xi, xi_dot, interval index)`` at times ``t`` (constant ``u`` per interval)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration or 0.0)
        times = self.times()
        k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(self.xi) - 2)
        tau = t - times[k]
        u = self.accelerations()[k]
        xi = np.minimum(self.xi[k] + self.speed[k] * tau + 0.5 * u * tau**2, self.xi[k + 1])
        speed = np.maximum(self.speed[k] + u * tau, 0.0)
        return xi, speed, k

    def resample(self, t: np.ndarray) -> dict[str, Any]:
        """CoM position ``x(t)``, velocity ``x_dot(t)`` and contact forces ``f_i(t)``.

        Forces come from the oracle's LP at each time with the interval's
        stance (a chattering interval reports the time-averaged force of its
        convex combination). Returns ``{"t", "xi", "x", "x_dot", "forces"}``
        with ``forces[name]`` of shape ``(len(t), dim)`` in newtons.
        """
        from .oracle.lp import admissible_residual

        sc = self.scenario
        xi, speed, k = self.state_at_time(t)
        pos, tangent, _ = sc.path.evaluate(xi)
        forces = {c.name: np.zeros((len(xi), sc.dim)) for c in sc.contacts}
        u = self.accelerations()
        for i, (x_i, s_i, k_i) in enumerate(zip(xi, speed, k, strict=True)):
            stances = self.interval_stances(int(k_i))
            if not stances:
                continue
            _, phi = admissible_residual(sc, stances, float(x_i), float(u[k_i]), float(s_i**2))
            _add_contact_forces(forces, stances, phi, i)
        return {"t": np.asarray(t, float), "xi": xi, "x": pos,
                "x_dot": tangent * speed[:, None], "forces": forces}

    def interval_stances(self, k: int) -> list[Stance]:
        label = self.stance[k] if k < len(self.stance) else ""
        if not label:
            return []
        return [self.scenario.stance(n) for n in label.split(CHATTER_SEPARATOR)]

    # -- verification -------------------------------------------------------
    def check(self) -> FeasibilityReport:
        """Re-derive forces at interval midpoints and report the worst violations.

        One LP per interval (HiGHS, :func:`formulations.oracle.lp.batch_residual`),
        independent of the method that made the plan; computed once per plan. The
        LPs of all intervals of one stance label are built at once
        (:func:`formulations.dynamics.residual_lp_batch`, the same arrays as
        :func:`formulations.dynamics.residual_lp` per interval) and solved in
        interval order on one cleared solver.
        """
        if self._report is None:
            self._report = self._check()
        return self._report

    def _check(self) -> FeasibilityReport:
        from .dynamics import residual_lp_batch
        from .oracle.lp import batch_residual, residual_highs

        sc = self.scenario
        mid = 0.5 * (self.xi[:-1] + self.xi[1:])
        b_mid = 0.5 * (self.b[:-1] + self.b[1:])
        u = self.accelerations()
        # The intervals of each stance label (one stance, or chattering ones), and
        # each label's residual LPs at all its midpoints in one vectorised build
        # (eqs. (4), (5) in one path evaluation, the matrices as one dense block:
        # assembling a sparse matrix per interval was over half the check's time).
        groups: dict[str, list[int]] = {}
        rows: dict[str, list[int]] = {}  # the intervals of each stance, in any label
        for k in range(len(mid)):
            if k < len(self.stance) and self.stance[k]:
                groups.setdefault(self.stance[k], []).append(k)
                for name in self.stance[k].split(CHATTER_SEPARATOR):
                    rows.setdefault(name, []).append(k)
        dyn = {name: (stance_rows(sc, sc.stance(name), mid[ks]), {k: i for i, k in
                                                                   enumerate(ks)})
               for name, ks in rows.items()}
        where: dict[int, tuple[str, int]] = {}
        batches: dict[str, tuple[Any, Any, list[np.ndarray]]] = {}
        for label, ks in groups.items():
            stances = self.interval_stances(ks[0])
            dyns = [dyn[s.name][0].take([dyn[s.name][1][k] for k in ks]) for s in stances]
            batches[label] = (_cone_layout(stances),
                              residual_lp_batch(dyns, u[ks], b_mid[ks]),
                              [sc.is_valid(s, mid[ks]) for s in stances])
            where.update((k, (label, i)) for i, k in enumerate(ks))
        highs = residual_highs()  # one solver, cleared per interval (not rebuilt)
        worst = (0.0, 0.0)
        worst_xi = float("nan")
        invalid = 0
        for k in range(len(mid)):
            if k not in where:
                invalid += 1
                continue
            label, i = where[k]
            layout, batch, valid = batches[label]
            if not all(bool(v[i]) for v in valid):
                invalid += 1
            residual, phi = batch_residual(batch, i, float(mid[k]), highs)
            cone = _cone_violation(phi, layout)
            if max(residual, cone) > max(worst):
                worst_xi = float(mid[k])
            worst = (max(worst[0], residual), max(worst[1], cone))
        excess = float(np.max(self.speed - sc.max_speed)) if len(self.speed) else 0.0
        return FeasibilityReport(worst[0], worst[1], max(excess, 0.0), invalid, worst_xi)

    # -- output ---------------------------------------------------------------
    def to_dict(self, check: bool = False) -> dict[str, Any]:
        """The JSON object of ``mctopp plan --json``.

        ``check=True`` adds ``"check"``: :meth:`check` as
        :meth:`FeasibilityReport.to_dict` (one LP per interval, so not free), or
        ``None`` when the plan is not a success.
        """
        out = {
            "scenario": self.scenario.name,
            "method": self.method,
            "status": self.status.value,
            "duration": _finite_or_none(self.duration),
            "xi": [float(v) for v in self.xi],
            "speed": [float(v) for v in self.speed],
            "stance": list(self.stance),
            "failure": self.failure.to_dict() if self.failure else None,
            "events": [e.to_dict() for e in self.events],
            "solve_time": self.solve_time,
            "grid": self.grid,
        }
        if check:
            out["check"] = (self.check().to_dict(self.scenario)
                            if self.ok and len(self.xi) > 1 else None)
        return out

    def to_json(self, check: bool = False) -> str:
        return json.dumps(self.to_dict(check=check))

    def summary(self) -> str:
        """A short human-readable account (used by ``mctopp plan``)."""
        lines = [f"{self.scenario.name} / {self.method}: {self.status.value}"]
        if self.duration is not None and math.isfinite(self.duration):
            lines.append(f"  duration   {self.duration:.6f} s")
        if self.failure:
            lines.append(f"  failure    at xi = {self.failure.xi:.4f} m: {self.failure.reason}")
        from .timeline import stance_sequence  # timeline imports this module

        used = stance_sequence(list(self.stance))
        if used:
            lines.append("  stances    " + used)
        for e in self.events:
            lines.append(f"  {e.source:>2} -> {e.target:<2} at xi = {e.xi:.4f} m, "
                         f"speed {e.speed:.4f} m/s: {e.reason}")
        lines.append(f"  solve time {self.solve_time * 1e3:.2f} ms")
        return "\n".join(lines)


def _finite_or_none(value: float | None) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return float(value)


def _cone_layout(stances: list) -> list[tuple[int, list[np.ndarray]]]:
    """Per stance: its number of generators and each contact's generator mask."""
    out = []
    for stance in stances:
        n = stance.generators.shape[1] if stance.contacts else 0
        owner = stance.generator_contact
        out.append((n, [owner == i for i in range(len(stance.contacts))]))
    return out


def _cone_violation(phi: np.ndarray | None,
                    layout: list[tuple[int, list[np.ndarray]]]) -> float:
    """Worst violation of (1) and of (2) (summed over chattering stances) of the forces
    ``phi`` of the stances whose :func:`_cone_layout` is ``layout``."""
    if phi is None or phi.size == 0:
        return 0.0
    worst = float(max(0.0, -phi.min()))
    offset = 0
    for n, masks in layout:
        for mask in masks:
            worst = max(worst, float(phi[offset:offset + n][mask].sum() - 1.0))
        offset += n
    return worst


def _add_contact_forces(forces: dict, stances: list, phi: np.ndarray | None, row: int) -> None:
    if phi is None:
        return
    offset = 0
    for stance in stances:
        n = stance.generators.shape[1] if stance.contacts else 0
        owner = stance.generator_contact
        block = phi[offset:offset + n]
        for i, contact in enumerate(stance.contacts):
            forces[contact.name][row] += contact.generators @ block[owner == i]
        offset += n
