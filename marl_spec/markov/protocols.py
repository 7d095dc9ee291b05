"""The game protocol: the one place algorithms meet games.

A game is a PettingZoo ``ParallelEnv`` with ``Discrete`` action spaces and full
observation, plus:

- ``horizon`` (H): trajectories are s₀ … s_H;
- ``snapshot()``: a hashable, immutable, complete state (everything ``step`` reads);
- ``restore(state)``: resume from any previously observed state (Assumption 6.1);
- ``predicates``: a registry name → ``PredicateFactory`` for the spec parser; predicates
  read snapshots, never observations;
- optionally ``transition_distribution(state, joint_action) -> {next_state: prob}``, the
  true model, for exact evaluation and tests only. A game that has it samples ``step``
  from that same table;
- recommended, ``initial_state``: s₀. Exact evaluation starts from it, and from the env's
  *current* snapshot when it is missing;
- optionally ``sample_transition(state, joint_action)`` / ``sample_transitions(state,
  joint_action, n)``: fast single and batched sampling, used instead of ``restore`` + ``step``.

Action 0 of every agent is the default action: learned policies play it in states they
never visited, so it should be a sensible one. ``games.conformance`` checks a game against
this protocol; ``adapters.DeepCopyAdapter`` supplies ``snapshot``/``restore`` by deep copies.

Algorithms never touch the env directly: they go through a ``Sampler`` (see
``marl_spec.markov.sampler``), which counts every simulator step.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

from ..errors import GameCapabilityError
from ..types import AgentID, EnvState

__all__ = ["RestorableGame", "TransitionModel", "require_capability", "has_transition_model"]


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
    """The true model of a game (exact evaluation and tests only)."""

    def transition_distribution(self, state: EnvState, joint_action: Any) -> Mapping[EnvState, float]:
        """P(state, joint_action, ·) as ``{next_state: probability}`` (probabilities sum to 1)."""
        ...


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
