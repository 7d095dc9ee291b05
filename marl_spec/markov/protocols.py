"""The game protocol: the one place algorithms meet games.

A game is a PettingZoo ``ParallelEnv`` with ``Discrete`` action spaces and full
observation, plus:

- ``horizon`` (H): trajectories are s₀ … s_H;
- ``snapshot()``: a hashable, immutable, complete state (everything ``step`` reads);
- ``restore(state)``: resume from any previously observed state (Assumption 6.1);
- ``predicates``: a registry name → ``PredicateFactory`` for the spec parser; predicates
  read snapshots, never observations;
- optionally ``transition_distribution(state, joint_action) -> {next_state: prob}``, the
  true model, for exact evaluation and tests. A game that has it samples ``step`` from that
  same table; the ``Sampler`` of a game that has it and no ``FastSampler`` method draws from
  it directly (``samples_from_model``), and algorithms still see only the draws;
- recommended, ``initial_state`` (``InitialState``): s₀. Exact evaluation starts from it, and from
  the snapshot after a reset when it is missing;
- optionally ``sample_transition(state, joint_action)`` / ``sample_transitions(state,
  joint_action, n)`` (``FastSampler``): fast single and batched sampling, used instead of
  ``restore`` + ``step``;
- optionally an integer-indexed simulator (``IndexedSimulator``: ``state_index``, ``state_of``,
  ``sample_indexed``), used by the vectorized learners;
- optionally per-game budgets (``GameDefaults``: ``default_edge_steps``, ``default_nvi_samples``,
  ``default_maqrm_steps``), read by the algorithms through ``game_default``.

Action 0 of every agent is the default action: learned policies play it in states they
never visited, so it should be a sensible one. ``games.conformance`` checks a game against
this protocol; ``adapters.DeepCopyAdapter`` supplies ``snapshot``/``restore`` by deep copies.

Algorithms never touch the env directly: they go through a ``Sampler`` (see
``marl_spec.markov.sampler``), which counts every simulator step.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from typing import Any, Protocol, TypeVar, runtime_checkable

import numpy as np
import numpy.typing as npt

from ..errors import GameCapabilityError
from ..types import AgentID, EnvState

__all__ = [
    "RestorableGame", "TransitionModel", "ModelledGame", "IndexedSimulator", "FastSampler", "FactoredTransitions",
    "InitialState", "GameDefaults", "has_factored_transitions",
    "require_capability", "has_transition_model", "has_indexed_simulator", "fast_sampler", "samples_from_model",
    "declared_initial_state", "game_default",
]


@runtime_checkable
class RestorableGame(Protocol):
    """A PettingZoo parallel env that can be snapshotted and restored (Assumption 6.1)."""

    possible_agents: list[AgentID]
    horizon: int
    predicates: Mapping[str, Any]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[Any, Any], dict[Any, Any]]:
        """Start an episode (PettingZoo ``reset``); ``seed`` seeds ``np_random``. Returns (observations, infos)."""
        ...

    def step(self, actions: Mapping[AgentID, int]) -> tuple[dict[Any, Any], ...]:
        """Apply one joint action (PettingZoo ``step``); returns the usual five per-agent dicts."""
        ...

    def action_space(self, agent: AgentID) -> Any:
        """Agent ``agent``'s action space: ``gymnasium.spaces.Discrete`` starting at 0."""
        ...

    def snapshot(self) -> EnvState:
        """The current state: hashable, immutable and complete (everything ``step`` reads)."""
        ...

    def restore(self, state: EnvState) -> dict[AgentID, Any]:
        """Resume from a previously observed ``state`` with every agent live; returns the observations."""
        ...


@runtime_checkable
class TransitionModel(Protocol):
    """The true model of a game: exact evaluation and tests read it, and the ``Sampler`` draws from
    it when the game has no ``FastSampler`` method (``samples_from_model``); algorithms never do."""

    def transition_distribution(self, state: EnvState, joint_action: Any) -> Mapping[EnvState, float]:
        """P(state, joint_action, ·) as ``{next_state: probability}`` (probabilities sum to 1)."""
        ...


@runtime_checkable
class ModelledGame(RestorableGame, TransitionModel, Protocol):
    """A restorable game with its true model: what exact evaluation (``evaluation.exact``) reads."""


@runtime_checkable
class IndexedSimulator(Protocol):
    """An integer-indexed simulator: states as ids, many transitions drawn in one call."""

    def state_index(self, state: EnvState) -> int:
        """The id of ``state`` (ids from 0, in order of first sight)."""
        ...

    def state_of(self, index: int) -> EnvState:
        """The state with id ``index`` (the inverse of ``state_index``)."""
        ...

    def sample_indexed(self, states: npt.NDArray[np.int64], joint_actions: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """One next-state id per (state id, joint-action id) pair; joint-action ids index
        ``itertools.product(*(range(n_i) for each agent))``."""
        ...


@runtime_checkable
class FastSampler(Protocol):
    """Sampling without ``restore`` + ``step``: one next state, or many as counts. A game may have
    either method or both; the ``Sampler`` counts every draw as a simulator step all the same."""

    def sample_transition(self, state: EnvState, joint_action: Any) -> EnvState:
        """One s' ~ P(state, joint_action, ·)."""
        ...

    def sample_transitions(self, state: EnvState, joint_action: Any, n: int) -> Mapping[EnvState, int]:
        """``n`` independent draws from (state, joint_action), as ``{next_state: count}``."""
        ...


@runtime_checkable
class FactoredTransitions(Protocol):
    """A transition that factors per agent: each agent's part of the next state is drawn on its own,

        P(s' | s, a) = Π_i P_i( part_i(s') | key_i(s, a) ),

    where ``key_i`` is what agent i's move depends on: (s_i, a_i) when the agents interact only
    through the state they reach (Intersection, Single Lane, Gridworld), or (s, a_i) when a move
    depends on the whole state. A declaration about the game's dynamics: the certificate pools the
    draws of every joint pair that shares a key into one estimate of P_i (``certificate.factored``),
    and ``games.conformance`` checks the declaration against the true model.
    """

    def state_parts(self, state: EnvState) -> tuple[Hashable, ...]:
        """(part_1(s), …, part_n(s)): each agent's part of ``state``; distinct states have distinct parts."""
        ...

    def factor_keys(self, state: EnvState, joint_action: Any) -> tuple[Hashable, ...]:
        """(key_1(s, a), …, key_n(s, a)): what each agent's next part depends on."""
        ...


class InitialState(Protocol):
    """The recommended attribute s₀ (exact evaluation starts there; without it, from the snapshot
    after a reset)."""

    initial_state: EnvState


def fast_sampler(game: object, name: str) -> Any:
    """The game's ``FastSampler`` method ``name`` if it has a callable one, else None.

    Raises:
        ValueError: ``name`` is not a ``FastSampler`` method.
    """
    if name not in ("sample_transition", "sample_transitions"):
        raise ValueError(f"{name!r} is not a FastSampler method; known: sample_transition, sample_transitions")
    method = getattr(game, name, None)
    return method if callable(method) else None


def samples_from_model(game: object) -> bool:
    """Whether the ``Sampler`` draws ``game``'s transitions from its ``TransitionModel``.

    True when the game has ``transition_distribution`` and neither ``FastSampler`` method: its
    draws then come from the cached distribution of each (state, joint action), as many per
    call as asked, instead of one ``restore`` + ``step`` each. A game's own ``FastSampler`` (or
    ``IndexedSimulator``, for ``Sampler.sample_batch``) always takes precedence.
    """
    own = any(fast_sampler(game, name) is not None for name in ("sample_transition", "sample_transitions"))
    return has_transition_model(game) and not own


def declared_initial_state(game: object) -> EnvState | None:
    """The game's ``initial_state`` (``InitialState``) if it declares one, else None."""
    return getattr(game, "initial_state", None)


class GameDefaults(Protocol):
    """Per-game budgets an algorithm uses when its caller sets none (each attribute optional)."""

    default_edge_steps: int
    """HIGHNASHSEARCH: Q-learning steps per product edge."""
    default_nvi_samples: int
    """NVI: K of BFS-ESTIMATE per (state, joint action)."""
    default_maqrm_steps: int
    """MAQRM: the simulator-step budget N."""


T = TypeVar("T")


def game_default(game: object, name: str, fallback: T) -> T:
    """The game's ``GameDefaults`` attribute ``name`` if it declares one, else ``fallback``.

    Raises:
        ValueError: ``name`` is not a ``GameDefaults`` attribute.
    """
    if name not in GameDefaults.__annotations__:
        raise ValueError(f"{name!r} is not a game default; known: {', '.join(GameDefaults.__annotations__)}")
    return getattr(game, name, fallback)


_CAPABILITY_HELP = {
    "snapshot": "snapshot() -> hashable state (see marl_spec.markov.adapters.DeepCopyAdapter for any env)",
    "restore": "restore(state) (Assumption 6.1: resume from any previously observed state)",
    "horizon": "a `horizon` attribute H (trajectories are s_0 ... s_H)",
    "predicates": "a `predicates` registry for the spec parser",
    "transition_distribution": "transition_distribution(state, joint_action) -> {next_state: prob} (the true model)",
    "reset": "reset(seed=..., options=...) (the PettingZoo ParallelEnv API)",
    "step": "step(actions) (the PettingZoo ParallelEnv API)",
    "action_space": "action_space(agent) returning gymnasium.spaces.Discrete",
}


_ATTRIBUTES = frozenset({"horizon", "predicates", "possible_agents"})
"""Capabilities that are data, not methods (every other one must be callable)."""


def require_capability(game: object, *capabilities: str, who: str = "this algorithm") -> None:
    """Raise ``GameCapabilityError`` naming the first capability ``game`` lacks."""
    for cap in capabilities:
        if not hasattr(game, cap) or (cap not in _ATTRIBUTES and not callable(getattr(game, cap))):
            raise GameCapabilityError(
                f"{who} needs {_CAPABILITY_HELP.get(cap, cap)}; {type(game).__name__} has no `{cap}`"
            )


def has_transition_model(game: object) -> bool:
    """Whether ``game`` has a callable ``transition_distribution`` (so exact evaluation is possible)."""
    return callable(getattr(game, "transition_distribution", None))


def has_factored_transitions(game: object) -> bool:
    """Whether ``game`` declares ``FactoredTransitions`` (both methods callable)."""
    return all(callable(getattr(game, name, None)) for name in ("state_parts", "factor_keys"))


def has_indexed_simulator(game: object) -> bool:
    """Whether ``game`` has the three callables of ``IndexedSimulator``."""
    return all(callable(getattr(game, name, None)) for name in ("state_index", "state_of", "sample_indexed"))
