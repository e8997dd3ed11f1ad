"""Exception hierarchy of mctopp (one root, as qpsolvers does).

Everything the toolkit raises on purpose derives from :class:`MctoppError`, so
the command line can catch the root, print one line and exit 2.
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


class ScheduleError(MctoppError, ValueError):
    """A stance schedule that does not fit its scenario."""


class SolverNotFound(MctoppError):
    """A requested backend or solver is not installed or not registered."""


class SolverError(MctoppError):
    """A solver failed in a way that cannot be expressed as a plan status."""
