"""Test doubles shared by the test modules: what every small hand-written game repeats, and the
hand-computed two-agent game ``TwoBits`` with its ``SPECS``."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from marl_spec import achieve
from marl_spec.spectrl.predicates import Atom


class ResetToInitial:
    """``reset`` of a small test game: reseed ``np_random`` when a seed is given, go back to
    ``initial_state``; every agent observes the state itself; no infos."""

    initial_state: Any
    agents: list[str]

    def reset(self, seed: int | None = None, options: Any = None) -> tuple[dict[str, Any], dict[str, Any]]:
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        self.state = self.initial_state
        return {a: self.state for a in self.agents}, {a: {} for a in self.agents}


class TwoBits(ResetToInitial):
    """Two agents, state (b0, b1) ∈ {0,1}²; action 1 = try to set one's own bit (succeeds w.p. 0.8);
    if both try while both bits are 0 they collide and nothing changes. H = 2."""

    possible_agents = ["a0", "a1"]
    horizon = 2
    initial_state = (0, 0)

    def __init__(self) -> None:
        self.np_random = np.random.default_rng(0)
        self.state = self.initial_state
        self.agents = list(self.possible_agents)

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return gymnasium.spaces.Discrete(2)

    def transition_distribution(self, s: tuple[int, int], a: tuple[int, int]) -> dict[tuple[int, int], float]:
        if s == (0, 0) and a == (1, 1):
            return {s: 1.0}
        marginals = []
        for bit, act in zip(s, a):
            marginals.append({1: 1.0} if bit == 1 else ({1: 0.8, 0: 0.2} if act == 1 else {0: 1.0}))
        out: dict[tuple[int, int], float] = {}
        for x, p in marginals[0].items():
            for y, q in marginals[1].items():
                out[(x, y)] = out.get((x, y), 0.0) + p * q
        return out

    def sample_transition(self, s: Any, a: Any) -> tuple[int, int]:
        dist = self.transition_distribution(s, tuple(a))
        keys = list(dist)
        return keys[int(self.np_random.choice(len(keys), p=[dist[k] for k in keys]))]

    def step(self, actions: dict[str, int]) -> Any:
        self.state = self.sample_transition(self.state, (actions["a0"], actions["a1"]))
        return {a: self.state for a in self.agents}, {}, {}, {}, {}

    def snapshot(self) -> tuple[int, int]:
        return self.state


SPECS = {
    "a0": achieve(Atom("bit0", lambda s: 1.0 if s[0] else -1.0)),
    "a1": achieve(Atom("bit1", lambda s: 1.0 if s[1] else -1.0)),
}
"""Agent a_i wants its own bit set (the specs of ``TwoBits``)."""
