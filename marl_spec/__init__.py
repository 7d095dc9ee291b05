"""marl_spec: high-welfare ε-Nash equilibria for multi-agent games with SPECTRL specifications.

The method is HIGHNASHSEARCH (Chapter 6 of the thesis): candidate joint policies (by default
planned on the estimated model so that no deviation pays; the thesis' path policies over product
abstract graphs with ``candidates="paths"``), verification with punishment games (Alg. 6), and a
certificate ε̄ from the samples alone: by default the search samples until π ⋈ τ is PAC-certified
(ε̄ ≤ ε) or its budget is spent.

The names below are imported on first use (``marl_spec.lazy``), so that ``import marl_spec``
and ``marl-search -h`` do not pay for SciPy, NetworkX or the solvers.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .lazy import lazy_face
from .policy import defer_policy_types
from .version import __version__

if TYPE_CHECKING:
    from .baselines import BaselineResult, TimedPolicy, maqrm, nash_value_iteration
    from .errors import (
        DependencyNotInstalled,
        EstimationError,
        GameCapabilityError,
        GameModelError,
        MarlSpecError,
        PolicyFormatError,
        PredicateArgumentError,
        SolverError,
        SpecError,
        SpecSyntaxError,
        StateBudgetExceeded,
        UnknownPredicateError,
    )
    from .evaluation import Evaluation, evaluate, exact_scores
    from .graph import AbstractGraph, ProductGraph, abstract_graph, product_graph
    from .jsonio import write_json_atomic
    from .policy import INITIAL_MEMORY, DeterministicPolicy, JointPolicy, policy_from_json, register_policy
    from .search import SearchConfig, SearchResult, high_nash_search
    from .spectrl import (
        TRUE,
        Atom,
        Predicate,
        PredicateFactory,
        Spec,
        achieve,
        ensuring,
        or_,
        parse_predicate,
        parse_spec,
        predicate,
        seq,
    )
    from .spectrl.reward_machine import RewardMachine, reward_machine

__all__ = [
    "__version__",
    "high_nash_search", "SearchConfig", "SearchResult",
    "evaluate", "exact_scores", "Evaluation", "policy_from_json", "register_policy", "write_json_atomic",
    "JointPolicy", "DeterministicPolicy", "INITIAL_MEMORY",
    "nash_value_iteration", "maqrm", "BaselineResult", "TimedPolicy",
    "parse_spec", "parse_predicate", "Spec", "achieve", "ensuring", "seq", "or_",
    "Predicate", "Atom", "TRUE", "PredicateFactory", "predicate",
    "abstract_graph", "AbstractGraph", "product_graph", "ProductGraph",
    "reward_machine", "RewardMachine",
    "MarlSpecError", "SpecError", "SpecSyntaxError", "UnknownPredicateError", "PredicateArgumentError",
    "GameCapabilityError", "EstimationError", "StateBudgetExceeded", "SolverError", "DependencyNotInstalled",
    "GameModelError", "PolicyFormatError",
]

__getattr__, __dir__ = lazy_face(__name__, {
    **dict.fromkeys(["BaselineResult", "TimedPolicy", "maqrm", "nash_value_iteration"], ".baselines"),
    **dict.fromkeys(["DependencyNotInstalled", "EstimationError", "GameCapabilityError", "GameModelError", "PolicyFormatError", "MarlSpecError", "PredicateArgumentError", "SolverError", "SpecError", "SpecSyntaxError", "StateBudgetExceeded", "UnknownPredicateError"], ".errors"),
    **dict.fromkeys(["Evaluation", "evaluate", "exact_scores"], ".evaluation"),
    **dict.fromkeys(["AbstractGraph", "ProductGraph", "abstract_graph", "product_graph"], ".graph"),
    **dict.fromkeys(["write_json_atomic"], ".jsonio"),
    **dict.fromkeys(["INITIAL_MEMORY", "DeterministicPolicy", "JointPolicy", "policy_from_json", "register_policy"], ".policy"),
    **dict.fromkeys(["SearchConfig", "SearchResult", "high_nash_search"], ".search"),
    **dict.fromkeys(["TRUE", "Atom", "Predicate", "PredicateFactory", "Spec", "achieve", "ensuring", "or_", "parse_predicate", "parse_spec", "predicate", "seq"], ".spectrl"),
    **dict.fromkeys(["RewardMachine", "reward_machine"], ".spectrl.reward_machine"),
})

defer_policy_types({
    "PathPolicy": "marl_spec.learning.policies",
    "NashPolicy": "marl_spec.nash.nash_policy",
    "PlannedPolicy": "marl_spec.search.planned_policy",
    "TimedPolicy": "marl_spec.baselines.common",
})
