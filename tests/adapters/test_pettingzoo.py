"""A PettingZoo environment written elsewhere (classic rock-paper-scissors, a parallel env with
simultaneous moves and a discrete state) searched through ``DeepCopyAdapter``."""

from __future__ import annotations

from typing import Any

import pytest

import marl_spec
from marl_spec import predicate
from marl_spec.markov.adapters import DeepCopyAdapter

rps_v2 = pytest.importorskip("pettingzoo.classic.rps_v2", reason="PettingZoo's classic environments are not installed")

NONE = 3
"""The move code rps shows before the first round."""


def full_copies(env: Any) -> Any:
    """Make ``copy.deepcopy`` copy the env's whole state: PettingZoo's envs are ``EzPickle``, whose
    copies are rebuilt from the constructor's arguments (a fresh env, its moves forgotten)."""
    raw = env.unwrapped
    plain = {"__getstate__": lambda self: self.__dict__.copy(), "__setstate__": lambda self, d: self.__dict__.update(d)}
    raw.__class__ = type(type(raw).__name__, (type(raw),), plain)
    return env


def last_moves(env: Any) -> tuple[int, ...]:
    """The snapshot: each player's last move (``NONE`` before the first round)."""
    raw = env.unwrapped
    return tuple(int(raw.state[a]) for a in raw.possible_agents)


@predicate("won", "player", doc="the player won the last round")
def won(player: Any) -> Any:
    if player not in ("player_0", "player_1"):
        raise marl_spec.PredicateArgumentError(f"expected player_0 or player_1, got {player!r}")
    i = int(player[-1])
    return lambda s: 1.0 if NONE not in s and (s[i] - s[1 - i]) % 3 == 1 else -1.0


def test_rock_paper_scissors_through_deep_copies() -> None:
    env = full_copies(rps_v2.parallel_env(max_cycles=10**6))  # the adapter truncates at H, not the env
    game = DeepCopyAdapter(env, horizon=4, predicates={"won": won}, key=last_moves)
    game.reset(seed=0)
    game.step({"player_0": 0, "player_1": 1})
    assert game.snapshot() == (0, 1)
    game.restore((NONE, NONE))
    assert game.snapshot() == (NONE, NONE) and game.agents == game.possible_agents
    specs = {a: marl_spec.parse_spec(f"achieve won({a})", game) for a in game.possible_agents}
    result = marl_spec.high_nash_search(game, specs, seed=0, edge_steps=3000, rollouts=100, samples_per_pair=100)
    assert result.found and result.welfare == pytest.approx(1.0)  # the players take turns to win
