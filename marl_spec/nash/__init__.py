"""Verification side of HIGHNASHSEARCH (§6.5): punishment games, min-max values, π ⋈ τ."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_face

if TYPE_CHECKING:
    from .minmax import PunisherValues, solve_deviated_game
    from .nash_policy import NashPolicy
    from .punishment import SupportGraph, deviation_values, punishment_tables, support_graph

__all__ = [
    "NashPolicy", "PunisherValues", "solve_deviated_game", "SupportGraph", "support_graph",
    "deviation_values", "punishment_tables",
]

__getattr__, __dir__ = lazy_face(__name__, {
    **dict.fromkeys(["PunisherValues", "solve_deviated_game"], ".minmax"),
    **dict.fromkeys(["NashPolicy"], ".nash_policy"),
    **dict.fromkeys(["SupportGraph", "deviation_values", "punishment_tables", "support_graph"], ".punishment"),
})
