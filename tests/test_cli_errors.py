"""Exit codes and one-line messages of the command line: bad input exits 2, a
solver failure inside a run is a status (exit 0), an internal error exits 1
without a traceback (unless --debug); small things found while trying it."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pytest
from conftest import run_cli

from comparisons import methods as method_layer
from formulations.errors import SolverError
from formulations.timeline import stance_sequence


def _one_line(err: str) -> bool:
    return len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_non_utf8_scenario_file(capsys, tmp_path):
    path = tmp_path / "binary.toml"
    path.write_bytes(b"\xff\xfe\x00\x01 not text")
    code, out, err = run_cli(capsys, "check", str(path))
    assert code == 2 and out == "" and _one_line(err)
    assert err.startswith("mctopp: scenario: ") and "not UTF-8" in err


@pytest.mark.parametrize("command", [["plan", "gap_hop"], ["compare", "gap_hop"],
                                     ["fuzz", "--n", "1"]])
@pytest.mark.parametrize("grid", ["0", "-5"])
def test_grid_must_be_positive(capsys, command, grid):
    code, out, err = run_cli(capsys, *command, "--grid", grid)
    assert code == 2 and out == "" and _one_line(err)
    assert "--grid: must be a positive number of intervals" in err


def test_bad_option_is_bad_input(capsys):
    code, _, err = run_cli(capsys, "plan", "gap_hop", "--method", "socp", "--backend", "faces")
    assert code == 2 and _one_line(err)
    assert err.startswith("mctopp: backend: unknown SOCP backend 'faces'")


def test_choices_come_from_the_registries(capsys):
    from formulations.registry import MI_SOLVERS

    code, _, err = run_cli(capsys, "plan", "gap_hop", "--solver", "nope")
    assert code == 2 and _one_line(err) and "invalid choice: 'nope'" in err
    code, help_text, _ = run_cli(capsys, "plan", "--help")
    assert code == 0
    for name in MI_SOLVERS.names():  # relax-round included
        assert name in help_text


def _patch(monkeypatch, method, target):
    monkeypatch.setitem(method_layer.METHODS, method,
                        dataclasses.replace(method_layer.METHODS[method], target=target))


def test_solver_failure_in_a_run_is_a_status(capsys, monkeypatch):
    def failing(*_, **__):
        raise SolverError("residual LP failed at xi=0.5")

    _patch(monkeypatch, "automaton", failing)
    code, out, err = run_cli(capsys, "plan", "double_integrator", "--json")
    assert code == 0 and json.loads(out)["status"] == "solver_error"


def test_solver_failure_outside_a_run_exits_1(capsys, monkeypatch):
    import formulations.oracle

    def failing(*_, **__):
        raise SolverError("qhull failed on stance 'bridge'")

    monkeypatch.setattr(formulations.oracle, "make_stance_oracle", failing)
    code, out, err = run_cli(capsys, "polygon", "gap_hop", "--stance", "bridge", "--xi", "0.5")
    assert code == 1 and out == "" and _one_line(err)
    assert err.startswith("mctopp: solver failure: SolverError: qhull failed")


def test_internal_error_exits_1_in_one_line(capsys, monkeypatch):
    def broken(*_, **__):
        raise RuntimeError("deliberately broken\nsecond line")

    _patch(monkeypatch, "automaton", broken)
    code, out, err = run_cli(capsys, "plan", "double_integrator")
    assert code == 1 and out == "" and _one_line(err)
    assert err.startswith("mctopp: internal error: RuntimeError: deliberately broken")
    with pytest.raises(RuntimeError, match="deliberately broken"):
        run_cli(capsys, "--debug", "plan", "double_integrator")


@pytest.mark.parametrize("argv", [
    ["plan", "gap_hop", "--method", "mi", "--solver", "highs", "--grid", "20"],
    ["plan", "gap_hop", "--method", "socp", "--json"],   # the automaton's Plan.check LP
])
def test_no_highs_banner(argv):
    # a fresh process: the banner is printed once per HiGHS instance, on the C stdout
    proc = subprocess.run([sys.executable, "-m", "comparisons.cli", *argv],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "Running HiGHS" not in proc.stderr + proc.stdout
    assert proc.stderr == ""


def test_stance_sequence_compresses_chatter():
    labels = ["start"] * 10 + ["bridge"] * 5 + ["end", "bridge"] * 8 + ["end"] * 30
    assert stance_sequence(labels) == "start -> bridge -> end|bridge (chatter x16) -> end"
    # a few short runs are not chatter; empty labels (no stance) are skipped
    assert stance_sequence(["a", "b", "b", "", "c"]) == "a -> b -> c"
    assert stance_sequence(["a"] * 3 + ["a|b"] * 4 + ["b"] * 3) == "a -> a|b -> b"


def test_plan_summary_of_a_chattering_schedule(capsys):
    code, out, _ = run_cli(capsys, "plan", "gap_hop", "--method", "socp")
    line = next(x for x in out.splitlines() if x.strip().startswith("stances"))
    assert code == 0 and "(chatter x" in line and line.count("->") <= 4, line
