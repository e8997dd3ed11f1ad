"""Machine and package facts recorded in every report (reproducibility)."""

from __future__ import annotations

import platform
from collections.abc import Iterable, Mapping
from importlib import metadata


def cpu_model() -> str:
    """CPU model name (Linux ``/proc/cpuinfo``; otherwise what ``platform`` knows)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def package_versions(names: Iterable[str]) -> dict[str, str]:
    """``{"python": ..., name: version}`` for installed distributions (``"missing"`` if not)."""
    out = {"python": platform.python_version()}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


def format_versions(versions: Mapping[str, str]) -> str:
    """``"python=3.11.7 numpy=2.4.6 ..."``."""
    return " ".join(f"{name}={value}" for name, value in versions.items())


def best_cpu_time(fn, repeat: int):
    """``(seconds, result)``: the least process CPU time of ``repeat`` calls of ``fn``
    (``time.process_time``: other load on the machine does not inflate it) and the
    last call's result."""
    import time

    best, result = float("inf"), None
    for _ in range(repeat):
        t0 = time.process_time()
        result = fn()
        best = min(best, time.process_time() - t0)
    return best, result
