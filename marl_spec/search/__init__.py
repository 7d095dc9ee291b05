"""HIGHNASHSEARCH (Alg. 3): candidate sources (PRIORITIZEDENUMERATION, Alg. 4), VERIFYNASH (Alg. 6)
and PUNSTRAT."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_face

if TYPE_CHECKING:
    from .candidates import Candidate, CandidateContext, CandidateSource, merge_candidates
    from .config import SearchConfig, validate_search_arguments
    from .high_nash_search import high_nash_search
    from .planned_policy import PlannedPolicy
    from .planner import PlannedCandidates, PlannerConfig, plan_candidates
    from .prioritized_enumeration import PathCandidates, prioritized_enumeration
    from .result import SearchResult
    from .verify import CandidateVerdict, punishment_strategy, verify_candidate, verify_nash

__all__ = [
    "high_nash_search", "SearchConfig", "SearchResult", "validate_search_arguments",
    "Candidate", "CandidateContext", "CandidateSource", "merge_candidates", "PathCandidates",
    "prioritized_enumeration", "PlannedCandidates", "PlannedPolicy", "PlannerConfig", "plan_candidates", "CandidateVerdict", "verify_candidate", "verify_nash", "punishment_strategy",
]

__getattr__, __dir__ = lazy_face(__name__, {
    **dict.fromkeys(["Candidate", "CandidateContext", "CandidateSource", "merge_candidates"], ".candidates"),
    **dict.fromkeys(["SearchConfig", "validate_search_arguments"], ".config"),
    **dict.fromkeys(["high_nash_search"], ".high_nash_search"),
    **dict.fromkeys(["PlannedPolicy"], ".planned_policy"),
    **dict.fromkeys(["PlannedCandidates", "PlannerConfig", "plan_candidates"], ".planner"),
    **dict.fromkeys(["PathCandidates", "prioritized_enumeration"], ".prioritized_enumeration"),
    **dict.fromkeys(["SearchResult"], ".result"),
    **dict.fromkeys(["CandidateVerdict", "punishment_strategy", "verify_candidate", "verify_nash"], ".verify"),
})
