"""More draws for an estimate (``markov.estimate.add_draws``) and the held-out split (``heldout_split``)."""

from __future__ import annotations

import numpy as np
import pytest

import games
from marl_spec.markov.estimate import add_draws, bfs_estimate, heldout_split
from marl_spec.markov.sampler import Sampler


def test_the_heldout_split_is_a_tenth_at_least_one_and_none_of_a_single_draw() -> None:
    assert [heldout_split(k) for k in (1, 2, 9, 10, 50, 2000)] == [0, 1, 1, 1, 5, 200]


def _estimate(split: int = 5) -> tuple[Sampler, object]:
    game = games.scenario("single-lane", 1).game
    sampler = Sampler(game, rng=np.random.default_rng(0))
    return sampler, bfs_estimate(sampler, samples_per_pair=50, horizon=game.horizon, split=split, levels=(50, 200, 800))


def test_a_refined_pair_holds_out_its_last_draws_and_the_estimate_is_left_as_it_was() -> None:
    sampler, model = _estimate()
    before = [c.copy() for c in model.counts[0]]
    steps = sampler.steps
    refined = add_draws(sampler, model, {(0, 3): 150, (1, 0): 750, (2, 1): 0}, growth=4, new_pair_samples=50)
    assert refined.num_samples == model.num_samples + 900 == model.num_samples + sampler.steps - steps
    assert int(refined.counts[0][3].sum()) == 200 and int(refined.heldout_counts[0][3].sum()) == 150
    # a jump of two levels: drawn up to 800 // 4 = 200 first, the last 600 held out
    assert int(refined.counts[1][0].sum()) == 800 and int(refined.heldout_counts[1][0].sum()) == 600
    assert int(refined.counts[2][1].sum()) == 50  # no extra draws
    assert all(np.array_equal(a, b) for a, b in zip(model.counts[0], before))
    for row_next, row_counts in zip(refined.next_states, refined.counts):
        for nxt, cnt in zip(row_next, row_counts):
            assert np.all(np.diff(nxt) > 0) and len(nxt) == len(cnt)  # successors in increasing state order


def test_an_estimate_without_held_out_draws_cannot_be_extended() -> None:
    sampler, model = _estimate(split=0)
    with pytest.raises(ValueError, match=r"kept none \(estimate it with bfs_estimate\(split=heldout_split\(K\)\)\)"):
        add_draws(sampler, model, {(0, 0): 150}, growth=4, new_pair_samples=50)
    sampler, model = _estimate()
    with pytest.raises(ValueError, match="new_pair_samples must be at least 2"):
        add_draws(sampler, model, {(0, 0): 150}, growth=4, new_pair_samples=1)
