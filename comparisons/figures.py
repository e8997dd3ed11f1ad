"""``mctopp figures``: regenerate the paper's figures (Thomas & Sentis, Figs. 3-10).

Written to ``--out`` (default ``results/figures``):

* ``algorithm_1_af_complex.png`` .. ``algorithm_4_end_complex.png`` -- the
  automaton's phases in the phase plane (Figs. 3-6), drawn from the
  automaton's own trace by :func:`illustration_from_plan`;
* ``phase_<scenario>.png`` -- the final plan over the MVC and each stance's
  speed limit (Figs. 9, 10);
* ``frames_gap_hop.png`` and ``gap_hop.gif`` -- the robot crossing the gap
  (Fig. 8; ``gap_hop.mp4`` too when ffmpeg is on the PATH);
* ``speed_profiles.png``, ``gap_vs_grid.png``, ``work_precision.png`` --
  every method against the automaton;
* ``scene3d_<scenario>.png`` -- a 3-D scenario rendered in 3-D;
* ``terrain_<scenario>.png`` -- a terrain scenario as in Fig. 2 a-f: terrain,
  path, swept body disc, limb workspaces, candidate contacts, each limb's
  contact windows and the derived stances' validity;
* ``timeline_<scenario>.png`` -- the per-limb Gantt chart of the automaton's
  plan on a terrain scenario (Fig. 2 h);
* ``optimized_<scenario>.png`` -- ``mctopp optimize`` on a 2-D scenario
  (gap_hop, or ``--scenario``): original vs optimised path over the
  terrain and contacts, both automaton profiles and ``T`` per iteration.

Figures are built on ``matplotlib.figure.Figure`` with an Agg canvas (no
pyplot state, headless); nothing happens at import time.
"""

from __future__ import annotations

import argparse
import csv
import logging
import math
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from comparisons import plotting, plotting_terrain
from formulations.model import Scenario
from formulations.plan import Plan
from formulations.timelaw import traversal_time

log = logging.getLogger(__name__)

DPI = 120


def _new_figure(width: float, height: float, dpi: int = DPI, **kw: Any) -> Any:
    """A pyplot-free figure with an Agg canvas and constrained layout."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=dpi, layout="constrained", **kw)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, path: FilePath) -> FilePath:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=fig.dpi)
    log.info("wrote %s", path)
    return path


# -- phase plane (Figs. 9, 10) -------------------------------------------------
def speed_limits(scenario: Scenario, oracle: Any,
                 n: int = 800) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``xi``, ``MVC(xi)`` and per-stance ``b_max,S(xi)`` on ``n`` points (eq. (7))."""
    xi = np.linspace(0.0, scenario.length, n)
    _, b_max = oracle.stance_b_ranges(xi)
    return xi, oracle.mvc(xi), b_max


def figure_phase_plane(plan: Plan, oracle: Any = None, *, dpi: int = DPI,
                       title: str | None = None) -> Any:
    """The plan in the phase plane over the MVC and every stance's ``sqrt(b_max,S)``."""
    if oracle is None:
        from formulations.oracle import Oracle

        oracle = Oracle(plan.scenario)
    fig = _new_figure(9.0, 4.2, dpi)
    ax = fig.add_subplot()
    colors = plotting.stance_colors(plan.scenario)
    xi, mvc, b_max = speed_limits(plan.scenario, oracle)
    plotting.plot_speed_limits(ax, plan.scenario, xi, mvc, b_max, colors)
    plotting.plot_plan_phase(ax, plan, colors)
    duration = f"T = {plan.duration:.4f} s" if plan.duration is not None else plan.status.value
    ax.set_title(title or f"{plan.scenario.name}: {plan.method} plan, {duration}", fontsize=9)
    return fig


# -- algorithm illustrations (Figs. 3-6) ---------------------------------------
@dataclass
class Run:
    """One phase of the automaton in the phase plane: state, samples, stance per sample."""

    state: str
    xi: np.ndarray
    speed: np.ndarray
    stance: list[str]
    cut_at: float = math.inf     # a later DB splice discarded the part beyond this xi
    note: str = ""


@dataclass
class Illustration:
    """The runs of :func:`illustration_from_plan` in the order the automaton made them."""

    scenario: Scenario
    runs: list[Run] = field(default_factory=list)
    final_xi: np.ndarray = field(default_factory=lambda: np.zeros(0))
    final_speed: np.ndarray = field(default_factory=lambda: np.zeros(0))
    source: str = "automaton trace"


def illustration_from_plan(plan: Plan) -> Illustration:
    """The automaton's own exploration of the phase plane (paper Figs. 3-7).

    ``plan.extras["trace"]`` lists every run the automaton made, in order:
    AF and FF forward, SA searches along the MVC, DB runs backward from a
    critical point or the end. A DB run replaces the forward trajectory
    between its intersection and its start, so earlier AF/FF runs get
    ``cut_at`` there (drawn as discarded from the step that splices).
    """
    ill = Illustration(plan.scenario, source="automaton trace")
    length = plan.scenario.length
    for run in plan.extras.get("trace", []):
        # One label per sample (the trace has one per interval).
        labels = list(run.stance) + [run.stance[-1] if run.stance else ""]
        at_end = float(np.max(run.xi)) >= length * (1 - 1e-12)
        note = ""
        if run.state == "SA":
            note = "end of path" if at_end else "critical point"
        elif run.state == "DB" and at_end:
            note = "final DB from the end"
        elif run.state == "DB" and ill.runs and ill.runs[-1].state == "DB" \
                and abs(float(np.max(run.xi)) - float(np.min(ill.runs[-1].xi))) <= 1e-9 * length:
            note = ill.runs[-1].note  # the same DB episode, continued with another stance
        ill.runs.append(Run(run.state, np.asarray(run.xi), np.asarray(run.speed), labels,
                            note=note))
        if run.state == "DB":
            lo, hi = float(np.min(run.xi)), float(np.max(run.xi))
            for prev in ill.runs[:-1]:
                if prev.state in ("AF", "FF") and prev.xi[-1] > lo and prev.xi[0] < hi:
                    prev.cut_at = min(prev.cut_at, lo)
    ill.final_xi, ill.final_speed = plan.xi, plan.speed
    return ill


def _draw_step(ax: Any, ill: Illustration, upto: int, colors: dict, grid: tuple,
               step: str) -> Any:
    """Runs ``0..upto`` of the illustration with the excluded regions of ``step``."""
    xi, mvc, b_max = grid
    sc = ill.scenario
    top = sc.max_speed * 1.2
    plotting.plot_speed_limits(ax, sc, xi, mvc, b_max, colors)
    mvc_speed = np.sqrt(np.clip(mvc, 0.0, None))
    runs = ill.runs[: upto + 1]
    # Excluded regions (paper Figs. 3-6): above the first AF (unreachable),
    # above the MVC (too fast), above each DB run (forced over the MVC / cannot stop).
    first_af = next((r for r in runs if r.state == "AF"), None)
    if first_af is not None:
        plotting.shade_excluded(ax, first_af.xi, first_af.speed, top, "unreachable",
                                "unreachable: faster than from the start")
    if step != "af":
        plotting.shade_excluded(ax, xi, np.where(np.isfinite(mvc_speed), mvc_speed, 0.0), top,
                                "max_speed", "above max speed")
    for r in runs:
        if r.state == "DB":
            order = np.argsort(r.xi)
            reason = "end" if "end" in r.note else "forced"
            plotting.shade_excluded(
                ax, r.xi[order], r.speed[order], top, reason,
                "too fast to stop at the end" if reason == "end" else
                "too fast to avoid exceeding max speed")
    for r in runs:
        if r.state == "SA":
            ax.plot(r.xi, r.speed, color="0.1", lw=2.4, ls=(0, (4, 2)), label="SA search ahead")
            ax.plot(r.xi[-1], r.speed[-1], ls="none", marker="*", ms=12, mfc="gold", mec="black",
                    zorder=7, label="critical point" if "critical" in r.note else "end of path")
            continue
        # Parts discarded by a later DB splice (shown only from the step
        # that splices) are drawn thin and dotted, as in the paper's Fig. 6.
        cut = r.cut_at if step in ("sa", "end") else math.inf
        if step == "sa" and r is not runs[-1] and not any(
                q.state == "DB" and q.xi[-1] <= r.cut_at for q in runs):
            cut = math.inf
        keep = r.xi <= cut
        if keep.sum() >= 2:
            plotting.plot_trajectory(ax, r.xi[keep], r.speed[keep],
                                     [lab for lab, k in zip(r.stance, keep, strict=True) if k],
                                     colors, state=r.state, label=r.state, lw=2.6)
        if (~keep).sum() >= 1:
            tail = np.nonzero(~keep)[0]
            tail = np.concatenate([[max(tail[0] - 1, 0)], tail])
            # Above the MVC line (zorder) so a discarded FF stretch stays visible.
            ax.plot(r.xi[tail], r.speed[tail], color="#ff00ff", lw=1.8, ls=(0, (1, 1.2)),
                    label="discarded by a DB splice", zorder=5)
    if step == "end" and len(ill.final_xi):
        ax.plot(ill.final_xi, ill.final_speed, color="black", lw=0.9, label="optimal trajectory")
    handles, labels = ax.get_legend_handles_labels()
    uniq = dict(zip(labels, handles, strict=True))
    for s in sc.stances:
        from matplotlib.lines import Line2D

        uniq[f"stance {s.name}"] = Line2D([], [], color=colors[s.name], lw=2.5)
    ax.legend(uniq.values(), uniq.keys(), fontsize=6, loc="upper left",
              bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    ax.set_ylim(0.0, top)
    return ax


def _duration(ill: Illustration) -> float:
    """Traversal time of the final profile by the chord rule (s), :mod:`formulations.timelaw`."""
    return traversal_time(ill.final_xi, ill.final_speed)


ILLUSTRATION_STEPS = (
    ("af", "algorithm_1_af", "Fig. 3: AF from the start until the max-speed curve"),
    ("ff", "algorithm_2_ff", "Fig. 4: FF follows the MVC until forced off it"),
    ("sa", "algorithm_3_sa_db", "Fig. 5: SA to a critical point, DB back to the trajectory"),
    ("end", "algorithm_4_end", "Fig. 6: final DB from the end; lower boundary = optimum"),
)


def figures_algorithm(ill: Illustration, oracle: Any, *, dpi: int = DPI) -> dict[str, Any]:
    """The four algorithm figures (paper Figs. 3-6) from an :class:`Illustration`."""
    sc = ill.scenario
    colors = plotting.stance_colors(sc)
    grid = speed_limits(sc, oracle)
    states = [r.state for r in ill.runs]
    # Last run index shown in each step.
    first_ff = next((i for i, s in enumerate(states) if s == "FF"), 0)
    first_db = next((i for i, s in enumerate(states) if s == "DB"), len(states) - 1)
    cut = {"af": next((i for i, s in enumerate(states) if s == "AF"), 0),
           "ff": max(first_ff, 0) if first_ff < first_db else first_db,
           "sa": first_db if first_db < len(states) - 1 else len(states) - 1,
           "end": len(states) - 1}
    out = {}
    for step, name, title in ILLUSTRATION_STEPS:
        fig = _new_figure(9.0, 4.2, dpi)
        ax = fig.add_subplot()
        _draw_step(ax, ill, cut[step], colors, grid, step)
        ax.set_title(f"{sc.name} — {title}\n(the automaton's own runs; "
                     f"final T = {_duration(ill):.4f} s)", fontsize=9)
        out[name] = fig
    return out


# -- robot frames and animation (Fig. 8) ---------------------------------------
def _frame_data(plan: Plan, times: np.ndarray) -> tuple[dict, list[str], np.ndarray]:
    """Resampled states, stance label and CoM acceleration ``x' u + x'' b`` at ``times``."""
    states = plan.resample(np.asarray(times, float))
    _, _, k = plan.state_at_time(times)
    labels = [plan.stance[int(i)] if int(i) < len(plan.stance) else "" for i in k]
    _, d1, d2 = plan.scenario.path.evaluate(states["xi"])
    u = plan.accelerations()[k]
    speed = np.linalg.norm(states["x_dot"], axis=-1)
    accel = d1 * u[:, None] + d2 * (speed**2)[:, None]
    return states, labels, accel


def _force_scale(plan: Plan, bounds: tuple[np.ndarray, np.ndarray]) -> float:
    """m/N so that the largest contact force limit spans a third of the scene height."""
    f = max(c.max_force for c in plan.scenario.contacts) if plan.scenario.contacts else 1.0
    return float(bounds[1][1] - bounds[0][1]) / 3.0 / f


def figure_frames(plan: Plan, times: Sequence[float], *, dpi: int = DPI, cols: int = 2) -> Any:
    """Frames of the robot crossing the scene at ``times`` (paper Fig. 8)."""
    times = np.asarray(times, float)
    states, labels, accel = _frame_data(plan, times)
    lo, hi = plotting.scene_bounds(plan.scenario)
    hi = hi + np.array([0.0, 0.25])  # room for the scale legend
    rows = int(math.ceil(len(times) / cols))
    aspect = float((hi[1] - lo[1]) / (hi[0] - lo[0]))
    fig = _new_figure(4.2 * cols, 4.2 * aspect * rows + 0.5, dpi)
    scale = _force_scale(plan, (lo, hi))
    colors = plotting.stance_colors(plan.scenario)
    for i in range(len(times)):
        ax = fig.add_subplot(rows, cols, i + 1)
        plotting.plot_robot_frame(ax, plan.scenario, states, i, labels[i], colors,
                                  force_scale=scale, accel=accel[i], bounds=(lo, hi),
                                  scale_legend=(i == 0))
    terrain = "" if plan.scenario.terrain is not None else \
        "; terrain drawn only as patches at the contacts"
    fig.suptitle(f"{plan.scenario.name}: {plan.method} plan, T = {plan.duration:.3f} s"
                 f"{terrain}", fontsize=9)
    return fig


def write_animation(plan: Plan, times: Sequence[float], path: FilePath, *, dpi: int = 80,
                    fps: float = 20.0) -> list[FilePath]:
    """GIF of the motion, one frame per entry of ``times`` (PillowWriter); MP4 too with ffmpeg."""
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

    times = np.asarray(times, float)
    states, labels, accel = _frame_data(plan, times)
    lo, hi = plotting.scene_bounds(plan.scenario)
    hi = hi + np.array([0.0, 0.25])
    aspect = float((hi[1] - lo[1]) / (hi[0] - lo[0]))
    fig = _new_figure(6.0, 6.0 * aspect + 0.3, dpi)
    ax = fig.add_subplot()
    scale = _force_scale(plan, (lo, hi))
    colors = plotting.stance_colors(plan.scenario)

    def draw(i: int) -> list:
        ax.clear()
        plotting.plot_robot_frame(ax, plan.scenario, states, i, labels[i], colors,
                                  force_scale=scale, accel=accel[i], bounds=(lo, hi))
        return []

    anim = FuncAnimation(fig, draw, frames=len(times), blit=False, repeat=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    written = [path]
    anim.save(path, writer=PillowWriter(fps=fps), dpi=dpi)
    if shutil.which("ffmpeg"):
        mp4 = path.with_suffix(".mp4")
        anim.save(mp4, writer=FFMpegWriter(fps=fps), dpi=dpi)
        written.append(mp4)
    return written


# -- comparison figures --------------------------------------------------------
COMPARED = ("socp", "toppra", "mi")


def figure_speed_profiles(plans: dict[str, tuple[Plan, list[Plan]]], *, dpi: int = DPI) -> Any:
    """One panel per scenario: every method's profile under the automaton's."""
    cols = min(2, len(plans)) or 1
    rows = int(math.ceil(len(plans) / cols)) or 1
    fig = _new_figure(5.0 * cols, 4.2 * rows, dpi)
    grid = fig.add_gridspec(rows, cols)
    for i, (_, (ref, others)) in enumerate(sorted(plans.items())):
        # Each cell: the profiles (top) and their difference to the automaton (bottom).
        cell = grid[i // cols, i % cols].subgridspec(2, 1, height_ratios=(3, 1), hspace=0.0)
        ax = fig.add_subplot(cell[0])
        labels = [f"{p.method} N={p.grid}" if p.grid else p.method for p in others]
        plotting.plot_speed_profiles(ax, ref, others, labels)
        ax.set_xlabel("")
        ax.tick_params(labelbottom=False)
        plotting.plot_speed_differences(fig.add_subplot(cell[1], sharex=ax), ref, others)
    return fig


def figure_rows(draw: Callable[[Any, list], Any], rows: list[dict], title: str, *,
                dpi: int = DPI) -> Any:
    """One panel per scenario of a comparison-row plot (gap vs grid, work-precision)."""
    names = sorted({r["scenario"] for r in rows}) or ["(no rows)"]
    cols = min(2, len(names))
    nrows = int(math.ceil(len(names) / cols))
    fig = _new_figure(7.0 * cols, 3.6 * nrows, dpi)  # room for the legends on the right
    for i, name in enumerate(names):
        ax = fig.add_subplot(nrows, cols, i + 1)
        draw(ax, [r for r in rows if r["scenario"] == name])
        ax.set_title(f"{name}: {title}", fontsize=9)
    return fig


def comparison_rows(scenarios: Sequence[Scenario], grids: Sequence[int],
                    methods: Sequence[str] = COMPARED, *, mi_time_limit: float = 20.0,
                    mi_max_grid: int = 80) -> tuple[list[dict], dict]:
    """Run the methods on ``grids`` via :func:`run_method`; rows with the gap to the automaton.

    ``gap = T / T_automaton - 1`` (relative, the automaton is the continuous
    optimum); the finest successful plan per method is kept for the
    speed-profile figure. MI is run only up to ``mi_max_grid`` intervals, with
    a time limit.
    """
    from comparisons.methods import run_method

    rows: list[dict] = []
    profiles: dict[str, tuple[Plan, list[Plan]]] = {}
    for sc in scenarios:
        ref = run_method(sc, "automaton")
        if not ref.ok or not ref.duration:
            log.warning("automaton failed on %s: %s", sc.name, ref.status.value)
            continue
        best: list[Plan] = []
        for method in methods:
            last = failed = None
            for grid in grids:
                if method == "mi" and grid > mi_max_grid:
                    continue
                opts: dict[str, Any] = {"grid": grid}
                if method == "mi":
                    opts["time_limit"] = mi_time_limit
                try:
                    plan = run_method(sc, method, **opts)
                except Exception as exc:  # a failing run is a row, never an aborted figure
                    log.warning("%s on %s (N=%d) raised %s", method, sc.name, grid, exc)
                    rows.append({"scenario": sc.name, "method": method, "grid": grid,
                                 "status": "error", "gap": math.nan, "solve_time": math.nan})
                    continue
                gap = plan.duration / ref.duration - 1.0 if plan.ok and plan.duration else math.nan
                rows.append({"scenario": sc.name, "method": method, "series": method,
                             "grid": grid, "status": plan.status.value, "gap": gap,
                             "solve_time": plan.solve_time})
                if plan.ok:
                    last = plan
                else:
                    failed = plan
            # A method with no successful grid still shows in the legend, with its status.
            if last is not None or failed is not None:
                best.append(last if last is not None else failed)
        profiles[sc.name] = (ref, best)
    return rows, profiles


def read_comparison_csv(path: FilePath) -> list[dict]:
    """Rows of the harness's ``comparison.csv``: scenario, method, series, grid, gap, solve_time.

    ``gap`` is the harness's relative gap ``gap_rel = (T - T_automaton) /
    T_automaton``; ``series`` names the method with its backend and schedule
    (one line per series in the plots). Automaton rows are left out (their
    gap is zero by definition).
    """
    out = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            if r.get("method") in ("automaton", "", None):
                continue

            def num(key: str, r: dict = r) -> float:
                try:
                    return float(r.get(key) or "nan")
                except ValueError:
                    return math.nan
            series = "/".join(v for v in (r.get("method"), r.get("backend"), r.get("schedule"))
                              if v)
            if num("switch_cost") > 0:
                series += f"/λ={num('switch_cost'):g}"
            out.append({"scenario": r.get("scenario", ""), "method": r["method"],
                        "series": series, "grid": num("grid"), "gap": num("gap_rel"),
                        "solve_time": num("solve_time"), "status": r.get("status", "")})
    return out


# -- 3-D -------------------------------------------------------------------------
def figure_3d(plan: Plan, times: Sequence[float] | None = None, *, dpi: int = DPI,
              automaton_status: str | None = None) -> Any:
    """A 3-D scenario with its plan: path coloured by stance, CoM at a few times.

    Default ``times``: the middle of each stance run (the six longest).

    At each frame the CoM is drawn with lines to its contacts, their force
    arrows and the stance's support polygon; ``automaton_status`` (when the
    plan shown is not the automaton's) goes into the title.
    """
    fig = _new_figure(6.0, 5.5, dpi)
    ax = fig.add_subplot(projection="3d")
    states, idx = None, ()
    if plan.ok and plan.duration:
        if times is None:
            # One frame in the middle of each stance run (at most six), so every
            # stance used is shown once.
            runs = plotting.label_runs(list(plan.stance))
            runs = sorted(runs, key=lambda r: plan.xi[r[1]] - plan.xi[r[0]], reverse=True)[:6]
            mids = sorted(0.5 * (plan.xi[k0] + plan.xi[k1]) for k0, k1, _ in runs)
            times = plan.time_at(np.array(mids))
        t = np.asarray(times, float)
        states = plan.resample(t)
        idx = range(len(t))
    f = max(c.max_force for c in plan.scenario.contacts) if plan.scenario.contacts else 1.0
    plotting.plot_scenario_3d(ax, plan.scenario, plan, states, idx, force_scale=0.3 / f)
    title = f"{plan.scenario.name} (3-D): {plan.method}"
    if plan.grid:
        title += f" N={plan.grid}"
    title += (f", T = {plan.duration:.3f} s" if plan.duration is not None
              else f", {plan.status.value}")
    if automaton_status and plan.method != "automaton":
        title += f"\n(automaton: {automaton_status})"
    if states is not None:
        title += "\nCoM at t = " + ", ".join(f"{t:.2f}" for t in states["t"]) + " s"
    ax.set_title(title, fontsize=8)
    return fig


# -- terrain scenarios (Fig. 2) ------------------------------------------------------
def figure_terrain(sc: Scenario, *, dpi: int = DPI, workspaces: int = 3) -> Any:
    """Fig. 2 a-f of a terrain scenario: the scene with limb workspaces at
    ``workspaces`` evenly spaced ``xi``, each limb's contact windows and the stances."""
    model = sc.terrain
    n_rows = sum(len(w) for w in model.windows.values())
    fig = _new_figure(9.0, 5.0 + 0.09 * (n_rows + len(sc.stances)), dpi)
    grid = fig.add_gridspec(3, 1, height_ratios=(4.0, 0.1 * n_rows + 0.6,
                                                 0.1 * len(sc.stances) + 0.6))
    xis = np.linspace(0.0, sc.length, workspaces + 2)[1:-1]
    if sc.dim == 2:
        plotting_terrain.plot_terrain_scene(fig.add_subplot(grid[0]), sc, xis)
    else:
        plotting_terrain.plot_terrain_scene_3d(fig.add_subplot(grid[0], projection="3d"), sc, xis)
    ax_w = fig.add_subplot(grid[1])
    plotting_terrain.plot_limb_windows(ax_w, sc)
    ax_s = fig.add_subplot(grid[2], sharex=ax_w)
    plotting_terrain.plot_stance_windows(ax_s, sc)
    for x in xis:  # where the workspaces are drawn
        for ax in (ax_w, ax_s):
            ax.axvline(x, color="0.5", lw=0.6, ls=":")
    n = model.counts
    ax_s.set_title(f"stances: {n['assignments']} limb assignments -> {n['merged']} contact "
                   f"sets -> {n['stances']} after subset pruning", fontsize=8)
    fig.suptitle(f"{sc.name}: stances from terrain and limb workspaces ({n['candidates']} "
                 f"candidate contacts, {n['reachable']} reachable)", fontsize=9)
    return fig


def figure_timeline(plan: Plan, *, dpi: int = DPI) -> Any:
    """Fig. 2 h: the per-limb contact timeline of a plan on a terrain scenario."""
    from formulations.timeline import limb_timeline

    tl = limb_timeline(plan)
    fig = _new_figure(9.0, 1.2 + 0.45 * len(tl.limbs), dpi)
    ax = fig.add_subplot()
    plotting_terrain.plot_limb_timeline(ax, tl)
    swing = {limb.name: limb.swing_time for limb in plan.scenario.terrain.robot.limbs}
    rule = ", ".join(f"{k} {v:g} s" for k, v in swing.items() if v > 0)
    note = f"; {len(tl.shortfalls)} swings shorter than swing_time ({rule}) in red" \
        if rule else ""
    ax.set_title(f"{plan.scenario.name}: contacts per limb, {plan.method} plan "
                 f"(T = {tl.duration:.3f} s); hatched = swing{note}", fontsize=8)
    return fig


def figure_path_optimization(result: Any, *, dpi: int = DPI) -> Any:
    """``mctopp optimize``'s result (:class:`comparisons.optimize.OptimizeResult`, 2-D):
    the two paths over the terrain, both automaton profiles, ``T`` per iteration."""
    fig = _new_figure(9.0, 7.0, dpi)
    grid = fig.add_gridspec(2, 2, height_ratios=(1.2, 1.0))
    plotting.plot_path_comparison(fig.add_subplot(grid[0, :]), result.original, result.scenario)
    plotting.plot_profiles_before_after(fig.add_subplot(grid[1, 0]), result.plan_before,
                                        result.plan_after)
    plotting.plot_duration_history(fig.add_subplot(grid[1, 1]), result.history,
                                   result.duration_before)
    rep = result.report()
    fig.suptitle(f"{result.original.name}: path optimised ({rep['iterations']} iterations, "
                 f"max shift {rep['settings']['max_shift']:g} m, "
                 f"{rep['schedule_changes']} schedule changes)", fontsize=9)
    return fig


# Iterations of the optimisation figure (gap_hop: ~10 s).
OPTIMIZE_FIGURE_ITERATIONS = 10


def optimization_figure(sc: Scenario, out: FilePath) -> list[FilePath]:
    """Run ``mctopp optimize`` on ``sc`` (2-D) and write ``optimized_<name>.png``."""
    from comparisons.optimize import optimize_path

    if sc.dim != 2:
        return []
    result = optimize_path(sc, iterations=OPTIMIZE_FIGURE_ITERATIONS)
    return [_save(figure_path_optimization(result), out / f"optimized_{sc.name}.png")]


# -- the command ------------------------------------------------------------------
def _frame_times(plan: Plan, count: int) -> np.ndarray:
    return np.linspace(0.0, float(plan.duration or 0.0), count)


def main(args: argparse.Namespace) -> int:
    """``mctopp figures [--scenario S] [--out DIR]``: write the figures (Agg, headless).

    Without ``--scenario``: the phase plane of every built-in 2-D scenario,
    the 3-D rendering of every 3-D one, the algorithm figures on ``complex``,
    the frames and animation of ``gap_hop``, the path optimisation of
    ``gap_hop`` and the comparison figures (from
    ``<out>/../comparison.csv`` when the harness has written it, otherwise
    from runs made here). With ``--scenario S`` (a name or a TOML path): all
    per-scenario figures of ``S`` -- phase plane, algorithm phases, frames
    and animation and the path optimisation (2-D) or the 3-D rendering -- and no
    comparison figures.
    Prints the path of every file written.
    """
    import matplotlib

    matplotlib.use("Agg")
    from formulations import builtin_names, load_scenario

    out = FilePath(getattr(args, "out", None) or "results/figures")
    out.mkdir(parents=True, exist_ok=True)
    single = getattr(args, "scenario", None)
    scenarios = [load_scenario(n) for n in ([single] if single else builtin_names())]
    written: list[FilePath] = []
    for sc in scenarios:
        written += scenario_figures(sc, out, illustrate=bool(single) or sc.name == "complex",
                                    animate=bool(single) or sc.name == "gap_hop")
    written += optimization_figure(scenarios[0] if single else load_scenario("gap_hop"), out)
    if not single:
        written += comparison_figures(out, scenarios)
    for p in written:
        print(p)
    return 0


def scenario_figures(sc: Scenario, out: FilePath, *, illustrate: bool = False,
                     animate: bool = False) -> list[FilePath]:
    """The per-scenario figures of :func:`main`; returns the paths written."""
    from comparisons.methods import run_method
    from formulations.oracle import Oracle

    written: list[FilePath] = []
    plan = run_method(sc, "automaton")
    if sc.terrain is not None:
        written.append(_save(figure_terrain(sc), out / f"terrain_{sc.name}.png"))
        if plan.ok:
            written.append(_save(figure_timeline(plan), out / f"timeline_{sc.name}.png"))
    if sc.dim == 3:
        shown = plan
        if not plan.ok:
            # The 3-D rendering needs some plan: the MI formulation (coarse
            # grid) stands in, and the title says so.
            log.warning("automaton %s on %s; drawing the MI plan", plan.status.value, sc.name)
            shown = run_method(sc, "mi", grid=40, time_limit=60.0)
        written.append(_save(figure_3d(shown, automaton_status=plan.status.value),
                             out / f"scene3d_{sc.name}.png"))
        return written
    oracle = Oracle(sc)
    if plan.ok:
        written.append(_save(figure_phase_plane(plan, oracle), out / f"phase_{sc.name}.png"))
    else:
        log.warning("automaton %s on %s: no phase-plane figure", plan.status.value, sc.name)
    if illustrate and plan.ok:
        ill = illustration_from_plan(plan)
        for name, fig in figures_algorithm(ill, oracle).items():
            written.append(_save(fig, out / f"{name}_{sc.name}.png"))
    if animate and plan.ok and plan.duration and math.isfinite(plan.duration):
        frame_t = np.array([0.2, 0.4, 0.6, 0.8]) * float(plan.duration)
        written.append(_save(figure_frames(plan, frame_t), out / f"frames_{sc.name}.png"))
        written += write_animation(plan, _frame_times(plan, ANIMATION_FRAMES),
                                   out / f"{sc.name}.gif")
    return written


# Frames of the animation: 50 frames at 20 fps play a ~1 s motion in 2.5 s.
ANIMATION_FRAMES = 50


def comparison_figures(out: FilePath, scenarios: list[Scenario]) -> list[FilePath]:
    """Speed profiles, gap vs grid and work-precision over the 2-D scenarios."""
    written: list[FilePath] = []
    csv_path = out.parent / "comparison.csv"
    two_d = [sc for sc in scenarios if sc.dim == 2]
    harness_rows = read_comparison_csv(csv_path) if csv_path.exists() else []
    if any(math.isfinite(r["gap"]) for r in harness_rows):
        log.info("comparison rows from %s", csv_path)
        rows = harness_rows
        _, profiles = comparison_rows(two_d, grids=(50, 200))
    else:
        rows, profiles = comparison_rows(two_d, grids=(25, 50, 100, 200))
    written.append(_save(figure_speed_profiles(profiles), out / "speed_profiles.png"))
    written.append(_save(figure_rows(plotting.plot_gap_vs_grid, rows, "gap vs grid"),
                         out / "gap_vs_grid.png"))
    written.append(_save(figure_rows(plotting.plot_work_precision, rows, "work-precision"),
                         out / "work_precision.png"))
    return written
