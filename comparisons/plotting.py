"""Plot functions for the paper's figures (Thomas & Sentis, Figs. 3-10).

Every function takes a Matplotlib ``ax`` (plus data), draws on it and returns
it; none creates a figure or calls ``show()``. Matplotlib is imported inside
the functions that need it, so importing this module does no work.

Conventions: the phase plane is ``(xi, xi_dot)`` (m, m/s) as in the paper,
so squared-speed limits ``b`` are drawn as ``sqrt(b)``. Each stance keeps
one colour everywhere (:func:`stance_colors`); a chattering interval
``"A|B"`` is drawn dashed in alternating colours of its stances.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from formulations.model import Scenario
from formulations.plan import CHATTER_SEPARATOR, Plan
from formulations.timeline import label_runs

# Matplotlib's qualitative "tab10" cycle, written out so that a colour map is
# not looked up at import time; stances beyond ten wrap around.
_STANCE_PALETTE = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
)
# Marker per automaton state (paper Fig. 7); unknown states get a dot.
STATE_MARKERS = {"AF": "o", "FF": "s", "SA": "D", "DB": "v", "S": "*", "F": "X"}
# Colours of the excluded regions of Figs. 3-6 (one per exclusion reason).
EXCLUDED_COLORS = {"unreachable": "#f4a582", "max_speed": "#bababa",
                   "forced": "#92c5de", "end": "#c2a5cf"}
METHOD_COLORS = {"automaton": "black", "socp": "#1f77b4", "toppra": "#ff7f0e",
                 "copp": "#8c564b", "mi": "#2ca02c", "relaxation": "#9467bd"}
METHOD_MARKERS = {"automaton": "*", "socp": "o", "toppra": "s", "copp": "D", "mi": "^",
                  "relaxation": "v"}


def stance_colors(scenario: Scenario) -> dict[str, str]:
    """One colour per stance name, in scenario order."""
    return {s.name: _STANCE_PALETTE[k % len(_STANCE_PALETTE)]
            for k, s in enumerate(scenario.stances)}


# -- phase plane --------------------------------------------------------------
def plot_speed_limits(ax: Any, scenario: Scenario, xi: np.ndarray, mvc: np.ndarray,
                      stance_b_max: np.ndarray | None = None,
                      colors: Mapping[str, str] | None = None) -> Any:
    """The maximum velocity curve ``sqrt(MVC(xi))`` and each stance's ``sqrt(b_max,S(xi))``.

    ``mvc`` is ``min(s_max^2, max_S b_max,S)`` (paper eq. (7)) sampled at
    ``xi``; ``stance_b_max`` has shape ``(n_stances, len(xi))`` with ``-inf``
    where a stance is invalid or admits no speed (not drawn there).
    """
    from matplotlib.transforms import blended_transform_factory

    colors = colors or stance_colors(scenario)
    if stance_b_max is not None:
        # Each stance's own limit (capped at s_max by (2), so it often lies on
        # the MVC): a wide translucent band under the MVC line, in its colour.
        for k, stance in enumerate(scenario.stances):
            b = np.asarray(stance_b_max[k], float)
            shown = np.where(np.isfinite(b) & (b >= 0.0), np.sqrt(np.clip(b, 0.0, None)), np.nan)
            ax.plot(xi, shown, color=colors[stance.name], lw=4.0, alpha=0.35, zorder=1,
                    solid_capstyle="butt", label=f"max speed of {stance.name}")
    # Validity intervals of the stances as bars along the top of the axes.
    top = blended_transform_factory(ax.transData, ax.transAxes)
    for k, stance in enumerate(scenario.stances):
        y = 0.975 - 0.03 * k
        for lo, hi in stance.valid:
            hi = min(hi, scenario.length)
            ax.plot([lo, hi], [y, y], transform=top, color=colors[stance.name], lw=3.0,
                    solid_capstyle="butt", zorder=2)
        ax.text(0.005, y, stance.name, transform=ax.transAxes, fontsize=5, va="center",
                color=colors[stance.name], zorder=3,
                bbox=dict(facecolor="white", edgecolor="none", pad=0.3, alpha=0.85))
    shown = np.where(np.isfinite(mvc) & (mvc >= 0.0), np.sqrt(np.clip(mvc, 0.0, None)), np.nan)
    ax.plot(xi, shown, color="0.25", lw=1.0, label="max speed (MVC)", gid="mvc")
    ax.axhline(scenario.max_speed, color="0.6", lw=0.6, ls="--")
    ax.set_xlabel(r"$\xi$ (m)")
    ax.set_ylabel(r"$\dot\xi$ (m/s)")
    ax.set_xlim(0.0, scenario.length)
    ax.set_ylim(0.0, scenario.max_speed * 1.2)
    return ax


def _draw_stance_line(ax: Any, xi: np.ndarray, speed: np.ndarray, stance_label: str,
                      colors: Mapping[str, str], lw: float, **kw: Any) -> None:
    """A run of one stance label; chatter ``A|B`` dashed in alternating colours."""
    if not stance_label:
        ax.plot(xi, speed, color="0.5", lw=lw, ls=":", **kw)
        return
    names = stance_label.split(CHATTER_SEPARATOR)
    if len(names) == 1:
        ax.plot(xi, speed, color=colors.get(names[0], "0.3"), lw=lw, solid_capstyle="butt", **kw)
        return
    # Chatter: dashes of the first stance with gaps coloured as the second
    # (more than two stances: the rest are overlaid with offset dashes).
    ax.plot(xi, speed, color=colors.get(names[0], "0.3"), lw=lw, ls=(0, (2.0, 2.0)),
            gapcolor=colors.get(names[1], "0.6"), dash_capstyle="butt", **kw)
    for j, name in enumerate(names[2:]):
        ax.plot(xi, speed, color=colors.get(name, "0.3"), lw=lw * 0.5,
                ls=(1.0 + j, (1.0, 3.0)), **kw)


def plot_plan_phase(ax: Any, plan: Plan, colors: Mapping[str, str] | None = None,
                    *, lw: float = 3.0, events: bool = True, legend: bool = True) -> Any:
    """The plan in the phase plane (paper Figs. 9, 10), each stance run in its colour.

    One thin black line (``gid="plan"``) carries exactly the plan's samples
    ``(xi_k, xi_dot_k)``; over it, each maximal run of one stance label is
    drawn in that stance's colour (chatter dashed in both colours). The start
    of each ``plan.segments`` entry is marked with its automaton state's marker.
    """
    colors = colors or stance_colors(plan.scenario)
    labels = list(plan.stance)
    seen: set[str] = set()
    for k0, k1, label in label_runs(labels):
        # Interval k spans samples k..k+1, so the run covers samples k0..k1.
        legend_label = None
        if label not in seen:
            seen.add(label)
            prefix = "chatter " if CHATTER_SEPARATOR in label else ""
            legend_label = prefix + (label or "no stance")
        _draw_stance_line(ax, plan.xi[k0:k1 + 1], plan.speed[k0:k1 + 1], label, colors, lw,
                          alpha=0.85, label=legend_label)
    ax.plot(plan.xi, plan.speed, color="black", lw=0.8, gid="plan", label="plan")
    if events and plan.segments:
        # The automaton state of each segment (AF, FF, DB ...), marked where it
        # starts on the final profile (the transition log also holds points of
        # discarded runs, which belong to the algorithm figures, not here).
        for state in sorted({seg.state for seg in plan.segments}):
            xs = np.array([seg.xi_start for seg in plan.segments if seg.state == state])
            ys = np.interp(xs, plan.xi, plan.speed)
            ax.plot(xs, ys, ls="none", marker=STATE_MARKERS.get(state, "."), mfc="white",
                    mec="black", ms=6, label=f"{state} segment starts", zorder=5)
    if legend:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    return ax


def plot_trajectory(ax: Any, xi: np.ndarray, speed: np.ndarray, stance: Sequence[str],
                    colors: Mapping[str, str], *, state: str = "AF", lw: float = 1.8,
                    ls: str = "-", label: str | None = None) -> Any:
    """One automaton run (Figs. 3-6): coloured per stance, stance changes as markers.

    ``stance`` has one label per sample (or per interval). Sample points
    where the label changes are drawn with the state's marker in the new
    stance's colour (the paper's internal-state-change markers).
    """
    xi, speed = np.asarray(xi, float), np.asarray(speed, float)
    labels = list(stance)[: len(xi)]
    for k0, k1, name in label_runs(labels):
        end = min(k1 + 1, len(xi))
        if CHATTER_SEPARATOR in name:
            _draw_stance_line(ax, xi[k0:end], speed[k0:end], name, colors, lw)
        else:
            ax.plot(xi[k0:end], speed[k0:end], color=colors.get(name, "0.4"), lw=lw, ls=ls)
        if k0 > 0:
            ax.plot(xi[k0], speed[k0], ls="none", marker="o", ms=6,
                    mfc=colors.get(name.split(CHATTER_SEPARATOR)[0], "0.4"), mec="black", zorder=6)
    marker = STATE_MARKERS.get(state, ".")
    ax.plot(xi[[0, -1]], speed[[0, -1]], ls="none", marker=marker, ms=7, mfc="white",
            mec="black", zorder=6, label=label or state)
    return ax


def shade_excluded(ax: Any, xi: np.ndarray, lower: np.ndarray, upper: float | np.ndarray,
                   reason: str = "unreachable", label: str | None = None) -> Any:
    """Shade the phase-plane region between ``lower(xi)`` and ``upper`` (excluded points)."""
    lower = np.asarray(lower, float)
    upper = np.broadcast_to(np.asarray(upper, float), lower.shape)
    ax.fill_between(xi, lower, np.maximum(lower, upper), color=EXCLUDED_COLORS.get(reason, "0.8"),
                    alpha=0.55, lw=0, label=label, zorder=0)
    return ax


# -- robot frames (Fig. 8) ----------------------------------------------------
def surface_segments(scenario: Scenario,
                     half_width: float = 0.12) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Terrain drawn at each contact: ``(a, b, normal)`` of a segment through it ⟂ its normal.

    The scenario model holds contacts (position, normal) but no terrain
    geometry, so the terrain shown is a short surface patch of width
    ``2 half_width`` (m) under each contact, nothing more.
    """
    out = []
    for c in scenario.contacts:
        n = np.asarray(c.normal, float)[:2]
        n = n / np.linalg.norm(n)
        t = np.array([-n[1], n[0]])
        p = np.asarray(c.position, float)[:2]
        out.append((p - half_width * t, p + half_width * t, n))
    return out


def plot_terrain(ax: Any, scenario: Scenario, half_width: float = 0.12) -> Any:
    """Surface patches at the contacts (floor, walls, ceiling), hatched on the solid side.

    A 2-D terrain scenario draws its terrain pieces instead of the patches.
    """
    from matplotlib.patches import Polygon

    if scenario.terrain is not None and scenario.dim == 2:
        plot_terrain_pieces(ax, scenario, depth=0.04)
    for a, b, n in ([] if scenario.terrain is not None else
                    surface_segments(scenario, half_width)):
        depth = 0.04 * n
        ax.add_patch(Polygon([a, b, b - depth, a - depth], closed=True, facecolor="0.85",
                             edgecolor="none", hatch="////", zorder=1))
        ax.plot([a[0], b[0]], [a[1], b[1]], color="0.15", lw=2.0, zorder=2)
    for c in scenario.contacts:
        ax.annotate(c.name, np.asarray(c.position, float)[:2], fontsize=5, color="0.3",
                    xytext=(0, -11 if c.normal[1] >= 0 else 8), textcoords="offset points",
                    ha="center")
    return ax


def _nice_grid(ax: Any, lo: np.ndarray, hi: np.ndarray, dx: float = 0.2, dy: float = 0.5) -> None:
    ax.set_xticks(np.arange(np.floor(lo[0] / dx) * dx, hi[0] + dx, dx))
    ax.set_yticks(np.arange(np.floor(lo[1] / dy) * dy, hi[1] + dy, dy))
    ax.grid(True, color="0.85", lw=0.6)
    ax.set_axisbelow(True)


def scene_bounds(scenario: Scenario, margin: float = 0.15) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box around the path and the contacts (first two coordinates)."""
    xi = np.linspace(0.0, scenario.length, 200)
    pts = [scenario.path.position(xi)[:, :2]] + [np.asarray(c.position, float)[None, :2]
                                                  for c in scenario.contacts]
    allp = np.vstack(pts)
    return allp.min(axis=0) - margin, allp.max(axis=0) + margin


def plot_robot_frame(ax: Any, scenario: Scenario, state: Mapping[str, Any], index: int,
                     stance_label: str, colors: Mapping[str, str] | None = None, *,
                     force_scale: float = 1e-3, speed_scale: float = 0.2,
                     accel: np.ndarray | None = None, accel_scale: float = 0.02,
                     bounds: tuple[np.ndarray, np.ndarray] | None = None,
                     scale_legend: bool = True, title: str | None = None) -> Any:
    """One frame of the robot crossing the terrain (paper Fig. 8), 2-D.

    ``state`` is :meth:`Plan.resample` output; row ``index`` is drawn: the CoM
    path, the point mass, a line and a shaded triangle to each contact of the
    stance in use (``stance_label``, chatter ``A|B`` uses all listed
    contacts), the contact force arrows at ``force_scale`` m/N, the velocity
    at ``speed_scale`` m per (m/s) and, if given, the CoM acceleration
    ``accel`` at ``accel_scale`` m per (m/s^2). The scale legend (lower left)
    relates the three to a 0.2 m distance. Grid: 0.2 m horizontally, 0.5 m
    vertically.
    """
    from matplotlib.patches import Polygon

    colors = colors or stance_colors(scenario)
    lo, hi = bounds or scene_bounds(scenario)
    plot_terrain(ax, scenario)
    xi = np.linspace(0.0, scenario.length, 300)
    path = scenario.path.position(xi)
    ax.plot(path[:, 0], path[:, 1], color="#e6550d", lw=1.2, alpha=0.8, zorder=2)
    x = np.asarray(state["x"][index], float)[:2]
    names = [n for n in stance_label.split(CHATTER_SEPARATOR) if n] if stance_label else []
    contacts = []
    for name in names:
        for c in scenario.stance(name).contacts:
            if c not in contacts:
                contacts.append(c)
    color = colors.get(names[0], "0.4") if names else "0.4"
    # One shaded polygon (CoM + its contacts) and contact lines per stance in
    # use, each in its stance's colour (chatter: both stances drawn).
    for name in names:
        c_color = colors.get(name, "0.4")
        pts = [np.asarray(c.position, float)[:2] for c in scenario.stance(name).contacts]
        if len(pts) >= 2:
            ax.add_patch(Polygon([x] + pts, closed=True, facecolor=c_color, alpha=0.22, lw=0,
                                 zorder=2))
        for p in pts:
            ax.plot([x[0], p[0]], [x[1], p[1]], color=c_color, lw=1.5, zorder=3)
    for c in contacts:
        p = np.asarray(c.position, float)[:2]
        f = np.asarray(state["forces"][c.name][index], float)[:2]
        # Arrows shorter than a centimetre are not drawn (nothing to see).
        if np.linalg.norm(force_scale * f) > 0.01:
            _arrow(ax, p, force_scale * f, "#b2182b")
    v = np.asarray(state["x_dot"][index], float)[:2]
    if np.linalg.norm(speed_scale * v) > 0.01:
        _arrow(ax, x, speed_scale * v, "#2166ac")
    if accel is not None:
        a = np.asarray(accel, float)[:2]
        if np.linalg.norm(accel_scale * a) > 0.01:
            _arrow(ax, x, accel_scale * a, "#1b7837")
    ax.plot(*x, marker="o", ms=9, mfc=color, mec="black", zorder=6)
    if scale_legend:
        _scale_legend(ax, lo, hi, force_scale, speed_scale,
                      accel_scale if accel is not None else None)
    _nice_grid(ax, lo, hi)
    # Limits after the ticks: set_ticks would widen the view to the outer ticks.
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.tick_params(labelsize=6)
    if title is None:
        title = f"t = {float(state['t'][index]):.3f} s  ({stance_label or 'no stance'})"
    ax.set_title(title, fontsize=8)
    return ax


def _arrow(ax: Any, start: np.ndarray, delta: np.ndarray, color: str) -> None:
    """An arrow in data units whose head shrinks with its length (quiver), unlike annotate."""
    ax.quiver([start[0]], [start[1]], [delta[0]], [delta[1]], angles="xy", scale_units="xy",
              scale=1.0, color=color, width=0.005, headwidth=4, headlength=5,
              headaxislength=4.5, zorder=7)


def _scale_legend(ax: Any, lo: np.ndarray, hi: np.ndarray, force_scale: float,
                  speed_scale: float, accel_scale: float | None) -> None:
    """Bars of one length ``d = 0.2 m`` labelled with the force, speed, acceleration shown."""
    d = 0.2
    x0 = lo[0] + 0.03 * (hi[0] - lo[0])
    y = hi[1] - 0.06 * (hi[1] - lo[1])
    step = 0.055 * (hi[1] - lo[1])
    rows = [("0.2 m", "0.2"), (f"{d / force_scale:.0f} N", "#b2182b"),
            (f"{d / speed_scale:.3g} m/s", "#2166ac")]
    if accel_scale is not None:
        rows.append((f"{d / accel_scale:.3g} m/s²", "#1b7837"))
    for k, (text, color) in enumerate(rows):
        yy = y - k * step
        ax.plot([x0, x0 + d], [yy, yy], color=color, lw=2.0, solid_capstyle="butt", zorder=7)
        ax.text(x0 + d + 0.02, yy, text, fontsize=6, va="center", zorder=7)


# -- comparison figures -------------------------------------------------------
def plot_speed_profiles(ax: Any, reference: Plan, others: Sequence[Plan],
                        labels: Sequence[str] | None = None) -> Any:
    """Every method's speed profile against the automaton's (an upper bound, docs/design.md)."""
    ax.fill_between(reference.xi, reference.speed, 0.0, color="0.92", lw=0, zorder=0)
    ax.plot(reference.xi, reference.speed, color="black", lw=2.2,
            label=f"automaton ({_fmt_duration(reference)})", zorder=3)
    for k, plan in enumerate(others):
        name = labels[k] if labels else plan.method
        if not plan.ok or len(plan.xi) < 2:
            ax.plot([], [], color=METHOD_COLORS.get(plan.method, "0.5"),
                    label=f"{name}: {plan.status.value}")
            continue
        ax.plot(plan.xi, plan.speed, color=METHOD_COLORS.get(plan.method, None), lw=1.1,
                ls=["-", "--", "-.", ":"][k % 4], label=f"{name} ({_fmt_duration(plan)})", zorder=4)
    ax.set_xlabel(r"$\xi$ (m)")
    ax.set_ylabel(r"$\dot\xi$ (m/s)")
    ax.set_xlim(0.0, reference.scenario.length)
    ax.set_ylim(bottom=0.0)
    ax.set_title(reference.scenario.name, fontsize=9)
    ax.legend(fontsize=6, loc="lower center")
    return ax


def plot_speed_differences(ax: Any, reference: Plan, others: Sequence[Plan]) -> Any:
    """``s_method(xi) - s_automaton(xi)`` at each method's nodes (m/s).

    The automaton's profile is the pointwise upper bound of the continuous
    problem (docs/design.md, "Comparison harness"), so the curves should lie at or below zero up to
    each method's O(dxi) discretisation error.
    """
    ax.axhline(0.0, color="black", lw=1.0)
    for k, plan in enumerate(others):
        if not plan.ok or len(plan.xi) < 2:
            continue
        diff = plan.speed - np.interp(plan.xi, reference.xi, reference.speed)
        ax.plot(plan.xi, diff, color=METHOD_COLORS.get(plan.method, None), lw=1.0,
                ls=["-", "--", "-.", ":"][k % 4])
    ax.set_xlim(0.0, reference.scenario.length)
    ax.set_xlabel(r"$\xi$ (m)")
    ax.set_ylabel(r"$\Delta\dot\xi$ (m/s)", fontsize=7)
    ax.tick_params(labelsize=6)
    return ax


def _fmt_duration(plan: Plan) -> str:
    return f"T = {plan.duration:.4f} s" if plan.duration is not None else plan.status.value


def _series(rows: Sequence[Mapping[str, Any]], x_key: str, y_key: str,
            order_key: str | None = None) -> dict[str, tuple]:
    """Finite ``(x, y)`` points per series (``series`` or ``method``) with their grid sizes.

    Points are sorted by ``order_key`` (default ``x_key``); returns
    ``{series: (method, x, y, grid)}``.
    """
    out: dict[str, tuple[str, list]] = {}
    for r in rows:
        x, y = r.get(x_key), r.get(y_key)
        if x is None or y is None or not (np.isfinite(x) and np.isfinite(y)):
            continue
        name = str(r.get("series") or r["method"])
        order = float(r.get(order_key or x_key) or 0.0)
        grid = float(r.get("grid") or np.nan)
        out.setdefault(name, (str(r["method"]), []))[1].append((order, float(x), float(y), grid))
    result = {}
    for k, (m, pts) in out.items():
        _, x, y, g = np.array(sorted(pts)).T
        result[k] = (m, x, y, g)
    return result


_SERIES_STYLES = ("-", "--", "-.", ":")


# Per-method colour ramps for the series of one method (backends, schedules):
# each series gets its own shade, so many series stay apart.
METHOD_CMAPS = {"automaton": "Greys", "socp": "Blues", "toppra": "Oranges", "copp": "copper",
                "mi": "Greens", "relaxation": "Purples"}


def _series_colors(series: dict) -> dict[str, Any]:
    from matplotlib import colormaps

    by_method: dict[str, list[str]] = {}
    for name, (method, *_rest) in sorted(series.items()):
        by_method.setdefault(method, []).append(name)
    out: dict[str, Any] = {}
    for method, names in by_method.items():
        if len(names) == 1 or method not in METHOD_CMAPS:
            out.update({n: METHOD_COLORS.get(method, "0.4") for n in names})
            continue
        cmap = colormaps[METHOD_CMAPS[method]]
        for n, level in zip(names, np.linspace(0.95, 0.45, len(names)), strict=True):
            out[n] = cmap(level)
    return out


def _draw_series(ax: Any, series: dict, signed: str, annotate_grid: bool = False) -> None:
    """One line per series; the ``signed`` axis ('x' or 'y') holds a signed gap, drawn as |gap|.

    Hollow markers where the gap is negative (below the automaton: a
    relaxation by construction, or an O(dxi) discretisation error); a zero
    gap is drawn at 1e-12, the floor of the log axis. Series of one method
    share its marker and a colour ramp, and cycle line styles.
    """
    colors = _series_colors(series)
    per_method: dict[str, int] = {}
    for name, (method, x, y, grid) in sorted(series.items()):
        k = per_method.get(method, 0)
        per_method[method] = k + 1
        gap = x if signed == "x" else y
        mag = np.maximum(np.abs(gap), 1e-12)
        xs, ys = (mag, y) if signed == "x" else (x, mag)
        color = colors[name]
        marker = METHOD_MARKERS.get(method, "o")
        ax.plot(xs, ys, marker=marker, ms=4, color=color, ls=_SERIES_STYLES[k % 4], lw=1.0,
                label=name)
        below = gap < 0  # per point: hollow where T < T_automaton
        if below.any():
            ax.plot(xs[below], ys[below], ls="none", marker=marker, ms=4, mec=color,
                    mfc="white", zorder=4)
        if annotate_grid:
            for xv, yv, g in zip(xs, ys, grid, strict=True):
                if np.isfinite(g):
                    ax.annotate(f"{g:.0f}", (xv, yv), fontsize=5, xytext=(3, 2),
                                textcoords="offset points", color=color)


def _outside_legend(ax: Any) -> None:
    ax.legend(fontsize=5, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _grid_ticks(ax: Any, rows: Sequence[Mapping[str, Any]]) -> None:
    """Major ticks at the grid sizes actually run, plain numbers, no minor labels."""
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    grids = sorted({float(r["grid"]) for r in rows
                    if r.get("grid") is not None and np.isfinite(r["grid"])})
    if grids:
        ax.set_xticks(grids)
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())


def plot_gap_vs_grid(ax: Any, rows: Sequence[Mapping[str, Any]]) -> Any:
    """Relative gap ``|T_method / T_automaton - 1|`` against grid intervals ``N``, log-log.

    ``rows``: mappings with ``method`` (colour), optional ``series`` (one line
    each), ``grid`` and ``gap`` (relative, signed). A zero gap is drawn at
    1e-12, the floor of the axis.
    """
    series = _series(rows, "grid", "gap")
    # Drawn as (N, |gap|): the sign goes into the marker fill.
    _draw_series(ax, series, signed="y")
    ax.set_xscale("log")
    ax.set_yscale("log")
    _grid_ticks(ax, rows)
    ax.set_xlabel("grid intervals N  (hollow: T below the automaton's)")
    ax.set_ylabel(r"$|T / T_{automaton} - 1|$")
    ax.grid(True, which="both", color="0.9", lw=0.5)
    if series:
        _outside_legend(ax)
    return ax


def plot_work_precision(ax: Any, rows: Sequence[Mapping[str, Any]]) -> Any:
    """Work-precision: solve time (s) against the error ``|T / T_automaton - 1|``, log-log."""
    pts = [dict(r, gap_abs=max(abs(r["gap"]), 1e-12)) for r in rows
           if r.get("gap") is not None and np.isfinite(r["gap"])
           and r.get("solve_time") is not None and np.isfinite(r["solve_time"])
           and r["solve_time"] > 0]
    # x carries the signed gap (for the marker fill); points joined in grid order.
    series = _series(pts, "gap", "solve_time", order_key="grid")
    _draw_series(ax, series, signed="x", annotate_grid=True)
    ax.set_xscale("log")
    ax.set_yscale("log")
    from matplotlib.ticker import NullFormatter

    ax.xaxis.set_minor_formatter(NullFormatter())  # minor labels collide on short decades
    ax.set_xlabel(r"error $|T / T_{automaton} - 1|$  (labels: N; hollow: below)")
    ax.set_ylabel("solve time (s)")
    ax.grid(True, which="both", color="0.9", lw=0.5)
    if series:
        _outside_legend(ax)
    return ax


# -- 3-D ------------------------------------------------------------------------
def plot_scenario_3d(ax: Any, scenario: Scenario, plan: Plan | None = None,
                     states: Mapping[str, Any] | None = None, frame_indices: Sequence[int] = (),
                     colors: Mapping[str, str] | None = None, *, patch: float = 0.1,
                     force_scale: float = 1e-3) -> Any:
    """A 3-D scenario on an ``Axes3D``: path, contact patches ⟂ normals, CoM frames.

    If ``plan`` is given the path is coloured by the stance in use; for each
    frame index of ``states`` (:meth:`Plan.resample` output) the CoM is drawn
    with lines to its contacts and force arrows (``force_scale`` m/N).
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    colors = colors or stance_colors(scenario)
    for c in scenario.contacts:
        n = np.asarray(c.normal, float)
        n = n / np.linalg.norm(n)
        axis = np.array([0.0, 1.0, 0.0]) if abs(n[0]) > 0.9 else np.array([1.0, 0.0, 0.0])
        t1 = axis - (axis @ n) * n
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        p = np.asarray(c.position, float)
        square = [p + patch * (a * t1 + b * t2) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
        ax.add_collection3d(Poly3DCollection([square], facecolor="0.75", edgecolor="0.3",
                                             alpha=0.6))
        ax.quiver(*p, *(0.1 * n), color="0.3", lw=0.8)
    xi = np.linspace(0.0, scenario.length, 300)
    path = scenario.path.position(xi)
    if plan is not None and plan.ok:
        for k0, k1, label in label_runs(list(plan.stance)):
            sel = (xi >= plan.xi[k0]) & (xi <= plan.xi[k1] if k1 < len(plan.xi) else True)
            name = label.split(CHATTER_SEPARATOR)[0] if label else ""
            ax.plot(*path[sel].T, color=colors.get(name, "0.5"), lw=2.5,
                    ls="--" if CHATTER_SEPARATOR in label else "-")
    else:
        ax.plot(*path.T, color="#e6550d", lw=1.5)
    if states is not None and plan is not None:
        for i in frame_indices:
            x = np.asarray(states["x"][i], float)
            k = int(np.clip(np.searchsorted(plan.xi, states["xi"][i], side="right") - 1,
                            0, len(plan.stance) - 1))
            label = plan.stance[k]
            names = [n for n in label.split(CHATTER_SEPARATOR) if n]
            color = colors.get(names[0], "0.4") if names else "0.4"
            ax.scatter(*x, s=40, color=color, edgecolor="black", depthshade=False)
            for name in names:
                feet = [np.asarray(c.position, float) for c in scenario.stance(name).contacts]
                if len(feet) >= 3:  # the support polygon of the stance, in its colour
                    ax.add_collection3d(Poly3DCollection([feet], facecolor=colors.get(name, "0.4"),
                                                         alpha=0.25, edgecolor="none"))
                for c in scenario.stance(name).contacts:
                    p = np.asarray(c.position, float)
                    ax.plot(*np.array([x, p]).T, color=color, lw=1.0)
                    f = np.asarray(states["forces"][c.name][i], float)
                    if np.linalg.norm(f) > 0:
                        ax.quiver(*p, *(force_scale * f), color="#b2182b", lw=1.0)
    from matplotlib.lines import Line2D

    ax.legend([Line2D([], [], color=colors[st.name], lw=2.5) for st in scenario.stances],
              [st.name for st in scenario.stances], fontsize=7, loc="upper left")
    pts = np.vstack([path] + [np.asarray(c.position, float)[None] for c in scenario.contacts])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) + patch
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(scenario.name, fontsize=9)
    return ax


# -- terrain scenarios: the surfaces (the rest of Fig. 2 is comparisons.plotting_terrain) --
def plot_terrain_pieces(ax: Any, scenario: Scenario, depth: float = 0.05) -> Any:
    """2-D terrain polylines with a hatched band on the solid side (right of travel)."""
    from matplotlib.patches import Polygon

    for piece in scenario.terrain.pieces:
        a, b = piece.segments()
        for p, q, n in zip(a, b, piece.segment_normals(), strict=True):
            ax.add_patch(Polygon([p, q, q - depth * n, p - depth * n], closed=True,
                                 facecolor="0.85", edgecolor="none", hatch="////", zorder=1))
        ax.plot(piece.points[:, 0], piece.points[:, 1], color="0.15", lw=1.8, zorder=2)
        mid = piece.points[len(piece.points) // 2]
        ax.annotate(piece.name, mid, fontsize=6, color="0.3", xytext=(3, 3),
                    textcoords="offset points")
    return ax


# -- path optimisation (mctopp optimize) ------------------------------------------------
def plot_path_comparison(ax: Any, original: Scenario, optimised: Scenario) -> Any:
    """Original (dashed grey) and optimised (solid) CoM paths over the terrain and contacts,
    with the control points (``gid="path_before"`` / ``"path_after"`` on the curves)."""
    plot_terrain(ax, original)
    for sc, style, gid, label in ((original, dict(color="0.45", ls="--"), "path_before",
                                   "original path"),
                                  (optimised, dict(color="#e6550d", ls="-"), "path_after",
                                   "optimised path")):
        xi = np.linspace(0.0, sc.length, 300)
        pts = sc.path.position(xi)
        ax.plot(pts[:, 0], pts[:, 1], lw=1.6, gid=gid, label=label, **style)
        ax.plot(sc.path.points[:, 0], sc.path.points[:, 1], ls="none", marker="o", ms=3,
                color=style["color"])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=7, loc="best")
    return ax


def plot_profiles_before_after(ax: Any, before: Plan, after: Plan) -> Any:
    """Both automaton profiles in the phase plane, over normalised arc length ``xi / L``
    (the two paths have different lengths)."""
    for plan, color, ls, gid, name in ((before, "0.45", "--", "profile_before", "original"),
                                       (after, "#e6550d", "-", "profile_after", "optimised")):
        if plan.duration is None or not len(plan.speed):
            continue
        ax.plot(plan.xi / plan.scenario.length, plan.speed, color=color, ls=ls, lw=1.6,
                gid=gid, label=f"{name}: T = {plan.duration:.4f} s")
    ax.set_xlabel(r"$\xi / L$")
    ax.set_ylabel(r"$\dot\xi$ (m/s)")
    ax.legend(fontsize=7, loc="best")
    return ax


def plot_duration_history(ax: Any, history: Sequence[Any], before: float | None) -> Any:
    """``T`` per iteration: the SOCP's on the current schedule (line) and the automaton's
    where it judged the path (markers; a filled marker = schedule changed there)."""
    it = np.array([h.iteration for h in history], float)
    socp = np.array([np.nan if h.socp_duration is None else h.socp_duration for h in history])
    ax.plot(it, socp, marker=".", color="#3182bd", lw=1.2, gid="history_socp",
            label="SOCP on the current schedule")
    judged = [h for h in history if h.automaton_duration is not None]
    if judged:
        ax.plot([h.iteration for h in judged], [h.automaton_duration for h in judged],
                ls="none", marker="s", ms=5, mfc="white", mec="black", gid="history_automaton",
                label="automaton (judged here)")
        changed = [h for h in judged if h.schedule_changed]
        if changed:
            ax.plot([h.iteration for h in changed], [h.automaton_duration for h in changed],
                    ls="none", marker="s", ms=5, color="black", label="schedule changed")
    if before is not None:
        ax.axhline(before, color="0.45", ls="--", lw=0.8, label="automaton, original path")
    ax.set_xlabel("iteration")
    ax.set_ylabel("T (s)")
    ax.legend(fontsize=7, loc="best")
    return ax
