"""Seeded random 2-D **terrain** scenarios: the default corpus of the bound checks and the fuzz.

Corpus ``terrain`` (version :data:`CORPUS_VERSION`). ``mctopp compare --random K`` and
``mctopp fuzz`` draw scenario ``i`` of seed ``S`` from its own generator
``numpy.random.default_rng([S, i])`` (so a scenario does not depend on how many are
drawn), named ``terrain_s<S>_<iii>``. Unlike the older ``gait`` corpus
(:mod:`comparisons.random_scenarios`, hand-placed footholds and stance windows), a
scenario here is a ``[robot]`` + ``[[terrain]]`` table: the terrain pipeline
(:func:`formulations.terrain.derive`, through
:func:`formulations.scenario_io.scenario_from_dict`) derives the candidate contacts,
each limb's usable windows and the stances. What is drawn:

* **Floor**: 3-5 floor pieces from ``x = -0.8`` to ``width + 0.8`` m, one polyline (solid
  below) with vertical risers between pieces of different height (``steps``, 4-15 cm)
  and, with feature ``gap``, a pit of 10-30 cm between two polylines (walls 0.5 m
  deep). Candidate contacts every ``spacing`` m along every segment (risers and pit
  walls included: a foot may push against a step's face).
* **Path**: a natural spline through 3-6 points at a height ``h`` in 0.45-0.75 m over the
  floor below each point (a gap takes its edges' mean), so steps become curvature;
  ``hill`` raises one interior point by 5-20 cm (a crest of the MVC).
* **Robot**: 2-4 limbs. Two legs (hips 0-0.2 m behind / ahead of the CoM, 0-0.1 m below
  it; reach from 10-45 % of the hip height up to 1.15-1.5 times it; 0.6-1.5 times the
  weight each); with ``ceiling`` an arm (hip 5-15 cm above the CoM; reach up to 0.1-0.2
  m beyond the ceiling) for a *short* ceiling piece (0.2-0.6 m, 25-50 cm above the
  path): its stances contain feet-only ones, so the MVC jumps where it is reachable;
  otherwise or as a fourth limb a middle leg. ``wall``: a wall beyond the end of the
  path, reached by the front leg. ``min_contacts`` 2 (1 on a fifth of the robots),
  body disc radius 5-15 cm. Narrow stance overlaps and stance changes under MVC kinks
  arise where a limb's reach meets the contact spacing and the steps.
* ``spacing``: 0.8-1.3 times a leg's horizontal reach (about two candidates within
  reach of each leg), at least 0.15 m. While the pipeline finds more stances than its
  cap (:data:`formulations.scenario_io.DEFAULT_MAX_STANCES`) the spacing grows by
  ``max(1.15, 1.05 sqrt(count / cap))`` (at most 1.6, :data:`SPACING_RETRIES` tries);
  a count far above the cap or one that stops falling is redrawn instead.

Kinds (the label is the first word after ``random`` in the description, see
:func:`comparisons.random_scenarios.scenario_kind`; probabilities :data:`KIND_PROBABILITIES`):

``traversable``   the draw is kept only when some stance is valid at every ``xi`` (checked
                  on :data:`COVERAGE_SAMPLES` points) and admits some speed there
                  (:func:`admissible_everywhere`, every 5 mm: a stance can be valid where
                  its contacts cannot hold the body at any speed), the body disc clears
                  the terrain, and both ends are holdable
                  (:func:`comparisons.random_scenarios.end_holdability`, the oracle
                  check of the gait corpus with its ``U_MARGIN`` / ``END_ZONE``).
                  Whether the whole path is traversable is the automaton's verdict.
``coverage_gap``  a pit wider than ``2 max_l(|hip_x| + r_max) + 35..60 cm``: over its
                  middle no hip is within reach of any terrain point, so no stance is
                  valid on a stretch of at least 35 cm (wider than two grid intervals of
                  the sweeps' coarsest grid) and every method must report the scenario
                  infeasible. No ceiling or wall (they could be reached over the pit).
``weak``          the same wide pit, with a ceiling over it held by two extra weak arms
                  (15 % of the weight each, so 4-6 limbs; ``min_contacts = 1``) and a
                  flat path over it:
                  mid-path only the arms carry the body, usually (not provably: a
                  curved path can help) too weak.

All kinds are redrawn (:data:`MAX_DRAWS` times at most, same generator) until both
ends are holdable, the body does not collide, and the stance count is under the cap;
the broken kinds therefore fail where their label says. The description records the
corpus, the limb count, the features and the stance count, e.g. ``"random traversable;
corpus terrain v1; 3 limbs; 9 stances; features: steps, ceiling"``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from formulations.errors import ScenarioError
from formulations.model import Scenario

from .random_scenarios import _floor_height  # the floor-height rule of both corpora

G = 9.81  # m/s^2
CORPUS_VERSION = 1
KINDS = ("traversable", "coverage_gap", "weak")
# Mostly traversable, so that >= 80 % of a batch exercises the automaton to the end.
KIND_PROBABILITIES = (0.9, 0.05, 0.05)
MAX_DRAWS = 200          # redraws until a draw is acceptable (typically a few)
COVERAGE_SAMPLES = 4001  # xi samples of the coverage check of traversable draws
ADMISSIBLE_STEP = 5e-3   # m: grid of the some-speed-admissible check of traversable draws
SPACING_GROWTH = 1.15    # least spacing factor per retry while the stance cap is exceeded
SPACING_RETRIES = 4
MAX_OVER_CAP = 4         # a first count above 4 x the cap is redrawn, not re-spaced
PIT_DEPTH = 0.5          # m: depth of the walls of a gap / pit
FLOOR_X0, FLOOR_MARGIN = -0.8, 0.8  # the floor starts at x = -0.8 and ends 0.8 past the path


def _floor_pieces(rng: np.random.Generator, width: float, steps: bool, gap: float,
                  gap_centre: float | None) -> list[tuple[float, float, float]]:
    """Floor pieces ``(x0, x1, height)`` from ``FLOOR_X0`` to ``width + FLOOR_MARGIN``;
    ``height = nan`` marks a gap of width ``gap`` centred at ``gap_centre``
    (``None``: at a random piece boundary inside the path)."""
    x_lo, x_hi = FLOOR_X0, width + FLOOR_MARGIN
    n = int(rng.integers(3, 6))
    inner = np.sort(rng.uniform(0.15 * width, 0.85 * width, n - 1))
    edges = np.concatenate([[x_lo], inner, [x_hi]])
    heights, h = [], 0.0
    for k in range(n):
        if steps and k > 0 and rng.random() < 0.6:
            h += float(rng.choice([-1.0, 1.0]) * rng.uniform(0.04, 0.15))
        heights.append(h)
    pieces = [(float(edges[k]), float(edges[k + 1]), heights[k]) for k in range(n)]
    if gap <= 0.0:
        return pieces
    centre = gap_centre if gap_centre is not None else float(rng.choice(inner))
    a, b = centre - 0.5 * gap, centre + 0.5 * gap
    out: list[tuple[float, float, float]] = []
    for x0, x1, hh in pieces:
        if x1 <= a or x0 >= b:
            out.append((x0, x1, hh))
            continue
        if x0 < a:
            out.append((x0, a, hh))
        if x1 > b:
            out.append((b, x1, hh))
    out.append((a, b, float("nan")))
    out.sort()
    return [(x0, x1, hh) for x0, x1, hh in out if x1 - x0 > 1e-6]


def _floor_polylines(pieces: list[tuple[float, float, float]]) -> list[list[list[float]]]:
    """Polylines of the floor, left to right (solid below): one per solid run, risers
    between pieces of different height, pit walls ``PIT_DEPTH`` deep at a gap."""
    lines: list[list[list[float]]] = []
    current: list[list[float]] = []
    for k, (a, b, h) in enumerate(pieces):
        if not np.isfinite(h):
            if current:
                current.append([a, current[-1][1] - PIT_DEPTH])  # wall down into the pit
                lines.append(current)
            current = []
            continue
        if not current:
            if k > 0:  # right of a pit: its wall up
                current = [[a, h - PIT_DEPTH]]
            current.append([a, h])
        elif abs(current[-1][1] - h) > 1e-9:
            current.append([a, h])  # a riser
        current.append([b, h])
    if current:
        lines.append(current)
    return [_dedupe(line) for line in lines]


def _dedupe(points: list[list[float]]) -> list[list[float]]:
    out = [points[0]]
    for p in points[1:]:
        if abs(p[0] - out[-1][0]) > 1e-9 or abs(p[1] - out[-1][1]) > 1e-9:
            out.append(p)
    return out


def _draw(rng: np.random.Generator, name: str, kind: str) -> dict[str, Any]:
    """One candidate terrain-scenario table of ``kind`` (not yet checked)."""
    mass = float(rng.uniform(20.0, 60.0))
    weight = mass * G
    height = float(rng.uniform(0.45, 0.75))   # CoM over the floor
    mu = float(rng.uniform(0.4, 1.0))
    broken = kind in ("coverage_gap", "weak")
    features = {f: bool(rng.random() < p) for f, p in (
        ("steps", 0.55), ("gap", 0.3), ("hill", 0.35), ("ceiling", 0.4), ("wall", 0.15))}
    if broken:
        features["ceiling"] = features["wall"] = False
        features["gap"] = True
        if kind == "weak":
            features["hill"] = False

    # robot: two legs, then an arm (ceiling) and/or a middle leg. Every leg has the
    # same force limit, so a terrain point is one model contact whichever leg uses it
    # (limbs with different limits give one contact per limit: twice the stances).
    n_limbs = int(rng.choice([2, 3, 4], p=[0.4, 0.35, 0.25]))
    if features["ceiling"]:
        n_limbs = max(n_limbs, 3)  # the arm
    hx, hy = float(rng.uniform(0.0, 0.2)), float(rng.uniform(0.0, 0.1))
    hip_h = height - hy
    leg_reach = [float(rng.uniform(0.3, 0.8)) * hip_h, float(rng.uniform(1.1, 1.35)) * hip_h]
    leg_force = float(rng.uniform(0.6, 1.5)) * weight
    limbs: list[dict[str, Any]] = [
        {"name": "back", "hip": [-hx, -hy], "reach": leg_reach, "max_force": leg_force},
        {"name": "front", "hip": [hx, -hy], "reach": leg_reach, "max_force": leg_force}]
    # the ceiling just beyond the legs' reach (hands only), the arm reaching 8-18 cm past it
    ceiling_rise = leg_reach[1] - hy + float(rng.uniform(0.03, 0.15))
    arm_hip = float(rng.uniform(0.05, 0.15))
    arm_top = ceiling_rise - arm_hip
    arm = {"name": "arm", "hip": [0.0, arm_hip],
           "reach": [max(0.05, arm_top - float(rng.uniform(0.1, 0.25))),
                     arm_top + float(rng.uniform(0.08, 0.18))],
           "max_force": float(rng.uniform(0.3, 1.0)) * weight}
    middle = {"name": "middle", "hip": [float(rng.uniform(-0.1, 0.1)), -hy],
              "reach": [float(rng.uniform(0.3, 0.8)) * hip_h,
                        float(rng.uniform(1.05, 1.3)) * hip_h],
              "max_force": leg_force}
    middle2 = {**middle, "name": "middle2", "hip": [-middle["hip"][0], -hy]}
    limbs += ([arm, middle] if features["ceiling"] else [middle, middle2])[:n_limbs - 2]
    if kind == "weak":  # two weak arms for the ceiling over the pit
        limbs += [{**arm, "name": f"arm{k}", "hip": [(k - 0.5) * 0.1, arm_hip],
                   "max_force": 0.15 * weight} for k in (0, 1)]
    reach_x = max(abs(limb["hip"][0]) + limb["reach"][1] for limb in limbs)

    # floor and path
    if broken:
        # the uncovered stretch (pit - 2 reach_x >= 0.35 m) holds at least two grid
        # nodes of N = 25 on paths up to 4.4 m, so the grid methods see it too
        pit = 2.0 * reach_x + float(rng.uniform(0.35, 0.6))
        width = pit + float(rng.uniform(0.8, 1.4))
        gap_centre: float | None = float(rng.uniform(0.45, 0.55)) * width
    else:
        width = float(rng.uniform(0.9, 2.0))
        pit = float(rng.uniform(0.1, 0.3)) if features["gap"] else 0.0
        gap_centre = None
    pieces = _floor_pieces(rng, width, features["steps"], pit, gap_centre)
    n_pts = int(rng.integers(3, 7))
    xs = np.linspace(0.0, width, n_pts)
    ys = np.array([_floor_height(pieces, x) + height + float(rng.normal(0.0, 0.02)) for x in xs])
    if features["hill"]:
        ys[int(rng.integers(1, n_pts - 1))] += float(rng.uniform(0.05, 0.2))
    if kind == "weak":  # flat over the pit: no ballistic help from curvature
        ys = np.full(n_pts, float(np.mean(ys)))
    points = [[float(x), float(y)] for x, y in zip(xs, ys, strict=True)]

    # about one to two candidates within a leg's horizontal reach (keeps the stances few)
    half_reach = float(np.sqrt(leg_reach[1] ** 2 - hip_h**2))
    spacing = max(0.15, float(rng.uniform(0.8, 1.3)) * half_reach)
    terrain: list[dict[str, Any]] = [
        {"name": f"floor{k}", "points": line, "friction": mu, "spacing": spacing}
        for k, line in enumerate(_floor_polylines(pieces))]
    detail = ""
    if features["ceiling"]:
        c_len = float(rng.uniform(0.2, 0.6))
        c0 = float(rng.uniform(0.0, max(width - c_len, 0.01)))
        top = float(np.interp(c0 + 0.5 * c_len, xs, ys)) + ceiling_rise
        terrain.append({"name": "ceiling", "points": [[c0 + c_len, top], [c0, top]],
                        "friction": float(rng.uniform(0.3, 0.8)),
                        "spacing": max(spacing, 0.5 * c_len)})
    if features["wall"]:
        wx = width + float(rng.uniform(0.2, 0.5))
        base = _floor_height(pieces, wx)
        terrain.append({"name": "wall", "points": [[wx, base], [wx, base + height + 0.4]],
                        "friction": mu, "spacing": spacing})
    if kind == "weak":
        a, b = gap_centre - 0.5 * pit, gap_centre + 0.5 * pit
        top = float(ys[0]) + ceiling_rise
        terrain.append({"name": "ceiling", "points": [[b + 0.2, top], [a - 0.2, top]],
                        "friction": float(rng.uniform(0.5, 1.0)), "spacing": spacing})
        detail = f"weak arms over the pit x in [{a:.3f}, {b:.3f}]"
    elif kind == "coverage_gap":
        a, b = gap_centre - 0.5 * pit, gap_centre + 0.5 * pit
        detail = f"pit x in [{a:.3f}, {b:.3f}] wider than any reach"

    min_contacts = 1 if kind == "weak" or rng.random() < 0.2 else 2
    on = [f for f, v in features.items() if v]
    return {
        "name": name,
        "description": f"random {kind}; corpus terrain v{CORPUS_VERSION}; {len(limbs)} limbs; "
                       f"features: {', '.join(on) or 'none'}" + (f"; {detail}" if detail else ""),
        "mass": mass, "gravity": [0.0, -G], "max_speed": float(rng.uniform(1.0, 3.0)),
        "start_speed": 0.0 if rng.random() < 0.7 else float(rng.uniform(0.1, 0.6)),
        "end_speed": 0.0 if rng.random() < 0.7 else float(rng.uniform(0.1, 0.6)),
        "path": {"points": points},
        "robot": {"body_radius": float(rng.uniform(0.05, 0.15)),
                  "min_contacts": min_contacts, "limbs": limbs},
        "terrain": terrain,
    }


def _with_spacing(data: dict[str, Any], factor: float) -> dict[str, Any]:
    pieces = [{**p, "spacing": p["spacing"] * factor} for p in data["terrain"]]
    return {**data, "terrain": pieces}


def _load(data: dict[str, Any]) -> tuple[dict[str, Any], Scenario] | None:
    """Load ``data``, growing its spacing while the stance cap is exceeded; ``None`` (redraw)
    when no stance exists, the count is far above the cap, stops falling, or is still above
    it after :data:`SPACING_RETRIES` tries (a fresh draw is cheaper than many derivations)."""
    import re

    from formulations.scenario_io import DEFAULT_MAX_STANCES, scenario_from_dict

    previous = None
    for _ in range(SPACING_RETRIES):
        try:
            return data, scenario_from_dict(data, str(data["name"]))
        except ScenarioError as exc:
            found = re.match(r"(\d+) stances", exc.reason)
            if exc.field != "robot.max_stances" or found is None:
                return None  # e.g. no stance anywhere, too many limb combinations
            count = int(found.group(1))
            if count > MAX_OVER_CAP * DEFAULT_MAX_STANCES or (previous and count >= previous):
                return None
            previous = count
            # the count falls roughly like spacing^-2: aim just below the cap
            growth = min(1.6, max(SPACING_GROWTH, 1.05 * (count / DEFAULT_MAX_STANCES) ** 0.5))
            data = _with_spacing(data, growth)
    return None


def acceptable(scenario: Scenario, kind: str) -> bool:
    """The acceptance test of a draw (module docstring): no body collision, holdable
    ends, and for ``traversable`` a valid stance at every sampled ``xi``."""
    from comparisons.random_scenarios import end_holdability

    if scenario.terrain is not None and scenario.terrain.collision is not None:
        return False
    if kind == "traversable":
        xi = np.linspace(0.0, scenario.length, COVERAGE_SAMPLES)
        if not scenario.valid_mask(xi).any(axis=0).all():
            return False
        if not admissible_everywhere(scenario):
            return False
    return all(end_holdability(scenario))


def admissible_everywhere(scenario: Scenario, backend: str = "faces") -> bool:
    """Some valid stance admits some speed (``b_min <= min(b_max, b_cap)``, a non-empty
    b-range below the speed cap) at every point of a grid of step :data:`ADMISSIBLE_STEP`:
    a necessary condition for traversal (a necessary one only: the MVC may still be
    too low to get over, and a hole between grid points is not seen)."""
    from formulations.oracle import Oracle

    n = max(201, int(np.ceil(scenario.length / ADMISSIBLE_STEP)) + 1)
    xi = np.linspace(0.0, scenario.length, n)
    b_lo, b_hi = Oracle(scenario, backend).stance_b_ranges(xi)
    return bool((b_lo <= np.minimum(b_hi, scenario.b_cap)).any(axis=0).all())


def random_terrain_dict(rng: np.random.Generator, name: str,
                        kind: str | None = None) -> dict[str, Any]:
    """One random terrain scenario table, redrawn until :func:`acceptable`.

    ``kind`` (default: drawn with :data:`KIND_PROBABILITIES`) is one of :data:`KINDS`.
    Should :data:`MAX_DRAWS` draws all fail (not seen), the last loadable draw is
    returned with kind ``unholdable`` so that a sweep still runs.
    """
    kind = kind or str(rng.choice(KINDS, p=KIND_PROBABILITIES))
    last: dict[str, Any] | None = None
    for _ in range(MAX_DRAWS):
        loaded = _load(_draw(rng, name, kind))
        if loaded is None:
            continue
        data, sc = loaded
        data["description"] += f"; {len(sc.stances)} stances"
        last = data
        if acceptable(sc, kind):
            return data
    if last is None:
        raise RuntimeError(f"{name}: no loadable terrain draw in {MAX_DRAWS} tries")
    last["description"] = last["description"].replace(f"random {kind}", "random unholdable", 1)
    return last


def random_terrain_dicts(count: int, seed: int = 0, start: int = 0) -> list[dict[str, Any]]:
    """Tables ``start .. start + count - 1``; number ``i`` comes from ``default_rng([seed, i])``."""
    return [random_terrain_dict(np.random.default_rng([seed, i]), f"terrain_s{seed}_{i:03d}")
            for i in range(start, start + count)]


# -- corpora -------------------------------------------------------------------------
# Versioned corpora of ``mctopp compare --random`` and ``mctopp fuzz --corpus``:
# ``terrain`` (this module, the default) and ``gait`` (comparisons.random_scenarios,
# hand-placed footholds; the corpus of the fuzz results committed before the terrain
# corpus and of the frozen regression data).
CORPORA = ("terrain", "gait")
DEFAULT_CORPUS = "terrain"


def corpus_dicts(count: int, seed: int = 0, start: int = 0,
                 corpus: str = DEFAULT_CORPUS) -> list[dict[str, Any]]:
    """Scenario tables ``start .. start + count - 1`` of ``corpus`` (one of :data:`CORPORA`),
    number ``i`` from ``default_rng([seed, i])``."""
    if corpus == "terrain":
        return random_terrain_dicts(count, seed, start)
    if corpus == "gait":
        from comparisons.random_scenarios import random_scenario_dicts

        return random_scenario_dicts(count, seed, start)
    raise ValueError(f"unknown corpus {corpus!r}; expected one of {', '.join(CORPORA)}")


def corpus_label(corpus: str) -> str:
    """One line naming the corpus and its generator (for report headers)."""
    if corpus == "terrain":
        return (f"corpus terrain v{CORPUS_VERSION} (comparisons/random_terrain.py: random "
                "terrains, stances derived by formulations/terrain.py)")
    return "corpus gait (comparisons/random_scenarios.py: hand-placed footholds and windows)"
