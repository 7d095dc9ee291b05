"""SPECTRL specifications (§4.2) and their semantics on finite trajectories.

    φ ::= achieve b | φ ensuring b | φ₁ ; φ₂ | φ₁ or φ₂

A trajectory is a sequence of states ζ = s₀ … s_t (t ≥ 0). The Boolean semantics
(``Spec.holds``) is the reference evaluator every other construction is tested against:

    ⟦achieve b⟧(ζ)     = ∃ i ≤ t. ⟦b⟧(sᵢ)
    ⟦φ ensuring b⟧(ζ)  = ⟦φ⟧(ζ) ∧ ∀ i ≤ t. ⟦b⟧(sᵢ)
    ⟦φ₁ ; φ₂⟧(ζ)       = ∃ i < t. ⟦φ₁⟧(ζ₀:ᵢ) ∧ ⟦φ₂⟧(ζᵢ₊₁:t)
    ⟦φ₁ or φ₂⟧(ζ)      = ⟦φ₁⟧(ζ) ∨ ⟦φ₂⟧(ζ)

``Spec.robustness`` is the quantitative semantics ⟦φ⟧_q of §4.3 (max / min in place of
∃ / ∀), positive exactly when ``holds``.

Text syntax (``str(spec)`` prints it, ``parse_spec`` reads it): ``ensuring`` binds
tightest, then ``;``, then ``or``; both binary operators associate to the left.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ..errors import SpecError
from ..types import EnvState
from .predicates import Atom, Predicate

__all__ = ["Spec", "Achieve", "Ensuring", "Sequencing", "Choice", "achieve", "ensuring", "seq", "or_"]


class Spec:
    """A SPECTRL specification φ (immutable; equal when structurally equal)."""

    __slots__ = ()

    # --- builders that read like the paper ---------------------------------------------
    def ensuring(self, safe: Predicate) -> Ensuring:
        """φ ensuring b."""
        return Ensuring(self, _pred(safe))

    def then(self, other: Spec) -> Sequencing:
        """φ ; φ'."""
        return Sequencing(self, _spec(other))

    def or_(self, other: Spec) -> Choice:
        """φ or φ'."""
        return Choice(self, _spec(other))

    # --- semantics ---------------------------------------------------------------------
    def holds(self, trajectory: Sequence[EnvState]) -> bool:
        """ζ ⊨ φ for ζ = s₀ … s_t (Boolean semantics of §4.2)."""
        traj = _check_trajectory(trajectory)
        truth = _TruthCache(traj)
        memo: dict[tuple[int, int, int], bool] = {}
        return _sat(self, 0, len(traj) - 1, truth, memo)

    def robustness(self, trajectory: Sequence[EnvState]) -> float:
        """⟦φ⟧_q(ζ), the quantitative semantics of §4.3 (> 0 iff ``holds``)."""
        traj = _check_trajectory(trajectory)
        memo: dict[tuple[int, int, int], float] = {}
        rob: dict[tuple[int, int], float] = {}

        def pred_rob(pred: Predicate, i: int) -> float:
            key = (id(pred), i)
            if key not in rob:
                rob[key] = pred.robustness(traj[i])
            return rob[key]

        return _rob(self, 0, len(traj) - 1, pred_rob, memo)

    # --- structure ---------------------------------------------------------------------
    @property
    def size(self) -> int:
        """|φ|: the number of operators (achieve, ensuring, ;, or) in φ."""
        raise NotImplementedError

    def atoms(self) -> tuple[Atom, ...]:
        """The distinct atomic predicates of φ in order of first occurrence."""
        seen: dict[Atom, None] = {}
        for pred in self.predicates():
            for atom in pred.atoms():
                seen.setdefault(atom, None)
        return tuple(seen)

    def predicates(self) -> tuple[Predicate, ...]:
        """Every predicate occurring in φ, left to right."""
        raise NotImplementedError

    def __str__(self) -> str:
        return self._fmt(0)

    def _fmt(self, level: int) -> str:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self})"


def _pred(obj: object) -> Predicate:
    if not isinstance(obj, Predicate):
        raise SpecError(f"expected a predicate, got {type(obj).__name__}: {obj!r}")
    return obj


def _spec(obj: object) -> Spec:
    if not isinstance(obj, Spec):
        raise SpecError(f"expected a specification, got {type(obj).__name__}: {obj!r}")
    return obj


@dataclass(frozen=True, repr=False)
class Achieve(Spec):
    """achieve b: reach a state satisfying b."""

    reach: Predicate

    def __post_init__(self) -> None:
        _pred(self.reach)

    @property
    def size(self) -> int:
        """|φ| = 1: ``achieve b`` is one operator."""
        return 1

    def predicates(self) -> tuple[Predicate, ...]:
        """The predicates the spec mentions, in order of first occurrence (here: the reach predicate)."""
        return (self.reach,)

    def _fmt(self, level: int) -> str:
        return f"achieve {self.reach._fmt(0)}"


@dataclass(frozen=True, repr=False)
class Ensuring(Spec):
    """φ ensuring b: satisfy φ while every state satisfies b."""

    spec: Spec
    safe: Predicate

    def __post_init__(self) -> None:
        _spec(self.spec)
        _pred(self.safe)

    @property
    def size(self) -> int:
        """Number of operators in the spec: one more than the inner spec's."""
        return self.spec.size + 1

    def predicates(self) -> tuple[Predicate, ...]:
        """The predicates of the inner spec, then the safety predicate."""
        return (*self.spec.predicates(), self.safe)

    def _fmt(self, level: int) -> str:
        text = f"{self.spec._fmt(3)} ensuring {self.safe._fmt(0)}"
        return f"({text})" if level > 3 else text


@dataclass(frozen=True, repr=False)
class Sequencing(Spec):
    """φ₁ ; φ₂: satisfy φ₁, then (from the next state on) φ₂."""

    first: Spec
    second: Spec

    def __post_init__(self) -> None:
        _spec(self.first)
        _spec(self.second)

    @property
    def size(self) -> int:
        """Number of operators in the spec: the sizes of both parts, plus one."""
        return self.first.size + self.second.size + 1

    def predicates(self) -> tuple[Predicate, ...]:
        """The predicates of the first part, then those of the second."""
        return (*self.first.predicates(), *self.second.predicates())

    def _fmt(self, level: int) -> str:
        text = f"{self.first._fmt(2)} ; {self.second._fmt(3)}"
        return f"({text})" if level > 2 else text


@dataclass(frozen=True, repr=False)
class Choice(Spec):
    """φ₁ or φ₂: satisfy either."""

    left: Spec
    right: Spec

    def __post_init__(self) -> None:
        _spec(self.left)
        _spec(self.right)

    @property
    def size(self) -> int:
        """Number of operators in the spec: the sizes of both branches, plus one."""
        return self.left.size + self.right.size + 1

    def predicates(self) -> tuple[Predicate, ...]:
        """The predicates of the left branch, then those of the right."""
        return (*self.left.predicates(), *self.right.predicates())

    def _fmt(self, level: int) -> str:
        text = f"{self.left._fmt(1)} or {self.right._fmt(2)}"
        return f"({text})" if level > 1 else text


def achieve(reach: Predicate) -> Achieve:
    """achieve b.

    Example:
        >>> from marl_spec.spectrl.predicates import Atom
        >>> goal = Atom("goal", lambda s: 1.0 if s == 3 else -1.0)
        >>> achieve(goal).holds([0, 1, 3])
        True
    """
    return Achieve(_pred(reach))


def ensuring(spec: Spec, safe: Predicate) -> Ensuring:
    """φ ensuring b."""
    return Ensuring(_spec(spec), _pred(safe))


def seq(*specs: Spec) -> Spec:
    """φ₁ ; φ₂ ; … (left-associated)."""
    if not specs:
        raise SpecError("seq() needs at least one specification")
    result = _spec(specs[0])
    for spec in specs[1:]:
        result = Sequencing(result, _spec(spec))
    return result


def or_(*specs: Spec) -> Spec:
    """φ₁ or φ₂ or … (left-associated)."""
    if not specs:
        raise SpecError("or_() needs at least one specification")
    result = _spec(specs[0])
    for spec in specs[1:]:
        result = Choice(result, _spec(spec))
    return result


# --- the reference evaluator ---------------------------------------------------------


def _check_trajectory(trajectory: Sequence[EnvState]) -> list[EnvState]:
    traj = list(trajectory)
    if not traj:
        raise SpecError("a trajectory s_0 ... s_t has at least one state; got an empty sequence")
    return traj


class _TruthCache:
    """⟦b⟧(sᵢ) for each predicate and index, computed once."""

    def __init__(self, traj: list[EnvState]) -> None:
        self.traj = traj
        self.cache: dict[tuple[int, int], bool] = {}

    def __call__(self, pred: Predicate, i: int) -> bool:
        key = (id(pred), i)
        value = self.cache.get(key)
        if value is None:
            value = pred.holds(self.traj[i])
            self.cache[key] = value
        return value


def _sat(spec: Spec, i: int, j: int, truth: _TruthCache, memo: dict[tuple[int, int, int], bool]) -> bool:
    key = (id(spec), i, j)
    if key in memo:
        return memo[key]
    if isinstance(spec, Achieve):
        result = any(truth(spec.reach, k) for k in range(i, j + 1))
    elif isinstance(spec, Ensuring):
        result = all(truth(spec.safe, k) for k in range(i, j + 1)) and _sat(spec.spec, i, j, truth, memo)
    elif isinstance(spec, Sequencing):
        result = any(
            _sat(spec.first, i, k, truth, memo) and _sat(spec.second, k + 1, j, truth, memo) for k in range(i, j)
        )
    elif isinstance(spec, Choice):
        result = _sat(spec.left, i, j, truth, memo) or _sat(spec.right, i, j, truth, memo)
    else:  # pragma: no cover - Spec is closed
        raise SpecError(f"not a SPECTRL specification: {spec!r}")
    memo[key] = result
    return result


def _rob(
    spec: Spec,
    i: int,
    j: int,
    rob: Callable[[Predicate, int], float],
    memo: dict[tuple[int, int, int], float],
) -> float:
    key = (id(spec), i, j)
    if key in memo:
        return memo[key]
    if isinstance(spec, Achieve):
        result = max(rob(spec.reach, k) for k in range(i, j + 1))
    elif isinstance(spec, Ensuring):
        result = min([_rob(spec.spec, i, j, rob, memo), *(rob(spec.safe, k) for k in range(i, j + 1))])
    elif isinstance(spec, Sequencing):
        result = max(
            (min(_rob(spec.first, i, k, rob, memo), _rob(spec.second, k + 1, j, rob, memo)) for k in range(i, j)),
            default=-math.inf,
        )
    elif isinstance(spec, Choice):
        result = max(_rob(spec.left, i, j, rob, memo), _rob(spec.right, i, j, rob, memo))
    else:  # pragma: no cover
        raise SpecError(f"not a SPECTRL specification: {spec!r}")
    memo[key] = result
    return result
