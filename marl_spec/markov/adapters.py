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


def _random_holder(env: Any) -> Any:
    """The env that owns the random generator: PettingZoo's and Gymnasium's ``env.unwrapped`` (a
    wrapper reads ``np_random`` through to it, but setting it on the wrapper would not reach it)."""
    return getattr(env, "unwrapped", env)


def _continue_stream(env: Any, live: Any) -> None:
    """Give a restored copy the generator the env was drawing from (its public ``np_random``, the
    attribute PettingZoo's environments seed in ``reset`` and Gymnasium's settable property).

    Without it the copy would draw from the generator as it was when the state was first seen,
    and every restore of one state would replay the same draws: a stochastic step would always
    give the same successor.

    Raises:
        GameCapabilityError: ``np_random`` cannot be set on the env.
    """
    if not hasattr(env, "np_random"):
        return
    try:
        env.np_random = live
    except AttributeError as exc:
        raise GameCapabilityError(
            f"{type(env).__name__}.np_random cannot be set, so a restored copy would replay the draws of its "
            "first visit; make np_random a plain attribute or a property with a setter"
        ) from exc


class DeepCopyAdapter:
    """Make a PettingZoo ``ParallelEnv`` restorable by deep copies.

    Args:
        env: the env (reset it once, or let the adapter's ``reset`` do it).
        horizon: H.
        predicates: registry name → ``PredicateFactory``; predicates read ``snapshot()`` keys,
            so give a ``key`` that makes them readable (e.g. a tuple of positions).
        key: env → hashable, immutable, complete state (default: bytes of ``env.state()``).

    Each distinct key keeps one deep copy of the env, so memory grows with the number of
    states visited. The env's randomness is one stream across restores: a restored copy draws
    from the generator the env was using (``env.unwrapped.np_random``, set through its public
    name), not from the copy's generator as it was when the state was first seen. Randomness kept
    anywhere else (an object inside the env holding its own generator) is restored with the copy,
    and so replayed.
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
        live = getattr(_random_holder(self.env), "np_random", None)
        self.env = copy.deepcopy(stored)
        if live is not None:
            _continue_stream(_random_holder(self.env), live)
        observe = getattr(self.env, "observe", None)
        if callable(observe):
            return {a: observe(a) for a in self.env.agents}
        return {}
