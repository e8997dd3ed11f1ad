"""Seeded random 2-D scenarios for the bound checks and the fuzz corpus.

``mctopp compare --random K`` and ``mctopp fuzz`` draw scenario ``i`` of seed ``S``
from its own generator ``numpy.random.default_rng([S, i])``, so a scenario does
not depend on how many are drawn. A scenario is a **walking gait** over random
terrain: floor pieces (with **steps** and **gaps**), a CoM path at roughly
constant height over the floor (natural cubic spline, so steps and the optional
**hill** become curvature), footholds ``f0, f1, ...`` spaced along the floor and
one stance per pair of consecutive footholds. Stance ``f_k f_{k+1}`` is valid
while the CoM's ``x`` lies in ``[x_k - a_k, x_{k+1} + a_{k+1}]``: consecutive
windows **overlap** by ``2 a`` around the shared foothold, where the transition
happens.

Terrain features that make critical points of the maximum velocity curve (MVC)
likely (listed in each scenario's ``description``):

``steps``           floor steps under the path: the path bends up or down over them.
``gap``             a floor gap: footholds move to its edges, so one stride is long.
``hill``            one path point raised: a crest where ``b kappa`` is limited by
                    gravity and the feet (the classic MVC minimum).
``ceiling``         a *short* ceiling with a hand hold; stances ``f_k h f_{k+1}``
                    valid only under it. Their polygons contain the feet-only ones,
                    so the MVC jumps where a hand stance starts or ends.
``narrow_overlap``  one overlap of only 2-10 mm: a stance change in a narrow window.
``kink_change``     one stance boundary moved to the crest of the path's curvature:
                    a stance change under a kink of the MVC.
``wall``            a wall hold in the last stance.

Kinds (the label is the first word after ``random`` in the description, see
:func:`scenario_kind`):

``traversable``   as above. Checked when drawing: at ``xi = 0`` some valid stance
                  admits ``b = start_speed^2`` (``b_min <= b <= b_max``) with an
                  acceleration ``u >= 0`` (``u >= U_MARGIN`` = 0.5 m/s^2 from rest, to
                  get going); at ``xi = L`` some valid stance admits ``end_speed^2``
                  with ``u <= 0`` (``u <= -U_MARGIN`` to come to rest); both over the
                  first / last 3 % of the path (:data:`END_ZONE`). The draw is
                  repeated with the same generator until both hold. This makes the
                  ends holdable, not the whole path: whether it is traversable is
                  decided by the automaton, and the harness checks that every
                  other method agrees. About 95 % are.
``coverage_gap``  deliberately broken: no window reaches into 2-6 % of ``L`` around
                  one interior foothold, so every method must report it infeasible.
``weak``          deliberately broken: one interior stance has its own contacts with
                  15 % of the weight each, and only it is valid mid-stride; usually
                  (not provably: a curved path can help) untraversable.

The broken kinds have holdable ends too (the same check), so they fail where
their label says. Scenarios are built through
:func:`formulations.scenario_io.scenario_from_dict`, i.e. validated like files.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from formulations.model import Path, Scenario

G = 9.81  # m/s^2
# Kinds and their probabilities: mostly traversable so that >= 80 % of a batch
# exercises the automaton to the end (paper Fig. 7), the rest deliberately broken.
KINDS = ("traversable", "coverage_gap", "weak")
KIND_PROBABILITIES = (0.9, 0.05, 0.05)
# Acceleration margin (m/s^2) at rest at the path ends: u_max(0, 0) >= U_MARGIN to
# get going and u_min(L, 0) <= -U_MARGIN to stop. A start with u_max(0, 0) ~ 0 is
# holdable but begins with a long creep whose duration hangs on the first grid
# interval (the discretised methods impose the dynamics at its midpoint, where
# u_max is larger): on a draw with u_max(0, 0) = 0.011 m/s^2 the HiGHS MI gave
# T(50, 100, 200, 400) = 2.49, 2.66, 2.80, 2.93 s against the automaton's 3.12 s,
# an order p ~ 0.3 that the harness' Richardson tolerances (p >= 0.5) do not
# cover. That exercises the grids, not the automaton; 0.5 m/s^2 (5 % of g) avoids it.
U_MARGIN = 0.5
# The margin holds over the first and last 3 % of the path (9 points each), not
# just at its ends: a stance whose u_min(xi, 0) drops from -2 to -0.2 m/s^2 one
# centimetre before the end gives the same slow creep to a stop (a drawn case: MI
# T(50, 100, 200) = 2.19, 2.30, 2.38 s against the automaton's 2.47 s).
END_ZONE, END_SAMPLES = 0.03, 9
MAX_DRAWS = 200  # redraws until the ends are holdable (typically 1-3 draws)


def scenario_kind(description: str) -> str:
    """The kind label of a random scenario's description (``"random KIND; ..."``)."""
    words = description.replace(";", " ").split()
    return words[1] if len(words) > 1 and words[0] == "random" else ""


def _floor(rng: np.random.Generator, x_lo: float, x_hi: float, steps: bool,
           gap: bool) -> list[tuple[float, float, float]]:
    """Floor pieces ``(x0, x1, height)``; ``height = nan`` marks a gap."""
    n = int(rng.integers(3, 6))
    edges = np.concatenate([[x_lo], np.sort(rng.uniform(x_lo + 0.3, x_hi - 0.3, n - 1)), [x_hi]])
    gap_at = int(rng.integers(1, n - 1)) if gap else -1
    pieces, height = [], 0.0
    for i in range(n):
        if i == gap_at:
            # a gap of at most 0.25 m: a stride must still reach across it
            a, b = edges[i], edges[i + 1]
            mid, half = 0.5 * (a + b), min(0.5 * (b - a), float(rng.uniform(0.08, 0.125)))
            pieces += [(a, mid - half, height), (mid - half, mid + half, float("nan")),
                       (mid + half, b, height)]
            continue
        if steps and i > 0 and rng.random() < 0.6:
            height += float(rng.choice([-1.0, 1.0]) * rng.uniform(0.04, 0.15))
        pieces.append((edges[i], edges[i + 1], height))
    return [(a, b, h) for a, b, h in pieces if b - a > 1e-6]


def _floor_height(pieces: list[tuple[float, float, float]], x: float) -> float:
    """Height of the floor at ``x`` (a gap takes its neighbours' mean)."""
    for k, (a, b, h) in enumerate(pieces):
        if a <= x <= b:
            if np.isfinite(h):
                return h
            near = [pieces[j][2] for j in (k - 1, k + 1) if 0 <= j < len(pieces)]
            return float(np.nanmean(near))
    return pieces[0][2] if x < pieces[0][0] else pieces[-1][2]


def _foothold(pieces, x: float) -> tuple[float, float]:
    """The floor point closest to ``x``, at least 1 cm inside a solid piece."""
    best = None
    for a, b, h in pieces:
        if not np.isfinite(h) or b - a < 0.02:
            continue
        px = min(max(x, a + 0.01), b - 0.01)
        if best is None or abs(px - x) < abs(best[0] - x):
            best = (float(px), float(h))
    assert best is not None  # at least two solid pieces exist by construction
    return best


def _draw(rng: np.random.Generator, name: str, kind: str) -> dict[str, Any]:
    """One candidate scenario table of ``kind`` (ends not yet checked)."""
    mass = float(rng.uniform(20.0, 60.0))
    weight = mass * G
    width = float(rng.uniform(0.8, 2.0))
    height = float(rng.uniform(0.6, 1.0))
    mu = float(rng.uniform(0.4, 1.0))
    features = {f: bool(rng.random() < p) for f, p in (
        ("steps", 0.5), ("gap", 0.3), ("hill", 0.35), ("ceiling", 0.4),
        ("narrow_overlap", 0.3), ("kink_change", 0.3), ("wall", 0.15))}
    pieces = _floor(rng, -0.6, width + 0.6, features["steps"], features["gap"])

    n_pts = int(rng.integers(3, 7))
    xs = np.linspace(0.0, width, n_pts)
    ys = np.array([_floor_height(pieces, x) + height + float(rng.normal(0.0, 0.02))
                   for x in xs])
    if features["hill"]:
        ys[int(rng.integers(1, n_pts - 1))] += float(rng.uniform(0.05, 0.2))
    points = [[float(x), float(y)] for x, y in zip(xs, ys, strict=True)]
    path = Path(np.array(points))
    length = path.length
    xi_dense = np.linspace(0.0, length, 2001)
    pos, _, curv = path.evaluate(xi_dense)
    x_dense = np.maximum.accumulate(pos[:, 0])  # the path is close to x-monotone

    def xi_of_x(x: float) -> float:
        return float(np.interp(x, x_dense, xi_dense))

    contacts: list[dict[str, Any]] = []

    def add_contact(cname: str, p, normal, force: float) -> str:
        contacts.append({"name": cname, "position": [float(p[0]), float(p[1])],
                         "normal": [float(normal[0]), float(normal[1])],
                         "friction": mu, "max_force": float(force)})
        return cname

    # footholds: the first behind x = 0, the last beyond x = width (the ends straddle)
    stride = float(rng.uniform(0.25, 0.45))
    foot_x = [-float(rng.uniform(0.1, 0.6 * stride))]
    while foot_x[-1] < width:
        foot_x.append(foot_x[-1] + stride * float(rng.uniform(0.8, 1.2)))
    feet: list[tuple[float, float]] = []
    for x in foot_x:
        p = _foothold(pieces, x)
        if feet and p[0] <= feet[-1][0] + 0.05:
            continue  # a gap pushed two footholds onto one edge
        feet.append(p)
    if feet[-1][0] < width + 0.02:
        feet.append(_foothold(pieces, width + 0.5 * stride))
    force = float(rng.uniform(0.6, 1.5)) * weight
    foot_names = [add_contact(f"f{k}", p, (float(rng.normal(0.0, 0.1)), 1.0), force)
                  for k, p in enumerate(feet)]

    # windows in CoM x: [x_k - a_k, x_{k+1} + a_{k+1}], overlap 2 a around foothold k
    n_st = len(feet) - 1
    a = rng.uniform(0.05, 0.12, len(feet))
    narrow = int(rng.integers(1, n_st)) if features["narrow_overlap"] and n_st > 1 else -1
    if narrow > 0:
        a[narrow] = float(rng.uniform(0.001, 0.005))  # overlap 2-10 mm
    windows = []
    for k in range(n_st):
        lo = 0.0 if k == 0 else xi_of_x(feet[k][0] - a[k])
        hi = length if k == n_st - 1 else xi_of_x(feet[k + 1][0] + a[k + 1])
        windows.append([lo, hi])
    if features["kink_change"] and n_st > 1:
        # move the boundary nearest to the curvature crest onto it
        crest = float(xi_dense[int(np.argmax(np.linalg.norm(curv, axis=1)))])
        k = int(np.argmin([abs(w[1] - crest) for w in windows[:-1]]))
        half = float(rng.uniform(0.002, 0.02))
        if windows[k][0] < crest - half and crest + half < windows[k + 1][1]:
            windows[k][1], windows[k + 1][0] = crest + half, crest - half
    stances: list[dict[str, Any]] = [
        {"name": f"f{k}f{k + 1}", "contacts": [foot_names[k], foot_names[k + 1]],
         "valid": windows[k]} for k in range(n_st)]

    if features["ceiling"]:
        # a short ceiling over part of the path, one hand hold on it
        c_len = float(rng.uniform(0.2, 0.6))
        c0 = float(rng.uniform(0.0, max(width - c_len, 0.01)))
        xi0, xi1 = xi_of_x(c0), xi_of_x(c0 + c_len)
        under = (xi_dense >= xi0) & (xi_dense <= xi1)
        top = float(pos[under, 1].max()) if under.any() else float(ys.max())
        hand = add_contact("h0", (c0 + float(rng.uniform(0.2, 0.8)) * c_len,
                                  top + float(rng.uniform(0.25, 0.5))), (0.0, -1.0),
                           float(rng.uniform(0.3, 1.0)) * weight)
        for k in range(n_st):
            lo, hi = max(windows[k][0], xi0), min(windows[k][1], xi1)
            if hi > lo + 0.02:
                stances.append({"name": f"f{k}h0f{k + 1}",
                                "contacts": [foot_names[k], hand, foot_names[k + 1]],
                                "valid": [lo, hi]})
    if features["wall"]:
        wall = add_contact("w0", (width + float(rng.uniform(0.2, 0.5)),
                                  float(ys[-1]) + float(rng.uniform(-0.2, 0.3))), (-1.0, 0.0),
                           float(rng.uniform(0.3, 1.0)) * weight)
        stances[n_st - 1]["contacts"].append(wall)

    detail = ""
    if kind == "weak" and n_st >= 3:
        j = int(rng.integers(1, n_st - 1))
        weak = [add_contact(f"weak{i}", feet[k], (0.0, 1.0), 0.15 * weight)
                for i, k in enumerate((j, j + 1))]
        for st in stances:
            if st["name"] == f"f{j}f{j + 1}":
                st["contacts"] = weak
        # hand stances over stride j would carry it: drop them
        stances = [st for st in stances if st["name"] != f"f{j}h0f{j + 1}"]
        detail = f"weak stance f{j}f{j + 1}"
    elif kind == "weak":
        kind = "traversable"  # too few strides to break one in the middle
    if kind == "coverage_gap":
        k = int(rng.integers(1, n_st)) if n_st > 1 else 0
        centre = xi_of_x(feet[k][0]) if n_st > 1 else 0.5 * length
        half_gap = float(rng.uniform(0.01, 0.03)) * length
        kept = []
        for st in stances:
            lo, hi = st["valid"]
            if hi > centre - half_gap and lo < centre + half_gap:
                if 0.5 * (lo + hi) < centre:
                    hi = centre - half_gap
                else:
                    lo = centre + half_gap
            if hi > lo + 1e-3 * length:
                kept.append({**st, "valid": [lo, hi]})
        stances = kept
        detail = f"no stance on xi in [{centre - half_gap:.4f}, {centre + half_gap:.4f}]"

    used = {c for st in stances for c in st["contacts"]}
    contacts = [c for c in contacts if c["name"] in used]
    for st in stances:
        st["valid"] = [[float(st["valid"][0]), float(st["valid"][1])]]
    on = [f for f, v in features.items() if v]
    return {
        "name": name,
        "description": f"random {kind}; features: {', '.join(on) or 'none'}"
                       + (f"; {detail}" if detail else ""),
        "mass": mass, "gravity": [0.0, -G], "max_speed": float(rng.uniform(1.0, 3.0)),
        "start_speed": 0.0 if rng.random() < 0.7 else float(rng.uniform(0.1, 0.6)),
        "end_speed": 0.0 if rng.random() < 0.7 else float(rng.uniform(0.1, 0.6)),
        "path": {"points": points}, "contacts": contacts, "stances": stances,
    }


def end_holdability(scenario: Scenario, backend: str = "faces") -> tuple[bool, bool]:
    """Whether the start and the end of the path are holdable (module docstring).

    Start: at ``xi = 0`` some valid stance has ``b_min <= v0^2 <= b_max`` and
    ``u_max(xi, v0^2) >= 0`` (``>= U_MARGIN`` when ``v0 = 0``), and so at every point
    of the first :data:`END_ZONE` of the path. End: the same over the last
    ``END_ZONE`` with the end speed and ``u_min(xi, v1^2) <= 0`` (``<= -U_MARGIN`` at
    rest).
    """
    from formulations.oracle import Oracle

    oracle = Oracle(scenario, backend)
    zone = END_ZONE * scenario.length

    def holdable(xi: np.ndarray, speed: float, sign: float) -> bool:
        b = np.full(xi.shape, speed**2)
        b_lo, b_hi = oracle.stance_b_ranges(xi)
        u_lo, u_hi = oracle.stance_u_ranges(xi, b)
        need = U_MARGIN if speed == 0.0 else 0.0
        ok = (b_lo <= b) & (b <= b_hi) & (u_lo <= u_hi)
        ok &= (u_hi >= need) if sign > 0 else (u_lo <= -need)
        return bool(ok.any(axis=0).all())  # some stance at every point

    return (holdable(np.linspace(0.0, zone, END_SAMPLES), scenario.start_speed, +1.0),
            holdable(scenario.length - np.linspace(0.0, zone, END_SAMPLES),
                     scenario.end_speed, -1.0))


def random_scenario_dict(rng: np.random.Generator, name: str,
                         kind: str | None = None) -> dict[str, Any]:
    """One random scenario as a TOML-schema table, redrawn until its ends are holdable.

    ``kind`` (default: drawn with :data:`KIND_PROBABILITIES`) is one of :data:`KINDS`.
    Should :data:`MAX_DRAWS` draws all fail the end check (never seen), the last
    draw is returned with kind ``unholdable`` so that a sweep still runs.
    """
    from formulations.scenario_io import scenario_from_dict

    kind = kind or str(rng.choice(KINDS, p=KIND_PROBABILITIES))
    data: dict[str, Any] = {}
    for _ in range(MAX_DRAWS):
        data = _draw(rng, name, kind)
        if all(end_holdability(scenario_from_dict(data, name))):
            return data
    data["description"] = data["description"].replace(f"random {kind}", "random unholdable", 1)
    return data


def random_scenario_dicts(count: int, seed: int = 0, start: int = 0) -> list[dict[str, Any]]:
    """Scenario tables ``start .. start + count - 1``; number ``i`` comes from
    ``default_rng([seed, i])``."""
    return [random_scenario_dict(np.random.default_rng([seed, i]), f"random_s{seed}_{i:03d}")
            for i in range(start, start + count)]


def random_scenarios(count: int, seed: int = 0) -> list[Scenario]:
    """Validated :class:`Scenario` objects (via ``scenario_from_dict``)."""
    from formulations.scenario_io import scenario_from_dict

    return [scenario_from_dict(d, d["name"]) for d in random_scenario_dicts(count, seed)]
