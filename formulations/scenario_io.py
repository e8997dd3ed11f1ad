"""Scenario files (TOML, docs/design.md "Scenario files"): loading, validation and writing.

Every invalid field raises :class:`~formulations.errors.ScenarioError` whose
message starts with the field's dotted name, e.g. ``contacts[1].friction``,
``robot.limbs[1].reach`` or ``terrain[0].points``.

Two kinds of file load into the same :class:`~formulations.model.Scenario`:
explicit ones (``[[contacts]]`` and ``[[stances]]`` with validity windows)
and terrain ones (``[robot]`` with ``[[robot.limbs]]``, and ``[[terrain]]``
pieces), whose contacts and stances :func:`formulations.terrain.derive`
computes (schema in :func:`_terrain_scenario`). :func:`scenario_to_toml`
writes either as an explicit file.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from .errors import ScenarioError
from .model import Contact, Path, Scenario, Stance

_TOP_KEYS = {
    "name", "description", "mass", "gravity", "max_speed", "start_speed", "end_speed",
    "path", "contacts", "stances",
}
_TOP_REQUIRED = {"mass", "gravity", "max_speed", "path", "contacts", "stances"}
_PATH_KEYS = {"points"}
_CONTACT_KEYS = {"name", "position", "normal", "friction", "max_force", "generators"}
_CONTACT_REQUIRED = {"name", "position", "normal", "friction", "max_force"}
_STANCE_KEYS = {"name", "contacts", "valid"}
_STANCE_REQUIRED = {"name", "contacts"}
# Consecutive path points closer than this (m) make the spline degenerate.
_MIN_POINT_SPACING = 1e-9


def builtin_names() -> list[str]:
    """Sorted names of the scenarios shipped with the package."""
    folder = resources.files("formulations") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_scenario(source: str | FilePath) -> Scenario:
    """Load a built-in scenario by name, or a TOML file by path."""
    text_source = str(source)
    if text_source in builtin_names():
        resource = resources.files("formulations") / "scenarios" / f"{text_source}.toml"
        return parse_scenario(resource.read_text(encoding="utf-8"), default_name=text_source)
    file = FilePath(text_source)
    if not file.is_file():
        raise ScenarioError(
            "scenario", f"{text_source!r} is neither a built-in scenario nor a file"
        )
    try:
        text = file.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError("scenario", f"{text_source!r} is not UTF-8 text (TOML is UTF-8): "
                            f"{exc.reason} at byte {exc.start}") from exc
    except OSError as exc:
        raise ScenarioError("scenario", f"cannot read {text_source!r}: {exc.strerror}") from exc
    return parse_scenario(text, default_name=file.stem)


def parse_scenario(text: str, default_name: str = "scenario") -> Scenario:
    """Parse TOML text into a validated :class:`Scenario`."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("toml", f"malformed TOML: {exc}") from exc
    return scenario_from_dict(data, default_name)


def _check_keys(table: Mapping, allowed: set[str], required: set[str], where: str) -> None:
    prefix = f"{where}." if where else ""
    for key in sorted(required - set(table)):
        raise ScenarioError(f"{prefix}{key}", "missing required key")
    for key in sorted(set(table) - allowed):
        raise ScenarioError(f"{prefix}{key}", "unknown key")


def _number(value: Any, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(field, f"expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ScenarioError(field, f"must be finite, got {value}")
    return value


def _positive(value: Any, field: str) -> float:
    value = _number(value, field)
    if value <= 0.0:
        raise ScenarioError(field, f"must be > 0, got {value}")
    return value


def _nonnegative(value: Any, field: str) -> float:
    value = _number(value, field)
    if value < 0.0:
        raise ScenarioError(field, f"must be >= 0, got {value}")
    return value


def _vector(value: Any, field: str, dim: int | None = None) -> np.ndarray:
    if not isinstance(value, list):
        raise ScenarioError(field, f"expected a list of numbers, got {value!r}")
    vec = np.array([_number(v, f"{field}[{i}]") for i, v in enumerate(value)])
    if dim is None and vec.size not in (2, 3):
        raise ScenarioError(field, f"must have 2 or 3 entries, got {vec.size}")
    if dim is not None and vec.size != dim:
        raise ScenarioError(field, f"must have {dim} entries (the dimension), got {vec.size}")
    return vec


def _name(value: Any, field: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ScenarioError(field, f"expected a non-empty string, got {value!r}")
    if "|" in value:
        raise ScenarioError(field, "must not contain '|' (it separates chattering stances)")
    return value


def _header(data: Mapping[str, Any], default_name: str) -> dict[str, Any]:
    """The fields every scenario has: name, description, mass, gravity, speeds, path."""
    name = _name(data.get("name", default_name), "name")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError("description", "expected a string")
    mass = _positive(data["mass"], "mass")
    gravity = _vector(data["gravity"], "gravity")
    dim = gravity.size
    max_speed = _positive(data["max_speed"], "max_speed")
    start_speed = _nonnegative(data.get("start_speed", 0.0), "start_speed")
    end_speed = _nonnegative(data.get("end_speed", 0.0), "end_speed")
    for key, value in (("start_speed", start_speed), ("end_speed", end_speed)):
        if value > max_speed:
            raise ScenarioError(key, f"{value} exceeds max_speed {max_speed}")

    path_table = data["path"]
    if not isinstance(path_table, Mapping):
        raise ScenarioError("path", "expected a table with 'points'")
    _check_keys(path_table, _PATH_KEYS, _PATH_KEYS, "path")
    raw_points = path_table["points"]
    if not isinstance(raw_points, list) or len(raw_points) < 2:
        raise ScenarioError("path.points", "need at least 2 points")
    points = np.array(
        [_vector(p, f"path.points[{i}]", dim) for i, p in enumerate(raw_points)]
    )
    gaps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    for i in np.flatnonzero(gaps < _MIN_POINT_SPACING):
        raise ScenarioError(f"path.points[{i + 1}]", "repeats the previous point")
    return {"name": name, "description": description, "mass": mass, "gravity": gravity,
            "dim": dim, "max_speed": max_speed, "start_speed": start_speed,
            "end_speed": end_speed, "path": Path(points)}


def scenario_from_dict(data: Mapping[str, Any], default_name: str = "scenario") -> Scenario:
    """Validate a parsed scenario table and build the model.

    A table with ``[robot]`` / ``[[terrain]]`` instead of ``contacts`` /
    ``stances`` is a terrain scenario: its contacts and stances are derived
    by :func:`formulations.terrain.derive` (schema in :func:`_terrain_scenario`).
    """
    if "robot" in data or "terrain" in data:
        return _terrain_scenario(data, default_name)
    _check_keys(data, _TOP_KEYS, _TOP_REQUIRED, "")
    head = _header(data, default_name)
    path, dim = head["path"], head["dim"]

    contacts_raw = data["contacts"]
    if not isinstance(contacts_raw, list):
        raise ScenarioError("contacts", "expected an array of tables [[contacts]]")
    contacts: dict[str, Contact] = {}
    for i, table in enumerate(contacts_raw):
        where = f"contacts[{i}]"
        if not isinstance(table, Mapping):
            raise ScenarioError(where, "expected a table")
        _check_keys(table, _CONTACT_KEYS, _CONTACT_REQUIRED, where)
        cname = _name(table["name"], f"{where}.name")
        if cname in contacts:
            raise ScenarioError(f"{where}.name", f"duplicate contact name {cname!r}")
        normal = _vector(table["normal"], f"{where}.normal", dim)
        if np.linalg.norm(normal) == 0.0:
            raise ScenarioError(f"{where}.normal", "must not be the zero vector")
        count = None
        if "generators" in table:
            gen = table["generators"]
            if dim == 2:
                raise ScenarioError(f"{where}.generators", "only for 3-D scenarios (2-D uses 2)")
            if isinstance(gen, bool) or not isinstance(gen, int) or gen < 3:
                raise ScenarioError(f"{where}.generators", f"must be an integer >= 3, got {gen!r}")
            count = gen
        contacts[cname] = Contact(
            name=cname,
            position=_vector(table["position"], f"{where}.position", dim),
            normal=normal,
            friction=_nonnegative(table["friction"], f"{where}.friction"),
            max_force=_positive(table["max_force"], f"{where}.max_force"),
            generator_count=count,
        )

    stances_raw = data["stances"]
    if not isinstance(stances_raw, list) or not stances_raw:
        raise ScenarioError("stances", "expected at least one [[stances]] table")
    stances: list[Stance] = []
    seen: set[str] = set()
    for i, table in enumerate(stances_raw):
        where = f"stances[{i}]"
        if not isinstance(table, Mapping):
            raise ScenarioError(where, "expected a table")
        _check_keys(table, _STANCE_KEYS, _STANCE_REQUIRED, where)
        sname = _name(table["name"], f"{where}.name")
        if sname in seen:
            raise ScenarioError(f"{where}.name", f"duplicate stance name {sname!r}")
        seen.add(sname)
        names = table["contacts"]
        if not isinstance(names, list):
            raise ScenarioError(f"{where}.contacts", "expected a list of contact names")
        members = []
        for j, cname in enumerate(names):
            if cname not in contacts:
                raise ScenarioError(f"{where}.contacts[{j}]", f"unknown contact {cname!r}")
            if contacts[cname] in members:
                raise ScenarioError(f"{where}.contacts[{j}]", f"contact {cname!r} listed twice")
            members.append(contacts[cname])
        raw_valid = table.get("valid", [[0.0, path.length]])
        intervals = _intervals(raw_valid, f"{where}.valid", path.length)
        stances.append(Stance(name=sname, contacts=tuple(members), valid=intervals))

    return _scenario(head, tuple(contacts.values()), tuple(stances), data)


def _scenario(head: dict[str, Any], contacts: tuple, stances: tuple, data: Mapping,
              terrain: Any = None) -> Scenario:
    return Scenario(
        name=head["name"], mass=head["mass"], gravity=head["gravity"],
        max_speed=head["max_speed"], path=head["path"], contacts=contacts, stances=stances,
        start_speed=head["start_speed"], end_speed=head["end_speed"],
        description=head["description"], source=dict(data), terrain=terrain,
    )


def _intervals(raw: Any, field: str, length: float) -> tuple[tuple[float, float], ...]:
    if not isinstance(raw, list):
        raise ScenarioError(field, "expected a list of [start, end] intervals")
    out = []
    for k, pair in enumerate(raw):
        where = f"{field}[{k}]"
        if not isinstance(pair, list) or len(pair) != 2:
            raise ScenarioError(where, "expected [start, end]")
        lo, hi = _number(pair[0], f"{where}[0]"), _number(pair[1], f"{where}[1]")
        if hi < lo:
            raise ScenarioError(where, f"reversed interval [{lo}, {hi}]")
        if lo < 0.0 or lo > length:
            raise ScenarioError(where, f"start {lo} lies outside the path [0, {length:.6g}]")
        out.append((lo, min(hi, length)))  # an end beyond the path is clipped
    return tuple(out)


def _toml_value(value: Any) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float | np.floating | np.integer):
        return repr(float(value)) if isinstance(value, float | np.floating) else str(int(value))
    if isinstance(value, list | tuple | np.ndarray):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def scenario_to_toml(scenario: Scenario) -> str:
    """Write a scenario back to the TOML schema (round-trips through the loader)."""
    lines = [f"name = {_toml_value(scenario.name)}"]
    if scenario.description:
        lines.append(f"description = {_toml_value(scenario.description)}")
    lines += [
        f"mass = {_toml_value(scenario.mass)}",
        f"gravity = {_toml_value(list(scenario.gravity))}",
        f"max_speed = {_toml_value(scenario.max_speed)}",
        f"start_speed = {_toml_value(scenario.start_speed)}",
        f"end_speed = {_toml_value(scenario.end_speed)}",
        "",
        "[path]",
        "points = [" + ", ".join(_toml_value(list(p)) for p in scenario.path.points) + "]",
    ]
    for c in scenario.contacts:
        lines += [
            "", "[[contacts]]", f"name = {_toml_value(c.name)}",
            f"position = {_toml_value(list(c.position))}",
            f"normal = {_toml_value(list(c.normal))}",
            f"friction = {_toml_value(c.friction)}",
            f"max_force = {_toml_value(c.max_force)}",
        ]
        if c.generator_count is not None:
            lines.append(f"generators = {c.generator_count}")
    for s in scenario.stances:
        lines += [
            "", "[[stances]]", f"name = {_toml_value(s.name)}",
            f"contacts = {_toml_value([c.name for c in s.contacts])}",
            f"valid = {_toml_value([list(v) for v in s.valid])}",
        ]
    return "\n".join(lines) + "\n"


# -- terrain scenarios (formulations.terrain) -----------------------------------------
_TERRAIN_TOP_KEYS = (_TOP_KEYS - {"contacts", "stances"}) | {"robot", "terrain"}
_TERRAIN_TOP_REQUIRED = (_TOP_REQUIRED - {"contacts", "stances"}) | {"robot", "terrain"}
_ROBOT_KEYS = {"body_radius", "flight", "min_contacts", "max_stances", "prune", "limbs"}
_ROBOT_REQUIRED = {"body_radius", "limbs"}
_LIMB_KEYS = {"name", "hip", "reach", "max_force", "generators", "swing_time"}
_LIMB_REQUIRED = {"name", "hip", "reach", "max_force"}
_PIECE_KEYS = {"name", "points", "friction", "spacing", "contacts"}
_PIECE_REQUIRED = {"name", "points", "friction"}
# Default cap on the derived stances (robot.max_stances): the mixed-integer
# formulation has one binary per stance and grid interval.
DEFAULT_MAX_STANCES = 16


def _integer(value: Any, field: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ScenarioError(field, f"must be an integer >= {minimum}, got {value!r}")
    return value


def _flag(value: Any, field: str) -> bool:
    if not isinstance(value, bool):
        raise ScenarioError(field, f"expected true or false, got {value!r}")
    return value


def _table_list(value: Any, field: str) -> list:
    if not isinstance(value, list) or not value:
        raise ScenarioError(field, f"expected at least one [[{field}]] table")
    for i, table in enumerate(value):
        if not isinstance(table, Mapping):
            raise ScenarioError(f"{field}[{i}]", "expected a table")
    return value


def _terrain_scenario(data: Mapping[str, Any], default_name: str) -> Scenario:
    """A scenario from ``[robot]`` and ``[[terrain]]`` (paper Fig. 2 a-f).

    Schema (lengths in m, forces in N; ``dim`` entries per point)::

        [robot]
        body_radius = 0.12        # body disc / sphere around the CoM (>= 0)
        flight = false            # allow the all-lifted stance (with min_contacts = 0)
        min_contacts = 1          # drop stances with fewer contacts
        max_stances = 16          # error if more stances remain after pruning
        prune = true              # drop a stance where a superset of it is valid
        [[robot.limbs]]
        name = "front"
        hip = [0.1, 0.0]          # hip offset from the CoM
        reach = [0.15, 0.7]       # min / max hip-to-contact distance
        max_force = 400.0         # force limit of the limb's contacts
        generators = 4            # 3-D only: friction-cone edges (default 4)
        swing_time = 0.1          # optional: minimum seconds between two contacts
        [[terrain]]
        name = "floor"
        points = [[-0.5, 0.0], [2.2, 0.0]]   # 2-D polyline (solid on the right of
                                             # travel) or 3-D convex polygon (normal
                                             # by the right-hand rule)
        friction = 0.7
        spacing = 0.2             # candidate contacts every 0.2 m, or instead
        contacts = [[0.3, 0.0]]   # explicit candidate points on the piece

    ``contacts`` and ``stances`` are not allowed: they are derived
    (:func:`formulations.terrain.derive`, whose docstring states exactly what
    is checked).
    """
    from . import terrain as tr

    for key in ("contacts", "stances"):
        if key in data:
            raise ScenarioError(key, "not allowed in a terrain scenario (contacts and stances "
                                "are derived from [robot] and [[terrain]])")
    _check_keys(data, _TERRAIN_TOP_KEYS, _TERRAIN_TOP_REQUIRED, "")
    head = _header(data, default_name)
    dim = head["dim"]

    robot_table = data["robot"]
    if not isinstance(robot_table, Mapping):
        raise ScenarioError("robot", "expected a table [robot]")
    _check_keys(robot_table, _ROBOT_KEYS, _ROBOT_REQUIRED, "robot")
    limbs: list[tr.Limb] = []
    for i, table in enumerate(_table_list(robot_table["limbs"], "robot.limbs")):
        where = f"robot.limbs[{i}]"
        _check_keys(table, _LIMB_KEYS, _LIMB_REQUIRED, where)
        lname = _name(table["name"], f"{where}.name")
        if any(limb.name == lname for limb in limbs):
            raise ScenarioError(f"{where}.name", f"duplicate limb name {lname!r}")
        reach = table["reach"]
        if not isinstance(reach, list) or len(reach) != 2:
            raise ScenarioError(f"{where}.reach", "expected [min, max]")
        r_min = _nonnegative(reach[0], f"{where}.reach[0]")
        r_max = _positive(reach[1], f"{where}.reach[1]")
        if r_max <= r_min:
            raise ScenarioError(f"{where}.reach", f"max {r_max} must exceed min {r_min}")
        count = None
        if "generators" in table:
            if dim == 2:
                raise ScenarioError(f"{where}.generators", "only for 3-D scenarios (2-D uses 2)")
            count = _integer(table["generators"], f"{where}.generators", 3)
        limbs.append(tr.Limb(
            name=lname, hip=_vector(table["hip"], f"{where}.hip", dim), reach=(r_min, r_max),
            max_force=_positive(table["max_force"], f"{where}.max_force"),
            generators=count if count is not None else (4 if dim == 3 else None),
            swing_time=_nonnegative(table.get("swing_time", 0.0), f"{where}.swing_time"),
        ))
    flight = _flag(robot_table.get("flight", False), "robot.flight")
    min_contacts = _integer(robot_table.get("min_contacts", 1), "robot.min_contacts", 0)
    if min_contacts == 0 and not flight:
        min_contacts = 1  # without flight the all-lifted stance is dropped anyway
    robot = tr.Robot(
        body_radius=_nonnegative(robot_table["body_radius"], "robot.body_radius"),
        limbs=tuple(limbs), flight=flight, min_contacts=min_contacts,
        max_stances=_integer(robot_table.get("max_stances", DEFAULT_MAX_STANCES),
                             "robot.max_stances", 1),
        prune=_flag(robot_table.get("prune", True), "robot.prune"),
    )
    if min_contacts > len(limbs):
        raise ScenarioError("robot.min_contacts",
                            f"{min_contacts} exceeds the number of limbs {len(limbs)}")

    pieces: list[tr.TerrainPiece] = []
    for i, table in enumerate(_table_list(data["terrain"], "terrain")):
        pieces.append(_terrain_piece(table, f"terrain[{i}]", dim, pieces))
    contacts, stances, model = tr.derive(head["path"], robot, pieces)
    return _scenario(head, tuple(contacts), tuple(stances), data, terrain=model)


def _terrain_piece(table: Mapping, where: str, dim: int, earlier: list) -> Any:
    from . import terrain as tr

    _check_keys(table, _PIECE_KEYS, _PIECE_REQUIRED, where)
    pname = _name(table["name"], f"{where}.name")
    for bad in ("+", "@"):
        if bad in pname:
            raise ScenarioError(f"{where}.name", f"must not contain {bad!r} (it separates "
                                "contact names in stance names)")
    if any(p.name == pname for p in earlier):
        raise ScenarioError(f"{where}.name", f"duplicate terrain name {pname!r}")
    raw = table["points"]
    need = 2 if dim == 2 else 3
    if not isinstance(raw, list) or len(raw) < need:
        raise ScenarioError(f"{where}.points", f"need at least {need} points")
    points = np.array([_vector(p, f"{where}.points[{k}]", dim) for k, p in enumerate(raw)])
    if dim == 2:
        gaps = np.linalg.norm(np.diff(points, axis=0), axis=1)
        for gap in np.flatnonzero(gaps < _MIN_POINT_SPACING).tolist():
            raise ScenarioError(f"{where}.points[{gap + 1}]", "repeats the previous point")
    else:
        problem = tr.polygon_problem(points)
        if problem:
            raise ScenarioError(f"{where}.points", problem)
    friction = _nonnegative(table["friction"], f"{where}.friction")
    if ("spacing" in table) == ("contacts" in table):
        raise ScenarioError(where, "give exactly one of 'spacing' and 'contacts'")
    spacing = explicit = None
    if "spacing" in table:
        spacing = _positive(table["spacing"], f"{where}.spacing")
    else:
        listed = table["contacts"]
        if not isinstance(listed, list) or not listed:
            raise ScenarioError(f"{where}.contacts", "expected a non-empty list of points")
        explicit = np.array([_vector(p, f"{where}.contacts[{k}]", dim)
                             for k, p in enumerate(listed)])
    piece = tr.TerrainPiece(pname, points, friction, spacing, explicit)
    if explicit is not None:
        for k, p in enumerate(explicit):
            off = tr.on_piece(piece, p)
            if off > tr.ON_SURFACE_TOL:
                raise ScenarioError(f"{where}.contacts[{k}]",
                                    f"lies {off:.3g} m off the piece (tolerance "
                                    f"{tr.ON_SURFACE_TOL:g} m)")
    return piece
