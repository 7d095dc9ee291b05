"""marl_spec: high-welfare ε-Nash equilibria for multi-agent games with SPECTRL specifications.

The method is HIGHNASHSEARCH (Chapter 6 of the thesis): prioritized enumeration of
path policies over product abstract graphs, then verification with punishment games.
"""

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
from .graph import AbstractGraph, ProductGraph, abstract_graph, product_graph
from .nash import RewardMachine, reward_machine
from .spec import (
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

__version__ = "0.1.0"

from .evaluation import Evaluation, evaluate, exact_scores  # noqa: E402
from .results import policy_from_json, write_json_atomic  # noqa: E402
from .search import SearchConfig, SearchResult, high_nash_search  # noqa: E402

__all__ = [
    "__version__",
    "high_nash_search", "SearchConfig", "SearchResult",
    "evaluate", "exact_scores", "Evaluation", "policy_from_json", "write_json_atomic",
    "parse_spec", "parse_predicate", "Spec", "achieve", "ensuring", "seq", "or_",
    "Predicate", "Atom", "TRUE", "PredicateFactory", "predicate",
    "abstract_graph", "AbstractGraph", "product_graph", "ProductGraph",
    "reward_machine", "RewardMachine",
    "MarlSpecError", "SpecError", "SpecSyntaxError", "UnknownPredicateError", "PredicateArgumentError",
    "GameCapabilityError", "GameModelError", "PolicyFormatError", "EstimationError", "StateBudgetExceeded",
    "SolverError", "DependencyNotInstalled",
]
