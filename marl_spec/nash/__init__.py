"""Verification side of HIGHNASHSEARCH (§6.5): punishment games, min-max values, π ⋈ τ."""

from .minmax import PunisherValues, solve_deviated_game
from .nash_policy import NashPolicy
from .punishment import SupportGraph, deviation_values, punishment_tables, support_graph

__all__ = [
    "NashPolicy", "PunisherValues", "solve_deviated_game", "SupportGraph", "support_graph",
    "deviation_values", "punishment_tables",
]
