"""Stances derived from terrain and limb workspaces (paper Fig. 2 a-f).

Instead of listing contacts and stances by hand, a scenario may describe the
terrain and the robot's limbs; this module derives the contacts, the
``xi``-windows where each limb can use each contact, and the stance list.
It is pure geometry and combinatorics: no dynamics (those stay in
:mod:`formulations.model`), no file parsing (:mod:`formulations.scenario_io`
validates the TOML tables and calls :func:`derive`).

Model (the body keeps its orientation along the path; everything is in the
world frame):

* **Terrain** (Fig. 2 b.3). 2-D: each piece is a polyline; the solid lies to
  the *right* of the direction of travel along its points, so a floor drawn
  left to right is solid below, a ceiling drawn right to left is solid
  above. A segment's outward normal is its direction rotated by +90 deg.
  3-D: each piece is a planar convex polygon; its outward normal is
  ``(v1 - v0) x (v2 - v0)`` normalised (Newell's sum over all edges, so
  vertices listed counter-clockwise seen from the free side).
* **Candidate contacts** (Fig. 2 d). Either the piece's explicit list
  ``contacts`` (points within ``ON_SURFACE_TOL`` of the piece, moved onto
  it by orthogonal projection), or one every ``spacing``
  metres: 2-D, each segment of length ``l`` gets ``max(1, round(l /
  spacing))`` contacts at the midpoints of as many equal parts (never on a
  corner, where the normal is undefined); 3-D, the points of a square grid
  of pitch ``spacing`` in the polygon's plane, centred on the vertex
  centroid, strictly inside the polygon (the centroid alone if none is).
  A contact's normal and friction are its surface's; its force limit and
  generator count are the limb's, so the same terrain point used by limbs
  with different force limits gives one model contact per limit.
* **Usable** (Fig. 2 e). Limb ``l`` with hip offset ``h_l`` can use a
  contact at ``p`` (normal ``n``) at ``xi`` iff, with the hip at
  ``q = x(xi) + h_l``:

  1. ``r_min <= |p - q| <= r_max`` (the limb workspace annulus / shell, e.3);
  2. ``(q - p) . n > 0``: the hip is on the free side of the contact's
     surface (a limb never reaches a surface from inside the solid);
  3. the straight segment ``q -> p`` meets no terrain piece except at ``p``
     itself (the safe-retraction test of e.4): it is tested against every
     segment (2-D) or polygon (3-D) of every piece, an intersection counting
     unless it lies within ``CONTACT_TOL`` (1e-9 m) of ``p``; touching a
     vertex counts as obstructed; a segment parallel to (collinear with) a
     terrain segment is not counted (a measure-zero configuration).

  Each contact's window for each limb is the set of ``xi`` where the test
  holds, a union of closed intervals. It is computed by sampling ``xi``
  with step at most ``SAMPLE_STEP`` (2 mm) and refining every change of the
  test between neighbouring samples by bisection to ``WINDOW_TOL`` (1e-10 m
  of ``xi``; ``|x'| = 1`` so that is also the hip's displacement). A window
  shorter than the sample step can be missed; window ends are exact to
  ``WINDOW_TOL``.
* **Body collision** (Fig. 2 a.2, b). The body is a disc (sphere) of radius
  ``body_radius`` around the CoM. It collides where the distance from
  ``x(xi)`` to the nearest terrain segment (polygon) is below the radius.
  The distance ``g(xi)`` is 1-Lipschitz in ``xi``, so a sample step ``h``
  can only hide a collision on an interval whose end values satisfy
  ``g_k + g_k+1 < h``; those intervals are minimised with
  ``scipy.optimize.minimize_scalar`` and the first collision is located by
  ``brentq`` to 1e-12 m. A collision does not make the file invalid: the
  scenario loads and every method returns an infeasible plan at the first
  collision ``xi`` with reason ``"body collides with terrain <name>"``
  (:func:`comparisons.methods.run_method` does that, from
  :attr:`TerrainModel.collision`).
* **Stances** (Fig. 2 f). Between two consecutive window ends every limb's
  options are constant: "lifted" or one of its usable contacts. A stance is
  one option per limb with no contact used by two limbs; stances with fewer
  than ``min_contacts`` contacts are dropped (and the all-lifted one unless
  ``flight``). Assignments with the same contact set are merged (their
  validity is the union). Then a stance is dropped on every such interval
  where a strict superset of its contacts is also a stance: the superset's
  admissible set contains the subset's (give the extra contacts zero force),
  so the subset can never be better. A stance left with no interval is
  removed. More than ``max_stances`` stances left is an error.

* **Names.** Candidates are ``<piece>_<k>`` in placement order (a model
  contact gets ``@<limb>`` appended when limbs with different force limits
  use the same point); a stance is its contact names joined by ``+``, the
  all-lifted one is ``flight`` (the oracle admits only ballistic motion
  there). Stances are listed by the start of their validity, then name.

All windows and validities are closed intervals in ``xi`` (m); adjacent
pieces closer than ``WINDOW_TOL`` are merged.

Limits: the body keeps its orientation (no body rotation along the path);
the retraction workspace is the straight hip-to-contact segment, not a
swept volume; swing feasibility (a collision-free swing between two
contacts) is not checked, only the swing time in
:mod:`formulations.timeline`; the body collision reaches the methods
through :func:`comparisons.methods.run_method` (calling a formulation
directly plans the derived stances as if the body were clear).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import ScenarioError
from .model import Contact, Path, Scenario, Stance

# Window sampling step in xi (m): windows shorter than this may be missed.
SAMPLE_STEP = 2e-3
# Bisection tolerance of window ends and collision points (m of xi).
WINDOW_TOL = 1e-10
# Intersections of the hip -> contact segment closer than this to the contact (m)
# are the contact's own surface, not an obstruction.
CONTACT_TOL = 1e-9
# A point of an explicit contact list must lie within this of its piece (m).
ON_SURFACE_TOL = 1e-6
# Bisection steps: 2 mm / 2^30 ~ 2e-12 m < WINDOW_TOL.
_BISECTIONS = 30
# Upper bound on limb-option combinations examined per elementary interval.
MAX_COMBINATIONS = 200_000

Interval = tuple[float, float]


@dataclass(frozen=True)
class Limb:
    """One limb: hip offset in the body frame (m), reach annulus (m), force limit (N)."""

    name: str
    hip: np.ndarray
    reach: tuple[float, float]
    max_force: float
    generators: int | None = None
    swing_time: float = 0.0

    @property
    def signature(self) -> tuple[float, int | None]:
        """What a contact takes from the limb: force limit and generator count."""
        return (self.max_force, self.generators)


@dataclass(frozen=True)
class Robot:
    """The robot-centric collision model and limb workspaces (paper Fig. 2 a)."""

    body_radius: float
    limbs: tuple[Limb, ...]
    flight: bool = False
    min_contacts: int = 1
    max_stances: int = 16
    prune: bool = True


@dataclass(frozen=True)
class TerrainPiece:
    """A polyline (2-D) or planar convex polygon (3-D) with its friction."""

    name: str
    points: np.ndarray
    friction: float
    spacing: float | None = None
    contacts: np.ndarray | None = None

    @property
    def dim(self) -> int:
        return int(self.points.shape[1])

    def segments(self) -> tuple[np.ndarray, np.ndarray]:
        """2-D: segment starts and ends, each ``(n - 1, 2)``."""
        return self.points[:-1], self.points[1:]

    def segment_normals(self) -> np.ndarray:
        """2-D: unit outward normal of each segment (direction rotated by +90 deg)."""
        d = np.diff(self.points, axis=0)
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        return np.stack([-d[:, 1], d[:, 0]], axis=1)

    @property
    def normal(self) -> np.ndarray:
        """3-D: unit outward normal by Newell's method (counter-clockwise from outside)."""
        return polygon_normal(self.points)


@dataclass(frozen=True)
class Candidate:
    """A candidate contact point on a terrain piece."""

    name: str
    piece: str
    position: np.ndarray
    normal: np.ndarray
    friction: float


@dataclass(frozen=True)
class Assignment:
    """One choice per limb (a contact name or ``None`` = lifted) and where it holds."""

    limbs: tuple[str | None, ...]
    valid: tuple[Interval, ...]


@dataclass(frozen=True)
class TerrainModel:
    """What :func:`derive` found; kept on :attr:`Scenario.terrain`.

    ``windows[limb][contact]``: the usable windows of a model contact by a
    limb; ``assignments[stance]``: the limb assignments giving that stance's
    contact set, each with its own validity (after pruning); ``counts``:
    ``candidates`` (points placed), ``reachable`` (usable by some limb
    somewhere), ``assignments`` (distinct limb assignments kept by
    ``min_contacts`` / ``flight``), ``merged`` (distinct contact sets),
    ``stances`` (left after subset pruning); ``collision``: ``(xi, piece)``
    of the first body collision, or ``None``.
    """

    robot: Robot
    pieces: tuple[TerrainPiece, ...]
    candidates: tuple[Candidate, ...]
    windows: dict[str, dict[str, tuple[Interval, ...]]]
    assignments: dict[str, tuple[Assignment, ...]]
    counts: dict[str, int]
    collision: tuple[float, str] | None = None
    contact_point: dict[str, str] = field(default_factory=dict)

    @property
    def limb_names(self) -> list[str]:
        return [limb.name for limb in self.robot.limbs]

    def limb(self, name: str) -> Limb:
        return next(limb for limb in self.robot.limbs if limb.name == name)

    def collision_reason(self) -> str | None:
        if self.collision is None:
            return None
        return f"body collides with terrain {self.collision[1]}"


# -- geometry ------------------------------------------------------------------------
def polygon_normal(points: np.ndarray) -> np.ndarray:
    """Unit normal of a planar polygon by Newell's method (right-hand rule)."""
    p = np.asarray(points, float)
    q = np.roll(p, -1, axis=0)
    n = np.array([np.sum((p[:, 1] - q[:, 1]) * (p[:, 2] + q[:, 2])),
                  np.sum((p[:, 2] - q[:, 2]) * (p[:, 0] + q[:, 0])),
                  np.sum((p[:, 0] - q[:, 0]) * (p[:, 1] + q[:, 1]))])
    norm = np.linalg.norm(n)
    return n / norm if norm > 0 else n


def polygon_problem(points: np.ndarray, tol: float = ON_SURFACE_TOL) -> str | None:
    """Why ``points`` is not a planar convex polygon with distinct vertices (or ``None``)."""
    p = np.asarray(points, float)
    if len(p) < 3:
        return "need at least 3 vertices"
    edges = np.roll(p, -1, axis=0) - p
    if np.any(np.linalg.norm(edges, axis=1) < 1e-9):
        return "repeats a vertex"
    n = polygon_normal(p)
    if not np.any(n):
        return "vertices are collinear"
    off = np.abs((p - p[0]) @ n)
    if off.max() > tol:
        return f"not planar (a vertex is {off.max():.3g} m off the plane)"
    turns = np.cross(edges, np.roll(edges, -1, axis=0)) @ n
    if np.any(turns <= 1e-12 * np.max(np.linalg.norm(edges, axis=1)) ** 2):
        return "not strictly convex (or not counter-clockwise about its normal)"
    return None


def _cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _point_segment_distance(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances ``(n_x, n_seg)`` from points ``x`` to segments ``a -> b`` (any dim)."""
    e = b - a
    ee = np.maximum(np.sum(e * e, axis=-1), 1e-300)
    rel = x[:, None, :] - a[None]
    t = np.clip(np.sum(rel * e[None], axis=-1) / ee[None], 0.0, 1.0)
    return np.linalg.norm(rel - t[..., None] * e[None], axis=-1)


def _inside_polygon(q: np.ndarray, verts: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Points ``q`` (..., 3) in the plane lie inside the convex polygon (closed)."""
    inside = np.ones(q.shape[:-1], dtype=bool)
    for i in range(len(verts)):
        e = verts[(i + 1) % len(verts)] - verts[i]
        inside &= (np.cross(e, q - verts[i]) @ n) >= 0.0
    return inside


def terrain_distance(pieces: Sequence[TerrainPiece],
                     x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each point ``x`` (n, dim) to the terrain and the nearest piece's index."""
    x = np.atleast_2d(np.asarray(x, float))
    per_piece = []
    for piece in pieces:
        if piece.dim == 2:
            a, b = piece.segments()
            per_piece.append(_point_segment_distance(x, a, b).min(axis=1))
            continue
        v, n = piece.points, piece.normal
        height = (x - v[0]) @ n
        foot = x - height[:, None] * n
        edge = _point_segment_distance(x, v, np.roll(v, -1, axis=0)).min(axis=1)
        per_piece.append(np.where(_inside_polygon(foot, v, n), np.abs(height), edge))
    d = np.array(per_piece)
    return d.min(axis=0), d.argmin(axis=0)


def _obstructed(pieces: Sequence[TerrainPiece], q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Segments ``q_k -> p_k`` (both (k, dim)) meet terrain other than within CONTACT_TOL of p."""
    d = p - q
    length = np.maximum(np.linalg.norm(d, axis=-1), 1e-300)
    t_max = 1.0 - CONTACT_TOL / length
    hit = np.zeros(len(q), dtype=bool)
    for piece in pieces:
        if piece.dim == 2:
            a, b = piece.segments()
            e = (b - a)[None]                       # (1, m, 2)
            rel = a[None] - q[:, None, :]           # (k, m, 2)
            dk = d[:, None, :]
            denom = _cross2(dk, e)
            ok = np.abs(denom) > 1e-15 * length[:, None] * np.linalg.norm(e, axis=-1)
            safe = np.where(ok, denom, 1.0)
            t = _cross2(rel, e) / safe
            s = _cross2(rel, dk) / safe
            hit |= np.any(ok & (t >= 0.0) & (t <= t_max[:, None]) & (s >= 0.0) & (s <= 1.0),
                          axis=1)
            continue
        v, n = piece.points, piece.normal
        dn = d @ n
        ok = np.abs(dn) > 1e-15 * length
        t = ((v[0] - q) @ n) / np.where(ok, dn, 1.0)
        cross = q + t[:, None] * d
        hit |= ok & (t >= 0.0) & (t <= t_max) & _inside_polygon(cross, v, n)
    return hit


# -- candidates ------------------------------------------------------------------------
def candidates(pieces: Sequence[TerrainPiece]) -> list[Candidate]:
    """Candidate contacts of every piece, named ``<piece>_<k>`` in placement order."""
    out: list[Candidate] = []
    for piece in pieces:
        points, normals = _piece_points(piece)
        out += [Candidate(f"{piece.name}_{k}", piece.name, p, n, piece.friction)
                for k, (p, n) in enumerate(zip(points, normals, strict=True))]
    return out


def _piece_points(piece: TerrainPiece) -> tuple[list[np.ndarray], list[np.ndarray]]:
    if piece.dim == 2:
        a, b = piece.segments()
        normals = piece.segment_normals()
        if piece.contacts is not None:
            # Each listed point moves onto its nearest segment (it lies within
            # ON_SURFACE_TOL of it): the obstruction test needs it exactly there.
            pts, nrm = [], []
            for p in piece.contacts:
                i = int(np.argmin(_point_segment_distance(p[None], a, b)[0]))
                e = b[i] - a[i]
                t = float(np.clip((p - a[i]) @ e / (e @ e), 0.0, 1.0))
                pts.append(a[i] + t * e)
                nrm.append(normals[i])
            return pts, nrm
        pts, nrm = [], []
        for i in range(len(a)):
            assert piece.spacing is not None  # contacts is None: spacing was given
            count = max(1, round(float(np.linalg.norm(b[i] - a[i])) / piece.spacing))
            for j in range(count):
                pts.append(a[i] + (j + 0.5) / count * (b[i] - a[i]))
                nrm.append(normals[i])
        return pts, nrm
    n = piece.normal
    if piece.contacts is not None:  # projected onto the plane, as in 2-D
        pts = [p - ((p - piece.points[0]) @ n) * n for p in np.asarray(piece.contacts, float)]
        return pts, [n] * len(pts)
    v = piece.points
    t1 = (v[1] - v[0]) / np.linalg.norm(v[1] - v[0])
    t2 = np.cross(n, t1)
    centre = v.mean(axis=0)
    uv = np.stack([(v - centre) @ t1, (v - centre) @ t2], axis=1)
    h = piece.spacing
    ku = np.arange(math.floor(uv[:, 0].min() / h), math.ceil(uv[:, 0].max() / h) + 1)
    kv = np.arange(math.floor(uv[:, 1].min() / h), math.ceil(uv[:, 1].max() / h) + 1)
    grid = [centre + h * (i * t1 + j * t2) for j in kv for i in ku]
    pts = [g for g in grid if _strictly_inside(g, v, n)] or [centre]
    return pts, [n] * len(pts)


def _strictly_inside(q: np.ndarray, verts: np.ndarray, n: np.ndarray) -> bool:
    for i in range(len(verts)):
        e = verts[(i + 1) % len(verts)] - verts[i]
        if np.cross(e, q - verts[i]) @ n <= 1e-9 * np.linalg.norm(e):
            return False
    return True


def on_piece(piece: TerrainPiece, p: np.ndarray) -> float:
    """Distance from ``p`` to the piece (to check an explicit contact list)."""
    return float(terrain_distance([piece], p[None])[0][0])


# -- windows ------------------------------------------------------------------------------
def _usable(path: Path, pieces: Sequence[TerrainPiece], limb: Limb, cand: Sequence[Candidate],
            xi: np.ndarray, which: np.ndarray | None = None) -> np.ndarray:
    """The usability test (1)-(3) of the module docstring.

    ``which is None``: a ``(len(xi), len(cand))`` mask over all pairs;
    otherwise elementwise for pairs ``(xi[k], cand[which[k]])``.
    """
    hips = path.position(xi) + limb.hip
    pos = np.array([c.position for c in cand])
    nrm = np.array([c.normal for c in cand])
    if which is None:
        q = np.repeat(hips, len(cand), axis=0)
        p, n = np.tile(pos, (len(xi), 1)), np.tile(nrm, (len(xi), 1))
    else:
        q, p, n = hips, pos[which], nrm[which]
    rel = q - p
    dist = np.linalg.norm(rel, axis=-1)
    ok = (dist >= limb.reach[0]) & (dist <= limb.reach[1]) & (np.sum(rel * n, axis=-1) > 0.0)
    idx = np.flatnonzero(ok)
    if len(idx):
        ok[idx] = ~_obstructed(pieces, q[idx], p[idx])
    return ok if which is not None else ok.reshape(len(xi), len(cand))


def _sample_grid(length: float) -> np.ndarray:
    return np.linspace(0.0, length, max(2, math.ceil(length / SAMPLE_STEP)) + 1)


def _refine(test: Callable[[np.ndarray], np.ndarray], xi_false: np.ndarray,
            xi_true: np.ndarray) -> np.ndarray:
    """Vectorised bisection: ``test(xi)`` is False at ``xi_false`` and True at ``xi_true``.

    Returns the end of the bracket where the test holds (inside the window).
    """
    a, b = xi_false.astype(float).copy(), xi_true.astype(float).copy()
    for _ in range(_BISECTIONS):
        if not len(a) or np.max(np.abs(b - a)) <= WINDOW_TOL:
            break
        m = 0.5 * (a + b)
        t = test(m)
        b = np.where(t, m, b)
        a = np.where(t, a, m)
    return b


def usable_windows(path: Path, pieces: Sequence[TerrainPiece], limb: Limb,
                   cand: Sequence[Candidate]) -> list[tuple[Interval, ...]]:
    """Windows (unions of closed ``xi``-intervals) where ``limb`` can use each candidate."""
    if not cand:
        return []
    xi = _sample_grid(path.length)
    mask = _usable(path, pieces, limb, cand, xi)
    # Changes between neighbouring samples: (k, j) with mask[k, j] != mask[k + 1, j].
    ks, js = np.nonzero(mask[1:] != mask[:-1])
    rising = ~mask[ks, js]  # False -> True: a window starts inside (xi_k, xi_k+1]

    def test(m: np.ndarray) -> np.ndarray:
        return _usable(path, pieces, limb, cand, m, js)

    lo, hi = xi[ks], xi[ks + 1]
    ends = _refine(test, np.where(rising, lo, hi), np.where(rising, hi, lo))
    out: list[tuple[Interval, ...]] = []
    for j in range(len(cand)):
        sel = js == j
        events = sorted(zip(ends[sel], rising[sel], strict=True))
        intervals: list[Interval] = []
        start = 0.0 if mask[0, j] else None
        for x, up in events:
            if up:
                start = float(x)
            elif start is not None:
                intervals.append((start, float(x)))
                start = None
        if start is not None:
            intervals.append((start, float(path.length)))
        out.append(tuple(_merge(intervals)))
    return out


def first_collision(path: Path, pieces: Sequence[TerrainPiece],
                    radius: float) -> tuple[float, str] | None:
    """``(xi, piece name)`` where the body disc first meets the terrain, or ``None``."""
    from scipy.optimize import brentq, minimize_scalar

    if radius <= 0.0 or not pieces:
        return None
    xi = _sample_grid(path.length)
    h = float(xi[1] - xi[0])

    def gap(x: float) -> float:
        return float(terrain_distance(pieces, path.position(np.array([x])))[0][0]) - radius

    d, _ = terrain_distance(pieces, path.position(xi))
    g = d - radius
    if g[0] < 0.0:
        return 0.0, _nearest(pieces, path, 0.0)
    for k in np.flatnonzero(g[:-1] + g[1:] < h):
        if g[k + 1] < 0.0:
            hit = brentq(gap, xi[k], xi[k + 1], xtol=1e-12)
        else:  # both ends clear: the 1-Lipschitz bound allows a dip in between
            res = minimize_scalar(gap, bounds=(xi[k], xi[k + 1]), method="bounded",
                                  options={"xatol": 1e-12})
            if res.fun >= 0.0:
                continue
            hit = brentq(gap, xi[k], res.x, xtol=1e-12)
        return float(hit), _nearest(pieces, path, float(hit))
    return None


def _nearest(pieces: Sequence[TerrainPiece], path: Path, xi: float) -> str:
    return pieces[int(terrain_distance(pieces, path.position(np.array([xi])))[1][0])].name


# -- intervals --------------------------------------------------------------------------
def _merge(intervals: Sequence[Interval], tol: float = WINDOW_TOL) -> list[Interval]:
    """Sorted union of closed intervals; gaps up to ``tol`` are closed."""
    out: list[list[float]] = []
    for lo, hi in sorted(intervals):
        if out and lo <= out[-1][1] + tol:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return [(a, b) for a, b in out]


def _covers(windows: Sequence[Interval], lo: float, hi: float) -> bool:
    return any(a <= lo + WINDOW_TOL and hi <= b + WINDOW_TOL for a, b in windows)


# -- derivation ---------------------------------------------------------------------------
def derive(path: Path, robot: Robot,
           pieces: Sequence[TerrainPiece]) -> tuple[list[Contact], list[Stance], TerrainModel]:
    """Contacts, stances and the :class:`TerrainModel` of a terrain scenario.

    Raises :class:`ScenarioError` (field ``robot.max_stances``) when more
    stances than the cap remain after pruning, and (field ``robot``) when no
    stance is left and the body does not collide.
    """
    cand = candidates(pieces)
    limbs = robot.limbs
    per_limb = [usable_windows(path, pieces, limb, cand) for limb in limbs]
    reachable = [j for j in range(len(cand)) if any(per_limb[i][j] for i in range(len(limbs)))]

    # Model contacts: one per (point, force signature of the limbs that use it).
    contacts: dict[tuple[int, tuple], Contact] = {}
    for j in reachable:
        sigs = list(dict.fromkeys(limb.signature for i, limb in enumerate(limbs)
                                  if per_limb[i][j]))
        for sig in sigs:
            name = cand[j].name
            if len(sigs) > 1:
                first = next(limb for i, limb in enumerate(limbs)
                             if limb.signature == sig and per_limb[i][j])
                name = f"{cand[j].name}@{first.name}"
            contacts[(j, sig)] = Contact(name, cand[j].position, cand[j].normal,
                                         cand[j].friction, sig[0], sig[1])
    windows = {limb.name: {contacts[(j, limb.signature)].name: per_limb[i][j]
                           for j in reachable if per_limb[i][j]}
               for i, limb in enumerate(limbs)}
    point_of = {c.name: cand[j].name for (j, _), c in contacts.items()}

    # Elementary intervals between consecutive window ends.
    ends = {0.0, float(path.length)}
    for w in windows.values():
        for intervals in w.values():
            for lo, hi in intervals:
                ends.update((lo, hi))
    cuts = _merge_points(sorted(ends))
    order = {c.name: k for k, c in enumerate(contacts.values())}
    by_set: dict[frozenset, dict[tuple, list[Interval]]] = {}
    assignment_count: set[tuple] = set()
    all_sets: set[frozenset] = set()
    for lo, hi in itertools.pairwise(cuts):
        options = []
        for limb in limbs:
            here = [name for name, w in windows[limb.name].items() if _covers(w, lo, hi)]
            options.append([None] + sorted(here, key=order.__getitem__))
        if math.prod(len(o) for o in options) > MAX_COMBINATIONS:
            raise ScenarioError("robot.limbs", f"more than {MAX_COMBINATIONS} limb-option "
                                f"combinations at xi = {lo:.4g} m; use fewer candidate contacts "
                                "(larger terrain spacing) or smaller reaches")
        sets_here: dict[frozenset, list[tuple]] = {}
        for combo in itertools.product(*options):
            used = [c for c in combo if c is not None]
            points = [point_of[c] for c in used]
            if len(set(points)) < len(points):
                continue  # two limbs on one terrain point
            if len(used) < robot.min_contacts or (not used and not robot.flight):
                continue
            sets_here.setdefault(frozenset(used), []).append(combo)
            assignment_count.add(combo)
        all_sets.update(sets_here)
        if robot.prune:
            keys = list(sets_here)
            sets_here = {s: a for s, a in sets_here.items()
                         if not any(s < other for other in keys)}
        for s, listed in sets_here.items():
            for combo in listed:
                by_set.setdefault(s, {}).setdefault(combo, []).append((lo, hi))

    merged_count = len(all_sets)
    stances: list[Stance] = []
    assignments: dict[str, tuple[Assignment, ...]] = {}
    for s, combos in by_set.items():
        names = sorted(s, key=order.__getitem__)
        valid = tuple(_merge([iv for ivs in combos.values() for iv in ivs]))
        stance_name = "+".join(names) if names else "flight"
        stances.append(Stance(stance_name, tuple(_contacts_by_name(contacts, names)), valid))
        assignments[stance_name] = tuple(Assignment(combo, tuple(_merge(ivs)))
                                         for combo, ivs in sorted(combos.items(),
                                                                  key=lambda kv: kv[1][0]))
    stances.sort(key=lambda st: (st.valid[0][0], st.name))
    used_names = {c.name for st in stances for c in st.contacts}
    model_contacts = [c for c in contacts.values() if c.name in used_names]
    collision = first_collision(path, pieces, robot.body_radius)
    counts = {"candidates": len(cand), "reachable": len(reachable),
              "assignments": len(assignment_count), "merged": merged_count,
              "stances": len(stances)}
    if len(stances) > robot.max_stances:
        raise ScenarioError("robot.max_stances", f"{len(stances)} stances remain after pruning "
                            f"({merged_count} contact sets before), more than the cap "
                            f"{robot.max_stances}; raise the cap or use fewer candidate contacts")
    if not stances and collision is None:
        raise ScenarioError("robot", "no stance anywhere on the path: no limb reaches "
                            f"{robot.min_contacts} usable contact(s) ({len(reachable)} of "
                            f"{len(cand)} candidates reachable)")
    model = TerrainModel(robot, tuple(pieces), tuple(cand), windows, assignments, counts,
                         collision, point_of)
    return model_contacts, stances, model


def _contacts_by_name(contacts: dict, names: Sequence[str]) -> list[Contact]:
    lookup = {c.name: c for c in contacts.values()}
    return [lookup[n] for n in names]


def _merge_points(points: Sequence[float]) -> list[float]:
    """Sorted points with neighbours closer than WINDOW_TOL collapsed."""
    out: list[float] = []
    for p in points:
        if not out or p - out[-1] > WINDOW_TOL:
            out.append(p)
        else:
            out[-1] = max(out[-1], p)
    return out


# -- reports -------------------------------------------------------------------------------
def stance_report(scenario: Scenario) -> dict[str, Any]:
    """What ``mctopp stances --json`` prints: contacts, per-limb windows, stances.

    Works for explicit scenarios too (then ``terrain`` is false and there are
    no limbs). Intervals are ``[start, end]`` lists in m of ``xi``.
    """
    model = scenario.terrain

    def ivs(intervals: Sequence[Interval]) -> list[list[float]]:
        return [[float(a), float(b)] for a, b in intervals]

    point_piece = {c.name: c.piece for c in model.candidates} if model else {}
    contacts = []
    for c in scenario.contacts:
        entry = {"name": c.name, "position": [float(v) for v in c.position],
                 "normal": [float(v) for v in c.normal], "friction": c.friction,
                 "max_force": c.max_force}
        if model:
            entry["piece"] = point_piece[model.contact_point[c.name]]
        contacts.append(entry)
    stances = []
    for st in scenario.stances:
        entry = {"name": st.name, "contacts": [c.name for c in st.contacts],
                 "valid": ivs(st.valid)}
        if model:
            entry["assignments"] = [
                {"limbs": dict(zip((limb.name for limb in model.robot.limbs), a.limbs,
                                   strict=True)), "valid": ivs(a.valid)}
                for a in model.assignments[st.name]]
        stances.append(entry)
    report: dict[str, Any] = {"scenario": scenario.name, "dim": scenario.dim,
                              "length": scenario.length, "terrain": model is not None,
                              "contacts": contacts, "stances": stances}
    if model:
        report["counts"] = dict(model.counts)
        report["collision"] = (None if model.collision is None else
                               {"xi": model.collision[0], "piece": model.collision[1],
                                "reason": model.collision_reason()})
        report["limbs"] = [{"name": limb.name, "hip": [float(v) for v in limb.hip],
                            "reach": list(limb.reach), "max_force": limb.max_force,
                            "swing_time": limb.swing_time,
                            "windows": {c: ivs(w) for c, w in model.windows[limb.name].items()}}
                           for limb in model.robot.limbs]
    return report


def stance_report_text(report: dict[str, Any]) -> str:
    """The human-readable form of :func:`stance_report` (``mctopp stances``)."""

    def ivs(intervals: list) -> str:
        return ", ".join(f"[{a:.4f}, {b:.4f}]" for a, b in intervals) or "never"

    lines = [f"{report['scenario']}: {report['dim']}-D, L = {report['length']:.4f} m, "
             + ("terrain scenario" if report["terrain"] else "explicit stances")]
    if report["terrain"]:
        n = report["counts"]
        lines.append(f"  {n['candidates']} candidate contacts, {n['reachable']} reachable; "
                     f"{n['assignments']} limb assignments -> {n['merged']} contact sets "
                     f"-> {n['stances']} stances after subset pruning")
        if report["collision"]:
            col = report["collision"]
            lines.append(f"  {col['reason']} at xi = {col['xi']:.6f} m: every plan is "
                         "infeasible")
        for limb in report["limbs"]:
            lines.append(f"  limb {limb['name']} (hip {limb['hip']}, reach "
                         f"{limb['reach'][0]:g}..{limb['reach'][1]:g} m, "
                         f"{limb['max_force']:g} N):")
            for c, w in limb["windows"].items():
                lines.append(f"    {c:<24} {ivs(w)}")
    else:
        for c in report["contacts"]:
            lines.append(f"  contact {c['name']:<20} at {c['position']}, normal {c['normal']}")
    lines.append("  stances:")
    for st in report["stances"]:
        lines.append(f"    {st['name']:<32} valid {ivs(st['valid'])}")
        for a in st.get("assignments", []):
            held = ", ".join(f"{limb}={c or '-'}" for limb, c in a["limbs"].items())
            lines.append(f"      {held}  on {ivs(a['valid'])}")
    return "\n".join(lines)
