"""Deliberate faults, for testing how the harness isolates runs (never part of a sweep).

A run whose method is ``"fault:KIND"`` executes one of these instead of a planner
(:func:`comparisons.methods.run_method` resolves the prefix here). They live in
the package, not under ``tests/``, because the run is resolved by name inside
the worker that executes it, and a worker (a local worker process or a Dask
worker on another machine) imports only the installed package. Each stands for
a failure seen with real solvers:

``abort``     ``os.abort()``: SIGABRT, as a C library aborts on heap corruption
              (SCIP on ``complex`` at N = 400 with switching costs).
``segfault``  a read of address 0: SIGSEGV, a native crash.
``kill``      SIGKILL to itself: what the out-of-memory killer does.
``hang``      blocks SIGALRM, then sleeps: a run stuck where no Python signal
              reaches it (native code that never returns); only a kill from
              outside ends it.
``slow``      sleeps where a signal does reach it: the harness' in-process
              alarm turns it into ``time_limit`` without losing the worker.
``raise``     raises ``RuntimeError``: an ordinary Python failure.
"""

from __future__ import annotations

import ctypes
import os
import signal
import time
from collections.abc import Callable
from typing import Any

from formulations.model import Scenario
from formulations.plan import Plan

PREFIX = "fault:"
SLEEP = 3600.0  # s: longer than any wall-clock limit a test sets


def _abort(scenario: Scenario, **_: Any) -> Plan:
    os.abort()


def _segfault(scenario: Scenario, **_: Any) -> Plan:
    ctypes.string_at(0)  # reads address 0
    raise AssertionError("unreachable: reading address 0 did not crash")


def _kill(scenario: Scenario, **_: Any) -> Plan:
    os.kill(os.getpid(), signal.SIGKILL)
    raise AssertionError("unreachable: SIGKILL did not end the process")


def _hang(scenario: Scenario, **_: Any) -> Plan:
    # a blocked SIGALRM stays pending: the harness' alarm cannot interrupt the sleep
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
    time.sleep(SLEEP)
    raise AssertionError("unreachable: the hang was not killed")


def _slow(scenario: Scenario, **_: Any) -> Plan:
    time.sleep(SLEEP)
    raise AssertionError("unreachable: the harness' alarm did not fire")


def _raise(scenario: Scenario, **_: Any) -> Plan:
    raise RuntimeError("deliberately broken (fault:raise)")


FAULTS: dict[str, Callable[..., Plan]] = {
    "abort": _abort, "segfault": _segfault, "kill": _kill, "hang": _hang, "slow": _slow,
    "raise": _raise,
}
