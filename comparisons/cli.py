"""The ``mctopp`` command line (docs/design.md, "Command line").

Exit codes: 0 when a plan or an infeasibility verdict was produced (a solver
failure or a time limit is a plan status too); 2 on bad input (a scenario
field, an option, a schedule, an unknown or missing backend: one line on
stderr naming it, no traceback); 1 on an internal error (one line on stderr;
``--debug`` shows the traceback). ``mctopp compare`` also returns 1 when a
bound check fails. The ``--method``, ``--backend`` and ``--solver`` choices
come from the registries (:data:`comparisons.methods.METHODS`,
:data:`formulations.oracle.ORACLE_BACKENDS`,
:data:`formulations.socp.SOCP_BACKENDS`,
:data:`formulations.registry.MI_SOLVERS`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import sys
from collections.abc import Iterator, Sequence

from formulations.errors import MctoppError, SolverError

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT = 0, 1, 2


def _positive_int(text: str, what: str = "integer") -> int:
    """argparse type of ``--iterations`` (and, as :func:`_grid_count`, ``--grid``)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive {what}, got {text!r}")
    return value


def _grid_count(text: str) -> int:
    """argparse type of ``--grid``: a positive number of intervals."""
    return _positive_int(text, "number of intervals")


def _positive_float(text: str) -> float:
    """argparse type of ``--max-shift``: a positive finite distance (m)."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0.0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive distance in metres, got {text!r}")
    return value


def _choices() -> dict[str, list[str]]:
    """The registries' names (importing them imports no solver)."""
    from comparisons.methods import METHODS
    from formulations.oracle import ORACLE_BACKENDS
    from formulations.registry import MI_SOLVERS
    from formulations.socp import SOCP_BACKENDS

    return {"method": METHODS.names(), "oracle": ORACLE_BACKENDS.names(),
            "socp": SOCP_BACKENDS.names(), "solver": MI_SOLVERS.names()}


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad usage as one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"mctopp: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mctopp", description="Time-optimal multi-contact planning "
                     "along a fixed centre-of-mass path.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an internal error")
    names = _choices()
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sub.add_parser("list", help="built-in scenarios")

    check = sub.add_parser("check", help="validate a scenario")
    check.add_argument("scenario")

    poly = sub.add_parser("polygon", help="admissible (u, b) polygon of a stance at xi")
    poly.add_argument("scenario")
    poly.add_argument("--stance", required=True)
    poly.add_argument("--xi", type=float, required=True)
    poly.add_argument("--backend", default="faces", choices=names["oracle"])
    poly.add_argument("--json", action="store_true")

    stances = sub.add_parser("stances", help="contacts and stances with their windows "
                             "(per limb for a terrain scenario)")
    stances.add_argument("scenario")
    stances.add_argument("--json", action="store_true")

    export = sub.add_parser("export", help="the scenario as explicit-stance TOML on stdout")
    export.add_argument("scenario")

    plan = sub.add_parser("plan", help="plan one scenario with one method")
    plan.add_argument("scenario")
    plan.add_argument("--method", default="automaton", choices=names["method"])
    plan.add_argument("--backend", default=None, choices=names["oracle"] + names["socp"],
                      help="oracle backend (automaton: " + " | ".join(names["oracle"])
                      + ") or modelling backend (socp: " + " | ".join(names["socp"]) + ")")
    plan.add_argument("--schedule", default=None,
                      help="single:NAME | auto | auto-after | auto-before | FILE")
    plan.add_argument("--grid", type=_grid_count, default=None,
                      help="number of grid intervals")
    plan.add_argument("--solver", default=None, choices=names["solver"],
                      help="MI solver: " + " | ".join(names["solver"]))
    plan.add_argument("--switch-cost", type=float, default=0.0, help="seconds per stance switch")
    plan.add_argument("--min-dwell", type=float, default=0.0, help="minimum stance length (m)")
    plan.add_argument("--time-limit", type=float, default=None, help="solver time limit (s)")
    plan.add_argument("--json", action="store_true")

    compare = sub.add_parser("compare", help="run the comparison harness")
    compare.add_argument("scenarios", nargs="*")
    compare.add_argument("--grid", type=_grid_count, nargs="+", default=None)
    compare.add_argument("--quick", action="store_true")
    compare.add_argument("--jobs", type=int, default=1,
                         help="worker processes (Dask: LocalCluster workers)")
    compare.add_argument("--dask", nargs="?", const=True, default=None, metavar="ADDRESS",
                         help="run on Dask: a LocalCluster of --jobs workers, or the "
                              "scheduler at ADDRESS (tcp://host:8786)")
    compare.add_argument("--random", type=int, default=0, help="number of random scenarios")
    compare.add_argument("--seed", type=int, default=0)
    compare.add_argument("--corpus", choices=("terrain", "gait"), default="terrain",
                         help="random scenario generator (comparisons/random_terrain.py)")
    compare.add_argument("--out", default="results")

    fuzz = sub.add_parser("fuzz", help="the automaton against every method on random scenarios")
    fuzz.add_argument("--n", type=int, default=100, help="number of random scenarios")
    fuzz.add_argument("--seed", type=int, default=0)
    fuzz.add_argument("--start", type=int, default=0, help="index of the first scenario")
    fuzz.add_argument("--corpus", choices=("terrain", "gait"), default="terrain",
                      help="random scenario generator: terrain (derived stances, default) "
                           "or gait (hand-placed, the corpus of earlier results)")
    fuzz.add_argument("--jobs", type=int, default=1,
                      help="worker processes (Dask: LocalCluster workers)")
    fuzz.add_argument("--dask", nargs="?", const=True, default=None, metavar="ADDRESS",
                      help="run on Dask: a LocalCluster of --jobs workers, or the "
                           "scheduler at ADDRESS (tcp://host:8786)")
    fuzz.add_argument("--grid", type=_grid_count, nargs="+", default=None,
                      help="relaxation and HiGHS MI grids (default 25 50 100)")
    fuzz.add_argument("--lp-cold-fraction", type=float, default=None,
                      help="seeded share of scenarios that also run lp-cold (default 0.2)")
    fuzz.add_argument("--timeout", type=float, default=None, help="wall-clock limit per run (s)")
    fuzz.add_argument("--diagnose", action="store_true",
                      help="refine every failed automaton-vs-discretisation check (finer MI grids, "
                           "finer automaton steps) and add 'which side is wrong' to fuzz.md")
    fuzz.add_argument("--out", default="results")
    fuzz.add_argument("--failures", default=None,
                      help="also write failing scenarios as TOML and INDEX.txt to this directory")

    opt = sub.add_parser("optimize", help="move the path's control points to reduce the "
                         "minimum time (writes the optimised scenario as TOML)")
    opt.add_argument("scenario")
    opt.add_argument("--iterations", type=_positive_int, default=20,
                     help="gradient iterations (default 20)")
    opt.add_argument("--max-shift", type=_positive_float, default=0.05,
                     help="how far each control point may move, m (default 0.05)")
    opt.add_argument("--fix-ends", action="store_true", help="keep the first and last point")
    opt.add_argument("--grid", type=_grid_count, default=200,
                     help="SOCP intervals of the gradient (default 200)")
    opt.add_argument("--out", default=None,
                     help="write the optimised scenario here (default: stdout)")
    opt.add_argument("--json", action="store_true",
                     help="the report as one JSON object on stdout (with the TOML under "
                     "'toml' unless --out is given) instead of text on stderr")

    figures = sub.add_parser("figures", help="regenerate the figures")
    figures.add_argument("--scenario", default=None)
    figures.add_argument("--out", default="results/figures")
    return parser


@contextlib.contextmanager
def _solver_output_to_stderr() -> Iterator[None]:
    """Send everything written to file descriptor 1 to stderr meanwhile.

    Native solvers print banners and logs straight to the process's stdout
    (HiGHS' copyright line on its first model, IPOPT's and Bonmin's headers),
    below Python's ``sys.stdout``. stdout carries only the command's result,
    so ``mctopp plan --json | jq`` always reads one JSON object.
    """
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def _cmd_list(args: argparse.Namespace) -> int:
    from formulations import builtin_names, load_scenario

    for name in builtin_names():
        sc = load_scenario(name)
        first = sc.description.split(".")[0].strip() if sc.description else ""
        print(f"{name:<28} {sc.dim}-D  {len(sc.stances)} stances  L = {sc.length:.3f} m  {first}")
    return EXIT_OK


def _cmd_check(args: argparse.Namespace) -> int:
    from formulations import load_scenario

    load_scenario(args.scenario)
    print("ok")
    return EXIT_OK


def _cmd_polygon(args: argparse.Namespace) -> int:
    from formulations import OptionError, load_scenario
    from formulations.oracle import make_stance_oracle

    sc = load_scenario(args.scenario)
    stance = sc.stance(args.stance)
    if not 0.0 <= args.xi <= sc.length:
        raise OptionError("--xi", f"{args.xi} lies outside the path [0, {sc.length:.6g}]")
    with _solver_output_to_stderr():
        vertices = make_stance_oracle(sc, stance, args.backend).polygon(args.xi)
    if args.json:
        print(json.dumps({"vertices": vertices.tolist()}))
    else:
        print(f"{sc.name} / {stance.name} at xi = {args.xi:g} m ({args.backend}):")
        if not len(vertices):
            print("  empty: no admissible (u, b)")
        for u, b in vertices:
            print(f"  u = {u: .6f} m/s^2   b = {b: .6f} m^2/s^2")
    return EXIT_OK


def _cmd_plan(args: argparse.Namespace) -> int:
    from comparisons.methods import run_method
    from formulations import load_scenario

    sc = load_scenario(args.scenario)
    with _solver_output_to_stderr():
        plan = run_method(sc, args.method, backend=args.backend, schedule=args.schedule,
                          grid=args.grid, solver=args.solver, switch_cost=args.switch_cost,
                          min_dwell=args.min_dwell, time_limit=args.time_limit)
    if args.json:
        with _solver_output_to_stderr():
            out = plan.to_dict(check=True)
        if sc.terrain is not None:
            from formulations.timeline import timeline_or_none

            out["timeline"] = timeline_or_none(plan)
        print(json.dumps(out))
    else:
        print(plan.summary())
    return EXIT_OK


def _cmd_stances(args: argparse.Namespace) -> int:
    from formulations import load_scenario
    from formulations.terrain import stance_report, stance_report_text

    report = stance_report(load_scenario(args.scenario))
    print(json.dumps(report) if args.json else stance_report_text(report))
    return EXIT_OK


def _cmd_export(args: argparse.Namespace) -> int:
    from formulations import load_scenario, scenario_to_toml

    print(scenario_to_toml(load_scenario(args.scenario)), end="")
    return EXIT_OK


def _cmd_compare(args: argparse.Namespace) -> int:
    from comparisons.harness import main as harness_main

    return harness_main(args)


def _cmd_fuzz(args: argparse.Namespace) -> int:
    from comparisons.fuzz import main as fuzz_main

    return fuzz_main(args)


def _cmd_optimize(args: argparse.Namespace) -> int:
    from comparisons.optimize import optimize_path
    from formulations import load_scenario

    sc = load_scenario(args.scenario)
    with _solver_output_to_stderr():
        result = optimize_path(sc, iterations=args.iterations, max_shift=args.max_shift,
                               fix_ends=args.fix_ends, grid=args.grid)
        report = result.report()
    text = result.to_toml()
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(text)
    if args.json:
        print(json.dumps({**report, **({} if args.out else {"toml": text})}))
        return EXIT_OK
    if not args.out:
        print(text, end="")
    before, after = report["duration_before"], report["duration_after"]
    fmt = (lambda v: "none" if v is None else f"{v:.6f} s")  # noqa: E731
    print(f"{sc.name}: automaton T {fmt(before)} -> {fmt(after)} "
          f"({report['status_after']}, check {'ok' if report['check_after'] else 'failed'}); "
          f"{report['iterations']} iterations, {report['accepted_steps']} steps accepted, "
          f"{report['schedule_changes']} schedule changes, largest point shift "
          f"{report['max_point_shift']:.4g} m; stop: {report['stop_reason']}", file=sys.stderr)
    return EXIT_OK


def _cmd_figures(args: argparse.Namespace) -> int:
    from comparisons.figures import main as figures_main

    return figures_main(args)


_COMMANDS = {
    "list": _cmd_list, "check": _cmd_check, "polygon": _cmd_polygon, "plan": _cmd_plan,
    "stances": _cmd_stances, "export": _cmd_export,
    "compare": _cmd_compare, "fuzz": _cmd_fuzz, "optimize": _cmd_optimize,
    "figures": _cmd_figures,
}


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # bad usage (one line, already printed) or --help
        return int(exc.code or 0)
    if args.verbose:
        logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    try:
        return _COMMANDS[args.command](args)
    except SolverError as exc:  # outside a planning run (where it is a status): not input
        return _internal(args, exc, "solver failure")
    except MctoppError as exc:  # every other deliberate error is about the input
        print(f"mctopp: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return EXIT_INTERNAL
    except Exception as exc:  # noqa: BLE001 - one line, not a traceback (unless --debug)
        return _internal(args, exc, "internal error")


def _internal(args: argparse.Namespace, exc: Exception, kind: str) -> int:
    """Exit 1 with one line on stderr; ``--debug`` re-raises for the traceback."""
    if args.debug:
        raise exc
    text = str(exc).splitlines()[0] if str(exc) else ""
    print(f"mctopp: {kind}: {type(exc).__name__}: {text} (--debug shows the traceback)",
          file=sys.stderr)
    return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
