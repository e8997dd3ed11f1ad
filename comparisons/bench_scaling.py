"""Scaling, 3-D and per-query measurements of the automaton (part of ``bench_automaton``).

``scaling``
    plan time (faces, ``verify=False``, process CPU, best of ``repeat``) against

    * path length: :func:`repeated_terrain` lays a terrain built-in
      (``biped_rough``: 1.6 m of rough ground) end to end ``k`` times
      (1x, 4x, 16x), path and ground repeated with the period of the path, the
      stances derived by the terrain pipeline as for the built-in (so their
      number grows with the length too). The scan and sample steps are held at
      the built-in's defaults (``L/128``, ``L/512`` of the 1x path): the
      planner's defaults scale with ``L``, which would keep the work per plan
      constant instead of per metre;
    * number of stances: :func:`many_stances` gives ``hill_single`` (one
      double-support stance over a 1.2 m hill) ``n`` stances valid along the
      whole path, stance ``i`` with its feet moved apart by ``i`` x 2 cm (each a
      genuinely different polygon, so the best-stance logic has real choices).

    The report gives ms, ms per metre and ms per stance, so linear growth shows
    as a constant column.
``3-D``
    ``tripod_3d``, ``tripod_terrain_3d``: the end-to-end plan (the faces
    oracle's qhull build included), the oracle build alone
    (``formulations.oracle.Oracle(scenario, "faces")``) and the plan with that
    prebuilt oracle passed in (``plan_automaton(..., oracle=...)``): what a
    prebuilt oracle saves.
``queries``
    per-query time of the faces and lp-warm backends, 2-D and 3-D, at two
    levels: the oracle's own stance queries (``u_range`` at ``b = MVC_S / 2``
    and ``b_range`` along each stance's window: :func:`comparisons.bench_oracle.
    time_stance`, the sweep of ``bench_oracle``, reused) and the automaton's
    slice engine (:func:`automaton.engine.make_engine`: ``b_ranges(xi)`` then
    ``u_ranges(xi, b)`` of every valid stance at distinct ``xi``, what one step of
    the automaton asks), with the ratio lp-warm / faces (issue 12's target:
    >= 100).
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable, Sequence
from importlib import resources
from typing import Any

import numpy as np

from comparisons.environment import best_cpu_time

LENGTH_BASE = "biped_rough"
STANCE_BASE = "hill_single"
QUERY_SCENARIOS = ("gap_hop", "hill_single", "tripod_3d", "tripod_terrain_3d")
THREE_D = ("tripod_3d", "tripod_terrain_3d")
QUERY_POINTS = 300  # engine queries per sweep in the scaling table


def _builtin_dict(name: str) -> dict[str, Any]:
    import tomllib

    text = (resources.files("formulations") / "scenarios" / f"{name}.toml").read_text(
        encoding="utf-8")
    return tomllib.loads(text)


def repeated_terrain(copies: int, name: str = LENGTH_BASE):
    """The 2-D terrain built-in ``name`` laid end to end ``copies`` times.

    With period ``X`` = the path's extent in ``x`` (first to last point): the path
    is its first point followed by ``copies`` shifted copies of its other points;
    each terrain polyline keeps its points left of the path's start and right of
    its end once (the latter shifted to the last copy) and repeats the points in
    between, shifted by ``k X``. ``copies = 1`` is the built-in itself. The stance
    cap is lifted (the pipeline derives more stances on a longer terrain).
    """
    from formulations.scenario_io import scenario_from_dict

    data = _builtin_dict(name)
    if copies == 1:
        return scenario_from_dict(data, name)
    pts = np.asarray(data["path"]["points"], float)
    x0, x1 = pts[0, 0], pts[-1, 0]
    period = x1 - x0
    shift = np.array([period, 0.0])
    path = [pts[0]] + [p + k * shift for k in range(copies) for p in pts[1:]]
    data = copy.deepcopy(data)
    data["name"] = f"{name}_x{copies}"
    data["path"]["points"] = [list(map(float, p)) for p in path]
    for piece in data["terrain"]:
        tp = np.asarray(piece["points"], float)
        head = tp[tp[:, 0] <= x0]
        mid = tp[(tp[:, 0] > x0) & (tp[:, 0] <= x1)]
        tail = tp[tp[:, 0] > x1]
        new = [*head, *(p + k * shift for k in range(copies) for p in mid),
               *(p + (copies - 1) * shift for p in tail)]
        piece["points"] = [list(map(float, p)) for p in new]
    data["robot"] = dict(data["robot"], max_stances=100 * copies)
    return scenario_from_dict(data, data["name"])


def many_stances(count: int, name: str = STANCE_BASE, spread: float = 0.02):
    """``name`` (one stance on two contacts) with ``count`` stances valid along the
    whole path: stance ``i`` has the two feet moved ``i * spread`` m further apart
    in ``x`` (rear foot back, front foot forward). ``count = 1`` is the built-in."""
    from formulations.scenario_io import scenario_from_dict

    data = _builtin_dict(name)
    if count == 1:
        return scenario_from_dict(data, name)
    (stance,) = data["stances"]
    rear, front = (next(c for c in data["contacts"] if c["name"] == n)
                   for n in stance["contacts"])
    contacts, stances = [], []
    for i in range(count):
        pair = []
        for c, sign in ((rear, -1.0), (front, 1.0)):
            moved = dict(c, name=f"{c['name']}_{i}")
            moved["position"] = [c["position"][0] + sign * i * spread, *c["position"][1:]]
            contacts.append(moved)
            pair.append(moved["name"])
        stances.append({k: v for k, v in stance.items() if k != "contacts"}
                       | {"name": f"{stance['name']}_{i}", "contacts": pair})
    data = dict(data, name=f"{name}_{count}_stances", contacts=contacts, stances=stances)
    return scenario_from_dict(data, data["name"])


_best_cpu = best_cpu_time


def scaling(lengths: Sequence[int] = (1, 4, 16), stances: Sequence[int] = (1, 2, 4, 8, 16),
            repeat: int = 3, log: Callable[[str], None] = print) -> list[dict]:
    """Rows ``{"scenario", "metric", "value", "size"}`` of the two scaling series."""
    from automaton import plan_automaton

    rows: list[dict] = []
    base = repeated_terrain(1)
    steps = {"scan_step": base.length / 128, "sample_step": base.length / 512}
    # Untimed warm-up: a process' first plan loads (or compiles) the compiled kernels.
    plan_automaton(base, verify=False)
    for k in lengths:
        sc = repeated_terrain(k)
        t, plan = _best_cpu(lambda sc=sc: plan_automaton(sc, verify=False, **steps), repeat)
        t_def, plan_def = _best_cpu(lambda sc=sc: plan_automaton(sc, verify=False), repeat)
        # the engine's per-xi query on the first copy's stretch (the same geometry at every
        # k): shows whether the work per xi grows with the stances elsewhere on the path
        xs = np.linspace(0.0, base.length, QUERY_POINTS + 2)[1:-1]
        per_xi = _engine_sweep(sc, "faces", xs) / len(xs)
        for metric, value in (("time_s", t), ("length_m", sc.length), ("query_s", per_xi),
                              ("stances", len(sc.stances)),
                              ("duration_s", plan.duration if plan.ok else np.nan),
                              ("ok", float(plan.ok)), ("default_steps_time_s", t_def),
                              ("default_steps_ok", float(plan_def.ok))):
            rows.append({"scenario": sc.name, "metric": f"length_{metric}", "value": value,
                         "size": k})
        log(f"scaling length x{k:<3d} {sc.length:6.2f} m {len(sc.stances):4d} stances "
            f"{t * 1e3:9.1f} ms ({plan.status.value}; default steps {t_def * 1e3:.1f} ms)")
    for n in stances:
        sc = many_stances(n)
        t, plan = _best_cpu(lambda sc=sc: plan_automaton(sc, verify=False), repeat)
        switches = sum(1 for a, b in zip(plan.stance, plan.stance[1:], strict=False) if a != b) \
            if plan.ok else 0
        for metric, value in (("time_s", t), ("length_m", sc.length), ("stances", n),
                              ("duration_s", plan.duration if plan.ok else np.nan),
                              ("ok", float(plan.ok)), ("switches", switches)):
            rows.append({"scenario": sc.name, "metric": f"stances_{metric}", "value": value,
                         "size": n})
        log(f"scaling stances {n:3d} {t * 1e3:9.1f} ms ({plan.status.value}, T = "
            f"{plan.duration})")
    return rows


def three_d(names: Sequence[str] = THREE_D, repeat: int = 3,
            log: Callable[[str], None] = print) -> list[dict]:
    """Rows of the 3-D section: end to end, oracle build, plan on a prebuilt oracle."""
    from automaton import plan_automaton
    from formulations import load_scenario
    from formulations.oracle import Oracle

    rows: list[dict] = []
    for name in names:
        sc = load_scenario(name)
        t_all, plan = _best_cpu(lambda sc=sc: plan_automaton(sc, verify=False), repeat)
        t_build, oracle = _best_cpu(lambda sc=sc: Oracle(sc, "faces"), repeat)
        t_pre, pre = _best_cpu(lambda sc=sc, o=oracle: plan_automaton(sc, verify=False,
                                                                       oracle=o), repeat)
        for metric, value in (("end_to_end_s", t_all), ("oracle_build_s", t_build),
                              ("prebuilt_oracle_s", t_pre), ("stances", len(sc.stances)),
                              ("same_duration", float(plan.duration == pre.duration))):
            rows.append({"scenario": name, "metric": metric, "value": value, "size": ""})
        log(f"3-D {name:20s} end to end {t_all * 1e3:8.1f} ms, oracle build "
            f"{t_build * 1e3:8.1f} ms, prebuilt {t_pre * 1e3:8.1f} ms")
    return rows


def _engine_sweep(sc, backend: str, xs: np.ndarray) -> float:
    """CPU seconds of ``b_ranges`` + ``u_ranges`` at every ``xs`` on a fresh engine
    (fresh: the engines cache per ``xi``), after one untimed warm-up query."""
    from automaton.engine import make_engine
    from formulations.oracle import Oracle

    engine = make_engine(Oracle(sc, backend))
    engine.b_ranges(0.0)  # untimed warm-up at the path's start (xs are interior points)
    t0 = time.process_time()
    for x in xs:
        lo, hi = engine.b_ranges(float(x))
        top = np.where(np.isfinite(hi), hi, 0.0)
        engine.u_ranges(float(x), 0.5 * float(np.max(top, initial=0.0)))
    return time.process_time() - t0


def _compiled_sweep(sc, xs: np.ndarray) -> float | None:
    """CPU seconds of the same queries inside compiled code
    (:func:`automaton.kernels.query_sweep_2d`, what the compiled scans and arcs pay per
    point), best of 5 sweeps after an untimed one; ``None`` where the scenario has no
    compiled engine (stances with more rows than it takes)."""
    from automaton import kernels
    from automaton.engine import make_engine
    from formulations.oracle import Oracle

    data = getattr(make_engine(Oracle(sc, "faces")), "kernel_data", None)
    if data is None:
        return None
    xs = np.ascontiguousarray(xs, dtype=float)
    kernels.query_sweep_2d(data, xs, 0.5)
    return _best_cpu(lambda: kernels.query_sweep_2d(data, xs, 0.5), 5)[0]


def queries(names: Sequence[str] = QUERY_SCENARIOS, n: int = 300,
            log: Callable[[str], None] = print) -> list[dict]:
    """Per-query microseconds of faces vs lp-warm: the oracle's stance queries
    (``bench_oracle``'s sweep) and the automaton's engine (module docstring)."""
    from comparisons.bench_oracle import query_counts, time_stance
    from formulations import load_scenario

    counts = query_counts(n)
    rows: list[dict] = []
    for name in names:
        sc = load_scenario(name)
        for backend in ("faces", "lp-warm"):
            for query in ("u_range", "b_range"):
                parts = [time_stance(sc, st, backend, query, counts[(backend, query)])
                         for st in sc.stances]
                us = 1e6 * sum(p["seconds"] for p in parts) / sum(p["n"] for p in parts)
                rows.append({"scenario": name, "metric": f"oracle_{query}_us", "value": us,
                             "size": backend})
            m = n if backend == "faces" else max(20, n // 5)
            xs = np.linspace(0.0, sc.length, m + 2)[1:-1]
            us = 1e6 * _engine_sweep(sc, backend, xs) / m
            rows.append({"scenario": name, "metric": "engine_query_us", "value": us,
                         "size": backend})
            compiled = _compiled_sweep(sc, xs) if backend == "faces" else None
            if compiled is not None:
                rows.append({"scenario": name, "metric": "compiled_query_us",
                             "value": 1e6 * compiled / m, "size": backend})
            log(f"queries {name:20s} {backend:8s} " + "  ".join(
                f"{r['metric']} {r['value']:.1f}" for r in rows[-3:]))
    return rows


def _get(rows: Sequence[dict], scenario: str | None, metric: str, size: Any = None):
    vals = [r["value"] for r in rows if (scenario is None or r["scenario"] == scenario)
            and r["metric"] == metric and (size is None or r["size"] == size)]
    return vals[-1] if vals else None


def markdown(scale: Sequence[dict], three: Sequence[dict], query: Sequence[dict]) -> list[str]:
    """The report's sections "Scaling", "3-D" and "Per-query time"."""
    out: list[str] = []
    if scale:
        sizes = sorted({r["size"] for r in scale if r["metric"] == "length_time_s"})
        base_t = _get(scale, None, "length_time_s", sizes[0]) if sizes else None
        out += [
            "", "## Scaling (faces backend)", "",
            f"Path length: `{LENGTH_BASE}` laid end to end k times "
            "(`comparisons.bench_scaling.repeated_terrain`: path and ground repeated with the "
            "path's period, stances derived by the terrain pipeline, so their number grows "
            "too); scan and sample steps held at the 1x path's defaults (L/128, L/512) so the "
            "resolution per metre is the same (the planner's own defaults scale with L: "
            "the column after ratio / k). Process CPU, best of the repeats, `verify=False`. "
            "Last column: the faces engine's `b_ranges` + `u_ranges` at "
            f"{QUERY_POINTS} points of the first copy's stretch (the same geometry and valid "
            "stances at every k): if it grows with k, the work per xi grows with the stances "
            "elsewhere on the path, and the plan time with the square of the length.", "",
            "| copies | length (m) | stances | status | T (s) | plan (ms) | ms per m "
            "| ratio to 1x | ratio / k | default steps (ms) | engine query on the 1x stretch "
            "(us) |",
            "|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for k in sizes:
            t = _get(scale, None, "length_time_s", k)
            length = _get(scale, None, "length_length_m", k)
            ok = _get(scale, None, "length_ok", k)
            ratio = t / base_t if base_t else float("nan")
            out.append(
                f"| {k} | {length:.2f} | {_get(scale, None, 'length_stances', k):.0f} "
                f"| {'success' if ok else 'not success'} "
                f"| {_get(scale, None, 'length_duration_s', k):.4f} | {t * 1e3:.1f} "
                f"| {t * 1e3 / length:.1f} | {ratio:.2f} | {ratio / k:.2f} "
                f"| {_get(scale, None, 'length_default_steps_time_s', k) * 1e3:.1f} "
                f"| {_get(scale, None, 'length_query_s', k) * 1e6:.1f} |")
        counts = sorted({r["size"] for r in scale if r["metric"] == "stances_time_s"})
        base_n = _get(scale, None, "stances_time_s", counts[0]) if counts else None
        out += [
            "", f"Number of stances: `{STANCE_BASE}` with n stances valid along the whole path "
            "(`comparisons.bench_scaling.many_stances`: stance i's feet 2i cm further apart, "
            "each a different polygon); default steps.", "",
            "| stances | status | T (s) | stance switches | plan (ms) | ms per stance "
            "| ratio to 1 stance |",
            "|---:|---|---:|---:|---:|---:|---:|",
        ]
        for n in counts:
            t = _get(scale, None, "stances_time_s", n)
            ok = _get(scale, None, "stances_ok", n)
            out.append(f"| {n} | {'success' if ok else 'not success'} "
                       f"| {_get(scale, None, 'stances_duration_s', n):.4f} "
                       f"| {_get(scale, None, 'stances_switches', n):.0f} | {t * 1e3:.1f} "
                       f"| {t * 1e3 / n:.2f} | {t / base_n:.2f} |")
    if three:
        out += [
            "", "## 3-D: the oracle build and what a prebuilt oracle saves (faces)", "",
            "End to end = `plan_automaton(scenario, verify=False)` (the faces oracle built "
            "inside: qhull of each stance's 6-D wrench set); oracle build = "
            "`Oracle(scenario, \"faces\")` alone; prebuilt = `plan_automaton(scenario, "
            "verify=False, oracle=oracle)`. Process CPU, best of the repeats.", "",
            "| scenario | stances | end to end (ms) | oracle build (ms) | prebuilt oracle (ms) "
            "| saved (ms) | saved share | same duration |",
            "|---|---:|---:|---:|---:|---:|---:|---|",
        ]
        for name in dict.fromkeys(r["scenario"] for r in three):
            t_all, t_build, t_pre = (_get(three, name, m) for m in (
                "end_to_end_s", "oracle_build_s", "prebuilt_oracle_s"))
            out.append(f"| {name} | {_get(three, name, 'stances'):.0f} | {t_all * 1e3:.1f} "
                       f"| {t_build * 1e3:.1f} | {t_pre * 1e3:.1f} "
                       f"| {(t_all - t_pre) * 1e3:.1f} | {(t_all - t_pre) / t_all:.0%} "
                       f"| {'yes' if _get(three, name, 'same_duration') else 'no'} |")
    if query:
        out += [
            "", "## Per-query time: faces vs lp-warm (target lp-warm / faces >= 100)", "",
            "Oracle: the stance oracle's scalar queries along each stance's window "
            "(`comparisons.bench_oracle.time_stance`; `u_range` at b = MVC_S / 2). Engine: "
            "the automaton's slice engine (`automaton.engine.make_engine`), `b_ranges(xi)` "
            "and `u_ranges(xi, b)` of every valid stance at distinct xi along the path (one "
            "automaton step's questions), fresh engine per sweep (its per-xi cache never "
            "hits), called from Python. Compiled: the same questions asked inside compiled "
            "code (`automaton.kernels.query_sweep_2d`: what the compiled engine's scans "
            "and arcs pay per point, planar and 3-D alike). Process CPU, us per query.", "",
            "| scenario | oracle u_range faces | lp-warm | lp-warm / faces | oracle b_range "
            "faces | lp-warm | lp-warm / faces | engine faces | engine lp-warm "
            "| lp-warm / faces | compiled faces | lp-warm engine / compiled |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for name in dict.fromkeys(r["scenario"] for r in query):
            cells = []
            for metric in ("oracle_u_range_us", "oracle_b_range_us", "engine_query_us"):
                f, w = _get(query, name, metric, "faces"), _get(query, name, metric, "lp-warm")
                cells += [f"{f:.1f}", f"{w:.1f}", f"{w / f:.1f}x"]
            c = _get(query, name, "compiled_query_us", "faces")
            w = _get(query, name, "engine_query_us", "lp-warm")
            cells += [f"{c:.2f}", f"{w / c:.0f}x"] if c else ["-", "-"]
            out.append(f"| {name} | " + " | ".join(cells) + " |")
    return out
