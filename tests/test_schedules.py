"""Stance schedules: sources, automaton-derived variants, chatter rules, errors.

The automaton-derived schedules are tested with Plans built here (a known
label sequence on a fine xi grid), so the derivation rules are checked
independently of the automaton's numerics.
"""

from __future__ import annotations

import numpy as np
import pytest

from formulations import load_scenario
from formulations.discretize import uniform_grid
from formulations.errors import ScheduleError
from formulations.oracle.faces import FacesOracle
from formulations.plan import Plan, PlanStatus
from formulations.schedules import (
    Schedule,
    make_schedule,
    schedule_from_entries,
    schedule_from_plan,
)


@pytest.fixture(scope="module")
def gap_hop():
    return load_scenario("gap_hop")


def _plan(sc, breaks, labels, n=1000):
    """A synthetic automaton plan: ``labels[i]`` on ``[breaks[i], breaks[i+1]]``."""
    xi = np.linspace(0.0, sc.length, n + 1)
    mid = 0.5 * (xi[:-1] + xi[1:])
    idx = np.searchsorted(np.asarray(breaks[1:-1]), mid, side="right")
    return Plan(sc, "automaton", PlanStatus.SUCCESS, xi=xi, speed=np.ones(n + 1),
                stance=[labels[i] for i in idx])


def test_single_and_list(gap_hop):
    sc = load_scenario("double_integrator")
    g = uniform_grid(sc, 10)
    s = make_schedule(sc, "single:both", g)
    assert s.stances == ("both",) * 10
    assert s.runs() == [("both", 0.0, pytest.approx(sc.length))]
    # A scenario with one stance needs no automaton for "auto".
    assert make_schedule(sc, "auto", g).stances == s.stances
    g = uniform_grid(gap_hop, 20)
    names = ["start"] * 8 + ["bridge"] * 4 + ["end"] * 8
    assert make_schedule(gap_hop, names, g).switch_nodes.tolist() == [8, 12]


def test_toml_file(gap_hop, tmp_path):
    path = tmp_path / "sched.toml"
    path.write_text('[[schedule]]\nstance = "start"\nuntil = 0.45\n'
                    '[[schedule]]\nstance = "bridge"\nuntil = 0.7\n'
                    '[[schedule]]\nstance = "end"\n')
    g = uniform_grid(gap_hop, 100)
    s = make_schedule(gap_hop, str(path), g)
    mid = g.mid
    expect = np.where(mid < 0.45, "start", np.where(mid < 0.7, "bridge", "end"))
    assert list(s.stances) == expect.tolist()


@pytest.mark.parametrize(("entries", "match"), [
    ([], "no \\[\\[schedule\\]\\] entries"),
    ([{"until": 1.0}], "schedule\\[0\\].stance"),
    ([{"stance": "start", "until": "x"}, {"stance": "end"}], "schedule\\[0\\].until"),
    ([{"stance": "start", "until": 0.5}, {"stance": "bridge", "until": 0.4},
      {"stance": "end"}], "does not increase"),
    ([{"stance": "start", "until": 0.5}, {"stance": "end", "until": 1.0}], "ends before the path"),
    ([{"stance": "nope"}], "unknown stance 'nope'"),
    ([{"stance": "start"}], "stance 'start' is not valid at xi = "),
])
def test_entry_errors(gap_hop, entries, match):
    with pytest.raises(ScheduleError, match=match):
        schedule_from_entries(gap_hop, uniform_grid(gap_hop, 50), entries)


def test_spec_errors(gap_hop, tmp_path):
    g = uniform_grid(gap_hop, 50)
    with pytest.raises(ScheduleError, match="not single:NAME, auto"):
        make_schedule(gap_hop, "whatever", g)
    with pytest.raises(ScheduleError, match="needs a stance name"):
        make_schedule(gap_hop, "single:", g)
    with pytest.raises(ScheduleError, match="stance 'bridge' is not valid at xi = "):
        make_schedule(gap_hop, "single:bridge", g)
    with pytest.raises(ScheduleError, match="cannot read"):
        make_schedule(gap_hop, str(tmp_path / "missing.toml"), g)
    bad = tmp_path / "bad.toml"
    bad.write_text("[[schedule]\n")
    with pytest.raises(ScheduleError, match="not valid TOML"):
        make_schedule(gap_hop, str(bad), g)
    with pytest.raises(ScheduleError, match="intervals"):
        Schedule(g, ("start",) * 3)
    with pytest.raises(ScheduleError, match="different grid"):
        make_schedule(gap_hop, Schedule(uniform_grid(gap_hop, 10), ("start",) * 10), g)


def test_auto_variants_shift_by_one_interval(gap_hop):
    plan = _plan(gap_hop, [0.0, 0.5, 0.8, gap_hop.length], ["start", "bridge", "end"])
    g = uniform_grid(gap_hop, 100)
    nominal = schedule_from_plan(gap_hop, g, plan, "auto")
    after = schedule_from_plan(gap_hop, g, plan, "auto-after")
    before = schedule_from_plan(gap_hop, g, plan, "auto-before")
    k = nominal.switch_nodes
    # The nominal switch is at the grid node nearest the transition point.
    assert np.allclose(g.xi[k], [0.5, 0.8], atol=g.dxi[0] / 2 + 1e-12)
    assert (after.switch_nodes == k + 1).all()
    assert (before.switch_nodes == k - 1).all()
    assert after.stances[k[0]] == "start" and before.stances[k[0] - 1] == "bridge"


def test_auto_shift_clamped_by_validity(gap_hop):
    # 'start' is valid up to xi = 0.6: a switch to 'end' at the first node past 0.6
    # cannot be delayed by one interval, so auto-after keeps the nominal switch.
    g = uniform_grid(gap_hop, 140)
    k = int(np.searchsorted(g.xi, 0.6))
    assert g.mid[k] > 0.6
    plan = _plan(gap_hop, [0.0, g.xi[k] - 0.1 * g.dxi[0], gap_hop.length], ["start", "end"])
    nominal = schedule_from_plan(gap_hop, g, plan, "auto")
    after = schedule_from_plan(gap_hop, g, plan, "auto-after")
    before = schedule_from_plan(gap_hop, g, plan, "auto-before")
    assert nominal.switch_nodes.tolist() == [k]
    assert after.stances == nominal.stances
    assert any("not valid" in note for note in after.notes)
    assert before.switch_nodes.tolist() == [k - 1]


def test_chatter_rules(gap_hop):
    plan = _plan(gap_hop, [0.0, 0.5, 0.6, 0.9, gap_hop.length],
                 ["start", "bridge", "bridge|end", "end"])
    g = uniform_grid(gap_hop, 100)
    best = schedule_from_plan(gap_hop, g, plan, "auto", chatter="bmax")
    alt = schedule_from_plan(gap_hop, g, plan, "auto", chatter="alternate")
    chat = np.flatnonzero((g.mid >= 0.6) & (g.mid < 0.9))
    oracles = {n: FacesOracle(gap_hop, gap_hop.stance(n)) for n in ("bridge", "end")}
    for k in chat:
        hi = {n: o.b_range(np.array([g.mid[k]]))[1][0] for n, o in oracles.items()}
        assert hi[best.stances[k]] == max(hi.values()), f"bmax rule wrong at interval {k}"
    assert [alt.stances[k] for k in chat[:4]] == ["bridge", "end", "bridge", "end"]
    with pytest.raises(ScheduleError, match="chatter rule"):
        schedule_from_plan(gap_hop, g, plan, "auto", chatter="random")


def test_plan_without_labels(gap_hop):
    g = uniform_grid(gap_hop, 20)
    failed = Plan(gap_hop, "automaton", PlanStatus.INFEASIBLE)
    with pytest.raises(ScheduleError, match="no stance labels"):
        schedule_from_plan(gap_hop, g, failed)
    holes = _plan(gap_hop, [0.0, 0.5, gap_hop.length], ["start", ""])
    with pytest.raises(ScheduleError, match="no stance at xi"):
        schedule_from_plan(gap_hop, g, holes)
