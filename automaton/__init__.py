"""The hybrid bang-bang automaton of Thomas & Sentis (section IV, Fig. 7).

``plan_automaton(scenario, backend="faces", **options) -> Plan``; see
:mod:`automaton.planner` for the semantics and the map of the modules
(state machine, extremal arcs, scans, assembly).
"""

from .planner import plan_automaton

__all__ = ["plan_automaton"]
