"""The Python API (``import mctopp``): known answers, agreement with the command
line, the registry it reports, and its errors."""

from __future__ import annotations

import dataclasses
import json
from importlib import resources

import numpy as np
import pytest
from conftest import lipm_flight_text, run_cli

import mctopp
from comparisons import methods as method_layer
from formulations.scenario_io import parse_scenario


def test_double_integrator_known_answer():
    # u in [-2, 2] m/s^2 from rest to rest: bang-bang, T = 2 sqrt(L / a) with a = 2;
    # the automaton is exact up to its root finding (rtol 1e-8; 1e-6 as the harness).
    sc = mctopp.load_scenario("double_integrator")
    plan = mctopp.plan(sc)
    assert plan.status is mctopp.PlanStatus.SUCCESS and plan.method == "automaton"
    assert plan.duration == pytest.approx(2.0 * np.sqrt(sc.length / 2.0), rel=1e-6)


def test_capped_trapezoid_socp_by_name():
    # switches at xi = 0.25 and 0.75 are grid nodes at N = 200: the SOCP is exact
    # (T = 1.5 s) to its solver tolerance (1e-9 on b; 1e-7 s, as tests/test_socp.py)
    plan = mctopp.plan("double_integrator_capped", "socp", grid=200)
    assert plan.ok and abs(plan.duration - 1.5) <= 1e-7
    assert plan.check().ok(1e-6)


@pytest.mark.parametrize("method", ["socp", "toppra"])
def test_agrees_with_the_cli_json(capsys, method):
    # the same code path (run_method, the auto schedule resolved from the automaton):
    # bit-identical durations and schedules
    code, out, _ = run_cli(capsys, "plan", "gap_hop", "--method", method, "--json")
    cli = json.loads(out)
    plan = mctopp.plan("gap_hop", method)
    assert code == 0 and cli["status"] == plan.status.value == "success"
    assert cli["duration"] == plan.duration
    assert cli["stance"] == list(plan.stance)


def test_auto_schedule_of_an_untraversable_path_is_a_verdict():
    sc = parse_scenario(lipm_flight_text(end_speed=1.0))
    for method in ("socp", "toppra", "copp"):
        plan = mctopp.plan(sc, method, grid=50)
        assert plan.status is mctopp.PlanStatus.INFEASIBLE
        assert plan.failure.reason.startswith("automaton: ")


def test_methods_and_backends_come_from_the_registries():
    names = [m.name for m in mctopp.methods()]
    assert names == method_layer.METHODS.names() == ["automaton", "socp", "toppra", "copp", "mi",
                                                     "relaxation"]
    # every dependency is in pyproject.toml, so everything is available here
    assert all(m.available and m.missing is None for m in mctopp.methods())
    kinds = {(b.kind, b.name) for b in mctopp.backends()}
    assert {("oracle backend", "faces"), ("SOCP backend", "casadi"),
            ("MI solver", "relax-round")} <= kinds


def test_unavailable_entry_names_its_install_hint(monkeypatch):
    entry = dataclasses.replace(method_layer.METHODS["toppra"], modules=("no_such_module_x",))
    monkeypatch.setitem(method_layer.METHODS, "toppra", entry)
    info = {m.name: m for m in mctopp.methods()}["toppra"]
    assert not info.available and "no_such_module_x" in info.missing
    with pytest.raises(mctopp.SolverNotFound, match="pip install toppra"):
        mctopp.plan("double_integrator", "toppra")


@pytest.mark.parametrize(("kwargs", "option"), [
    ({"method": "socp", "grid": 0}, "grid"),
    ({"method": "socp", "grid": -5}, "grid"),
    ({"method": "socp", "backend": "faces"}, "backend"),
    ({"method": "toppra", "at": "bogus"}, "at"),
    ({"method": "mi", "switch_cost": -1.0}, "switch_cost"),
    ({"method": "mi", "solver": "gurobi"}, "solver"),
    ({"method": "automaton", "grid": 50}, "grid"),   # not an option of the automaton
])
def test_bad_options_name_the_option(kwargs, option):
    with pytest.raises(mctopp.OptionError) as info:
        mctopp.plan("double_integrator", **kwargs)
    assert info.value.option == option and str(info.value).startswith(f"{option}: ")


def test_unknown_method():
    with pytest.raises(mctopp.SolverNotFound, match="unknown method 'qp'"):
        mctopp.plan("double_integrator", "qp")


def test_solver_failure_is_a_status(monkeypatch):
    def failing(*_, **__):
        raise mctopp.SolverError("residual LP failed")

    monkeypatch.setitem(method_layer.METHODS, "toppra",
                        dataclasses.replace(method_layer.METHODS["toppra"], target=failing))
    plan = mctopp.plan("double_integrator", "toppra")
    assert plan.status is mctopp.PlanStatus.SOLVER_ERROR
    assert "residual LP failed" in plan.extras["solver_status"]


def test_compare_returns_rows_and_checks():
    result = mctopp.compare(["double_integrator"], mode="random", grids=[10, 20],
                            isolate=False)
    assert result.results and not result.failed
    auto = [r for r in result.results if r.spec.method == "automaton"]
    assert auto and auto[0].duration == pytest.approx(np.sqrt(2.0), rel=1e-6)
    table = result.table()
    assert set(table["method"]) == {"automaton", "relaxation", "socp", "toppra", "copp", "mi"}
    with pytest.raises(mctopp.OptionError, match="^mode: "):
        mctopp.compare(["double_integrator"], mode="fast")


def test_installed_with_type_marker():
    for package in ("mctopp", "formulations", "comparisons"):
        assert resources.files(package).joinpath("py.typed").is_file(), package
