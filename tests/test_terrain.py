"""Stances derived from terrain and limb workspaces (formulations.terrain), the
per-limb timeline (formulations.timeline) and the `stances` / `export` commands.

Tolerances:

* window ends: 1e-9 m. The windows are refined by bisection to
  terrain.WINDOW_TOL = 1e-10 m; the path's arc-length map is exact to ~1e-12 m
  on a straight path, so 1e-9 leaves a factor 10 for both.
* body collision xi: 1e-9 m (brentq to 1e-12 m on the distance function).
* polygon containment (subset pruning): 1e-7 (1 + |u|) m/s^2, far above the
  oracle's ~1e-10 relative agreement between backends and far below any
  real difference between two stances' polygons.
* automaton durations with and without pruning: 1e-9 relative. Both plans
  integrate the same maximum over stances (the superset's polygon contains
  the subset's); what differs is the list of stances the automaton scans
  and the validity ends it steps on (measured: 0 on triskelion, 8e-13 on
  biped_rough), far inside the integration's rtol 1e-8.
"""

from __future__ import annotations

import json
import math
import tomllib

import numpy as np
import pytest
from conftest import run_cli

from comparisons.methods import METHODS, run_method
from formulations import ScenarioError, load_scenario, parse_scenario, scenario_to_toml
from formulations.oracle import make_stance_oracle
from formulations.plan import PlanStatus
from formulations.scenario_io import builtin_names, scenario_from_dict
from formulations.terrain import TerrainPiece, candidates, polygon_normal
from formulations.timeline import limb_timeline

WINDOW_ATOL = 1e-9
TERRAIN_BUILTINS = ["biped_rough", "triskelion", "tripod_terrain_3d"]


def _builtin_dict(name: str) -> dict:
    from importlib import resources

    text = (resources.files("formulations") / "scenarios" / f"{name}.toml").read_text()
    return tomllib.loads(text)


def _one_leg(name: str, path: str, reach: str, terrain: str, *, dim: int = 2,
             robot: str = "", limbs: str = "", body_radius: float = 0.1) -> str:
    """Scenario text: a 30 kg robot whose 600 N limb ``leg`` has its hip at the CoM.

    ``path`` and ``reach`` are TOML arrays; ``robot``: more ``[robot]`` lines (after
    ``body_radius``); ``limbs``: more text after the leg's table (other limbs);
    ``terrain``: the ``[[terrain]]`` tables.
    """
    gravity = "[0.0, -9.81]" if dim == 2 else "[0.0, 0.0, -9.81]"
    hip = "[0.0, 0.0]" if dim == 2 else "[0.0, 0.0, 0.0]"
    return f"""
name = "{name}"
mass = 30.0
gravity = {gravity}
max_speed = 2.0
[path]
points = {path}
[robot]
body_radius = {body_radius}
{robot}[[robot.limbs]]
name = "leg"
hip = {hip}
reach = {reach}
max_force = 600.0
{limbs}{terrain}"""


def _flat(h: float = 0.5, reach=(0.0, 0.7), spacing: float = 0.25, extra: str = "") -> str:
    """One limb at the CoM over a flat floor y = 0; straight path at height h, x in [0, 1]."""
    return _one_leg("flat", f"[[0.0, {h}], [1.0, {h}]]", f"[{reach[0]}, {reach[1]}]", f"""
[[terrain]]
name = "floor"
points = [[-1.0, 0.0], [2.0, 0.0]]
friction = 0.6
spacing = {spacing}
""", robot="max_stances = 50\n", limbs=extra)


def _write(file, text: str):
    """``text`` written to ``file`` (a scenario for the command line); returns ``file``."""
    file.write_text(text)
    return file


def _expected_windows(p: float, h: float, r_min: float, r_max: float, length: float = 1.0):
    """Closed form: the hip at (x, h) reaches (p, 0) iff r_min <= hypot(x - p, h) <= r_max."""
    outer = math.sqrt(r_max**2 - h**2)
    if r_min <= h:
        pieces = [(p - outer, p + outer)]
    else:
        inner = math.sqrt(r_min**2 - h**2)
        pieces = [(p - outer, p - inner), (p + inner, p + outer)]
    out = [(max(lo, 0.0), min(hi, length)) for lo, hi in pieces]
    return [(lo, hi) for lo, hi in out if hi > lo]


def _assert_windows(found, expected, what):
    assert len(found) == len(expected), f"{what}: {found} vs {expected}"
    for (a, b), (c, d) in zip(found, expected, strict=True):
        assert abs(a - c) <= WINDOW_ATOL and abs(b - d) <= WINDOW_ATOL, \
            f"{what}: {found} vs {expected}"


# -- windows: known answers -------------------------------------------------------------
@pytest.mark.parametrize("h, reach", [(0.5, (0.0, 0.7)), (0.45, (0.0, 0.62)),
                                      (0.5, (0.55, 0.7))])
def test_flat_floor_windows_closed_form(h, reach):
    """|x - p| <= sqrt(r^2 - h^2) (and >= sqrt(r_min^2 - h^2) for an annulus that
    excludes the floor below the hip: two windows per contact)."""
    sc = parse_scenario(_flat(h, reach))
    model = sc.terrain
    windows = model.windows["leg"]
    assert windows, "no contact reachable"
    # Every candidate is checked: the unreachable ones must have no window at all.
    for cand in model.candidates:
        p = float(cand.position[0])
        expected = _expected_windows(p, h, *reach)
        _assert_windows(windows.get(cand.name, ()), expected, cand.name)
    if reach[0] > h:
        assert any(len(w) == 2 for w in windows.values())


def test_flat_floor_windows_closed_form_3d():
    """The same in 3-D: a square floor polygon, the path along x at height h, a
    contact at lateral offset y_p: usable iff (x - x_p)^2 + y_p^2 + h^2 <= r^2."""
    h, r = 0.5, 0.7
    text = _one_leg("flat3d", f"[[0.0, 0.0, {h}], [1.0, 0.0, {h}]]", f"[0.0, {r}]", """[[terrain]]
name = "floor"
points = [[-1.0, -1.0, 0.0], [2.0, -1.0, 0.0], [2.0, 1.0, 0.0], [-1.0, 1.0, 0.0]]
friction = 0.6
contacts = [[0.2, 0.3, 0.0], [0.7, -0.1, 0.0], [0.5, 0.6, 0.0]]
""", dim=3, robot="max_stances = 50\n")
    sc = parse_scenario(text)
    for cand in sc.terrain.candidates:
        x, y, _ = cand.position
        half = math.sqrt(max(r**2 - h**2 - y**2, 0.0))
        expected = [(max(x - half, 0.0), min(x + half, 1.0))] if half > 0 else []
        _assert_windows(sc.terrain.windows["leg"].get(cand.name, ()), expected, cand.name)
        np.testing.assert_allclose(cand.normal, [0.0, 0.0, 1.0], atol=1e-15)


def test_step_corner_obstructs_the_straight_segment():
    """A floor contact at (0.3, 0) behind a riser of height s at x = 0.5: the hip at
    (x, h) sees it while the segment passes above the corner (0.5, s), i.e. for
    x < 0.3 + 0.2 h / s (similar triangles). Reach is large, so only that limits."""
    h, s = 0.6, 0.2
    text = _one_leg("step", f"[[0.0, {h}], [1.2, {h}]]", "[0.0, 5.0]", f"""[[terrain]]
name = "ground"
points = [[-1.0, 0.0], [0.5, 0.0], [0.5, {s}], [3.0, {s}]]
friction = 0.6
contacts = [[0.3, 0.0], [1.0, {s}]]
""")
    sc = parse_scenario(text)
    w = sc.terrain.windows["leg"]
    _assert_windows(w["ground_0"], [(0.0, 0.3 + 0.2 * h / s)], "behind the step")
    # The contact on the upper floor is seen from everywhere on the path.
    _assert_windows(w["ground_1"], [(0.0, 1.2)], "on the step")


def test_wall_polygon_obstructs_the_straight_segment_3d():
    """3-D version of the step test: a vertical wall polygon x = 0.5, 0 <= z <= s,
    between a floor contact (0.3, 0, 0) and the hip (x, 0, h): usable while the
    segment passes over the wall's top edge, x < 0.3 + 0.2 h / s."""
    h, s = 0.6, 0.2
    text = _one_leg("wall3d", f"[[0.0, 0.0, {h}], [1.2, 0.0, {h}]]", "[0.0, 5.0]", f"""[[terrain]]
name = "floor"
points = [[-1.0, -1.0, 0.0], [2.0, -1.0, 0.0], [2.0, 1.0, 0.0], [-1.0, 1.0, 0.0]]
friction = 0.6
contacts = [[0.3, 0.0, 0.0]]
[[terrain]]
name = "wall"
points = [[0.5, -1.0, 0.0], [0.5, -1.0, {s}], [0.5, 1.0, {s}], [0.5, 1.0, 0.0]]
friction = 0.6
contacts = [[0.5, 0.5, 0.1]]
""", dim=3)
    sc = parse_scenario(text)
    np.testing.assert_allclose(sc.terrain.pieces[1].normal, [-1.0, 0.0, 0.0], atol=1e-15)
    w = sc.terrain.windows["leg"]
    _assert_windows(w["floor_0"], [(0.0, 0.3 + 0.2 * h / s)], "behind the wall")
    # the wall's own foothold faces -x: usable only from the hip side x < 0.5
    assert w["wall_0"][-1][1] <= 0.5 + WINDOW_ATOL


def test_surface_orientation_from_point_order():
    """A bar above the path: drawn right to left it is a ceiling (solid above, normal
    down) that the hip below can use; drawn left to right its normal points up,
    away from the hip, so it is never usable (and no stance remains)."""
    base = _flat(0.5, (0.0, 0.7), extra="").replace(
        'name = "floor"\npoints = [[-1.0, 0.0], [2.0, 0.0]]',
        'name = "bar"\npoints = [[1.0, 1.0], [0.0, 1.0]]')
    sc = parse_scenario(base)
    assert sc.terrain.windows["leg"]
    for cand in sc.terrain.candidates:
        np.testing.assert_allclose(cand.normal, [0.0, -1.0], atol=1e-15)
    flipped = base.replace("[[1.0, 1.0], [0.0, 1.0]]", "[[0.0, 1.0], [1.0, 1.0]]")
    with pytest.raises(ScenarioError, match="^robot: no stance anywhere"):
        parse_scenario(flipped)


def test_polygon_normal_and_spacing_grid_3d():
    """Newell normal follows the vertex order; a 1 m square with spacing 0.3 gets
    the 3 x 3 grid k * 0.3 (|k| <= 1) around its centre, all on the plane."""
    square = np.array([[0.0, 0.0, 0.2], [1.0, 0.0, 0.2], [1.0, 1.0, 0.2], [0.0, 1.0, 0.2]])
    np.testing.assert_allclose(polygon_normal(square), [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(polygon_normal(square[::-1]), [0, 0, -1], atol=1e-15)
    piece = TerrainPiece("sq", square, 0.5, spacing=0.3)
    pts = np.array([c.position for c in candidates([piece])])
    assert len(pts) == 9
    expected = {(round(0.5 + 0.3 * i, 9), round(0.5 + 0.3 * j, 9))
                for i in (-1, 0, 1) for j in (-1, 0, 1)}
    assert {(round(x, 9), round(y, 9)) for x, y, _ in pts} == expected
    np.testing.assert_allclose(pts[:, 2], 0.2, atol=1e-15)


def test_segment_spacing_places_midpoints_never_corners():
    piece = TerrainPiece("g", np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.25]]), 0.5, spacing=0.3)
    pts = np.array([c.position for c in candidates([piece])])
    # 1 m -> round(1 / 0.3) = 3 parts, midpoints 1/6, 1/2, 5/6; 0.25 m -> 1 part.
    np.testing.assert_allclose(pts, [[1 / 6, 0], [0.5, 0], [5 / 6, 0], [1.0, 0.125]],
                               atol=1e-15)


# -- body collision -----------------------------------------------------------------------
def _clipping(h: float = 0.5, s: float = 0.45, r: float = 0.12, a: float = 0.6) -> str:
    """Two identical legs; a floor up to x = a, then a riser of height s (a step)."""
    return _one_leg("clip", f"[[0.0, {h}], [1.2, {h}]]", "[0.0, 0.7]", f"""[[terrain]]
name = "floor"
points = [[-1.0, 0.0], [{a}, 0.0]]
friction = 0.6
spacing = 0.2
[[terrain]]
name = "step"
points = [[{a}, 0.0], [{a}, {s}], [2.0, {s}]]
friction = 0.6
spacing = 0.2
""", robot="max_stances = 100\n", limbs="""[[robot.limbs]]
name = "leg2"
hip = [0.0, 0.0]
reach = [0.0, 0.7]
max_force = 600.0
""", body_radius=r)


def test_body_clipping_a_step_is_infeasible_at_the_first_contact_xi():
    """The disc (centre height h, radius r) first touches the step's corner (a, s)
    when (a - x)^2 + (h - s)^2 = r^2: x = a - sqrt(r^2 - (h - s)^2)."""
    h, s, r, a = 0.5, 0.45, 0.12, 0.6
    sc = parse_scenario(_clipping(h, s, r, a))  # loading succeeds
    expected = a - math.sqrt(r**2 - (h - s) ** 2)
    xi, piece = sc.terrain.collision
    assert piece == "step" and abs(xi - expected) <= WINDOW_ATOL, (xi, expected)
    for method in sorted(METHODS):
        plan = run_method(sc, method, grid=20)
        assert plan.status is PlanStatus.INFEASIBLE, method
        assert plan.failure.reason == "body collides with terrain step"
        assert abs(plan.failure.xi - expected) <= WINDOW_ATOL


def test_body_clear_of_the_step_has_no_collision():
    sc = parse_scenario(_clipping(h=0.6, s=0.45, r=0.12))  # 0.15 m above the step
    assert sc.terrain.collision is None


def test_clipping_reported_by_the_cli(capsys, tmp_path):
    file = _write(tmp_path / "clip.toml", _clipping())
    code, out, _ = run_cli(capsys, "plan", str(file), "--json")
    plan = json.loads(out)
    assert code == 0 and plan["status"] == "infeasible"
    assert plan["failure"]["reason"] == "body collides with terrain step"
    assert plan["timeline"] is None
    code, out, _ = run_cli(capsys, "stances", str(file))
    assert code == 0 and "body collides with terrain step at xi = " in out


# -- stances: merging, pruning, the cap --------------------------------------------------
def test_identical_contact_sets_merge_and_two_limbs_never_share_a_point():
    sc = parse_scenario(_clipping(h=0.6))  # two identical legs
    model = sc.terrain
    for st in sc.stances:
        names = [c.name for c in st.contacts]
        assert len(set(names)) == len(names)
        # both leg orders give the same set: one stance, its validity the union
        union = sorted(iv for a in model.assignments[st.name] for iv in a.valid)
        covered = _union(union)
        assert covered == [tuple(v) for v in st.valid], st.name
    assert model.counts["assignments"] > model.counts["merged"]


def _union(intervals):
    out = []
    for lo, hi in sorted(intervals):
        if out and lo <= out[-1][1] + 1e-10:
            out[-1] = (out[-1][0], max(out[-1][1], hi))
        else:
            out.append((lo, hi))
    return out


def _builtin_with_robot(name: str, **robot):
    """The built-in ``name`` with its ``[robot]`` table's fields overridden by ``robot``."""
    data = _builtin_dict(name)
    data["robot"] = dict(data["robot"], **robot)
    return scenario_from_dict(data, name)


def _unpruned(name: str):
    return _builtin_with_robot(name, prune=False, max_stances=500)


@pytest.mark.parametrize("name", ["triskelion", "biped_rough"])
def test_superset_polygon_contains_the_subset_polygon(name):
    """The pruning claim, checked with the oracle on the unpruned stance list: where a
    stance and a strict superset of its contacts are both valid, every vertex of the
    subset's (u, b) polygon lies in the superset's u range at that b."""
    sc = _unpruned(name)
    pairs = 0
    for sub in sc.stances:
        names = {c.name for c in sub.contacts}
        for sup in sc.stances:
            if not names < {c.name for c in sup.contacts}:
                continue
            xs = [x for lo, hi in sub.valid for x in np.linspace(lo, hi, 7)[1:-1]
                  if sup.is_valid(x)]
            if not xs:
                continue
            o_sub, o_sup = (make_stance_oracle(sc, s, "faces") for s in (sub, sup))
            for x in xs:
                for u, b in o_sub.polygon(x):
                    lo, hi = o_sup.u_range(x, b)
                    tol = 1e-7 * (1.0 + abs(u))
                    assert lo[0] - tol <= u <= hi[0] + tol, (sub.name, sup.name, x, u, b)
                pairs += 1
    assert pairs > 10  # the claim was exercised


@pytest.mark.parametrize("name", ["triskelion", "biped_rough"])
def test_pruning_never_changes_the_automaton_duration(name):
    from automaton import plan_automaton

    pruned, full = load_scenario(name), _unpruned(name)
    assert len(full.stances) > len(pruned.stances)
    a, b = plan_automaton(pruned), plan_automaton(full)
    assert a.status is b.status is PlanStatus.SUCCESS
    assert abs(a.duration / b.duration - 1.0) <= 1e-9, (a.duration, b.duration)


def test_stance_cap_is_an_error_naming_the_field():
    with pytest.raises(ScenarioError, match=r"^robot\.max_stances: 13 stances remain"):
        _builtin_with_robot("triskelion", max_stances=3)


def test_min_contacts_drops_smaller_stances():
    """Unpruned, biped_rough lists one-foot stances; min_contacts = 2 removes them."""
    assert any(len(st.contacts) == 1 for st in _unpruned("biped_rough").stances)
    sc = _builtin_with_robot("biped_rough", min_contacts=2, prune=False, max_stances=500)
    assert sc.stances and all(len(st.contacts) == 2 for st in sc.stances)


def test_limbs_with_different_force_limits_get_their_own_contacts():
    """The same floor point used by a 600 N leg and a 200 N arm is two model contacts,
    each with its limb's force limit; the never-reachable candidates are no contacts."""
    text = _flat(0.5, (0.0, 0.7), extra="""[[robot.limbs]]
name = "arm"
hip = [0.0, 0.0]
reach = [0.0, 0.7]
max_force = 200.0
""")
    sc = parse_scenario(text)
    by_name = {c.name: c for c in sc.contacts}
    shared = [n for n in by_name if n.endswith("@arm")]
    assert shared
    for name in shared:
        leg_name = name.removesuffix("@arm") + "@leg"
        assert by_name[name].max_force == 200.0 and by_name[leg_name].max_force == 600.0
        np.testing.assert_array_equal(by_name[name].position, by_name[leg_name].position)
    points = {sc.terrain.contact_point[c.name] for c in sc.contacts}
    assert points == {c for c in sc.terrain.contact_point.values()}
    assert len(points) == sc.terrain.counts["reachable"] < sc.terrain.counts["candidates"]
    for st in sc.stances:  # no terrain point twice in one stance
        pts = [sc.terrain.contact_point[c.name] for c in st.contacts]
        assert len(set(pts)) == len(pts)


def test_flight_stance_where_no_contact_is_usable():
    """flight = true, min_contacts = 0: past the floor's end the only option is the
    all-lifted stance 'flight' (no contacts); elsewhere a contact stance prunes it."""
    text = _flat(0.5, (0.0, 0.7)).replace("[robot]", "[robot]\nflight = true\n"
                                          "min_contacts = 0").replace(
        "points = [[-1.0, 0.0], [2.0, 0.0]]", "points = [[-1.0, 0.0], [0.3, 0.0]]")
    sc = parse_scenario(text)
    flight = sc.stance("flight")
    assert flight.contacts == ()
    last = max(hi for w in sc.terrain.windows["leg"].values() for _, hi in w)
    _assert_windows(list(flight.valid), [(last, 1.0)], "flight")
    # the floor [-1, 0.3] gets round(1.3 / 0.25) = 5 parts: the last midpoint is x = 0.17,
    # usable up to 0.17 + sqrt(r^2 - h^2)
    assert abs(last - (0.17 + math.sqrt(0.7**2 - 0.5**2))) <= WINDOW_ATOL


# -- built-ins ---------------------------------------------------------------------------
def test_terrain_builtins_are_listed():
    assert set(TERRAIN_BUILTINS) <= set(builtin_names())


@pytest.mark.parametrize("name", TERRAIN_BUILTINS)
def test_terrain_builtin_windows_hold_the_usability_test(name):
    """Every window's interior passes the usability test of its limb and contact, and
    points just outside a window end (1e-6 m) fail it unless the path ends there."""
    from formulations.terrain import _usable

    sc = load_scenario(name)
    model = sc.terrain
    point = {c.name: c for c in model.candidates}
    for limb in model.robot.limbs:
        for contact, windows in model.windows[limb.name].items():
            cand = [point[model.contact_point[contact]]]
            for lo, hi in windows:
                inside = np.linspace(lo, hi, 9)[1:-1]
                assert _usable(sc.path, model.pieces, limb, cand, inside).all()
                for x in (lo - 1e-6, hi + 1e-6):
                    if 0.0 <= x <= sc.length:
                        assert not _usable(sc.path, model.pieces, limb, cand,
                                           np.array([x])).any(), (limb.name, contact, x)


@pytest.mark.parametrize("name", TERRAIN_BUILTINS)
def test_terrain_builtin_stances_are_the_limbs_options(name):
    """At sampled xi: each stance valid there has a limb assignment whose contacts are
    each inside that limb's window, and the stances cover the whole path."""
    sc = load_scenario(name)
    model = sc.terrain
    assert sc.terrain.collision is None
    xi = np.linspace(0.0, sc.length, 301)
    assert sc.valid_mask(xi).any(axis=0).all()
    for st in sc.stances:
        for x in xi[st.is_valid(xi)]:
            ok = False
            for a in model.assignments[st.name]:
                if not any(lo - 1e-9 <= x <= hi + 1e-9 for lo, hi in a.valid):
                    continue
                ok = all(c is None or any(lo - 1e-9 <= x <= hi + 1e-9
                                          for lo, hi in model.windows[limb][c])
                         for limb, c in zip(model.limb_names, a.limbs, strict=True))
                assert sorted(c for c in a.limbs if c) == sorted(c.name for c in st.contacts)
                if ok:
                    break
            assert ok, (st.name, x)


@pytest.mark.parametrize("name", TERRAIN_BUILTINS)
def test_export_round_trip_plans_identically(name, capsys):
    from automaton import plan_automaton

    sc = load_scenario(name)
    code, out, err = run_cli(capsys, "export", name)
    assert code == 0 and err == ""
    assert "[robot]" not in out and "[[stances]]" in out
    again = parse_scenario(out)
    assert again.terrain is None
    assert [s.name for s in again.stances] == [s.name for s in sc.stances]
    assert [s.valid for s in again.stances] == [s.valid for s in sc.stances]
    for c, d in zip(again.contacts, sc.contacts, strict=True):
        assert c.name == d.name and np.array_equal(c.generators, d.generators)
    a, b = plan_automaton(sc), plan_automaton(again)
    assert a.status is b.status is PlanStatus.SUCCESS
    assert a.duration == b.duration and a.stance == b.stance
    assert scenario_to_toml(again) == out  # the writer is a fixed point


# -- timeline ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["triskelion", "biped_rough"])
def test_timeline_tiles_time_and_matches_the_plan(name):
    from conftest import automaton_plan

    plan = automaton_plan(name)
    tl = limb_timeline(plan)
    model = plan.scenario.terrain
    T = tl.duration  # the plan's sampled time law (plan.duration may differ by ~1e-5)
    assert T == plan.times()[-1]
    for limb in tl.limbs:
        phases, swings = tl.of(limb)
        pieces = sorted([(p.t_down, p.t_up) for p in phases]
                        + [(s.t_start, s.t_end) for s in swings])
        # contact phases and swings tile [0, T] without gaps or overlaps
        assert pieces[0][0] == 0.0 and abs(pieces[-1][1] - T) <= 1e-12 * T
        for (_, b), (c, _) in zip(pieces[:-1], pieces[1:], strict=True):
            assert abs(b - c) <= 1e-12 * T
        for p in phases:  # a limb holds a contact only inside its window
            windows = model.windows[limb][p.contact]
            assert any(lo - 1e-9 <= p.xi_down and p.xi_up <= hi + 1e-9 for lo, hi in windows)
    # at every interval the held contacts are the stance's contacts
    times = plan.times()
    for k, label in enumerate(plan.stance):
        t_mid = 0.5 * (times[k] + times[k + 1])
        held = sorted(p.contact for p in tl.phases if p.t_down <= t_mid <= p.t_up)
        want = sorted(c.name for c in plan.scenario.stance(label.split("|")[0]).contacts)
        assert held == want, (k, label)


def test_swing_time_shortfalls():
    """The automaton's transitions are instantaneous: a foot moving to a new foothold
    is a zero-length swing, short of biped_rough's swing_time 0.1 s by 0.1 s."""
    from conftest import automaton_plan

    tl = limb_timeline(automaton_plan("biped_rough"))
    between = [s for s in tl.swings if s.from_contact and s.to_contact]
    assert between
    assert len(tl.shortfalls) == sum(s.duration < 0.1 for s in between)
    for f in tl.shortfalls:
        assert f.shortfall == pytest.approx(0.1 - (f.t_end - f.t_start), abs=1e-15)
        assert 0.0 < f.shortfall <= 0.1


def test_timeline_of_a_discretised_plan():
    """Any method's plan gives a timeline: the SOCP on the automaton's schedule."""
    sc = load_scenario("triskelion")
    plan = run_method(sc, "socp", grid=60)
    assert plan.ok
    tl = limb_timeline(plan)
    assert {p.limb for p in tl.phases} == {"back", "front", "arm"}
    assert tl.duration == pytest.approx(plan.duration, rel=1e-12)


def test_plan_json_has_the_timeline_for_terrain_scenarios_only(capsys):
    code, out, _ = run_cli(capsys, "plan", "biped_rough", "--json")
    data = json.loads(out)
    assert code == 0 and data["status"] == "success"
    tl = data["timeline"]
    assert tl["limbs"] == ["left", "right"] and tl["phases"] and "shortfalls" in tl
    code, out, _ = run_cli(capsys, "plan", "double_integrator", "--json")
    assert "timeline" not in json.loads(out)


# -- commands ------------------------------------------------------------------------------
def test_stances_json(capsys):
    code, out, err = run_cli(capsys, "stances", "triskelion", "--json")
    assert code == 0 and err == ""
    data = json.loads(out)
    sc = load_scenario("triskelion")
    assert data["terrain"] and data["counts"]["stances"] == len(sc.stances) == 13
    assert data["counts"]["merged"] >= data["counts"]["stances"]
    assert [limb["name"] for limb in data["limbs"]] == ["back", "front", "arm"]
    assert "bar_0" in data["limbs"][2]["windows"]  # the arm holds the bar
    assert "bar_0" not in data["limbs"][0]["windows"]  # a leg cannot reach it
    assert [s["name"] for s in data["stances"]] == [s.name for s in sc.stances]


def test_stances_text_for_explicit_scenarios(capsys):
    code, out, _ = run_cli(capsys, "stances", "gap_hop")
    assert code == 0 and "explicit stances" in out and "bridge" in out


# -- bad input ----------------------------------------------------------------------------
GOOD = _clipping(h=0.6)

BAD = [
    (GOOD.replace("reach = [0.0, 0.7]\nmax_force = 600.0\n[[robot.limbs]]\nname = \"leg2\"\n"
                  "hip = [0.0, 0.0]\nreach = [0.0, 0.7]",
                  "reach = [0.0, 0.7]\nmax_force = 600.0\n[[robot.limbs]]\nname = \"leg2\"\n"
                  "hip = [0.0, 0.0]\nreach = [0.7, 0.2]"), "robot.limbs[1].reach"),
    (GOOD.replace("points = [[-1.0, 0.0], [0.6, 0.0]]", "points = [[-1.0, 0.0]]"),
     "terrain[0].points"),
    (GOOD.replace("points = [[-1.0, 0.0], [0.6, 0.0]]", "points = [[-1.0, 0.0], [-1.0, 0.0]]"),
     "terrain[0].points[1]"),
    (GOOD.replace("friction = 0.6\nspacing = 0.2\n[[terrain]]",
                  "friction = 0.6\ncontacts = [[0.0, 0.1]]\n[[terrain]]"),
     "terrain[0].contacts[0]"),
    (GOOD.replace("spacing = 0.2\n[[terrain]]", "spacing = 0.2\ncontacts = [[0.0, 0.0]]\n"
                  "[[terrain]]"), "terrain[0]"),
    (GOOD.replace('name = "step"', 'name = "floor"'), "terrain[1].name"),
    (GOOD.replace("body_radius = 0.12", "body_radius = -0.1"), "robot.body_radius"),
    (GOOD.replace("max_force = 600.0", "max_force = 600.0\ngenerators = 4", 1),
     "robot.limbs[0].generators"),
    (GOOD.replace("[robot]", "[robot]\nmin_contacts = 3"), "robot.min_contacts"),
    (GOOD.replace("hip = [0.0, 0.0]", "hip = [0.0, 0.0, 0.0]", 1), "robot.limbs[0].hip"),
    (GOOD + '\n[[contacts]]\nname = "x"\n', "contacts"),
    (GOOD.replace("spacing = 0.2", "spacing = 0.0", 1), "terrain[0].spacing"),
    (GOOD.replace("[robot]", "[robot]\nwheels = 4"), "robot.wheels"),
]


@pytest.mark.parametrize("text, field", BAD, ids=[f for _, f in BAD])
def test_bad_terrain_input_one_line_exit_2(capsys, tmp_path, text, field):
    assert text != GOOD
    file = _write(tmp_path / "bad.toml", text)
    code, out, err = run_cli(capsys, "check", str(file))
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"mctopp: {field}: "), lines


def test_good_terrain_file_checks(capsys, tmp_path):
    file = _write(tmp_path / "good.toml", GOOD)
    assert run_cli(capsys, "check", str(file)) == (0, "ok\n", "")


@pytest.mark.parametrize("bad, why", [
    ([[0, 0, 0], [1, 0, 0], [1, 1, 0.1], [0, 1, 0]], "not planar"),
    ([[0, 0, 0], [1, 0, 0], [0.2, 0.2, 0], [0, 1, 0]], "not strictly convex"),
    ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], "collinear"),
])
def test_bad_3d_polygon_names_the_field(bad, why):
    text = _one_leg("p", "[[0.0, 0.0, 0.5], [1.0, 0.0, 0.5]]", "[0.0, 0.7]", f"""[[terrain]]
name = "floor"
points = {json.dumps(bad)}
friction = 0.6
spacing = 0.2
""", dim=3)
    with pytest.raises(ScenarioError, match=rf"^terrain\[0\]\.points: .*{why}"):
        parse_scenario(text)


# -- figures ------------------------------------------------------------------------------
@pytest.fixture
def agg():
    """Matplotlib's non-interactive backend (the figure tests draw, never show)."""
    import matplotlib

    matplotlib.use("Agg")
def _bars(ax):
    """(x_start, width) of every broken_barh rectangle on ``ax``, per collection."""
    from matplotlib.collections import PolyCollection

    out = []
    for coll in ax.collections:
        if isinstance(coll, PolyCollection):
            spans = []
            for path in coll.get_paths():
                xs = path.vertices[:, 0]
                spans.append((float(xs.min()), float(xs.max() - xs.min())))
            out.append(spans)
    return out


def test_terrain_figure_draws_every_window_and_stance(agg):
    from comparisons.figures import figure_terrain

    sc = load_scenario("triskelion")
    fig = figure_terrain(sc, dpi=40)
    scene, windows_ax, stances_ax = fig.axes
    expected = [w for limb in sc.terrain.limb_names
                for w in sc.terrain.windows[limb].values()]
    drawn = _bars(windows_ax)
    assert len(drawn) == len(expected)
    for spans, w in zip(drawn, expected, strict=True):
        np.testing.assert_allclose(spans, [(lo, hi - lo) for lo, hi in w], atol=1e-12)
    drawn = _bars(stances_ax)
    assert len(drawn) == len(sc.stances)
    for spans, st in zip(drawn, sc.stances, strict=True):
        np.testing.assert_allclose(spans, [(lo, hi - lo) for lo, hi in st.valid], atol=1e-12)
    labels = [t.get_text() for t in stances_ax.get_yticklabels()]
    assert labels == [st.name for st in sc.stances]


def test_timeline_figure_draws_every_phase_and_flags_short_swings(agg):
    from conftest import automaton_plan

    from comparisons.figures import figure_timeline

    plan = automaton_plan("biped_rough")
    tl = limb_timeline(plan)
    fig = figure_timeline(plan, dpi=40)
    ax = fig.axes[0]
    spans = sorted(s for coll in _bars(ax) for s in coll)
    want = sorted([(p.t_down, p.t_up - p.t_down) for p in tl.phases]
                  + [(s.t_start, s.duration) for s in tl.swings if s.duration > 0])
    np.testing.assert_allclose(spans, want, atol=1e-12)
    red_ticks = [ln for ln in ax.lines if ln.get_color() == "red"]
    assert len(red_ticks) == sum(s.t_end == s.t_start for s in tl.shortfalls) > 0


def test_scenario_figures_write_the_terrain_files(agg, tmp_path):
    from comparisons.figures import scenario_figures

    written = scenario_figures(load_scenario("biped_rough"), tmp_path)
    names = sorted(p.name for p in written)
    assert names == ["phase_biped_rough.png", "terrain_biped_rough.png",
                     "timeline_biped_rough.png"]
    assert all(p.stat().st_size > 0 for p in written)
