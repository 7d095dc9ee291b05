"""marl_spec: high-welfare ε-Nash equilibria for multi-agent games with SPECTRL specifications.

The method is HIGHNASHSEARCH (Chapter 6 of the thesis): prioritized enumeration of
path policies over product abstract graphs, then verification with punishment games.
"""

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
from .version import __version__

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
    "GameCapabilityError", "GameModelError", "PolicyFormatError", "EstimationError", "StateBudgetExceeded",
    "SolverError", "DependencyNotInstalled",
]
