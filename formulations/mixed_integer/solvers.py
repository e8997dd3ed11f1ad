"""The MI solver front ends: name, availability, install hint, runner."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cvxpy as cp

from ..errors import SolverNotFound
from .bonmin_ import solve_bonmin
from .highs_ import has_highs, solve_highs
from .relax_round_ import solve_relax_round
from .results import Raw
from .scip_ import has_scip, solve_scip


@dataclass(frozen=True)
class SolverInfo:
    """One MI solver: how to tell whether it imports, and how to run it."""

    name: str
    description: str
    available: Callable[[], bool]
    run: Callable[..., Raw]
    certifies: bool  # returns a proven lower bound on the objective


def _has_bonmin() -> bool:
    try:
        import casadi
    except ImportError:
        return False
    return bool(casadi.has_nlpsol("bonmin"))


def _has_clarabel_scip() -> bool:
    return "CLARABEL" in cp.installed_solvers() and has_scip()


SOLVERS: dict[str, SolverInfo] = {
    "scip": SolverInfo("scip", "MISOCP through CVXPY + SCIP", has_scip, solve_scip, True),
    "bonmin": SolverInfo("bonmin", "MINLP through CasADi + Bonmin (B-BB, c^2 <= b)",
                         _has_bonmin, solve_bonmin, False),
    "highs": SolverInfo("highs", "MILP surrogate max sum b (HiGHS), exact time afterwards",
                        has_highs, solve_highs, False),
    "relax-round": SolverInfo("relax-round", "hull relaxation bound + rounding; SCIP fallback",
                              _has_clarabel_scip, solve_relax_round, True),
}


def available_solvers() -> list[str]:
    """Names of the MI solvers whose imports work here."""
    return [name for name, info in SOLVERS.items() if info.available()]


def get_solver(name: str) -> SolverInfo:
    if name not in SOLVERS:
        raise SolverNotFound(f"unknown MI solver {name!r}; choose from {', '.join(SOLVERS)}")
    info = SOLVERS[name]
    if not info.available():
        hint = {"scip": "pip install pyscipopt", "highs": "pip install highspy",
                "bonmin": "a CasADi build with the bonmin plugin",
                "relax-round": "pip install clarabel pyscipopt"}[name]
        raise SolverNotFound(f"MI solver {name!r} is not available ({hint})")
    return info
