"""SPECTRL (Ch. 4): predicates, specifications, semantics, the text syntax, and the reward machine
ℛ_φ of a specification (Thm. 6.7) with one labelling cache for several machines."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_face

if TYPE_CHECKING:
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
    from .reward_machine import JointLabeller, RewardMachine, reward_machine

__all__ = [
    "Spec", "Achieve", "Ensuring", "Sequencing", "Choice", "achieve", "ensuring", "seq", "or_",
    "parse_spec", "parse_predicate", "Predicate", "Atom", "Conj", "Disj", "TRUE", "conj", "ListArg",
    "PredicateFactory", "PredicateRegistry", "predicate", "RewardMachine", "reward_machine", "JointLabeller",
]

__getattr__, __dir__ = lazy_face(__name__, {
    **dict.fromkeys(["Achieve", "Choice", "Ensuring", "Sequencing", "Spec", "achieve", "ensuring", "or_", "seq"], ".ast"),
    **dict.fromkeys(["parse_predicate", "parse_spec"], ".parser"),
    **dict.fromkeys(["TRUE", "Atom", "Conj", "Disj", "ListArg", "Predicate", "PredicateFactory", "PredicateRegistry", "conj", "predicate"], ".predicates"),
    **dict.fromkeys(["JointLabeller", "RewardMachine", "reward_machine"], ".reward_machine"),
})
