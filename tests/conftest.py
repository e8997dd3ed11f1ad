"""Shared test fixtures."""

from __future__ import annotations

from functools import cache

from formulations import load_scenario


@cache
def automaton_plan(name: str, fine: bool = False):
    """The automaton's plan of a built-in scenario, computed once per test session.

    ``fine=True`` refines the scan and sample steps to (L/512, L/1024): the
    change between the two estimates the automaton's own event-location error.
    """
    from automaton import plan_automaton

    sc = load_scenario(name)
    if not fine:
        return plan_automaton(sc)
    return plan_automaton(sc, scan_step=sc.length / 512, sample_step=sc.length / 1024)


def assert_same_plan(fast, ref, scenario, xi_tol: float, t_rel: float) -> None:
    """Two automaton plans of ``scenario`` agree: the same status and transitions
    (source, target, reason), event points within ``xi_tol max(1, L)`` and durations
    within ``t_rel`` relative; a successful ``fast`` passes ``Plan.check()``."""
    import pytest

    assert fast.status == ref.status
    assert [(e.source, e.target, e.reason) for e in fast.events] == \
        [(e.source, e.target, e.reason) for e in ref.events]
    for a, b in zip(fast.events, ref.events, strict=True):
        assert abs(a.xi - b.xi) <= xi_tol * max(1.0, scenario.length)
    assert fast.duration == pytest.approx(ref.duration, rel=t_rel)
    assert fast.check().passes(scenario)


def random_v1_tables(indices) -> dict[int, dict]:
    """Scenario tables ``random_s0_<i>`` as the first random generator drew them
    (seed 0), frozen in tests/data/random_v1: the regression cases found on them
    stay reproducible now that comparisons.random_scenarios draws other terrains."""
    import tomllib
    from pathlib import Path

    folder = Path(__file__).parent / "data" / "random_v1"
    return {i: tomllib.loads((folder / f"random_s0_{i:03d}.toml").read_text(encoding="utf-8"))
            for i in indices}


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    """``mctopp ARGV`` in-process: its exit code, stdout and stderr (pytest's capsys)."""
    from comparisons.cli import main

    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def lipm_flight_text(end_speed: float) -> str:
    """The built-in LIPM with an extra (contact-free) flight stance, as TOML text.

    The flight stance admits nothing on this horizontal path (no force can
    hold the mass up), so a schedule using it is infeasible; the pendulum's
    conserved energy fixes the reachable end speed at 1.2 m/s.
    """
    return f"""
name = "lipm_flight"
mass = 30.0
gravity = [0.0, -9.81]
max_speed = 2.0
start_speed = 1.2
end_speed = {end_speed}
[path]
points = [[-0.3, 1.0], [0.3, 1.0]]
[[contacts]]
name = "foot"
position = [0.0, 0.0]
normal = [0.0, 1.0]
friction = 1.0
max_force = 1000.0
[[stances]]
name = "single_support"
contacts = ["foot"]
[[stances]]
name = "flight"
contacts = []
"""
