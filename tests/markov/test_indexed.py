"""The integer-indexed simulator built from any game's ``transition_distribution``."""

from __future__ import annotations

import itertools

import numpy as np

import games
from marl_spec.markov.indexed import indexed_transitions


def test_ids_invert_and_frequencies_match_the_model() -> None:
    sc = games.scenario("intersection", 1)
    game = sc.game
    sizes = [game.action_space(a).n for a in game.possible_agents]
    rng = np.random.default_rng(3)
    table = indexed_transitions(game, sizes, lambda: rng)
    s0 = game.initial_state
    sid = table.state_index(s0)
    assert sid == 0 and table.state_of(sid) == s0 and table.state_index(s0) == 0
    joint = list(itertools.product(*(range(n) for n in sizes)))
    aid = len(joint) - 1  # every car moves
    n = 20_000
    nxt = table.sample_indexed(np.full(n, sid), np.full(n, aid))
    counts: dict[object, int] = {}
    for k in nxt.tolist():
        counts[table.state_of(k)] = counts.get(table.state_of(k), 0) + 1
    dist = game.transition_distribution(s0, joint[aid])
    assert set(counts) <= set(dist)
    for state, p in dist.items():
        assert abs(counts.get(state, 0) / n - p) < 4 * np.sqrt(p * (1 - p) / n) + 1e-9


def test_a_tabular_game_draws_the_same_as_the_generic_adapter() -> None:
    game = games.scenario("single-lane", 1).game
    sizes = [game.action_space(a).n for a in game.possible_agents]
    game.reset(seed=5)
    ours = np.random.default_rng(5)
    generic = indexed_transitions(game, sizes, lambda: ours)
    states = np.zeros(500, dtype=np.int64)
    actions = np.arange(500) % int(np.prod(sizes))
    assert game.state_index(game.initial_state) == generic.state_index(game.initial_state) == 0
    game.np_random = np.random.default_rng(5)
    mine = game.sample_indexed(states, actions)
    theirs = generic.sample_indexed(states, actions)
    assert [game.state_of(k) for k in mine.tolist()] == [generic.state_of(k) for k in theirs.tolist()]
