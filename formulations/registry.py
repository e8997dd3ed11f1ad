"""One registry shape for everything that can be chosen by name.

Planning methods (:data:`comparisons.methods.METHODS`), oracle backends
(:data:`formulations.oracle.ORACLE_BACKENDS`), SOCP backends
(:data:`formulations.socp.SOCP_BACKENDS`) and mixed-integer solvers
(:data:`MI_SOLVERS`) are each a :class:`Registry`: a dict from name to
:class:`Entry`, where an entry says what it is, whether it is available here
(its modules import and its probe, if any, says yes) and how to install it
when it is not. The command line takes its ``--method``, ``--backend`` and
``--solver`` choices from these registries, and :func:`mctopp.methods`
reports them.

Availability is computed when first asked and cached per process: building a
registry imports nothing heavy, so ``mctopp list`` does not pay for CVXPY.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from typing import Any

from .errors import SolverNotFound


@cache
def _imports(module: str) -> str | None:
    """``None`` when ``module`` imports, else the error's text."""
    try:
        importlib.import_module(module)
    except ImportError as exc:
        return str(exc)
    return None


@dataclass(frozen=True)
class Entry:
    """One choosable thing: its name, what it is, what it needs, what it runs.

    ``modules`` must import for the entry to be available; ``probe`` (optional)
    is a further check once they do (e.g. CasADi built with a given plugin).
    ``target`` is what the owner of the registry calls (a factory or a runner).
    """

    name: str
    description: str
    modules: tuple[str, ...] = ()
    hint: str = ""
    probe: Callable[[], bool] | None = None
    target: Any = field(default=None, compare=False, repr=False)

    def missing(self) -> str | None:
        """Why the entry is unavailable here (``None`` when it is available)."""
        for module in self.modules:
            error = _imports(module)
            if error is not None:
                return f"{module} does not import ({error})"
        if self.probe is not None and not self.probe():
            return "its solver plugin is not installed"
        return None

    def available(self) -> bool:
        return self.missing() is None


class Registry(dict[str, Entry]):
    """Entries by name, in registration order, with their kind (for messages)."""

    def __init__(self, kind: str, entries: list[Entry] | tuple[Entry, ...] = ()):
        super().__init__((e.name, e) for e in entries)
        self.kind = kind

    def names(self) -> list[str]:
        """Every registered name (the command line's choices)."""
        return list(self)

    def available(self) -> list[str]:
        """The names whose entries are available here."""
        return [name for name, entry in self.items() if entry.available()]

    def require(self, name: str) -> Entry:
        """The entry ``name``; :class:`SolverNotFound` (with the install hint) otherwise."""
        if name not in self:
            raise SolverNotFound(f"unknown {self.kind} {name!r}; choose from "
                                 f"{', '.join(self)}")
        entry = self[name]
        why = entry.missing()
        if why is not None:
            hint = f"; install: {entry.hint}" if entry.hint else ""
            raise SolverNotFound(f"{self.kind} {name!r} is not available: {why}{hint}")
        return entry


def _mi_probe(name: str) -> Callable[[], bool]:
    def probe() -> bool:
        from .mixed_integer import SOLVERS

        return bool(SOLVERS[name].available())
    return probe


# The MI solvers of formulations.mixed_integer (its SOLVERS table holds how to run
# them); listed here so that the command line can name them without importing CVXPY.
MI_SOLVERS = Registry("MI solver", [
    Entry("scip", "MISOCP through CVXPY + SCIP (exact minimum time)", ("cvxpy", "pyscipopt"),
          "pip install pyscipopt", _mi_probe("scip")),
    Entry("bonmin", "MINLP through CasADi + Bonmin (B-BB, c^2 <= b)", ("casadi",),
          "a CasADi build with the bonmin plugin", _mi_probe("bonmin")),
    Entry("highs", "MILP surrogate max sum b (HiGHS), exact time afterwards",
          ("cvxpy", "highspy"), "pip install highspy", _mi_probe("highs")),
    Entry("relax-round", "hull relaxation bound + rounding; SCIP fallback",
          ("cvxpy", "clarabel", "pyscipopt"), "pip install clarabel pyscipopt",
          _mi_probe("relax-round")),
])


__all__ = ["MI_SOLVERS", "Entry", "Registry"]
