"""SPECTRL predicates (§4.2): atomic predicates and their negation-free combinations.

An atomic predicate ``p`` carries a quantitative semantics ⟦p⟧_q : S → ℝ with
⟦p⟧(s) ⇔ ⟦p⟧_q(s) > 0. Predicates ``b ::= p | b ∧ b | b ∨ b`` combine them with
min (∧) and max (∨). ``TRUE`` (⟦⊤⟧_q = +∞) stands for the whole state space S
(β(u₀) = S, 𝒵_f = 𝒵_⊤).

Atoms compare by name and arguments, never by their function, so a spec parsed twice
from the same text is equal to itself.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from ..errors import PredicateArgumentError
from ..types import EnvState

__all__ = [
    "Predicate",
    "Atom",
    "Conj",
    "Disj",
    "Top",
    "TRUE",
    "conj",
    "ListArg",
    "PredicateFactory",
    "PredicateRegistry",
    "predicate",
    "format_arg",
]

QuantFn = Callable[[EnvState], float]


class ListArg(tuple):  # type: ignore[type-arg]
    """A predicate argument written as a list ``[a, b]`` (a tuple that prints with brackets)."""

    __slots__ = ()

    def __repr__(self) -> str:
        return "[" + ", ".join(format_arg(a) for a in self) + "]"


def format_arg(arg: Any) -> str:
    """The text-syntax form of one predicate argument."""
    if isinstance(arg, bool):
        raise PredicateArgumentError(f"boolean predicate arguments are not supported: {arg!r}")
    if isinstance(arg, ListArg):
        return "[" + ", ".join(format_arg(a) for a in arg) + "]"
    if isinstance(arg, tuple):
        inner = ", ".join(format_arg(a) for a in arg)
        return "(" + inner + ("," if len(arg) == 1 else "") + ")"
    if isinstance(arg, str):
        if _NAME_RE.fullmatch(arg) and arg not in _KEYWORDS:
            return arg
        return '"' + arg.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(arg, (int, float)):
        return repr(arg)
    raise PredicateArgumentError(f"unsupported predicate argument {arg!r} of type {type(arg).__name__}")


_KEYWORDS = frozenset({"achieve", "ensuring", "or"})
_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z_0-9]*")
"""A bare name of the text syntax (ASCII only, as the parser reads it)."""


class Predicate:
    """A SPECTRL predicate b: Boolean semantics ``holds`` and quantitative ``robustness``."""

    __slots__ = ()

    def robustness(self, state: EnvState) -> float:
        """⟦b⟧_q(s); positive exactly when ``holds(s)``."""
        raise NotImplementedError

    def holds(self, state: EnvState) -> bool:
        """⟦b⟧(s)."""
        raise NotImplementedError

    def atoms(self) -> tuple[Atom, ...]:
        """The distinct atomic predicates of b, in order of first occurrence."""
        seen: dict[Atom, None] = {}
        for atom in self._iter_atoms():
            seen.setdefault(atom, None)
        return tuple(seen)

    def _iter_atoms(self) -> Iterator[Atom]:
        raise NotImplementedError

    def eval_atoms(self, truth: Mapping[Atom, bool]) -> bool:
        """⟦b⟧ given the truth value of each atom (used for reward-machine labels)."""
        raise NotImplementedError

    def __and__(self, other: Predicate) -> Predicate:
        return Conj(self, _check_pred(other))

    def __or__(self, other: Predicate) -> Predicate:
        return Disj(self, _check_pred(other))

    def __str__(self) -> str:
        return self._fmt(0)

    def _fmt(self, level: int) -> str:
        raise NotImplementedError


def _check_pred(obj: object) -> Predicate:
    if not isinstance(obj, Predicate):
        raise TypeError(f"expected a Predicate, got {type(obj).__name__}")
    return obj


@dataclass(frozen=True, eq=True, repr=False)
class Atom(Predicate):
    """An atomic predicate ``name(args)`` with quantitative semantics ``fn`` (> 0 means true).

    Args:
        name: the predicate's name in the text syntax.
        fn: ⟦p⟧_q, a function of the game snapshot.
        args: the (hashable) arguments it was built with; part of its identity.
        boolean: optional faster ⟦p⟧; must agree with ``fn(s) > 0``.

    Example:
        >>> p = Atom("positive", lambda s: s)
        >>> p.holds(3), p.holds(0)
        (True, False)
    """

    name: str
    fn: QuantFn = field(compare=False, hash=False)
    args: tuple[Any, ...] = ()
    boolean: Callable[[EnvState], bool] | None = field(default=None, compare=False, hash=False)
    factory: PredicateFactory | None = field(default=None, compare=False, hash=False)
    """The registry entry that built the atom (None for a hand-built one): lets an algorithm check
    that a spec belongs to the game it is run on."""

    def robustness(self, state: EnvState) -> float:
        """⟦p⟧_q(s) = ``fn(state)`` as a float; positive exactly when the atom holds."""
        return float(self.fn(state))

    def holds(self, state: EnvState) -> bool:
        """⟦p⟧(s): the Boolean shortcut if one was given, else ``fn(state) > 0``."""
        if self.boolean is not None:
            return bool(self.boolean(state))
        return self.fn(state) > 0

    def _iter_atoms(self) -> Iterator[Atom]:
        yield self

    def eval_atoms(self, truth: Mapping[Atom, bool]) -> bool:
        """The atom's truth value as given in ``truth`` (raises ``KeyError`` if absent)."""
        return truth[self]

    def _fmt(self, level: int) -> str:
        if not self.args:
            return self.name
        return f"{self.name}({', '.join(format_arg(a) for a in self.args)})"

    def __repr__(self) -> str:
        return f"Atom({self._fmt(0)})"


@dataclass(frozen=True, repr=False)
class Conj(Predicate):
    """b₁ ∧ b₂ (quantitative: min)."""

    left: Predicate
    right: Predicate

    def robustness(self, state: EnvState) -> float:
        """min(⟦b₁⟧_q(s), ⟦b₂⟧_q(s))."""
        return min(self.left.robustness(state), self.right.robustness(state))

    def holds(self, state: EnvState) -> bool:
        """⟦b₁⟧(s) and ⟦b₂⟧(s)."""
        return self.left.holds(state) and self.right.holds(state)

    def _iter_atoms(self) -> Iterator[Atom]:
        yield from self.left._iter_atoms()
        yield from self.right._iter_atoms()

    def eval_atoms(self, truth: Mapping[Atom, bool]) -> bool:
        """b₁ ∧ b₂ given the truth value of each atom."""
        return self.left.eval_atoms(truth) and self.right.eval_atoms(truth)

    def _fmt(self, level: int) -> str:
        text = f"{self.left._fmt(2)} & {self.right._fmt(3)}"
        return f"({text})" if level > 2 else text

    def __repr__(self) -> str:
        return f"Conj({self})"


@dataclass(frozen=True, repr=False)
class Disj(Predicate):
    """b₁ ∨ b₂ (quantitative: max)."""

    left: Predicate
    right: Predicate

    def robustness(self, state: EnvState) -> float:
        """max(⟦b₁⟧_q(s), ⟦b₂⟧_q(s))."""
        return max(self.left.robustness(state), self.right.robustness(state))

    def holds(self, state: EnvState) -> bool:
        """⟦b₁⟧(s) or ⟦b₂⟧(s)."""
        return self.left.holds(state) or self.right.holds(state)

    def _iter_atoms(self) -> Iterator[Atom]:
        yield from self.left._iter_atoms()
        yield from self.right._iter_atoms()

    def eval_atoms(self, truth: Mapping[Atom, bool]) -> bool:
        """b₁ ∨ b₂ given the truth value of each atom."""
        return self.left.eval_atoms(truth) or self.right.eval_atoms(truth)

    def _fmt(self, level: int) -> str:
        text = f"{self.left._fmt(1)} | {self.right._fmt(2)}"
        return f"({text})" if level > 1 else text

    def __repr__(self) -> str:
        return f"Disj({self})"


@dataclass(frozen=True, repr=False)
class Top(Predicate):
    """⊤: holds everywhere (the region S, and 𝒵_⊤ = 𝒵_f). Not part of the text syntax."""

    def robustness(self, state: EnvState) -> float:
        """+∞: ⊤ holds everywhere."""
        return math.inf

    def holds(self, state: EnvState) -> bool:
        """Always True."""
        return True

    def _iter_atoms(self) -> Iterator[Atom]:
        return iter(())

    def eval_atoms(self, truth: Mapping[Atom, bool]) -> bool:
        """Always True (⊤ has no atoms)."""
        return True

    def _fmt(self, level: int) -> str:
        return "true"

    def __repr__(self) -> str:
        return "TRUE"


TRUE = Top()


def conj(*preds: Predicate) -> Predicate:
    """b₁ ∧ … ∧ bₖ, dropping ⊤ and repeated conjuncts (⊤ when empty)."""
    parts: list[Predicate] = []
    for pred in preds:
        for part in _conjuncts(pred):
            if part not in parts:
                parts.append(part)
    if not parts:
        return TRUE
    result = parts[0]
    for part in parts[1:]:
        result = Conj(result, part)
    return result


def _conjuncts(pred: Predicate) -> list[Predicate]:
    if isinstance(pred, Top):
        return []
    if isinstance(pred, Conj):
        return _conjuncts(pred.left) + _conjuncts(pred.right)
    return [pred]


@dataclass(frozen=True)
class PredicateFactory:
    """A named constructor of atomic predicates, as a game registers it for the parser.

    Args:
        name: the name used in spec text, e.g. ``"before"``.
        params: parameter names; the arity is ``len(params)``.
        build: called with the parsed arguments, returns ⟦p⟧_q as a function of the
            snapshot; raises ``PredicateArgumentError`` for arguments it does not accept.
        doc: one line shown by ``marl-search list``.
        boolean: optional, called with the same arguments, returns a faster ⟦p⟧.
    """

    name: str
    params: tuple[str, ...]
    build: Callable[..., QuantFn]
    doc: str = ""
    boolean: Callable[..., Callable[[EnvState], bool]] | None = None

    @property
    def arity(self) -> int:
        """Number of arguments the predicate takes (``len(params)``)."""
        return len(self.params)

    def signature(self) -> str:
        """The predicate as written in spec text, e.g. ``before(i, L)`` (just the name if it takes none)."""
        return f"{self.name}({', '.join(self.params)})" if self.params else self.name

    def __call__(self, *args: Any) -> Atom:
        if len(args) != self.arity:
            raise PredicateArgumentError(
                f"predicate {self.signature()} takes {self.arity} argument(s), got {len(args)}"
            )
        args = tuple(_freeze(a) for a in args)
        fn = self.build(*args)
        boolean = self.boolean(*args) if self.boolean is not None else None
        return Atom(self.name, fn, args, boolean, self)


def _freeze(arg: Any) -> Any:
    if isinstance(arg, ListArg):
        return ListArg(_freeze(a) for a in arg)
    if isinstance(arg, list):
        return ListArg(_freeze(a) for a in arg)
    if isinstance(arg, tuple):
        return tuple(_freeze(a) for a in arg)
    return arg


PredicateRegistry = Mapping[str, PredicateFactory]
"""What a game supplies to the parser: predicate name → factory."""


def predicate(
    name: str, *params: str, doc: str = "", boolean: Callable[..., Callable[[EnvState], bool]] | None = None
) -> Callable[[Callable[..., QuantFn]], PredicateFactory]:
    """Decorator turning a builder of ⟦p⟧_q into a ``PredicateFactory``.

    Example:
        >>> @predicate("at_least", "k")
        ... def at_least(k):
        ...     return lambda s: s - k + 0.5
        >>> at_least(2).holds(2)
        True
    """

    def wrap(build: Callable[..., QuantFn]) -> PredicateFactory:
        return PredicateFactory(name, tuple(params), build, doc or (build.__doc__ or "").strip(), boolean)

    return wrap
