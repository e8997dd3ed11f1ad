"""How the harness executes its runs: isolated worker processes, locally or on Dask.

Isolation
---------
Every run executes in a *worker process* owned by the harness (a fresh Python
interpreter running :func:`child_main`, talking to its owner over a socket pair
with pickled messages, as :mod:`multiprocessing` does). A worker is reused run
after run, so its imports and its cache of automaton plans stay warm, until

* it **dies** (segmentation fault, ``abort()`` on heap corruption, the
  out-of-memory killer's SIGKILL, any exit): the run becomes a ``solver_error``
  row whose notes start with ``worker died:`` and name the signal or exit code
  and the worker's last line of output, and the next run gets a fresh worker;
* it gives **no answer** within the run's wall-clock limit plus
  :data:`KILL_GRACE`: its owner kills it (SIGKILL from outside, which native
  code that never returns to Python cannot ignore), the run becomes a
  ``time_limit`` row whose notes start with ``killed by the harness``, and the
  next run gets a fresh worker.

Inside the worker, :func:`comparisons.harness.execute` still arms its SIGALRM
at the limit: that stops a run in Python code cleanly (``time_limit``, worker
kept); the kill from outside is the backstop for code the signal cannot reach.
A worker also dies with its owner (``PR_SET_PDEATHSIG`` on Linux, a watchdog
thread elsewhere), so a killed harness or Dask worker leaves no hung solver.

Executors (:func:`run_tasks`)
-----------------------------
``local``   ``jobs`` threads in this process, each driving one worker process
            (``--jobs 1`` is one worker: isolated too).
``dask``    one Dask task per run on a ``distributed`` scheduler: a
            :class:`~distributed.LocalCluster` started here (``--jobs`` worker
            processes with one thread each) or a running scheduler at an address.
            The task (:func:`run_isolated`) runs the same isolated worker from inside
            the Dask worker, one per Dask worker thread, so a crash or a hang is dealt
            with on the machine where it happens and the Dask worker survives. If a
            Dask worker itself dies (its nanny kills it past its memory limit, the
            machine goes away), the scheduler reports :class:`~distributed.KilledWorker`
            for a task that was on ``allowed-failures + 1`` dead workers, and that
            becomes a ``solver_error`` row. The LocalCluster started here sets
            ``allowed-failures`` to 0 (no retry, as locally) and ``worker-saturation``
            to 1.0 (a one-thread worker holds one task at a time, so only the run it was
            executing is charged with its death; distributed queues this way once a
            sweep has more than twice as many runs as threads). A remote scheduler keeps
            its own settings (distributed's default retries a task 3 times).
``inline``  ``isolate=False``: one run after another in this process, no isolation
            (for debuggers and profilers, and tests that patch a method in-process).

Workers receive a built-in scenario's name or the scenario as a dict
(:func:`portable_source`), never a file path: a remote worker needs only the
installed package. Message passing uses POSIX facilities (socket pairs,
``pass_fds``), like the harness' SIGALRM.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import tomllib
import uuid
from collections.abc import Callable, Iterator, Sequence
from multiprocessing.connection import Connection
from pathlib import Path as FilePath
from typing import Any

from formulations.errors import MctoppError

# Seconds between a run's wall-clock limit and the kill from outside: the in-process
# alarm stops Python code at the limit and its result arrives within milliseconds,
# so the grace only has to cover pickling a result on a loaded machine.
KILL_GRACE = 5.0
# LocalCluster settings (module docstring): no retry of a run whose worker died,
# and one task at a time on a one-thread worker.
LOCAL_CLUSTER_CONFIG = {
    "distributed.scheduler.allowed-failures": 0,
    "distributed.scheduler.worker-saturation": 1.0,
}
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
_TAIL_CHARS = 160  # of a dead worker's last output line, kept in the notes

Task = tuple[str | dict, Any]  # (scenario source, comparisons.harness.RunSpec)
Done = Callable[[int, Any], None]


class ExecutorError(MctoppError):
    """The requested executor cannot be used (e.g. no scheduler at the address)."""


# -- sources ---------------------------------------------------------------------------
def portable_source(source: str | FilePath | dict) -> str | dict:
    """What a worker anywhere can load: a built-in name as is, a file as its TOML dict.

    The file's stem becomes the scenario's name when the file gives none (as
    :func:`formulations.scenario_io.load_scenario` does). The file must have been
    validated already (the harness loads every scenario before planning its runs).
    """
    from formulations.scenario_io import builtin_names

    if isinstance(source, dict) or str(source) in builtin_names():
        return source if isinstance(source, dict) else str(source)
    path = FilePath(source)
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    data.setdefault("name", path.stem)
    return data


def source_name(source: str | dict) -> str:
    """The scenario name a run of ``source`` reports (before loading it)."""
    return source if isinstance(source, str) else str(source.get("name", "random"))


# -- the worker process ----------------------------------------------------------------
def child_main(fd: int, owner: int) -> None:
    """Body of a worker process: run ``(source, spec, timeout)`` messages until told to stop.

    ``fd`` is the worker's end of the socket pair, ``owner`` the pid it must not outlive.
    """
    # Ctrl-C reaches the whole process group: the owner handles it and ends its workers
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_owner(owner)
    from automaton.compiled import warm_up
    from comparisons.runner import execute

    conn = Connection(fd)
    # the compiled kernels loaded before the first run, then ready: the owner's clock
    # for the first run starts here, not at the process start
    try:
        warm_up()
    except Exception:  # noqa: BLE001 - a broken automaton fails its own runs, as rows
        pass
    conn.send(_READY)

    while True:
        try:
            message = conn.recv()
        except EOFError:  # the owner closed its end (or died)
            return
        if message is None:
            return
        source, spec, timeout = message
        result = execute(source, spec, timeout)
        sys.stdout.flush()
        conn.send(result)


def _die_with_owner(owner: int) -> None:
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            # prctl(PR_SET_PDEATHSIG, SIGKILL): the kernel kills us when the owner's
            # thread that started us exits, even while we are stuck in native code
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))
    if os.getppid() != owner:  # the owner died before the line above
        os._exit(1)

    def watch() -> None:  # elsewhere (and as a backstop): poll for a new parent
        while os.getppid() == owner:
            time.sleep(2.0)
        os._exit(1)

    threading.Thread(target=watch, name="mctopp-owner-watch", daemon=True).start()


# A worker's first message: its start-up is done; how long that may take at most (s:
# a cold compile of the automaton's kernels is the long part).
_READY = "ready"
STARTUP_LIMIT = 900.0


class _WorkerLost(Exception):
    """The worker was gone before it received the run (not the run's fault)."""


_SIGNAL_MEANING = {
    "SIGSEGV": "segmentation fault",
    "SIGABRT": "abort, e.g. heap corruption caught by the C library",
    "SIGKILL": "killed, e.g. by the out-of-memory killer",
    "SIGBUS": "bus error",
    "SIGFPE": "arithmetic exception",
    "SIGILL": "illegal instruction",
}


class _Worker:
    """One worker process and its owner's end of the socket pair (see module docstring)."""

    def __init__(self) -> None:
        ours, theirs = socket.socketpair()
        # The worker's stdout and stderr (native solvers print banners straight to
        # them) go to a file, truncated before every run: its tail names a crash.
        self._log = tempfile.TemporaryFile()
        code = ("import sys; from comparisons.execution import child_main; "
                "child_main(int(sys.argv[1]), int(sys.argv[2]))")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        for name in _THREAD_VARIABLES:  # one run per core: no BLAS/OpenMP thread pools,
            env.setdefault(name, "1")   # as Dask's nanny sets for its workers
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-c", code, str(theirs.fileno()), str(os.getpid())],
                stdin=subprocess.DEVNULL, stdout=self._log, stderr=self._log,
                pass_fds=(theirs.fileno(),), env=env)
        finally:
            theirs.close()
        self.conn = Connection(ours.detach())
        self._ready = False  # the child says when its start-up is done (child_main)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def run(self, source: str | dict, spec: Any, timeout: float | None,
            grace: float) -> tuple[Any, bool]:
        """The run's RunResult and whether this worker can take another run.

        Raises :class:`_WorkerLost` if the worker was gone before it got the run.
        """
        from comparisons.runs import RunResult

        if not self._ready:
            # start-up (imports, the compiled kernels loaded or, on a cold cache,
            # compiled) is not part of the first run's wall-clock limit
            try:
                if not self.conn.poll(STARTUP_LIMIT) or self.conn.recv() != _READY:
                    raise _WorkerLost
            except (EOFError, OSError) as exc:
                raise _WorkerLost from exc
            self._ready = True
        start = time.perf_counter()
        self._log.seek(0)
        self._log.truncate()
        try:
            self.conn.send((source, spec, timeout))
        except OSError as exc:
            raise _WorkerLost from exc
        limit = timeout + grace if timeout else None
        if not self.conn.poll(limit):
            self.kill()
            return RunResult(
                source_name(source), spec, "time_limit", wall_time=time.perf_counter() - start,
                notes=f"killed by the harness: no result {limit:g} s after the start "
                      f"(wall-clock limit {timeout:g} s + {grace:g} s grace), e.g. stuck "
                      "in native code"), False
        try:
            return self.conn.recv(), True
        except (EOFError, OSError):
            pass
        except Exception as exc:  # noqa: BLE001 - an unreadable answer is a row too
            self.kill()
            return RunResult(source_name(source), spec, "solver_error",
                             wall_time=time.perf_counter() - start,
                             notes=f"worker answer unreadable: {type(exc).__name__}: {exc}"), \
                False
        try:
            code = self.proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:  # closed its socket but lingers: end it
            self.kill()
            code = self.proc.returncode
        return RunResult(source_name(source), spec, "solver_error",
                         wall_time=time.perf_counter() - start,
                         notes=self._death_reason(code)), False

    def _death_reason(self, code: int | None) -> str:
        if code is not None and code < 0:
            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = f"signal {-code}"
            text = f"worker died: killed by {name}"
            if name in _SIGNAL_MEANING:
                text += f" ({_SIGNAL_MEANING[name]})"
        else:
            text = f"worker died: the worker process exited with code {code}"
        self._log.seek(0)
        lines = [ln.strip() for ln in self._log.read().decode("utf-8", "replace").splitlines()
                 if ln.strip()]
        if lines:
            text += f"; its last output: {lines[-1][-_TAIL_CHARS:]}"
        return text

    def kill(self) -> None:
        if self.alive():
            self.proc.kill()
        self.proc.wait()

    def close(self) -> None:
        """Ask the worker to stop; kill it if it does not within a second."""
        with contextlib.suppress(OSError):
            self.conn.send(None)
        try:
            self.proc.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            self.kill()
        self.conn.close()
        self._log.close()


def _run_on(worker: _Worker | None, source: str | dict, spec: Any, timeout: float | None,
            grace: float) -> tuple[Any, _Worker | None]:
    """Run one task on ``worker`` (or a fresh one); returns the result and the worker
    to use next (``None`` when it died or was killed)."""
    for _ in range(2):  # a worker lost while idle is replaced once, silently
        if worker is None or not worker.alive():
            if worker is not None:
                worker.close()
            worker = _Worker()
        try:
            result, reusable = worker.run(source, spec, timeout, grace)
        except _WorkerLost:
            worker.close()
            worker = None
            continue
        if not reusable:
            worker.close()
            worker = None
        return result, worker
    from comparisons.runs import RunResult

    return RunResult(source_name(source), spec, "solver_error",
                     notes="worker died: two fresh worker processes died before the run "
                           "reached them"), None


_THREAD = threading.local()


def run_isolated(source: str | dict, spec: Any, timeout: float | None = None,
                 grace: float = KILL_GRACE) -> Any:
    """Run one task in this thread's worker process (started on first use and replaced
    after a crash or a kill); returns its RunResult, never raises for the run's sake.

    This is the Dask task: it runs inside a Dask worker, one worker process per thread.
    """
    result, _THREAD.worker = _run_on(getattr(_THREAD, "worker", None), source, spec,
                                     timeout, grace)
    return result


# -- executors -------------------------------------------------------------------------
def run_tasks(tasks: Sequence[Task], done: Done, *, jobs: int = 1,
              timeout: float | None = None, dask: Any = None, isolate: bool = True,
              grace: float = KILL_GRACE) -> None:
    """Execute every task, calling ``done(index, result)`` as each finishes (any order).

    ``dask``: ``None``/``False`` for local worker processes; ``True`` (or ``""``) to start
    a LocalCluster of ``jobs`` workers; a scheduler address (``tcp://host:8786``); or a
    :class:`distributed.Client` to submit through. ``isolate=False`` (only without
    ``dask``) runs in this process. ``timeout`` is the wall-clock limit per run (s),
    ``grace`` the time after it at which a worker that has not answered is killed.
    """
    if dask is not None and dask is not False:
        with dask_client(dask, jobs) as client:
            _run_dask(tasks, done, client, timeout, grace)
    elif not isolate:
        from comparisons.runner import execute

        for i, (source, spec) in enumerate(tasks):
            done(i, execute(source, spec, timeout))
    else:
        _run_local(tasks, done, max(1, jobs), timeout, grace)


def _run_local(tasks: Sequence[Task], done: Done, jobs: int, timeout: float | None,
               grace: float) -> None:
    """``jobs`` threads, each driving one worker process through a shared queue of runs."""
    import queue

    from automaton.compiled import warm_up

    # One process compiles the kernels on a cold cache (numba's on-disk cache), the
    # workers started after it load them (started together, each compiled its own).
    warm_up()
    todo: queue.SimpleQueue[int] = queue.SimpleQueue()
    for i in range(len(tasks)):
        todo.put(i)
    finished: queue.SimpleQueue[tuple[int, Any]] = queue.SimpleQueue()
    workers: list[_Worker | None] = [None] * jobs

    def drive(slot: int) -> None:
        while True:
            try:
                i = todo.get_nowait()
            except queue.Empty:
                return
            source, spec = tasks[i]
            try:
                result, workers[slot] = _run_on(workers[slot], source, spec, timeout, grace)
            except Exception as exc:  # noqa: BLE001 - e.g. no process could be started
                from comparisons.runs import RunResult

                result = RunResult(source_name(source), spec, "solver_error",
                                   notes=f"harness error: {type(exc).__name__}: {exc}")
            finished.put((i, result))

    threads = [threading.Thread(target=drive, args=(k,), name=f"mctopp-run-{k}", daemon=True)
               for k in range(min(jobs, len(tasks)))]
    completed = False
    try:
        for t in threads:
            t.start()
        for _ in range(len(tasks)):
            done(*finished.get())
        completed = True
    finally:
        if completed:
            for t in threads:
                t.join()
        else:  # interrupted (or ``done`` raised): take no further runs, end the running ones
            with contextlib.suppress(queue.Empty):
                while True:
                    todo.get_nowait()
            for w in workers:
                if w is not None:
                    w.kill()
        for k, w in enumerate(workers):
            if w is not None:
                w.close()
                workers[k] = None
        for t in threads:
            t.join(timeout=5.0)


@contextlib.contextmanager
def dask_client(dask: Any, jobs: int = 1) -> Iterator[Any]:
    """A :class:`distributed.Client` for ``dask`` (see :func:`run_tasks`), closed after
    use unless it was given; the LocalCluster uses :data:`LOCAL_CLUSTER_CONFIG`."""
    try:
        import dask as dask_config
        from distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise ExecutorError(f"--dask needs dask.distributed ({exc}); "
                            "pip install 'dask[distributed]'") from exc
    if isinstance(dask, Client):
        yield dask
        return
    if dask is True or dask == "":
        with dask_config.config.set(LOCAL_CLUSTER_CONFIG):
            # no dashboard; the scheduler's small HTTP server on a free local port, not
            # distributed's fixed 8787 (which another cluster may hold)
            cluster = LocalCluster(n_workers=max(1, jobs), threads_per_worker=1,
                                   processes=True, dashboard_address="127.0.0.1:0",
                                   scheduler_kwargs={"dashboard": False})
            client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
            cluster.close()
        return
    if ":" not in str(dask):
        raise ExecutorError(f"--dask {dask}: not a scheduler address (tcp://host:8786); put "
                            "--dask after the scenarios, or write --dask=ADDRESS")
    try:
        client = Client(str(dask), timeout=30)
    except (OSError, TimeoutError) as exc:
        raise ExecutorError(f"--dask {dask}: no scheduler reachable ({exc})") from exc
    try:
        yield client
    finally:
        client.close()


def _run_dask(tasks: Sequence[Task], done: Done, client: Any, timeout: float | None,
              grace: float) -> None:
    """One task per run, all in one graph (so the scheduler sees the whole group at once
    and queues it); results are taken as they complete."""
    from distributed import KilledWorker, as_completed

    from comparisons.runs import RunResult

    if not tasks:
        return
    token = uuid.uuid4().hex[:12]
    keys = [f"mctopp-run-{i}-{token}" for i in range(len(tasks))]
    n = len(tasks)
    futures = client.map(run_isolated, [s for s, _ in tasks], [sp for _, sp in tasks],
                         [timeout] * n, [grace] * n, key=keys, pure=False, retries=0)
    index = {f.key: i for i, f in enumerate(futures)}
    try:  # for the notes of a KilledWorker row
        # a lambda travels by value: the scheduler needs no mctopp installed
        allowed = client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.allowed_failures)
    except Exception:  # noqa: BLE001 - a scheduler may refuse run_on_scheduler
        allowed = None
    pending = set(index)
    try:
        for fut in as_completed(futures):
            i = index[fut.key]
            source, spec = tasks[i]
            try:
                result = fut.result()
            except KilledWorker as exc:
                times = "" if allowed is None else f" {allowed + 1} time(s)"
                result = RunResult(
                    source_name(source), spec, "solver_error",
                    notes=f"worker died: the Dask worker running it died{times} "
                          f"(KilledWorker, allowed-failures = {allowed}): "
                          f"{exc}".replace("\n", " ")[:300])
            except Exception as exc:  # noqa: BLE001 - e.g. cancelled, unpicklable
                result = RunResult(source_name(source), spec, "solver_error",
                                   notes=f"dask task failed: {type(exc).__name__}: "
                                         f"{exc}".replace("\n", " ")[:300])
            pending.discard(fut.key)
            fut.release()
            done(i, result)
    finally:
        if pending:  # interrupted: do not leave the runs on the cluster
            client.cancel([f for f in futures if f.key in pending])


__all__ = ["KILL_GRACE", "ExecutorError", "child_main", "dask_client", "portable_source",
           "run_isolated", "run_tasks", "source_name"]
