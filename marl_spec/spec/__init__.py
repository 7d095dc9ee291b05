"""SPECTRL (Ch. 4): predicates, specifications, semantics and the text syntax."""

from .ast import Achieve, Choice, Ensuring, Sequencing, Spec, achieve, ensuring, or_, seq
from .parser import parse_predicate, parse_spec
from .predicates import (
    TRUE,
    Atom,
    Conj,
    Disj,
    ListArg,
    Predicate,
    PredicateFactory,
    PredicateRegistry,
    conj,
    predicate,
)

__all__ = [
    "Spec", "Achieve", "Ensuring", "Sequencing", "Choice", "achieve", "ensuring", "seq", "or_",
    "parse_spec", "parse_predicate", "Predicate", "Atom", "Conj", "Disj", "TRUE", "conj", "ListArg",
    "PredicateFactory", "PredicateRegistry", "predicate",
]
