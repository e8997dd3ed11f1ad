"""Admissible-set oracle over all stances, behind a small backend registry.

Backends (all answer the same queries, see :mod:`.base`):

``lp-cold``  a fresh HiGHS LP per query (the paper's baseline),
``lp-warm``  one HiGHS model per stance modified in place (active-set reuse),
``faces``    contact-wrench polytope in half-space form, vectorised (default).

A backend is listed by :func:`available_backends` only if its imports work
(:data:`ORACLE_BACKENDS`, a :class:`~formulations.registry.Registry`).
:data:`EXACT_BACKEND` is the one the formulations use for exact per-stance
queries of their own (empty-polygon presolve, half-planes for toppra, the
``bmax`` chatter rule): closed-form half-spaces, no LP tolerance.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..model import Scenario, Stance
from ..registry import Entry, Registry
from .base import EMPTY_HI, EMPTY_LO, StanceOracle, order_ccw

DEFAULT_BACKEND = "faces"
EXACT_BACKEND = "faces"


def _lp(warm: bool) -> Callable[[Scenario, Stance], StanceOracle]:
    def factory(scenario: Scenario, stance: Stance) -> StanceOracle:
        from .lp import LPStanceOracle

        return LPStanceOracle(scenario, stance, warm=warm)
    return factory


def _faces(scenario: Scenario, stance: Stance) -> StanceOracle:
    from .faces import FacesOracle

    return FacesOracle(scenario, stance)


ORACLE_BACKENDS = Registry("oracle backend", [
    Entry("faces", "contact-wrench polytope in half-space form, vectorised (default)",
          ("scipy.spatial",), "pip install scipy", target=_faces),
    Entry("lp-cold", "a fresh HiGHS LP per query (the paper's baseline)", ("highspy",),
          "pip install highspy", target=_lp(False)),
    Entry("lp-warm", "one HiGHS model per stance modified in place (active-set reuse)",
          ("highspy",), "pip install highspy", target=_lp(True)),
])


def available_backends() -> list[str]:
    """Sorted names of the oracle backends whose imports succeed."""
    return sorted(ORACLE_BACKENDS.available())


def make_stance_oracle(
    scenario: Scenario, stance: Stance, backend: str = DEFAULT_BACKEND
) -> StanceOracle:
    """The per-stance oracle of ``backend`` (raises SolverNotFound if unavailable)."""
    return ORACLE_BACKENDS.require(backend).target(scenario, stance)


class Oracle:
    """Queries over every stance of a scenario (paper eqs. (6), (7)).

    All methods are vectorised over ``xi`` (and ``b``). A stance counts at
    ``xi`` only where it is valid; "no stance" is the empty interval
    ``(+inf, -inf)`` with stance index ``-1``.
    """

    def __init__(self, scenario: Scenario, backend: str = DEFAULT_BACKEND):
        self.scenario = scenario
        self.backend = backend
        self.stances: list[StanceOracle] = [
            make_stance_oracle(scenario, s, backend) for s in scenario.stances
        ]

    def __len__(self) -> int:
        return len(self.stances)

    def _valid(self, xi: np.ndarray) -> np.ndarray:
        return self.scenario.valid_mask(xi)

    def stance_u_ranges(self, xi: np.ndarray | float,
                b: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """``(n_stances, ...)`` arrays of per-stance ``u_min``, ``u_max`` (invalid: empty)."""
        xi, b = np.broadcast_arrays(np.atleast_1d(np.asarray(xi, float)),
                                    np.atleast_1d(np.asarray(b, float)))
        valid = self._valid(xi)
        lo = np.full((len(self),) + xi.shape, EMPTY_LO)
        hi = np.full((len(self),) + xi.shape, EMPTY_HI)
        for k, oracle in enumerate(self.stances):
            if valid[k].any():
                sl, sh = oracle.u_range(xi[valid[k]], b[valid[k]])
                lo[k][valid[k]], hi[k][valid[k]] = sl, sh
        return lo, hi

    def stance_b_ranges(self, xi: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """``(n_stances, ...)`` arrays of per-stance ``b_min``, ``b_max`` (invalid: empty)."""
        xi = np.atleast_1d(np.asarray(xi, float))
        valid = self._valid(xi)
        lo = np.full((len(self),) + xi.shape, EMPTY_LO)
        hi = np.full((len(self),) + xi.shape, EMPTY_HI)
        for k, oracle in enumerate(self.stances):
            if valid[k].any():
                sl, sh = oracle.b_range(xi[valid[k]])
                lo[k][valid[k]], hi[k][valid[k]] = sl, sh
        return lo, hi

    def u_max(self, xi: np.ndarray | float,
                b: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Eq. (6): best acceleration over valid stances and the stance achieving it."""
        lo, hi = self.stance_u_ranges(xi, b)
        best = np.argmax(hi, axis=0)
        value = np.take_along_axis(hi, best[None], axis=0)[0]
        return value, np.where(np.isfinite(value), best, -1)

    def u_min(self, xi: np.ndarray | float,
                b: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Eq. (6) as a minimisation: best deceleration and its stance."""
        lo, hi = self.stance_u_ranges(xi, b)
        best = np.argmin(lo, axis=0)
        value = np.take_along_axis(lo, best[None], axis=0)[0]
        return value, np.where(np.isfinite(value), best, -1)

    def mvc(self, xi: np.ndarray | float) -> np.ndarray:
        """``MVC(xi) = min(s_max^2, max_S b_max,S(xi))``.

        ``-inf`` where no stance admits any speed.
        """
        _, hi = self.stance_b_ranges(xi)
        return np.minimum(self.scenario.b_cap, hi.max(axis=0))

    def min_speed_curve(self, xi: np.ndarray | float) -> np.ndarray:
        """``min_S b_min,S(xi)``: below it no valid stance admits the speed (``+inf`` if none)."""
        lo, _ = self.stance_b_ranges(xi)
        return lo.min(axis=0)


__all__ = [
    "DEFAULT_BACKEND", "EMPTY_HI", "EMPTY_LO", "EXACT_BACKEND", "ORACLE_BACKENDS", "Oracle",
    "StanceOracle",
    "available_backends", "make_stance_oracle", "order_ccw",
]
