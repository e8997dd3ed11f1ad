"""The hybrid bang-bang automaton of Thomas & Sentis (section IV, Fig. 7).

``plan_automaton(scenario, backend="faces", **options) -> Plan``; see
:mod:`automaton.planner` for the states, events and chatter handling.
"""

from .planner import plan_automaton

__all__ = ["plan_automaton"]
