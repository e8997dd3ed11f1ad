"""Exception hierarchy of mctopp (one root, as qpsolvers does).

Everything the toolkit raises on purpose derives from :class:`MctoppError`.
The command line maps them to exit codes (docs/design.md, "Command line"):

* bad input, exit 2, one line naming what is wrong: every :class:`MctoppError`
  but :class:`SolverError`, i.e. :class:`ScenarioError` (a scenario field),
  :class:`OptionError` (a method or command-line option), :class:`ScheduleError`
  (a schedule that does not fit), :class:`SolverNotFound` (a backend or solver
  that is unknown or not installed);
* :class:`SolverError`, a solver that failed outright: inside a planning run it
  becomes a plan with status ``solver_error``
  (:func:`comparisons.methods.run_method`); where no plan can carry it (e.g.
  ``mctopp polygon``) it is an internal error, exit 1.
"""

from __future__ import annotations


class MctoppError(Exception):
    """Root of every error mctopp raises deliberately."""


class ScenarioError(MctoppError, ValueError):
    """An invalid scenario field. The message always starts with the field."""

    def __init__(self, field: str, reason: str):
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")


class OptionError(MctoppError, ValueError):
    """An invalid option of a method or command (grid, solver, time limit, ...).

    The message always starts with the option's name.
    """

    def __init__(self, option: str, reason: str):
        self.option = option
        self.reason = reason
        super().__init__(f"{option}: {reason}")


class ScheduleError(MctoppError, ValueError):
    """A stance schedule that does not fit its scenario."""


class SolverNotFound(MctoppError):
    """A requested backend or solver is not installed or not registered."""


class SolverError(MctoppError):
    """A solver failed outright (an LP that returned no verdict, qhull, ...)."""

