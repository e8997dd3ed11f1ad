"""mctopp formulations: the model, the oracle, and the fixed-schedule and
mixed-integer formulations. Importing this package does no work beyond
importing numpy/scipy; solver front ends are imported when first used."""

import logging

from .errors import (
    MctoppError,
    OptionError,
    ScenarioError,
    ScheduleError,
    SolverError,
    SolverNotFound,
)
from .model import Contact, Path, Scenario, Stance, cone_generators
from .scenario_io import builtin_names, load_scenario, parse_scenario, scenario_to_toml

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = [
    "Contact", "MctoppError", "OptionError", "Path", "Scenario", "ScenarioError", "ScheduleError",
    "SolverError", "SolverNotFound", "Stance", "builtin_names", "cone_generators",
    "load_scenario", "parse_scenario", "scenario_to_toml",
]
