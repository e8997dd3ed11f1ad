"""Figures of terrain scenarios (paper Fig. 2 a-f, h): terrain, swept body and limb
workspaces, validity bars of contacts per limb and of the derived stances, and the
per-limb contact timeline of a plan.

Every function draws into an ``ax`` it is given and returns it (as
:mod:`comparisons.plotting`, whose stance colours these share); matplotlib is
imported inside the functions that need it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from formulations.model import Scenario

from .plotting import _STANCE_PALETTE, plot_terrain_pieces, stance_colors

_LIMB_PALETTE = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02")


def limb_colors(scenario: Scenario) -> dict[str, str]:
    """One colour per limb of a terrain scenario, in limb order."""
    names = scenario.terrain.limb_names if scenario.terrain is not None else []
    return {n: _LIMB_PALETTE[k % len(_LIMB_PALETTE)] for k, n in enumerate(names)}


def plot_terrain_scene(ax: Any, scenario: Scenario, xis: Sequence[float]) -> Any:
    """Fig. 2 a-d in 2-D: terrain, CoM path, the body disc swept along it, limb
    workspaces (reach annuli around the hips) at ``xis`` and the candidate contacts
    (filled: reachable by some limb somewhere; hollow: never; labelled by name).
    A body collision is marked with a red cross at the CoM's first collision point."""
    from matplotlib.patches import Circle, Wedge

    model = scenario.terrain
    plot_terrain_pieces(ax, scenario)
    xi = np.linspace(0.0, scenario.length, 400)
    path = scenario.path.position(xi)
    r = model.robot.body_radius
    # The swept body: discs along the path (their union is the swept region, b.1).
    for p in scenario.path.position(np.linspace(0.0, scenario.length, 60)):
        ax.add_patch(Circle(p, r, facecolor="#fdd0a2", edgecolor="none", alpha=0.25, zorder=1))
    ax.plot(path[:, 0], path[:, 1], color="#e6550d", lw=1.4, zorder=3, label="CoM path")
    colors = limb_colors(scenario)
    for x in xis:
        centre = scenario.path.position(np.array([x]))[0]
        ax.add_patch(Circle(centre, r, facecolor="none", edgecolor="#e6550d", lw=1.0, zorder=4))
        for limb in model.robot.limbs:
            hip = centre + limb.hip
            r0, r1 = limb.reach
            ax.add_patch(Wedge(hip, r1, 0, 360, width=r1 - r0, facecolor=colors[limb.name],
                               alpha=0.08, edgecolor=colors[limb.name], lw=0.6, ls="--",
                               zorder=2))
            ax.plot(*hip, marker="o", ms=3, color=colors[limb.name], zorder=5)
    reachable = set(model.contact_point.values())
    for c in model.candidates:
        used = c.name in reachable
        ax.plot(*c.position[:2], marker="o", ms=4, ls="none", zorder=6,
                mfc="black" if used else "white", mec="black")
        ax.annotate(c.name, c.position[:2], fontsize=5, color="0.25", xytext=(0, -9),
                    textcoords="offset points", ha="center")
    if model.collision is not None:
        hit = scenario.path.position(np.array([model.collision[0]]))[0]
        ax.plot(*hit, marker="X", ms=10, color="red", zorder=7,
                label=model.collision_reason())
    for limb in model.robot.limbs:
        ax.plot([], [], color=colors[limb.name], lw=4, alpha=0.5,
                label=f"limb {limb.name}: reach {limb.reach[0]:g}..{limb.reach[1]:g} m")
    ax.set_aspect("equal")
    ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return ax


def plot_terrain_scene_3d(ax: Any, scenario: Scenario, xis: Sequence[float]) -> Any:
    """Fig. 2 a-d in 3-D (on an ``Axes3D``): polygons, path, candidate contacts and,
    at ``xis``, the hips with a line to every contact each limb can use there."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    model = scenario.terrain
    for piece in model.pieces:
        ax.add_collection3d(Poly3DCollection([piece.points], facecolor="0.8", edgecolor="0.3",
                                             alpha=0.5))
    path = scenario.path.position(np.linspace(0.0, scenario.length, 300))
    ax.plot(*path.T, color="#e6550d", lw=1.5)
    reachable = set(model.contact_point.values())
    for c in model.candidates:
        ax.scatter(*c.position, s=12, color="black" if c.name in reachable else "white",
                   edgecolor="black", depthshade=False)
    colors = limb_colors(scenario)
    by_point = {c.name: c for c in model.candidates}
    for x in xis:
        centre = scenario.path.position(np.array([x]))[0]
        ax.scatter(*centre, s=30, color="#e6550d", edgecolor="black", depthshade=False)
        for limb in model.robot.limbs:
            hip = centre + limb.hip
            for contact, windows in model.windows[limb.name].items():
                if any(lo <= x <= hi for lo, hi in windows):
                    p = by_point[model.contact_point[contact]].position
                    ax.plot(*np.array([hip, p]).T, color=colors[limb.name], lw=1.0)
    pts = np.vstack([path] + [piece.points for piece in model.pieces])
    lo, hi = pts.min(axis=0) - 0.05, pts.max(axis=0) + 0.05
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo))  # true proportions
    ax.view_init(elev=25, azim=-60)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    return ax


def plot_limb_windows(ax: Any, scenario: Scenario) -> Any:
    """Fig. 2 e/f: one bar row per (limb, contact) over the ``xi`` where the limb can
    use the contact, grouped by limb in the limb's colour."""
    model = scenario.terrain
    colors = limb_colors(scenario)
    labels = []
    row = 0
    for limb in model.robot.limbs:
        for contact, windows in model.windows[limb.name].items():
            ax.broken_barh([(lo, hi - lo) for lo, hi in windows], (row - 0.35, 0.7),
                           facecolors=colors[limb.name])
            labels.append(f"{limb.name}: {contact}")
            row += 1
    ax.set_yticks(range(len(labels)), labels, fontsize=5)
    ax.set_ylim(len(labels) - 0.5, -0.5)
    ax.set_xlim(0.0, scenario.length)
    ax.set_xlabel(r"$\xi$ (m)")
    ax.set_title("contact windows per limb (reach, facing, retraction segment free)",
                 fontsize=8)
    return ax


def plot_stance_windows(ax: Any, scenario: Scenario,
                        colors: Mapping[str, str] | None = None) -> Any:
    """Fig. 2 f.2/f.3: the stance list with each stance's validity as bars."""
    colors = colors or stance_colors(scenario)
    for k, st in enumerate(scenario.stances):
        ax.broken_barh([(lo, min(hi, scenario.length) - lo) for lo, hi in st.valid],
                       (k - 0.35, 0.7), facecolors=colors[st.name])
    ax.set_yticks(range(len(scenario.stances)), [st.name for st in scenario.stances],
                  fontsize=5)
    ax.set_ylim(len(scenario.stances) - 0.5, -0.5)
    ax.set_xlim(0.0, scenario.length)
    ax.set_xlabel(r"$\xi$ (m)")
    return ax


def plot_limb_timeline(ax: Any, timeline: Any, contact_colors: Mapping[str, str] | None = None,
                       swing_times: Mapping[str, float] | None = None) -> Any:
    """Fig. 2 h: a Gantt chart, one row per limb: contact phases as bars labelled with
    the contact, swings as hatched gaps; a swing shorter than the limb's swing time is
    outlined in red; chatter intervals are shaded over all rows."""
    names = sorted({p.contact for p in timeline.phases})
    contact_colors = contact_colors or {n: _STANCE_PALETTE[k % len(_STANCE_PALETTE)]
                                        for k, n in enumerate(names)}
    short = {(s.limb, s.t_start, s.t_end) for s in timeline.shortfalls}
    for t0, t1, _ in timeline.chatter:
        ax.axvspan(t0, t1, color="0.9", zorder=0)
    for row, limb in enumerate(timeline.limbs):
        phases, swings = timeline.of(limb)
        for p in phases:
            ax.broken_barh([(p.t_down, p.t_up - p.t_down)], (row - 0.35, 0.7),
                           facecolors=contact_colors[p.contact], edgecolor="black", lw=0.4)
            ax.text(0.5 * (p.t_down + p.t_up), row, p.contact, ha="center", va="center",
                    fontsize=5, clip_on=True)
        for s in swings:
            flagged = (s.limb, s.t_start, s.t_end) in short
            if s.duration > 0:
                ax.broken_barh([(s.t_start, s.duration)], (row - 0.15, 0.3), facecolors="white",
                               edgecolor="red" if flagged else "0.5", hatch="///", lw=0.6)
            elif flagged:  # an instantaneous switch: a red tick
                ax.plot([s.t_start, s.t_start], [row - 0.45, row + 0.45], color="red", lw=1.2)
    ax.set_yticks(range(len(timeline.limbs)), timeline.limbs, fontsize=7)
    ax.set_ylim(len(timeline.limbs) - 0.5, -0.5)
    ax.set_xlim(0.0, timeline.duration)
    ax.set_xlabel("t (s)")
    return ax
