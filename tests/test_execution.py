"""Isolated execution of the harness' runs (comparisons/execution.py), locally and on a
Dask LocalCluster: a crashing or hanging run becomes a row with the right status and
reason and the sweep goes on; a sweep gives the same rows on both executors.

The faults are the package's test-only methods ``fault:KIND`` (comparisons/faults.py),
which any worker process resolves from the installed package. One LocalCluster of two
one-thread workers serves the whole module (starting one takes a few seconds).
"""

from __future__ import annotations

import csv
import os
import signal
import threading
import time
import tomllib

import psutil
import pytest

from comparisons import execution, harness
from comparisons.harness import RunSpec
from formulations.scenario_io import load_scenario

# Wall-clock limit of the fault sweeps: an automaton run on the double integrator
# takes ~0.8 s (0.01 s to plan, the rest its Plan.check(), one LP per interval), and
# the first one in a fresh worker (after every crash) also imports the automaton and
# HiGHS inside the limit: ~1.5 s on an idle machine, about three times that on a
# loaded one. The grace (kill at limit + grace) only has to exceed the time to
# pickle a result back.
LIMIT, GRACE = 10.0, 1.0
# "slow" (a sleep the in-process alarm interrupts) exercises the same code on every
# executor; it runs in the local one-worker test only, to keep the module fast.
FAULTS = ("abort", "segfault", "kill", "hang", "raise")


def _fault_tasks(faults: tuple[str, ...] = FAULTS) -> list[tuple[str, RunSpec]]:
    """A good run, then each fault followed by a good run (which must still succeed)."""
    tasks = [("double_integrator", RunSpec("automaton", backend="faces"))]
    for kind in faults:
        tasks += [("double_integrator", RunSpec(f"fault:{kind}")),
                  ("double_integrator", RunSpec("automaton", backend="faces"))]
    return tasks


def _check_fault_rows(results: list[harness.RunResult],
                      faults: tuple[str, ...] = FAULTS) -> None:
    tasks = _fault_tasks(faults)
    assert [(r.scenario, r.spec) for r in results] == tasks  # every row, in task order
    good = [r for r in results if r.spec.method == "automaton"]
    # T = 2 sqrt(L / a) = sqrt(2) s; the automaton is exact up to its root finding (1e-6)
    assert len(good) == 1 + len(faults)
    for r in good:
        assert r.status == "success", r.notes
        assert r.duration == pytest.approx(2**0.5, rel=1e-6)
    by_kind = {r.spec.method.removeprefix("fault:"): r for r in results
               if r.spec.method.startswith("fault:")}
    for kind, sig in (("abort", "SIGABRT"), ("segfault", "SIGSEGV"), ("kill", "SIGKILL")):
        r = by_kind[kind]
        assert r.status == "solver_error", kind
        assert r.notes.startswith(f"worker died: killed by {sig}"), r.notes
    hang = by_kind["hang"]
    assert hang.status == "time_limit"
    assert hang.notes.startswith("killed by the harness"), hang.notes
    assert hang.wall_time >= LIMIT + GRACE  # not killed before its limit + grace
    if "slow" in by_kind:  # reached by the in-process alarm: no kill needed
        slow = by_kind["slow"]
        assert slow.status == "time_limit"
        assert slow.notes.startswith("stopped by the harness' wall-clock limit"), slow.notes
    assert by_kind["raise"].status == "solver_error"
    assert "deliberately broken" in by_kind["raise"].notes


def _run_workers(pid: int) -> list[psutil.Process]:
    """Isolation workers that are direct children of process ``pid``."""
    out = []
    for p in psutil.Process(pid).children():
        try:
            if "child_main" in " ".join(p.cmdline()):
                out.append(p)
        except psutil.NoSuchProcess:
            pass
    return out


@pytest.fixture(scope="module")
def client():
    with execution.dask_client(True, jobs=2) as c:
        yield c


@pytest.mark.parametrize("jobs", [1, 2])
def test_local_workers_survive_crashes_and_hangs(jobs):
    faults = FAULTS + ("slow",) if jobs == 1 else FAULTS
    results = harness.run_all(_fault_tasks(faults), jobs=jobs, progress=False, timeout=LIMIT,
                              kill_grace=GRACE)
    _check_fault_rows(results, faults)
    assert _run_workers(os.getpid()) == []  # every worker ended, none orphaned


def test_dask_workers_survive_crashes_and_hangs(client):
    # the LocalCluster neither retries a run whose worker died nor queues two on one
    assert client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.allowed_failures) == 0
    results = harness.run_all(_fault_tasks(), progress=False, timeout=LIMIT,
                              kill_grace=GRACE, dask=client)
    _check_fault_rows(results)


def test_a_dask_worker_killed_mid_run_is_a_row(client):
    """A Dask worker that dies under a run (as when its nanny kills it) gives that run a
    solver_error row naming KilledWorker; the rest of the sweep completes, and the run's
    isolation worker dies with its owner instead of hanging on."""
    client.wait_for_workers(2, timeout=60)
    tasks = [("double_integrator", RunSpec("fault:hang"))]
    tasks += [("lipm", RunSpec("automaton", backend="faces"))] * 6  # > 2 x threads: queued
    out: dict[str, list] = {}
    sweep = threading.Thread(target=lambda: out.update(results=harness.run_all(
        tasks, progress=False, timeout=120.0, dask=client)))
    sweep.start()
    deadline = time.monotonic() + 60.0
    address, runners = None, []
    while time.monotonic() < deadline and not runners:
        for addr, keys in client.processing().items():
            if any(str(k).startswith("mctopp-run-0-") for k in keys):
                address = addr
        if address:
            pid = client.run(os.getpid, workers=[address])[address]
            runners = _run_workers(pid)
        time.sleep(0.1)
    assert runners, "the hanging run never started"
    os.kill(pid, signal.SIGKILL)
    sweep.join(timeout=120.0)
    assert not sweep.is_alive()
    results = out["results"]
    assert results[0].status == "solver_error"
    assert results[0].notes.startswith("worker died: the Dask worker running it died")
    assert "KilledWorker" in results[0].notes
    assert all(r.status == "success" for r in results[1:])
    _, alive = psutil.wait_procs(runners, timeout=10.0)
    assert not alive, "the hanging run outlived its Dask worker"
    client.wait_for_workers(2, timeout=60)  # the nanny restarted it: the cluster is whole


def _strip_timing_csv(path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    for row in rows:
        for col in ("build_time", "solve_time", "wall_time"):
            row.pop(col)
    return rows


def _strip_timing_md(text: str) -> list[str]:
    """Report lines without the header facts that differ by run (date, command with its
    wall time) and without the table columns of compute times."""
    timing = {"build (s)", "solve (s)", "compute time (s)"}
    lines, drop = [], set()
    for line in text.splitlines():
        if line.startswith(("- date:", "- command:")):
            continue
        if line.startswith("|"):
            cells = line.strip("|").split("|")
            if not set(cells) <= set(" -:"):  # not the separator row
                names = [c.strip() for c in cells]
                if timing & set(names):
                    drop = {i for i, n in enumerate(names) if n in timing}
            line = "|".join(c for i, c in enumerate(cells) if i not in drop)
        else:
            drop = set()
        lines.append(line)
    return lines


def test_local_and_dask_sweeps_give_identical_rows(client, tmp_path):
    # a scenario file too: the workers must get its contents, not its path
    scenario_file = tmp_path / "lipm_file.toml"
    scenario_file.write_text(_builtin_text("lipm").replace('name = "lipm"', 'name = "lipm_file"'))
    sources = ["double_integrator", str(scenario_file)]
    settings = harness.random_settings([10, 20])
    versions = harness.harness_versions()
    reports = {}
    for mode, kw in (("local", {"jobs": 2}), ("dask", {"dask": client})):
        results, checks, elapsed = harness.compare(sources, settings, progress=False, **kw)
        assert {r.scenario for r in results} == {"double_integrator", "lipm_file"}
        out = tmp_path / mode
        out.mkdir()
        harness.write_csv(out / "c.csv", results, versions)
        harness.write_markdown(out / "c.md", results, checks, settings, versions, elapsed,
                               "mctopp compare", 2)
        reports[mode] = (_strip_timing_csv(out / "c.csv"),
                         _strip_timing_md((out / "c.md").read_text()))
    csv_local, md_local = reports["local"]
    csv_dask, md_dask = reports["dask"]
    assert len(csv_local) >= 10 and all(r["status"] for r in csv_local)
    assert csv_dask == csv_local  # same deterministic solvers on the same data: same digits
    assert md_dask == md_local


def _builtin_text(name: str) -> str:
    from importlib import resources

    return (resources.files("formulations") / "scenarios" / f"{name}.toml").read_text()


def test_portable_source_sends_contents_not_paths(tmp_path):
    path = tmp_path / "my_lipm.toml"
    text = _builtin_text("lipm").replace('name = "lipm"\n', "")
    path.write_text(text)
    portable = execution.portable_source(str(path))
    assert portable == {**tomllib.loads(text), "name": "my_lipm"}  # the file stem, as loading
    assert execution.portable_source("lipm") == "lipm"  # built-ins resolve on the worker
    path.unlink()  # the worker's copy needs no file
    loaded, builtin = harness._load(portable), load_scenario("lipm")
    assert loaded.name == "my_lipm" and loaded.length == builtin.length


def test_cli_compare_on_a_local_cluster(capsys, tmp_path):
    from conftest import run_cli

    code, out, err = run_cli(capsys, "compare", "--random", "1", "--grid", "10", "--out",
                             str(tmp_path), "--dask")
    assert code == 0, err
    md = (tmp_path / "comparison_random.md").read_text()
    assert "--dask" in md.split("- command:")[1].splitlines()[0]
    with open(tmp_path / "comparison_random.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and {r["scenario"] for r in rows} == {"terrain_s0_000"}  # the default corpus


def test_cli_dask_address_must_be_an_address(capsys, tmp_path):
    from conftest import run_cli

    code, _, err = run_cli(capsys, "compare", "--out", str(tmp_path), "--dask", "lipm")
    assert code == 2
    assert err.strip().count("\n") == 0 and "not a scheduler address" in err


def test_runs_submitted_to_a_scheduler_address(client):
    # what `--dask tcp://host:8786` does: a Client of its own on a running scheduler
    address = client.scheduler.address
    assert address.startswith("tcp://")
    tasks = [("double_integrator", RunSpec("automaton", backend="faces")),
             ("lipm", RunSpec("automaton", backend="faces"))]
    results = harness.run_all(tasks, progress=False, dask=address)
    assert [r.status for r in results] == ["success", "success"]
    # T = 2 sqrt(L / a) = sqrt(2) s, to the automaton's root-finding tolerance 1e-6
    assert results[0].duration == pytest.approx(2**0.5, rel=1e-6)
