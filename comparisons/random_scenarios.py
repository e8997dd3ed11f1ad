"""Seeded random 2-D scenarios for the bound checks (``mctopp compare --random K``).

Each scenario is drawn from its own generator ``numpy.random.default_rng([seed, i])``,
so scenario ``i`` does not depend on how many are drawn. A scenario is a
terrain of floor pieces (with **gaps** and **steps**), optionally a **ceiling**
and a **wall**, a CoM path at roughly constant height over the floor, footholds
on the floor pieces and hand holds on the ceiling / wall, and a sequence of
stances whose validity windows along the path **overlap** (so a transition is
possible) — except in the deliberately broken cases:

``kind = "traversable"``  windows overlap; the first and last stances straddle the
                          start and end of the path (static start/stop is possible).
``kind = "coverage_gap"`` one window ends before the next starts: some stretch of
                          the path has no valid stance, so every method must report
                          it infeasible.
``kind = "weak"``         one window's stance can push with less than a third of the
                          weight: usually (not provably, a curved path can help)
                          untraversable.

Whether a scenario is traversable is decided by the automaton; the harness checks
that every other method agrees. Scenarios are built through
:func:`formulations.scenario_io.scenario_from_dict`, i.e. validated like files.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from formulations.model import Path, Scenario

G = 9.81  # m/s^2
KINDS = ("traversable", "traversable", "coverage_gap", "weak")


def _floor(rng: np.random.Generator, x_lo: float, x_hi: float) -> list[tuple[float, float, float]]:
    """Floor pieces ``(x0, x1, height)``; ``height = nan`` marks a gap."""
    n = int(rng.integers(2, 5))
    edges = np.concatenate([[x_lo], np.sort(rng.uniform(x_lo + 0.2, x_hi - 0.2, n - 1)), [x_hi]])
    pieces, height = [], 0.0
    for i in range(n):
        if 0 < i < n - 1 and rng.random() < 0.3:
            pieces.append((edges[i], edges[i + 1], float("nan")))  # a gap
            continue
        if i > 0 and rng.random() < 0.4:
            height += float(rng.choice([-1.0, 1.0]) * rng.uniform(0.05, 0.2))  # a step
        pieces.append((edges[i], edges[i + 1], height))
    return pieces


def _floor_height(pieces: list[tuple[float, float, float]], x: float) -> float:
    """Height of the nearest floor piece at ``x`` (gaps take the neighbours' mean)."""
    solid = [(a, b, h) for a, b, h in pieces if np.isfinite(h)]
    for a, b, h in solid:
        if a <= x <= b:
            return h
    return float(np.mean([h for _, _, h in solid]))


def _foothold(pieces, x: float) -> tuple[float, float] | None:
    """The floor point closest to ``x`` (None if there is no floor)."""
    best = None
    for a, b, h in pieces:
        if not np.isfinite(h):
            continue
        px = min(max(x, a + 0.01), b - 0.01)
        if best is None or abs(px - x) < abs(best[0] - x):
            best = (float(px), float(h))
    return best


def random_scenario_dict(rng: np.random.Generator, name: str,
                         kind: str | None = None) -> dict[str, Any]:
    """One random scenario as a TOML-schema table (DESIGN.md §5)."""
    kind = kind or str(rng.choice(KINDS))
    mass = float(rng.uniform(20.0, 60.0))
    width = float(rng.uniform(0.8, 2.0))
    height = float(rng.uniform(0.6, 1.0))
    pieces = _floor(rng, -0.4, width + 0.4)

    n_pts = int(rng.integers(2, 6))
    xs = np.linspace(0.0, width, n_pts)
    ys = [_floor_height(pieces, x) + height + float(rng.normal(0.0, 0.03)) for x in xs]
    points = [[float(x), float(y)] for x, y in zip(xs, ys, strict=True)]
    length = Path(np.array(points)).length

    contacts: list[dict[str, Any]] = []

    def add_contact(pos, normal, force_scale=1.0) -> str:
        cname = f"c{len(contacts)}"
        contacts.append({
            "name": cname, "position": [float(pos[0]), float(pos[1])],
            "normal": [float(normal[0]), float(normal[1])],
            "friction": float(rng.uniform(0.3, 1.0)),
            "max_force": float(force_scale * rng.uniform(0.6, 1.5) * mass * G),
        })
        return cname

    ceiling = None
    if rng.random() < 0.4:
        ceiling = max(ys) + float(rng.uniform(0.3, 0.6))
    wall = None
    if rng.random() < 0.3:
        wall = width + float(rng.uniform(0.2, 0.5))

    # stance windows along the arc length
    n_win = int(rng.integers(2, 5))
    cuts = np.sort(rng.uniform(0.15, 0.85, n_win - 1)) * length
    bounds = np.concatenate([[0.0], cuts, [length]])
    overlap = float(rng.uniform(0.03, 0.1)) * length
    broken = int(rng.integers(0, n_win)) if kind != "traversable" else -1
    if kind == "coverage_gap":
        broken = int(rng.integers(0, n_win - 1))  # the gap is after window `broken`
    half_gap = float(rng.uniform(0.01, 0.03)) * length
    stances: list[dict[str, Any]] = []
    for j in range(n_win):
        lo = max(0.0, bounds[j] - (overlap if j > 0 else 0.0))
        hi = min(length, bounds[j + 1] + (overlap if j < n_win - 1 else 0.0))
        if kind == "coverage_gap":
            # no window reaches into the 2-6 % of L around bounds[broken + 1]
            centre = bounds[broken + 1]
            if j <= broken:
                hi = min(hi, centre - half_gap)
            else:
                lo = max(lo, centre + half_gap)
            if hi <= lo + 1e-3 * length:
                continue  # the gap swallowed this window
        # the CoM's x over this window (the path is close to x-monotone)
        x_mid = float(np.interp(0.5 * (lo + hi), [0.0, length], [0.0, width]))
        half = 0.5 * (hi - lo) * width / length + float(rng.uniform(0.1, 0.3))
        scale = 0.3 if (kind == "weak" and j == broken) else 1.0
        members = []
        for x_target in (x_mid - half, x_mid + half):
            foot = _foothold(pieces, x_target)
            if foot is not None:
                members.append(add_contact(foot, (float(rng.normal(0, 0.1)), 1.0),
                                           scale / 2 if scale < 1 else 1.0))
        if ceiling is not None and rng.random() < 0.5:
            members.append(add_contact((x_mid + float(rng.normal(0, 0.2)), ceiling),
                                       (0.0, -1.0), scale))
        if wall is not None and j == n_win - 1 and rng.random() < 0.7:
            members.append(add_contact((wall, ys[-1] + float(rng.uniform(-0.2, 0.3))),
                                       (-1.0, 0.0), scale))
        stances.append({"name": f"s{j}", "contacts": members,
                        "valid": [[float(lo), float(hi)]]})

    return {
        "name": name,
        "description": f"random ({kind}); floor pieces {len(pieces)}, "
                       f"ceiling {'yes' if ceiling is not None else 'no'}, "
                       f"wall {'yes' if wall is not None else 'no'}",
        "mass": mass, "gravity": [0.0, -G], "max_speed": float(rng.uniform(1.0, 3.0)),
        "start_speed": 0.0 if rng.random() < 0.7 else float(rng.uniform(0.1, 0.6)),
        "end_speed": 0.0 if rng.random() < 0.7 else float(rng.uniform(0.1, 0.6)),
        "path": {"points": points}, "contacts": contacts, "stances": stances,
    }


def random_scenario_dicts(count: int, seed: int = 0) -> list[dict[str, Any]]:
    """``count`` scenario tables; number ``i`` comes from ``default_rng([seed, i])``."""
    return [random_scenario_dict(np.random.default_rng([seed, i]), f"random_s{seed}_{i:03d}")
            for i in range(count)]


def random_scenarios(count: int, seed: int = 0) -> list[Scenario]:
    """Validated :class:`Scenario` objects (via ``scenario_from_dict``)."""
    from formulations.scenario_io import scenario_from_dict

    return [scenario_from_dict(d, d["name"]) for d in random_scenario_dicts(count, seed)]
