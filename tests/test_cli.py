"""The `mctopp` command: list, check, polygon (docs/design.md, "Command line")."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import run_cli

from comparisons.cli import main
from formulations import builtin_names, load_scenario
from formulations.oracle import available_backends, make_stance_oracle

GOOD = """\
mass = 30.0
gravity = [0.0, -9.81]
max_speed = 2.0

[path]
points = [[0.0, 0.6], [1.0, 0.6]]

[[contacts]]
name = "foot"
position = [0.5, 0.0]
normal = [0.0, 1.0]
friction = 0.6
max_force = 600.0

[[stances]]
name = "stand"
contacts = ["foot"]

[[stances]]
name = "fly"
contacts = []
"""


def test_list_prints_every_builtin(capsys):
    code, out, err = run_cli(capsys, "list")
    assert code == 0 and err == ""
    listed = [line.split()[0] for line in out.strip().splitlines()]
    assert listed == builtin_names()
    assert "3-D" in out and "2-D" in out


@pytest.mark.parametrize("name", builtin_names())
def test_check_builtin_ok(capsys, name):
    code, out, err = run_cli(capsys, "check", name)
    assert (code, out, err) == (0, "ok\n", "")


def test_check_file_ok(capsys, tmp_path):
    file = tmp_path / "good.toml"
    file.write_text(GOOD)
    assert run_cli(capsys, "check", str(file)) == (0, "ok\n", "")


BAD = [
    (GOOD.replace("friction = 0.6", "friction = -0.6"), "contacts[0].friction"),
    (GOOD.replace("mass = 30.0", "mass = 0.0"), "mass"),
    (GOOD.replace("mass = 30.0", "mass = [30.0"), "toml"),
    (GOOD.replace('contacts = ["foot"]', 'contacts = ["hand"]'), "stances[0].contacts[0]"),
    (GOOD.replace("[[0.0, 0.6], [1.0, 0.6]]", "[[0.0, 0.6]]"), "path.points"),
    (GOOD + "\nextra = 1\n", "stances[1].extra"),  # lands in the last table
]


@pytest.mark.parametrize("text, field", BAD, ids=[f for _, f in BAD])
def test_check_bad_file_one_line_exit_2(capsys, tmp_path, text, field):
    file = tmp_path / "bad.toml"
    file.write_text(text)
    code, out, err = run_cli(capsys, "check", str(file))
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"mctopp: {field}: ")
    assert "Traceback" not in err


def test_check_missing_file(capsys, tmp_path):
    code, out, err = run_cli(capsys, "check", str(tmp_path / "nope.toml"))
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert err.startswith("mctopp: scenario: ")


def test_check_subprocess_no_traceback(tmp_path):
    """The real entry point (python -m comparisons.cli) as a user runs it."""
    bad = tmp_path / "bad.toml"
    bad.write_text(GOOD.replace("normal = [0.0, 1.0]", "normal = [0.0, 0.0]"))
    proc = subprocess.run([sys.executable, "-m", "comparisons.cli", "check", str(bad)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.strip().splitlines() == [
        "mctopp: contacts[0].normal: must not be the zero vector"]
    good = tmp_path / "good.toml"
    good.write_text(GOOD)
    proc = subprocess.run([sys.executable, "-m", "comparisons.cli", "check", str(good)],
                          capture_output=True, text=True, timeout=120)
    assert (proc.returncode, proc.stdout, proc.stderr) == (0, "ok\n", "")


def test_usage_error_exit_2(capsys):
    code = main(["polygon", "gap_hop"])  # --stance and --xi are required
    _, err = capsys.readouterr()
    assert code == 2 and len(err.strip().splitlines()) == 1


def _signed_area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


@pytest.mark.parametrize("backend", available_backends())
@pytest.mark.parametrize("name, stance, xi", [("gap_hop", "bridge", 0.6),
                                              ("tripod_3d", "s2", 0.5),
                                              ("double_integrator", "both", 0.5)])
def test_polygon_json_ccw(capsys, name, stance, xi, backend):
    code, out, err = run_cli(capsys, "polygon", name, "--stance", stance, "--xi", str(xi),
                          "--backend", backend, "--json")
    assert code == 0 and err == ""
    data = json.loads(out)
    assert list(data) == ["vertices"]
    v = np.array(data["vertices"])
    assert v.shape[1] == 2 and len(v) >= 3
    assert _signed_area(v) > 0.0  # counter-clockwise
    # every turn is a left turn (convex, CCW)
    e1 = np.roll(v, -1, axis=0) - v
    e2 = np.roll(v, -2, axis=0) - np.roll(v, -1, axis=0)
    assert np.all(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] > 0.0)
    sc = load_scenario(name)
    expected = make_stance_oracle(sc, sc.stance(stance), backend).polygon(xi)
    np.testing.assert_allclose(v, expected, rtol=1e-12, atol=1e-12)


def test_polygon_empty_list_when_nothing_admissible(capsys, tmp_path):
    """A flight stance on a horizontal straight path needs x_ddot = g: impossible."""
    file = tmp_path / "fly.toml"
    file.write_text(GOOD)
    for backend in available_backends():
        code, out, err = run_cli(capsys, "polygon", str(file), "--stance", "fly", "--xi", "0.5",
                              "--backend", backend, "--json")
        assert code == 0 and err == ""
        assert json.loads(out) == {"vertices": []}
    code, out, _ = run_cli(capsys, "polygon", str(file), "--stance", "fly", "--xi", "0.5")
    assert code == 0 and "empty" in out


def test_polygon_text_output(capsys):
    code, out, err = run_cli(capsys, "polygon", "double_integrator", "--stance", "both",
                          "--xi", "0.25")
    assert code == 0 and err == ""
    assert out.count("u = ") == 4  # the box [-2, 2] x [0, 9]


@pytest.mark.parametrize(
    "argv, start",
    [
        (["polygon", "gap_hop", "--stance", "nope", "--xi", "0.5"], "mctopp: stance: "),
        (["polygon", "gap_hop", "--stance", "bridge", "--xi", "9.0"], "mctopp: --xi: "),
        (["polygon", "gap_hop", "--stance", "bridge", "--xi", "0.5", "--backend", "qp"],
         "mctopp: argument --backend: invalid choice: 'qp'"),
    ],
)
def test_polygon_bad_input_exit_2(capsys, argv, start):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and err.startswith(start)


def test_plan_json_stdout_is_one_object_despite_solver_banners():
    """HiGHS prints a banner on its first model straight to fd 1; --json must stay clean.

    A fresh process (the banner appears once per process) with the LP oracle.
    """
    proc = subprocess.run(
        [sys.executable, "-m", "comparisons.cli", "plan", "lipm", "--backend", "lp-warm",
         "--json"], capture_output=True, text=True, check=False,
    )
    assert proc.returncode == 0, proc.stderr
    plan = json.loads(proc.stdout)  # raises if anything but the one object is on stdout
    assert plan["status"] == "success" and plan["method"] == "automaton"


CHECK_KEYS = {"dynamics_residual", "cone_violation", "speed_excess", "invalid_stance",
              "worst_xi", "ok"}


@pytest.mark.parametrize("method, extra", [
    ("automaton", []), ("socp", ["--grid", "40"]), ("toppra", ["--grid", "40"]),
    ("mi", ["--grid", "20"]), ("relaxation", ["--grid", "20"]),
])
def test_plan_json_check_object_every_method(capsys, method, extra):
    """``"check"`` is Plan.check() of the very plan printed, with ``ok`` by the standard
    tolerances; recomputed here from the JSON profile (same xi, speed, stances), so the
    numbers must agree to rounding (1e-9 N: the same LPs on the same inputs)."""
    from formulations.plan import Plan, PlanStatus

    code, out, _ = run_cli(capsys, "plan", "double_integrator_capped", "--method", method,
                           *extra, "--json")
    assert code == 0
    data = json.loads(out)
    assert data["status"] == "success"
    check = data["check"]
    assert set(check) == CHECK_KEYS
    sc = load_scenario("double_integrator_capped")
    plan = Plan(sc, method, PlanStatus.SUCCESS, xi=data["xi"], speed=data["speed"],
                stance=data["stance"])
    report = plan.check()
    assert check["dynamics_residual"] == pytest.approx(report.dynamics_residual, abs=1e-9)
    assert check["cone_violation"] == pytest.approx(report.cone_violation, abs=1e-9)
    assert check["speed_excess"] == pytest.approx(report.speed_excess, abs=1e-12)
    assert check["invalid_stance"] == report.invalid_stance == 0
    assert check["ok"] is report.passes(sc) is True


def test_plan_json_check_null_when_not_a_success(capsys, tmp_path):
    """The LIPM conserves its orbital energy: end speed 1.5 m/s is unreachable from 1.2."""
    from conftest import lipm_flight_text

    file = tmp_path / "lipm_unreachable.toml"
    file.write_text(lipm_flight_text(end_speed=1.5))
    for method in ("automaton", "relaxation"):
        code, out, _ = run_cli(capsys, "plan", str(file), "--method", method, "--grid", "20",
                               "--json")
        data = json.loads(out)
        assert code == 0 and data["status"] == "infeasible", method
        assert "check" in data and data["check"] is None, method
