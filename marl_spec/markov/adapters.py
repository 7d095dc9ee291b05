"""Adapting any PettingZoo parallel env to the game protocol (bring your own game).

``DeepCopyAdapter`` wraps an env whose state can be captured by ``copy.deepcopy``: it
adds ``snapshot()`` (a hashable key of the global state, by default the bytes of
``env.state()``) and ``restore(key)`` (a deep copy of the env as it was when that key was
first seen), plus ``horizon`` and a ``predicates`` registry.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..errors import GameCapabilityError
from ..spectrl.predicates import PredicateFactory
from ..types import AgentID, EnvState

__all__ = ["DeepCopyAdapter"]


def _default_key(env: Any) -> EnvState:
    try:
        state = env.state()
    except (NotImplementedError, AttributeError) as exc:
        raise GameCapabilityError(
            f"{type(env).__name__}.state() is not available; pass key=lambda env: <hashable state> to DeepCopyAdapter"
        ) from exc
    arr = np.asarray(state)
    return (arr.shape, arr.dtype.str, arr.tobytes())


class DeepCopyAdapter:
    """Make a PettingZoo ``ParallelEnv`` restorable by deep copies.

    Args:
        env: the env (reset it once, or let the adapter's ``reset`` do it).
        horizon: H.
        predicates: registry name → ``PredicateFactory``; predicates read ``snapshot()`` keys,
            so give a ``key`` that makes them readable (e.g. a tuple of positions).
        key: env → hashable, immutable, complete state (default: bytes of ``env.state()``).

    Each distinct key keeps one deep copy of the env, so memory grows with the number of
    states visited.
    """

    def __init__(
        self,
        env: Any,
        *,
        horizon: int,
        predicates: Mapping[str, PredicateFactory] | None = None,
        key: Callable[[Any], EnvState] | None = None,
    ) -> None:
        self.env = env
        self.horizon = int(horizon)
        self.predicates = dict(predicates or {})
        self._key = key or _default_key
        self._copies: dict[EnvState, Any] = {}

    # PettingZoo surface, delegated
    @property
    def possible_agents(self) -> list[AgentID]:
        """The wrapped env's ``possible_agents``."""
        return list(self.env.possible_agents)

    @property
    def agents(self) -> list[AgentID]:
        """The wrapped env's live agents."""
        return list(self.env.agents)

    def action_space(self, agent: AgentID) -> Any:
        """The wrapped env's action space of ``agent`` (must be ``Discrete``)."""
        return self.env.action_space(agent)

    def observation_space(self, agent: AgentID) -> Any:
        """The wrapped env's observation space of ``agent``."""
        return self.env.observation_space(agent)

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        """Reset the wrapped env (PettingZoo ``reset``) and remember a copy of its initial state."""
        out = self.env.reset(seed=seed, options=options)
        self.snapshot()
        return out

    def step(self, actions: Mapping[AgentID, int]) -> Any:
        """Step the wrapped env (PettingZoo ``step``) and remember a copy of the state it reached."""
        out = self.env.step(dict(actions))
        self.snapshot()
        return out

    def snapshot(self) -> EnvState:
        """The key of the current state (``key(env)``), keeping a deep copy of the env the first time it is seen."""
        key = self._key(self.env)
        saved = self._copies.get(key)
        # prefer a copy whose agents are still live: a copy taken when the env's own episode
        # limit had ended the episode could not be stepped after restore
        if saved is None or (not getattr(saved, "agents", True) and getattr(self.env, "agents", False)):
            self._copies[key] = copy.deepcopy(self.env)
        return key

    def restore(self, state: EnvState) -> dict[AgentID, Any]:
        """Replace the wrapped env by a copy of the one saved under ``state``.

        Returns:
            The observations of that state (``env.observe(agent)`` per agent when the env has
            ``observe``, else an empty dict).

        Raises:
            GameCapabilityError: ``state`` was never observed through ``snapshot``.

        """
        stored = self._copies.get(state)
        if stored is None:
            raise GameCapabilityError(
                "restore() can only resume from a state this adapter has observed (Assumption 6.1); "
                f"unknown state {state!r:.80}"
            )
        rng = getattr(self.env, "np_random", None)
        self.env = copy.deepcopy(stored)
        if rng is not None and hasattr(self.env, "_np_random"):
            self.env._np_random = rng  # keep one random stream across restores
        observe = getattr(self.env, "observe", None)
        if callable(observe):
            return {a: observe(a) for a in self.env.agents}
        return {}
