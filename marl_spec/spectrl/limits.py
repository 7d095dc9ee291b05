"""How large a SPECTRL specification may be before it is refused at parse time.

A specification is only usable if its abstract graph (§5.1), reward machine and product
graphs (§6.4) stay small: the product over n agents grows like the product of their sizes.
The limits below are far above every specification of the thesis (Tables 6.1-6.3 use at
most a dozen operators) and far below the point where printing, hashing or compiling a
spec would exhaust Python's recursion limit, so a spec that passes them never raises
``RecursionError`` anywhere in marl_spec.
"""

from __future__ import annotations

from typing import Any

from ..errors import SpecError

__all__ = [
    "MAX_DEPTH",
    "MAX_INT_DIGITS",
    "MAX_ATOMS",
    "MAX_NESTING",
    "MAX_NODES",
    "MAX_TEXT_LENGTH",
    "check_size",
    "measure",
]

MAX_TEXT_LENGTH = 100_000
"""Characters of spec text the parser reads at most."""
MAX_NESTING = 50
"""Brackets ``( [`` open at once (parenthesised specs, predicates and arguments together)."""
MAX_DEPTH = 120
"""Height of the syntax tree (operators and predicate connectives along the longest branch)."""
MAX_NODES = 2_000
"""Operators, connectives and atoms in the whole specification."""
MAX_INT_DIGITS = 30
"""Digits of an integer literal."""
MAX_ATOMS = 16
"""Distinct atomic predicates of one specification: its reward machine's label alphabet has 2^atoms
letters (``reward_machine``), so more than this is refused when the text is parsed."""


def _children(node: Any) -> tuple[Any, ...]:
    from .ast import Achieve, Choice, Ensuring, Sequencing
    from .predicates import Conj, Disj

    if isinstance(node, Achieve):
        return (node.reach,)
    if isinstance(node, Ensuring):
        return (node.spec, node.safe)
    if isinstance(node, Sequencing):
        return (node.first, node.second)
    if isinstance(node, Choice):
        return (node.left, node.right)
    if isinstance(node, (Conj, Disj)):
        return (node.left, node.right)
    return ()


def measure(node: Any) -> tuple[int, int]:
    """(number of nodes, height) of a ``Spec`` or ``Predicate``, computed without recursion."""
    nodes = height = 0
    stack: list[tuple[Any, int]] = [(node, 1)]
    while stack:
        current, level = stack.pop()
        nodes += 1
        height = max(height, level)
        stack.extend((child, level + 1) for child in _children(current))
    return nodes, height


def check_size(node: Any, what: str = "specification") -> None:
    """Raise ``SpecError`` with the spec's size when it exceeds ``MAX_NODES`` or ``MAX_DEPTH``."""
    nodes, height = measure(node)
    if nodes > MAX_NODES or height > MAX_DEPTH:
        raise SpecError(
            f"{what} too large to use: {nodes} operators and atoms, nesting height {height} "
            f"(at most {MAX_NODES} and {MAX_DEPTH}); split it or simplify it"
        )
