"""Compile cost and compiled-code cache reuse of the automaton (part of ``bench_automaton``).

The automaton's kernels are compiled by numba on their first call and cached on
disk (``cache=True``): next to ``automaton/kernels.py`` in ``__pycache__``, or in
``NUMBA_CACHE_DIR`` when that is set. What a user pays for that is measured here
in fresh Python processes with a controlled environment (single-threaded BLAS,
``NUMBA_CACHE_DIR`` pointing at a temporary directory owned by the benchmark):

``import``
    ``import automaton`` and ``import mctopp`` alone, each in its own fresh
    process (timed inside it with ``time.perf_counter``; the interpreter's start
    is reported separately as the wall time of ``python -c pass``). Python's own
    bytecode cache is warm in every case.
``cold`` / ``warm cache``
    the first ``plan_automaton(scenario, verify=False)`` of a fresh process whose
    ``NUMBA_CACHE_DIR`` is a new, empty directory (numba compiles every kernel
    the plan reaches), then the same in a second fresh process on the directory
    the first one filled (numba loads the compiled code); that second process
    then plans again three times: ``warm in-process`` is the median of those.
``cli``
    the installed command ``mctopp plan gap_hop`` (wall time of the whole
    process, measured by the benchmark) on a warm cache, against the same work
    in a warm process (``comparisons.methods.run_method(scenario,
    "automaton")``: the CLI's default, with ``Plan.check``): the difference is
    the overhead of answering from a fresh process (interpreter start, imports,
    loading the cached kernels, first-call costs), which issue 12 requires to be
    well under a second.

Every measurement is repeated ``runs`` times (a new empty cache directory per
cold run) and the median reported, with wall and CPU seconds (CPU of the child
processes by ``resource.getrusage``, or ``time.process_time`` inside them).

**Harness workers** (:mod:`comparisons.execution`): a worker is a fresh
``python -c`` process that inherits the owner's environment, so every worker of
one sweep resolves the same numba cache (same ``NUMBA_CACHE_DIR``, or the same
``__pycache__`` next to the installed module). :func:`worker_runs` checks that
they reuse it: two batches of automaton runs through
:func:`comparisons.execution.run_tasks` (``jobs`` workers), the first on an
empty cache directory, the second (new workers) on the directory the first
filled, with each run's ``solve_time`` and the cache's files counted between
them.
"""

from __future__ import annotations

import contextlib
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path as FilePath

# What `mctopp plan` imports before it plans (comparisons.cli itself is light).
CLI_IMPORTS = "import comparisons.cli, comparisons.methods, automaton"

# The child process of the cold / warm measurements: prints one JSON line.
_PLAN_CHILD = """
import json, sys, time
t0, c0 = time.perf_counter(), time.process_time()
import automaton
from formulations import load_scenario
t1, c1 = time.perf_counter(), time.process_time()
sc = load_scenario(sys.argv[1])
warm = int(sys.argv[2])
t2, c2 = time.perf_counter(), time.process_time()
plan = automaton.plan_automaton(sc, verify=False)
t3, c3 = time.perf_counter(), time.process_time()
again = []
for _ in range(warm):
    w0, d0 = time.perf_counter(), time.process_time()
    automaton.plan_automaton(sc, verify=False)
    again.append((time.perf_counter() - w0, time.process_time() - d0))
print(json.dumps({"import_s": t1 - t0, "import_cpu_s": c1 - c0, "first_s": t3 - t2,
                  "first_cpu_s": c3 - c2, "again": again, "status": plan.status.value,
                  "duration": plan.duration}))
"""

# The same work as `mctopp plan NAME` in a warm process (after a first call).
_CLI_WORK_CHILD = """
import json, sys, time
from comparisons.methods import run_method
from formulations import load_scenario
run_method(load_scenario(sys.argv[1]), "automaton")
again = []
for _ in range(int(sys.argv[2])):
    w0, d0 = time.perf_counter(), time.process_time()
    plan = run_method(load_scenario(sys.argv[1]), "automaton")
    plan.summary()
    again.append((time.perf_counter() - w0, time.process_time() - d0))
print(json.dumps({"again": again}))
"""

# The floor of any process on this stack: the interpreter, numpy, scipy.interpolate (the
# model's splines) and numba, and one call of a trivial function numba loads from its
# cache (numba initialises its typing and lowering registries at a process's first
# compiled call, cached or not). argv[1]: a folder holding the trivial module.
_FLOOR_MODULE = """from numba import njit


@njit(cache=True)
def one_more(x):
    return x + 1.0
"""
_FLOOR_CHILD = """
import sys
import numpy, scipy.interpolate, numba
sys.path.insert(0, sys.argv[1])
import mctopp_floor_probe
mctopp_floor_probe.one_more(1.0)
"""

_IMPORT_CHILD = """
import json, sys, time, importlib
t0, c0 = time.perf_counter(), time.process_time()
importlib.import_module(sys.argv[1])
print(json.dumps({"s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}))
"""


def import_times(statement: str, env: dict[str, str]) -> dict[str, float]:
    """Import seconds per top-level package of ``statement`` in a fresh process: the
    ``self`` times of ``python -X importtime`` summed over each package's modules (so
    the packages' shares add up to the statement's import time)."""
    done = subprocess.run([sys.executable, "-X", "importtime", "-c", statement], env=env,
                          capture_output=True, text=True, check=True)
    out: dict[str, float] = {}
    for line in done.stderr.splitlines():
        parts = line.split("|")
        if len(parts) != 3 or not parts[0].split(":")[-1].strip().isdigit():
            continue
        top = parts[2].strip().split(".")[0]
        out[top] = out.get(top, 0.0) + int(parts[0].split(":")[-1]) * 1e-6
    return out


def child_env(cache_dir: str | os.PathLike) -> dict[str, str]:
    """The environment of every measured process: this one's, single-threaded BLAS
    (as the harness' workers), unbuffered output and ``NUMBA_CACHE_DIR = cache_dir``."""
    env = dict(os.environ, PYTHONUNBUFFERED="1", NUMBA_CACHE_DIR=str(cache_dir))
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[var] = "1"
    return env


def _timed_process(argv: Sequence[str], env: dict[str, str]) -> tuple[float, float, str]:
    """Wall and CPU seconds (user + system of the child) of one process, its stdout."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(list(argv), env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(argv[:3])}... exited {done.returncode}: "
                           f"{done.stderr.strip()[-400:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, done.stdout


def _json_child(code: str, args: Sequence[str], env: dict[str, str]) -> dict:
    _, _, out = _timed_process([sys.executable, "-c", code, *args], env)
    return json.loads(out.strip().splitlines()[-1])


def cli_command() -> list[str]:
    """The installed ``mctopp`` entry point next to this interpreter (a virtual
    environment's ``bin``), else ``python -m comparisons.cli``."""
    script = FilePath(sys.executable).with_name("mctopp")
    if script.exists():
        return [str(script)]
    found = shutil.which("mctopp")
    return [found] if found else [sys.executable, "-m", "comparisons.cli"]


def cache_files(cache_dir: str | os.PathLike) -> dict[str, int]:
    """numba's cache files under ``cache_dir``: ``index`` (``*.nbi``, one per compiled
    function) and ``data`` (``*.nbc``, one per compiled signature)."""
    root = FilePath(cache_dir)
    return {"index": len(list(root.rglob("*.nbi"))), "data": len(list(root.rglob("*.nbc")))}


def default_cache_location() -> tuple[str, bool]:
    """Where numba caches the kernels without ``NUMBA_CACHE_DIR`` (the package's own
    ``__pycache__``, described relative to the package) and whether it is writable
    (numba falls back to a per-user cache directory if not)."""
    import automaton

    folder = FilePath(automaton.__file__).parent / "__pycache__"
    target = folder if folder.exists() else folder.parent
    return "automaton/__pycache__", os.access(target, os.W_OK)


@contextlib.contextmanager
def _cache_dir() -> Iterator[str]:
    folder = tempfile.mkdtemp(prefix="mctopp-numba-")
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _median(values: Sequence[float]) -> float:
    return float(statistics.median(values))


def run(scenarios: Sequence[str] = ("double_integrator", "gap_hop"), runs: int = 3,
        cli_scenario: str = "gap_hop", warm_repeats: int = 3, prime: bool = True,
        log: Callable[[str], None] = print) -> list[dict]:
    """Import, cold-cache, warm-cache and CLI times (module docstring) as long rows
    ``{"scenario", "metric", "value"}``; each value the median of ``runs``. ``prime``:
    run the command once untimed first (the CLI's own modules' first import)."""
    rows: list[dict] = []

    def add(scenario: str, metric: str, values: Sequence[float]) -> None:
        rows.append({"scenario": scenario, "metric": metric, "value": _median(values),
                     "runs": len(values)})

    with _cache_dir() as scratch:
        env = child_env(scratch)
        start = [_timed_process([sys.executable, "-c", "pass"], env)[0] for _ in range(runs)]
        add("", "python_start_s", start)
        probe = FilePath(scratch) / "floor"
        probe.mkdir()
        (probe / "mctopp_floor_probe.py").write_text(_FLOOR_MODULE)
        floor = [_timed_process([sys.executable, "-c", _FLOOR_CHILD, str(probe)], env)
                 for _ in range(runs + 1)][1:]  # the first one fills the cache
        add("", "library_floor_s", [f[0] for f in floor])
        add("", "library_floor_cpu_s", [f[1] for f in floor])
        log(f"library floor {_median([f[0] for f in floor]) * 1e3:8.1f} ms")
        for module in ("automaton", "mctopp"):
            got = [_json_child(_IMPORT_CHILD, [module], env) for _ in range(runs)]
            add("", f"import_{module}_s", [g["s"] for g in got])
            add("", f"import_{module}_cpu_s", [g["cpu_s"] for g in got])
            log(f"import {module:10s} {_median([g['s'] for g in got]) * 1e3:8.1f} ms")
        per_package: dict[str, list[float]] = {}
        for _ in range(runs):
            for name, value in import_times(CLI_IMPORTS, env).items():
                per_package.setdefault(name, []).append(value)
        for name, values in sorted(per_package.items(), key=lambda kv: -_median(kv[1])):
            if len(values) == runs and _median(values) >= 0.005:  # the ones that matter
                add(name, "import_package_s", values)
    warm_dir = None
    for name in scenarios:
        series: dict[str, list[float]] = {}
        for trial in range(runs):
            folder = tempfile.mkdtemp(prefix="mctopp-numba-")
            try:
                env = child_env(folder)
                cold = _json_child(_PLAN_CHILD, [name, "0"], env)
                files = cache_files(folder)
                warm = _json_child(_PLAN_CHILD, [name, str(warm_repeats)], env)
            finally:
                if name == cli_scenario and trial == runs - 1:
                    warm_dir = folder  # kept for the CLI runs below
                else:
                    shutil.rmtree(folder, ignore_errors=True)
            for key, value in (("cold_first_s", cold["first_s"]),
                               ("cold_first_cpu_s", cold["first_cpu_s"]),
                               ("warm_cache_first_s", warm["first_s"]),
                               ("warm_cache_first_cpu_s", warm["first_cpu_s"]),
                               ("warm_inprocess_s", _median([a[0] for a in warm["again"]])),
                               ("warm_inprocess_cpu_s",
                                _median([a[1] for a in warm["again"]])),
                               ("cache_index_files", files["index"]),
                               ("cache_data_files", files["data"])):
                series.setdefault(key, []).append(value)
            log(f"{name:20s} cold {cold['first_s'] * 1e3:8.1f} ms  warm cache "
                f"{warm['first_s'] * 1e3:8.1f} ms  in-process "
                f"{series['warm_inprocess_s'][-1] * 1e3:8.1f} ms  ({warm['status']})")
        for key, values in series.items():
            add(name, key, values)
    if warm_dir is None:  # the CLI scenario was not among the planned ones: warm its cache
        warm_dir = tempfile.mkdtemp(prefix="mctopp-numba-")
        _json_child(_PLAN_CHILD, [cli_scenario, "0"], child_env(warm_dir))
    try:
        env = child_env(warm_dir)
        command = [*cli_command(), "plan", cli_scenario]
        if prime:
            _timed_process(command, env)  # untimed: the CLI's own imports' bytecode
        timed = [_timed_process(command, env) for _ in range(runs)]
        work = [_json_child(_CLI_WORK_CHILD, [cli_scenario, str(warm_repeats)], env)
                for _ in range(runs)]
    finally:
        shutil.rmtree(warm_dir, ignore_errors=True)
    add(cli_scenario, "cli_wall_s", [t[0] for t in timed])
    add(cli_scenario, "cli_cpu_s", [t[1] for t in timed])
    in_proc = [_median([a[0] for a in w["again"]]) for w in work]
    in_proc_cpu = [_median([a[1] for a in w["again"]]) for w in work]
    add(cli_scenario, "cli_work_inprocess_s", in_proc)
    add(cli_scenario, "cli_work_inprocess_cpu_s", in_proc_cpu)
    add(cli_scenario, "cli_overhead_s", [t[0] - w for t, w in zip(timed, in_proc, strict=True)])
    add(cli_scenario, "cli_overhead_cpu_s",
        [t[1] - w for t, w in zip(timed, in_proc_cpu, strict=True)])
    rows.append({"scenario": cli_scenario, "metric": "cli_command",
                 "value": float("nan"), "runs": runs,
                 "text": " ".join(["mctopp", *command[len(cli_command()):]])})
    log(f"mctopp plan {cli_scenario}: {_median([t[0] for t in timed]) * 1e3:.0f} ms wall, "
        f"same work in-process {_median(in_proc) * 1e3:.0f} ms")
    return rows


def worker_runs(scenarios: Sequence[str] = ("double_integrator", "gap_hop", "hill_single",
                                            "arc_single"), jobs: int = 2,
                log: Callable[[str], None] = print) -> list[dict]:
    """Automaton runs (faces) through the harness' isolated workers: one batch on an
    empty numba cache directory, one (new workers) on the directory it filled.

    Rows ``{"scenario", "metric", "value"}``: ``worker_cold_solve_s`` /
    ``worker_warm_solve_s`` (the run's ``solve_time``, compile or cache load
    included when it is its worker's first automaton run), ``first_in_worker``
    (the run was among the first ``jobs`` handed out: its worker's first),
    ``inprocess_solve_s`` (the same run in this process, warm), and the cache's
    file counts after each batch.
    """
    from comparisons.execution import run_tasks
    from comparisons.runner import execute
    from comparisons.runs import RunSpec

    tasks = [(name, RunSpec("automaton", "faces")) for name in scenarios]
    rows: list[dict] = []
    saved = os.environ.get("NUMBA_CACHE_DIR")
    with _cache_dir() as folder:
        os.environ["NUMBA_CACHE_DIR"] = folder  # inherited by the workers
        try:
            for batch in ("cold", "warm"):
                results: dict[int, object] = {}
                run_tasks(tasks, results.__setitem__, jobs=jobs)
                files = cache_files(folder)
                for i, (name, _) in enumerate(tasks):
                    r = results[i]
                    rows.append({"scenario": name, "metric": f"worker_{batch}_solve_s",
                                 "value": float(r.solve_time), "runs": 1,
                                 "text": r.status})
                    log(f"worker ({batch} cache) {name:20s} {r.solve_time * 1e3:8.1f} ms "
                        f"({r.status})")
                rows += [{"scenario": "", "metric": f"cache_{k}_files_after_{batch}",
                          "value": float(v), "runs": 1} for k, v in files.items()]
        finally:
            if saved is None:
                os.environ.pop("NUMBA_CACHE_DIR", None)
            else:
                os.environ["NUMBA_CACHE_DIR"] = saved
    for i, (name, spec) in enumerate(tasks):
        execute(name, spec)  # warm-up of this process
        rows.append({"scenario": name, "metric": "inprocess_solve_s",
                     "value": float(execute(name, spec).solve_time), "runs": 1})
        rows.append({"scenario": name, "metric": "first_in_worker", "value": float(i < jobs),
                     "runs": 1})
    where, writable = default_cache_location()
    rows.append({"scenario": "", "metric": "default_cache_writable", "value": float(writable),
                 "runs": 1, "text": where})
    return rows


def _get(rows: Sequence[dict], scenario: str, metric: str) -> float | None:
    vals = [r["value"] for r in rows if r["scenario"] == scenario and r["metric"] == metric]
    return vals[-1] if vals else None


def markdown(rows: Sequence[dict], workers: Sequence[dict], runs: int) -> list[str]:
    """The report's sections "Compile cost" and "Compiled-code cache in worker processes"."""

    def ms(value: float | None) -> str:
        return "" if value is None else f"{value * 1e3:.1f}"

    scenarios = [s for s in dict.fromkeys(r["scenario"] for r in rows
                                          if r["metric"] == "cold_first_s")]
    cli = next((r for r in rows if r["metric"] == "cli_command"), None)
    out = [
        "", "## Compile cost (fresh processes)", "",
        f"Median of {runs} runs each, wall (CPU) ms. Every process runs with single-threaded "
        "BLAS and `NUMBA_CACHE_DIR` set to a temporary directory of the benchmark: "
        "*cold* = a fresh process on a new, empty cache directory (numba compiles every "
        "kernel the plan reaches), *warm cache* = a second fresh process on the directory "
        "the first one filled, *warm in-process* = the median of three more plans in that "
        "second process. Plans are `plan_automaton(scenario, verify=False)` (faces). "
        "Python's bytecode cache is warm throughout.", "",
        f"- interpreter start (`python -c pass`, wall): {ms(_get(rows, '', 'python_start_s'))} ms",
        f"- `import automaton`: {ms(_get(rows, '', 'import_automaton_s'))} "
        f"({ms(_get(rows, '', 'import_automaton_cpu_s'))}) ms; `import mctopp`: "
        f"{ms(_get(rows, '', 'import_mctopp_s'))} ({ms(_get(rows, '', 'import_mctopp_cpu_s'))}) "
        "ms (each in its own fresh process, timed inside it)",
        "- import time by package on the command line's path (`python -X importtime -c "
        f"\"{CLI_IMPORTS}\"`, the modules' own times summed per top-level package, "
        "packages of 5 ms or more, ms): "
        + ", ".join(f"{r['scenario']} {r['value'] * 1e3:.0f}" for r in rows
                    if r["metric"] == "import_package_s"),
        "",
        "| scenario | cold first plan | warm-cache first plan | warm in-process plan "
        "| cold - warm in-process (compile) | warm cache - warm in-process (cache load, "
        "first calls) | cache files (index / data) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for sc in scenarios:
        cold, warm, hot = (_get(rows, sc, m) for m in ("cold_first_s", "warm_cache_first_s",
                                                       "warm_inprocess_s"))
        cold_c, warm_c, hot_c = (_get(rows, sc, m) for m in (
            "cold_first_cpu_s", "warm_cache_first_cpu_s", "warm_inprocess_cpu_s"))
        out.append(
            f"| {sc} | {ms(cold)} ({ms(cold_c)}) | {ms(warm)} ({ms(warm_c)}) | {ms(hot)} "
            f"({ms(hot_c)}) | {ms(cold - hot)} | {ms(warm - hot)} "
            f"| {_get(rows, sc, 'cache_index_files'):.0f} / "
            f"{_get(rows, sc, 'cache_data_files'):.0f} |")
    if cli is not None:
        sc = cli["scenario"]
        out += [
            "", f"Command line, warm cache: `{cli['text']}` (the installed entry point; the "
            "whole process, wall time measured by the benchmark, CPU = the child's user + "
            "system time) against the same work in a warm process "
            "(`run_method(load_scenario(...), \"automaton\")`, i.e. `plan_automaton` with "
            "its default `Plan.check`, and the summary text):", "",
            "| command | wall (ms) | CPU (ms) | same work in-process, wall (ms) | CPU (ms) "
            "| overhead, wall (ms) | overhead, CPU (ms) | target |",
            "|---|---:|---:|---:|---:|---:|---:|---|",
            f"| `{cli['text']}` | {ms(_get(rows, sc, 'cli_wall_s'))} "
            f"| {ms(_get(rows, sc, 'cli_cpu_s'))} | {ms(_get(rows, sc, 'cli_work_inprocess_s'))} "
            f"| {ms(_get(rows, sc, 'cli_work_inprocess_cpu_s'))} "
            f"| {ms(_get(rows, sc, 'cli_overhead_s'))} "
            f"| {ms(_get(rows, sc, 'cli_overhead_cpu_s'))} | well under 1000 ms |",
        ]
        load = _get(rows, sc, "warm_cache_first_cpu_s")
        if load is not None:
            load -= _get(rows, sc, "warm_inprocess_cpu_s")
            start, imp = _get(rows, "", "python_start_s"), _get(rows, "", "import_automaton_cpu_s")
            rest = _get(rows, sc, "cli_overhead_cpu_s") - start - imp - load
            out += ["", f"Of the CPU overhead: interpreter start {ms(start)} ms (wall), "
                    f"`import automaton` {ms(imp)} ms, loading the cached kernels and other "
                    f"first-call costs of the plan {ms(load)} ms (warm cache - warm in-process "
                    f"above), the rest {ms(rest)} ms (the command's other imports, e.g. "
                    "`comparisons.methods` and the LP solver of `Plan.check`, and its first "
                    "check)."]
        floor = _get(rows, "", "library_floor_s")
        if floor is not None:
            out += ["", f"The libraries' own floor on this machine: {ms(floor)} "
                    f"({ms(_get(rows, '', 'library_floor_cpu_s'))}) ms, a fresh process that "
                    "imports numpy, `scipy.interpolate` (the model's splines) and numba and "
                    "calls one trivial function numba loads from its cache (numba sets up its "
                    "typing and lowering registries at a process's first compiled call, "
                    "cached or not). The command's overhead above that floor: "
                    f"{ms(_get(rows, sc, 'cli_overhead_s') - floor)} ms wall."]
    if workers:
        names = list(dict.fromkeys(r["scenario"] for r in workers
                                   if r["metric"] == "worker_cold_solve_s"))
        jobs = int(sum(_get(workers, n, "first_in_worker") or 0 for n in names))
        where = next((r for r in workers if r["metric"] == "default_cache_writable"), None)
        out += [
            "", "## Compiled-code cache in worker processes", "",
            f"The harness' isolated workers (`comparisons.execution.run_tasks`, {jobs} "
            "workers, `RunSpec(\"automaton\", \"faces\")`, the plan's `solve_time`): a first "
            "batch on an empty `NUMBA_CACHE_DIR`, then a second batch (new workers) on the "
            "directory the first filled; the workers inherit the owner's environment, so "
            "they share one cache. The first run of each worker (marked *) pays the "
            "compilation (cold) or the cache load (warm); the others run on code compiled "
            "in that worker.", "",
            "| scenario | cold-cache worker (ms) | warm-cache worker (ms) "
            "| warm in-process (ms) |",
            "|---|---:|---:|---:|",
        ]
        for n in names:
            star = " *" if _get(workers, n, "first_in_worker") else ""
            out.append(f"| {n}{star} | {ms(_get(workers, n, 'worker_cold_solve_s'))} "
                       f"| {ms(_get(workers, n, 'worker_warm_solve_s'))} "
                       f"| {ms(_get(workers, n, 'inprocess_solve_s'))} |")
        counts = {b: (_get(workers, "", f"cache_index_files_after_{b}"),
                      _get(workers, "", f"cache_data_files_after_{b}")) for b in ("cold", "warm")}
        same = counts["cold"] == counts["warm"]
        out += ["", "numba cache files (index *.nbi / data *.nbc) after the cold batch: "
                "{:.0f} / {:.0f}; after the warm batch: {:.0f} / {:.0f} ".format(
                    *counts["cold"], *counts["warm"])
                + ("(unchanged: the warm workers compiled nothing new)." if same else
                   "(the warm batch added files: some kernel was compiled again).")]
        if where is not None:
            out.append(f"Without `NUMBA_CACHE_DIR` the cache is `{where['text']}` next to the "
                       "installed module, " + ("writable here" if where["value"] else
                                               "not writable here (numba then uses a "
                                               "per-user cache directory)") + ".")
    return out
