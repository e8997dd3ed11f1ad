"""Scenario files: validation of every field, round trip, built-ins."""

from __future__ import annotations

import copy
import re

import numpy as np
import pytest

from formulations import (
    ScenarioError,
    builtin_names,
    load_scenario,
    parse_scenario,
    scenario_to_toml,
)
from formulations.scenario_io import scenario_from_dict

BASE = {
    "name": "base",
    "mass": 30.0,
    "gravity": [0.0, -9.81],
    "max_speed": 2.0,
    "path": {"points": [[0.0, 0.6], [0.5, 0.65], [1.0, 0.6]]},
    "contacts": [
        {"name": "left", "position": [-0.2, 0.0], "normal": [0.0, 1.0], "friction": 0.6,
         "max_force": 500.0},
        {"name": "right", "position": [1.2, 0.0], "normal": [0.0, 1.0], "friction": 0.6,
         "max_force": 500.0},
    ],
    "stances": [
        {"name": "both", "contacts": ["left", "right"], "valid": [[0.0, 0.8]]},
        {"name": "one", "contacts": ["right"], "valid": [[0.5, 5.0]]},
    ],
}

BASE_TOML = """\
name = "base"
mass = 30.0
gravity = [0.0, -9.81]
max_speed = 2.0

[path]
points = [[0.0, 0.6], [0.5, 0.65], [1.0, 0.6]]

[[contacts]]
name = "left"
position = [-0.2, 0.0]
normal = [0.0, 1.0]
friction = 0.6
max_force = 500.0

[[stances]]
name = "both"
contacts = ["left"]
"""


def _with(path: str, value, base=BASE):
    """Copy of ``base`` with the dotted ``path`` (list indices as ints) set or deleted."""
    data = copy.deepcopy(base)
    keys = [int(k) if k.isdigit() else k for k in path.split(".")]
    target = data
    for k in keys[:-1]:
        target = target[k]
    if value is _DELETE:
        del target[keys[-1]]
    else:
        target[keys[-1]] = value
    return data


_DELETE = object()

INVALID = [
    # (dotted path to change, new value, field named in the message, reason regex)
    ("mass", _DELETE, "mass", "missing"),
    ("gravity", _DELETE, "gravity", "missing"),
    ("max_speed", _DELETE, "max_speed", "missing"),
    ("path", _DELETE, "path", "missing"),
    ("contacts", _DELETE, "contacts", "missing"),
    ("stances", _DELETE, "stances", "missing"),
    ("path.points", _DELETE, "path.points", "missing"),
    ("contacts.0.friction", _DELETE, "contacts[0].friction", "missing"),
    ("contacts.1.normal", _DELETE, "contacts[1].normal", "missing"),
    ("stances.0.name", _DELETE, "stances[0].name", "missing"),
    ("stances.1.contacts", _DELETE, "stances[1].contacts", "missing"),
    ("colou", "red", "colou", "unknown key"),
    ("path.knots", [0, 1], "path.knots", "unknown key"),
    ("contacts.0.stiffness", 1.0, "contacts[0].stiffness", "unknown key"),
    ("stances.0.weight", 1.0, "stances[0].weight", "unknown key"),
    # wrong dimension
    ("gravity", [0.0, 0.0, -9.81, 0.0], "gravity", "2 or 3 entries"),
    ("gravity", [9.81], "gravity", "2 or 3 entries"),
    ("contacts.0.position", [0.0, 0.0, 0.0], "contacts[0].position", "2 entries"),
    ("contacts.1.normal", [1.0], "contacts[1].normal", "2 entries"),
    ("path.points", [[0.0, 0.6], [0.5, 0.65, 0.0]], "path.points[1]", "2 entries"),
    # non-finite numbers
    ("mass", float("inf"), "mass", "finite"),
    ("max_speed", float("nan"), "max_speed", "finite"),
    ("gravity", [0.0, float("nan")], "gravity[1]", "finite"),
    ("contacts.0.position", [float("inf"), 0.0], "contacts[0].position[0]", "finite"),
    ("contacts.1.max_force", float("inf"), "contacts[1].max_force", "finite"),
    ("path.points", [[0.0, 0.6], [float("nan"), 0.6]], "path.points[1][0]", "finite"),
    ("stances.0.valid", [[0.0, float("nan")]], "stances[0].valid[0][1]", "finite"),
    # non-numbers
    ("mass", "heavy", "mass", "expected a numbe"),
    ("mass", True, "mass", "expected a numbe"),
    # signs
    ("mass", 0.0, "mass", "> 0"),
    ("mass", -1.0, "mass", "> 0"),
    ("max_speed", 0.0, "max_speed", "> 0"),
    ("contacts.0.max_force", 0.0, "contacts[0].max_force", "> 0"),
    ("contacts.1.max_force", -5.0, "contacts[1].max_force", "> 0"),
    ("contacts.0.friction", -0.1, "contacts[0].friction", ">= 0"),
    ("start_speed", -0.5, "start_speed", ">= 0"),
    ("end_speed", 3.0, "end_speed", "exceeds max_speed"),
    ("contacts.1.normal", [0.0, 0.0], "contacts[1].normal", "zero vecto"),
    ("contacts.0.generators", 4, "contacts[0].generators", "only for 3-D"),
    # path points
    ("path.points", [[0.0, 0.6]], "path.points", "at least 2 points"),
    ("path.points", [[0.0, 0.6], [0.5, 0.6], [0.5, 0.6], [1.0, 0.6]], "path.points[2]",
     "repeats the previous point"),
    # names
    ("contacts.1.name", "left", "contacts[1].name", "duplicate contact"),
    ("stances.1.name", "both", "stances[1].name", "duplicate stance"),
    ("stances.0.contacts", ["left", "middle"], "stances[0].contacts[1]", "unknown contact"),
    ("stances.0.contacts", ["left", "left"], "stances[0].contacts[1]", "listed twice"),
    ("stances.0.name", "a|b", "stances[0].name", "must not contain '[|]'"),
    ("contacts.0.name", "", "contacts[0].name", "non-empty string"),
    ("stances", [], "stances", "at least one"),
    # intervals
    ("stances.0.valid", [[0.6, 0.2]], "stances[0].valid[0]", "reversed"),
    ("stances.1.valid", [[-0.1, 0.5]], "stances[1].valid[0]", "outside the path"),
    ("stances.1.valid", [[0.0, 0.2], [1.5, 2.0]], "stances[1].valid[1]", "outside the path"),
    ("stances.0.valid", [[0.0]], "stances[0].valid[0]", "expected .start, end."),
    ("stances.0.valid", 0.5, "stances[0].valid", "list of"),
]


@pytest.mark.parametrize("path, value, field, reason", INVALID,
                         ids=[f"{p}={'<del>' if v is _DELETE else v}" for p, v, _, _ in INVALID])
def test_invalid_field_is_named(path, value, field, reason):
    with pytest.raises(ScenarioError, match=rf"^{re.escape(field)}: .*{reason}") as info:
        scenario_from_dict(_with(path, value))
    assert info.value.field == field


def test_base_is_valid():
    sc = scenario_from_dict(BASE)
    assert sc.dim == 2 and len(sc.stances) == 2


def test_3d_generator_count_checked():
    data = copy.deepcopy(BASE)
    data["gravity"] = [0.0, 0.0, -9.81]
    data["path"]["points"] = [[0.0, 0.0, 0.6], [1.0, 0.0, 0.6]]
    for c in data["contacts"]:
        c["position"] = c["position"] + [0.0]
        c["normal"] = [0.0, 0.0, 1.0]
    data["contacts"][0]["generators"] = 2
    with pytest.raises(ScenarioError, match=r"^contacts\[0\].generators: .*>= 3"):
        scenario_from_dict(data)
    data["contacts"][0]["generators"] = 6
    sc = scenario_from_dict(data)
    assert sc.contacts[0].generators.shape == (3, 6)
    assert sc.contacts[1].generators.shape == (3, 4)  # default 4


def test_end_beyond_path_is_clipped():
    sc = scenario_from_dict(BASE)
    assert sc.stance("one").valid == ((0.5, sc.length),)
    # default validity: the whole path
    data = copy.deepcopy(BASE)
    del data["stances"][0]["valid"]
    assert scenario_from_dict(data).stance("both").valid == ((0.0, sc.length),)


@pytest.mark.parametrize(
    "text, field",
    [
        ("mass = 30.0\nmass = 31.0\n", "toml"),              # duplicate key
        ("mass = [1.0, \n", "toml"),                        # unterminated array
        ("[path\npoints = []\n", "toml"),                   # bad table header
        ("mass = 30.0 kg\n", "toml"),
    ],
)
def test_malformed_toml(text, field):
    with pytest.raises(ScenarioError, match=rf"^{field}: malformed TOML"):
        parse_scenario(text)


@pytest.mark.parametrize(
    "old, new, field",
    [
        ("mass = 30.0", "mass = inf", "mass"),
        ("mass = 30.0", "mass = nan", "mass"),
        ("max_speed = 2.0", "max_speed = -inf", "max_speed"),
        ("friction = 0.6", "friction = nan", r"contacts\[0\].friction"),
    ],
)
def test_toml_non_finite_literals(old, new, field):
    assert old in BASE_TOML
    with pytest.raises(ScenarioError, match=rf"^{field}: must be finite"):
        parse_scenario(BASE_TOML.replace(old, new))


def test_parse_toml_text():
    sc = parse_scenario(BASE_TOML)
    assert sc.name == "base" and sc.stances[0].contacts[0].name == "left"
    assert parse_scenario(BASE_TOML.replace('name = "base"\n', ""), "fallback").name == "fallback"


def test_load_unknown_scenario():
    with pytest.raises(ScenarioError, match="^scenario: .*neither a built-in"):
        load_scenario("no_such_scenario_anywhere")


def test_load_from_file(tmp_path):
    file = tmp_path / "mine.toml"
    file.write_text(BASE_TOML.replace('name = "base"\n', ""))
    assert load_scenario(file).name == "mine"  # the file stem names it


def _assert_same_scenario(a, b):
    assert a.name == b.name and a.description == b.description
    assert a.mass == b.mass and a.max_speed == b.max_speed
    assert a.start_speed == b.start_speed and a.end_speed == b.end_speed
    np.testing.assert_array_equal(a.gravity, b.gravity)
    np.testing.assert_array_equal(a.path.points, b.path.points)
    assert a.path.length == b.path.length
    assert len(a.contacts) == len(b.contacts)
    for ca, cb in zip(a.contacts, b.contacts, strict=True):
        assert (ca.name, ca.friction, ca.max_force, ca.generator_count) == (
            cb.name, cb.friction, cb.max_force, cb.generator_count)
        np.testing.assert_array_equal(ca.position, cb.position)
        np.testing.assert_array_equal(ca.normal, cb.normal)
        np.testing.assert_array_equal(ca.generators, cb.generators)
    assert [(s.name, [c.name for c in s.contacts], s.valid) for s in a.stances] == [
        (s.name, [c.name for c in s.contacts], s.valid) for s in b.stances]


@pytest.mark.parametrize("name", builtin_names())
def test_toml_round_trip(name):
    """scenario_to_toml then parse gives the same model (floats written by repr: exact)."""
    sc = load_scenario(name)
    again = parse_scenario(scenario_to_toml(sc))
    _assert_same_scenario(sc, again)
    xi = np.linspace(0.0, sc.length, 7)
    for u, v in zip(sc.path.evaluate(xi), again.path.evaluate(xi), strict=True):
        np.testing.assert_array_equal(u, v)


def test_round_trip_flight_stance_and_generators():
    data = _with("stances.1.contacts", [])
    sc = scenario_from_dict(data)
    _assert_same_scenario(sc, parse_scenario(scenario_to_toml(sc)))


EXPECTED_BUILTINS = {
    "double_integrator", "double_integrator_capped", "lipm", "gap_hop", "complex",
    "tripod_3d", "arc_single", "hill_single",
}


def test_builtins_present_and_described():
    names = set(builtin_names())
    assert EXPECTED_BUILTINS <= names
    for name in names:
        sc = load_scenario(name)
        assert sc.name == name
        assert len(sc.description) > 80, name  # a real explanation, not a label
    assert load_scenario("tripod_3d").dim == 3
    assert {load_scenario(n).dim for n in names} == {2, 3}
