"""Factored confidence sets (``certificate.factored``): they contain the true model, the robust DP
on them bounds the exact values, the windows are as documented, and a declared factorization is
checked against the model (``games.conformance.factorization_test``)."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import games
from games.conformance import factorization_test
from marl_spec import high_nash_search
from marl_spec.certificate.factored import factor_sets, factored_confidence_sets, window_index, window_size
from marl_spec.certificate.robust_dp import robust_bounds
from marl_spec.evaluation import exact_scores
from marl_spec.markov.estimate import bfs_estimate
from marl_spec.markov.sampler import Sampler
from marl_spec.spectrl.reward_machine import reward_machine

from .random_games import FactoredTableGame, RandomPolicy


class PairStatePolicy(RandomPolicy):
    """``RandomPolicy`` on the pair states of ``FactoredTableGame``."""

    def action_distribution(self, memory, state, t):
        return super().action_distribution(memory, 10 * int(state[0]) + int(state[1]), t)


def _estimate(game: FactoredTableGame, k: int, seed: int):
    sampler = Sampler(game, rng=np.random.default_rng(seed))
    log = sampler.log_draws()
    with sampler.phase("estimation"):
        model = bfs_estimate(sampler, samples_per_pair=k, horizon=game.horizon, split=max(1, k // 10))
    return model, log


@settings(max_examples=20, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), k=st.sampled_from([10, 60, 300]), rare=st.sampled_from([0.0, 0.03]))
def test_factored_sets_contain_the_true_model(seed: int, k: int, rare: float) -> None:
    game = FactoredTableGame(seed, rare=rare)
    model, log = _estimate(game, k, seed)
    sets = factored_confidence_sets(model, log, game, 1e-3, seed=seed)
    for s, state in enumerate(model.states):
        for a, joint in enumerate(model.joint_actions):
            f = s * model.num_joint_actions + a
            true = game.transition_distribution(state, joint)
            lo, hi = int(sets.ptr[f]), int(sets.ptr[f + 1])
            inside = 0.0
            for x, low, up in zip(sets.cells[lo:hi], sets.lower[lo:hi], sets.upper[lo:hi]):
                prob = true.get(model.states[int(x)], 0.0)
                assert low - 1e-12 <= prob <= up + 1e-12
                inside += prob
            assert 1.0 - inside <= sets.rest_upper[f] + 1e-12  # everything else fits in the rest cell


@settings(max_examples=15, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), k=st.sampled_from([20, 200]), mixed=st.booleans())
def test_robust_bounds_on_factored_sets_contain_the_exact_values(seed: int, k: int, mixed: bool) -> None:
    game = FactoredTableGame(seed, rare=0.03)
    model, log = _estimate(game, k, seed)
    sets = factored_confidence_sets(model, log, game, 1e-3, seed=seed)
    policy = PairStatePolicy(seed, mixed=mixed)
    machines = [reward_machine(s) for s in game.specs().values()]
    exact = exact_scores(game, game.specs(), policy)
    for b, agent in zip(robust_bounds(model, sets, policy, machines), game.possible_agents):
        assert b.on_policy <= exact.scores[agent] + 1e-9
        assert b.deviation >= exact.best_response[agent] - 1e-9


@settings(max_examples=15, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), k=st.sampled_from([10, 20, 60]))
def test_products_of_factor_cells_a_pair_never_showed_are_cells_that_hold_their_true_mass(seed: int, k: int) -> None:
    game = FactoredTableGame(seed, rare=0.03)
    model, log = _estimate(game, k, seed)
    sets = factored_confidence_sets(model, log, game, 1e-3, seed=seed)
    if sets.observed is None:  # every product of cells was shown by its pair
        return
    pair_of = np.repeat(np.arange(sets.num_pairs), np.diff(sets.ptr))
    for c in np.flatnonzero(~sets.observed):
        s, a = divmod(int(pair_of[c]), model.num_joint_actions)
        successor = int(sets.cells[c])
        assert successor not in model.next_states[s][a].tolist()
        true = game.transition_distribution(model.states[s], model.joint_actions[a])
        assert sets.lower[c] - 1e-12 <= true.get(model.states[successor], 0.0) <= sets.upper[c] + 1e-12
        assert true.get(model.states[successor], 0.0) > 0.0  # a product of cells of true outcomes


@pytest.mark.parametrize("seed", [7, 11])
def test_composed_cells_only_tighten_the_robust_expectations(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    import marl_spec.certificate.factored as factored
    from marl_spec.certificate.robust_dp import pair_expectations

    game = FactoredTableGame(seed, parts=4, rare=0.03)
    model, log = _estimate(game, 40, seed)
    composed = factored_confidence_sets(model, log, game, 1e-3, seed=seed)
    monkeypatch.setattr(factored, "_COMPOSED_PER_PAIR", 0)
    shown_only = factored_confidence_sets(model, log, game, 1e-3, seed=seed)
    assert shown_only.observed is None and composed.observed is not None and not composed.observed.all()
    kept = composed.observed  # the observed cells are the same, with the same bounds
    assert np.array_equal(composed.cells[kept], shown_only.cells)
    assert np.array_equal(composed.upper[kept], shown_only.upper)
    values = np.random.default_rng(seed).random((model.num_states, 3))
    high = [pair_expectations(x, values, np.ones(3), maximize=True) for x in (composed, shown_only)]
    low = [pair_expectations(x, values, np.zeros(3), maximize=False) for x in (composed, shown_only)]
    assert np.all(high[0] <= high[1] + 1e-12) and np.all(low[0] >= low[1] - 1e-12)
    assert np.any(high[0] < high[1] - 1e-6) and np.any(low[0] > low[1] + 1e-6)


def test_a_stream_counts_all_but_the_first_sixteenth_of_its_largest_window() -> None:
    class Solo:
        possible_agents = ["a"]

        def state_parts(self, s):
            return (s,)

        def factor_keys(self, s, a):
            return ((0, a[0]),)

    log = [(0, (0,), {0: 30, 1: 10}), (0, (0,), {0: 60, 2: 3})]  # 103 draws of one stream
    sets = factor_sets(log, Solo(), 0.05, seed=1)
    only = sets[(0, (0, 0))]
    assert window_size(window_index(103)) == 90 == int(2 ** (3 + 14 / 4))  # the next, ⌊2^(3 + 15/4)⌋ = 107 > 103
    assert only.heldout == 90 - 5  # cells from draws 0-4, masses from 5-89
    assert set(only.cells) == {0, 1}  # the first 5 draws are the first batch's: part 2 comes later
    assert factor_sets(log, Solo(), 0.05, seed=1) == sets  # the order inside a cut batch is drawn the same way
    assert all(lo <= f <= hi for lo, hi, f in only.cells.values())
    short = factor_sets([(0, (0,), {0: 7})], Solo(), 0.05, seed=1)[(0, (0, 0))]
    assert short.cells == {} and short.rest_upper == 1.0 and short.heldout == 0


@given(total=st.integers(1, 10**12))
def test_a_stream_of_n_draws_uses_the_largest_window_up_to_n_and_counts_most_of_it(total: int) -> None:
    k = window_index(total)
    if total < 8:
        assert k == -1
        return
    assert window_size(k) <= total < window_size(k + 1)
    assert window_size(k + 1) > window_size(k) >= 8 * 2 ** (k / 4) - 1
    counted = window_size(k) - window_size(k) // 16  # the draws after those that fix the cells
    assert counted >= 0.75 * total


def test_the_windows_failure_shares_sum_to_at_most_one() -> None:
    shares = sum(1.0 / ((k + 1) * (k + 2)) for k in range(100_000))
    assert shares <= 1.0 and shares > 1.0 - 1e-4


def test_a_declared_factorization_is_checked_against_the_model() -> None:
    assert factorization_test(FactoredTableGame(3)) > 0
    assert factorization_test(games.scenario("single-lane", 1).game) == 125 * 8
    assert factorization_test(games.scenario("intersection", 1).game) == 48 * 8
    with pytest.raises(AssertionError, match="does not determine it|does not factor"):
        factorization_test(FactoredTableGame(3, coupled=True))


@settings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), parts=st.sampled_from([3, 4]))
def test_a_search_on_a_factored_game_is_certified_soundly(seed: int, parts: int) -> None:
    game = FactoredTableGame(seed, parts=parts, horizon=4, rare=0.03)
    result = high_nash_search(game, game.specs(), seed=seed)
    assert result.certificate is not None and "pooled" in result.certificate["method"]
    exact = exact_scores(game, game.specs(), result.policy)
    assert exact.epsilon_min <= result.epsilon_bound + 1e-9
    for name, part in result.certificate["agents"].items():
        assert part["J_lower"] <= exact.scores[name] + 1e-9
    assert Counter(result.samples) and result.samples["total"] >= result.samples["estimation"]


@settings(max_examples=15, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), cuts=st.lists(st.integers(1, 40), min_size=1, max_size=6))
def test_sets_kept_up_to_date_as_the_log_grows_equal_sets_built_at_once(seed: int, cuts: list[int]) -> None:
    from marl_spec.certificate.factored import FactorStreams

    game = FactoredTableGame(seed, rare=0.03)
    gen = np.random.default_rng(seed)
    states = [(x0, x1) for x0 in range(3) for x1 in range(3)]
    log = []
    for _ in range(60):
        s = states[int(gen.integers(len(states)))]
        a = (int(gen.integers(2)), int(gen.integers(2)))
        log.append((s, a, game.sample_transitions(s, a, int(gen.integers(1, 200)))))
    growing = FactorStreams(game)
    end = 0
    for cut in cuts:  # the log grows in pieces; each time its sets are read
        end = min(len(log), end + cut)
        growing.update(log[:end])
        growing.sets(0.05, seed=seed)
    growing.update(log)
    assert growing.sets(0.05, seed=seed) == factor_sets(log, game, 0.05, seed=seed)
