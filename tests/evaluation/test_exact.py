"""The vectorized exact DP (marl_spec.evaluation.exact) against a direct reference DP over (s, memory, q, t).

The reference below is the recurrence of the module docstring written out node by node with
dicts and no sharing: slow, obviously right. It is the oracle for the matrix form, on real
HIGHNASHSEARCH policies (mixed punishments included) and on random stochastic, time-dependent
policies whose memory records the joint action (``memory_ignores_time`` false).
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import games
from marl_spec.evaluation import exact_best_response, exact_scores
from marl_spec.markov.sampler import joint_actions_of
from marl_spec.search import high_nash_search
from marl_spec.spectrl.reward_machine import reward_machine

from ..toy_games import SPECS, TwoBits


def reference_values(game: Any, spec: Any, policy: Any, i: int) -> tuple[float, float]:
    """(J_i(π), J_i(π₋ᵢ, br_i(π))) by recursion over (t, s, memory, q) with memoization only."""
    value, _ = reference(game, spec, policy, i)
    s0 = game.initial_state if getattr(game, "initial_state", None) is not None else (game.reset(), game.snapshot())[1]
    return value(0, s0, policy.initial_memory(), reward_machine(spec).initial)


def reference(game: Any, spec: Any, policy: Any, i: int) -> tuple[Any, Any]:
    """The reference recursion: value(t, s, mem, q) = (V, V^br) and q_br(t, s, mem, q) = Q^br(·)."""
    _, sizes = joint_actions_of(game)
    rm = reward_machine(spec)
    horizon = int(game.horizon)
    memo: dict[tuple[Any, ...], tuple[float, float]] = {}

    def value(t: int, s: Any, mem: Hashable, q: int) -> tuple[float, float]:
        key = (t, s, mem, q)
        if key in memo:
            return memo[key]
        lab = rm.label(s)
        r = float(rm.reward_table[q, lab])
        if t == horizon:
            memo[key] = (r, r)
            return r, r
        q2 = int(rm.table[q, lab])
        dist = policy.action_distribution(mem, s, t)
        on = sum(
            pa * ps * value(t + 1, s2, policy.next_memory(mem, s, a, s2, t), q2)[0]
            for a, pa in dist.items()
            for s2, ps in game.transition_distribution(s, a).items()
        )
        others: dict[tuple[int, ...], float] = {}
        for a, pa in dist.items():
            others[a[:i] + a[i + 1 :]] = others.get(a[:i] + a[i + 1 :], 0.0) + pa
        best = max(q_br(t, s, mem, q)) - r
        memo[key] = (r + on, r + best)
        return memo[key]

    def q_br(t: int, s: Any, mem: Hashable, q: int) -> list[float]:
        lab = rm.label(s)
        r, q2 = float(rm.reward_table[q, lab]), int(rm.table[q, lab])
        others: dict[tuple[int, ...], float] = {}
        for a, pa in policy.action_distribution(mem, s, t).items():
            others[a[:i] + a[i + 1 :]] = others.get(a[:i] + a[i + 1 :], 0.0) + pa
        out = []
        for ai in range(sizes[i]):
            val = 0.0
            for rest, pr in others.items():
                joint = rest[:i] + (ai,) + rest[i:]
                for s2, ps in game.transition_distribution(s, joint).items():
                    val += pr * ps * value(t + 1, s2, policy.next_memory(mem, s, joint, s2, t), q2)[1]
            out.append(r + val)
        return out

    return value, q_br


def assert_matches_reference(game: Any, specs: Any, policy: Any) -> None:
    ev = exact_scores(game, specs, policy)
    agents, _ = joint_actions_of(game)
    for i, agent in enumerate(agents):
        on, br = reference_values(game, specs[agent], policy, i)
        assert ev.scores[str(agent)] == pytest.approx(on, abs=1e-9)
        assert ev.best_response[str(agent)] == pytest.approx(br, abs=1e-9)
        assert exact_best_response(game, specs[agent], policy, agent).value == pytest.approx(br, abs=1e-9)


@pytest.fixture(scope="module", params=[("single-lane", 4, 1), ("intersection", 1, 3)], ids=["pure", "mixed"])
def search_result(request: pytest.FixtureRequest) -> Any:
    """HIGHNASHSEARCH policies with pure (Single Lane φ4) and mixed (Intersection φ1) punishments."""
    game, k, seed = request.param
    sc = games.scenario(game, k)
    for attempt in range(seed, seed + 4):  # (with these small budgets a seed may find no equilibrium)
        result = high_nash_search(sc.game, sc.specs, seed=attempt, edge_steps=3000, rollouts=100, samples_per_pair=200,
                                  candidates="paths")
        if result.found:
            break
    assert result.found and result.policy.all_pure == (request.param[0] == "single-lane")
    return sc, result


def test_matches_reference_on_high_nash_policies(search_result: Any) -> None:
    sc, result = search_result
    assert_matches_reference(sc.game, sc.specs, result.policy)


def test_batch_memory_updates_equal_single_ones(search_result: Any) -> None:
    sc, result = search_result
    policy, game = result.policy, sc.game
    rng = np.random.default_rng(0)
    _, sizes = joint_actions_of(game)
    checked = 0
    for _ in range(20):
        s, mem = game.initial_state, policy.initial_memory()
        for t in range(game.horizon):
            joint = (
                tuple(int(rng.integers(n)) for n in sizes)
                if rng.random() < 0.2
                else next(iter(policy.action_distribution(mem, s, t)))
            )
            nexts = list(game.transition_distribution(s, joint))
            batch = policy.next_memories(mem, s, joint, nexts, t)
            assert batch == [policy.next_memory(mem, s, joint, s2, t) for s2 in nexts]
            checked += len(nexts)
            s2 = nexts[int(rng.integers(len(nexts)))]
            s, mem = s2, batch[nexts.index(s2)]
    assert checked > 100


def test_best_response_values_match_reference_along_deviating_rollouts(search_result: Any) -> None:
    # Q^br at the nodes a rollout meets while the deviator plays at random (sinks of φ_i included)
    sc, result = search_result
    game, policy = sc.game, result.policy
    agents, sizes = joint_actions_of(game)
    rng = np.random.default_rng(1)
    checked, absorbing = 0, 0
    for i, agent in enumerate(agents):
        br = exact_best_response(game, sc.specs[agent], policy, agent)
        _, q_br = reference(game, sc.specs[agent], policy, i)
        sink = np.all(br.machine.table == np.arange(br.machine.num_states)[:, None], axis=1)
        for _ in range(8):
            s, mem, q = game.initial_state, policy.initial_memory(), br.machine.initial
            for t in range(game.horizon):
                assert br.values(t, s, mem, q) == pytest.approx(q_br(t, s, mem, q), abs=1e-9)
                checked, absorbing = checked + 1, absorbing + int(sink[q])
                joint = list(next(iter(policy.action_distribution(mem, s, t))))
                joint[i] = int(rng.integers(sizes[i])) if rng.random() < 0.3 else joint[i]
                nexts = game.transition_distribution(s, tuple(joint))
                s2 = list(nexts)[int(rng.choice(len(nexts), p=list(nexts.values())))]
                mem, q, s = policy.next_memory(mem, s, tuple(joint), s2, t), br.machine.transition(q, s), s2
    assert checked > 100 and absorbing > 0  # nodes past the sink (never expanded) were checked too
    with pytest.raises(KeyError):
        br.values(0, ("a state no rollout meets",), policy.initial_memory(), br.machine.initial)
    for q in range(br.machine.num_states):  # at t = 0 the machine has read nothing: only q₀ is reachable
        if q != br.machine.initial and not sink[q]:
            with pytest.raises(KeyError):
                br.values(0, game.initial_state, policy.initial_memory(), q)


class RandomPolicy:
    """A stochastic, time-dependent policy whose memory is the last joint action and t mod 2."""

    def __init__(self, seed: int) -> None:
        self.agents = ["a0", "a1"]
        self.rng_seed = seed
        self.table: dict[tuple[Any, ...], dict[tuple[int, int], float]] = {}

    def initial_memory(self) -> Hashable:
        return None

    def action_distribution(self, memory: Hashable, state: Any, t: int) -> dict[tuple[int, int], float]:
        key = (memory, state, t)
        if key not in self.table:
            rng = np.random.default_rng([self.rng_seed, hash(key) % (2**32)])
            support = [(a, b) for a in range(2) for b in range(2) if rng.random() < 0.6] or [(0, 0)]
            weights = rng.random(len(support))
            self.table[key] = {a: float(w / weights.sum()) for a, w in zip(support, weights)}
        return self.table[key]

    def next_memory(self, memory: Hashable, state: Any, joint_action: Any, next_state: Any, t: int) -> Hashable:
        return (tuple(joint_action), t % 2)


class StateMemoryPolicy(RandomPolicy):
    """RandomPolicy whose memory reads s_{t+1} (successors of one joint action have different
    memories) and ignores t (one step matrix serves every step)."""

    memory_ignores_time = True

    def next_memory(self, memory: Hashable, state: Any, joint_action: Any, next_state: Any, t: int) -> Hashable:
        return (tuple(joint_action), next_state)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000))
def test_matches_reference_on_random_time_dependent_policies(seed: int) -> None:
    game = TwoBits()
    game.horizon = 3
    assert_matches_reference(game, SPECS, RandomPolicy(seed))


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 4))
def test_matches_reference_on_random_policies_with_state_memories(seed: int, horizon: int) -> None:
    game = TwoBits()
    game.horizon = horizon
    assert_matches_reference(game, SPECS, StateMemoryPolicy(seed))


def test_progress_counts_every_step_of_both_passes() -> None:
    calls: list[tuple[str, int, int]] = []
    game = TwoBits()
    game.horizon = 3
    ev = exact_scores(game, SPECS, RandomPolicy(7), on_progress=lambda *c: calls.append(c))
    total = 2 * 3 * 2  # forward and backward, H steps each, per agent
    assert [c[1] for c in calls] == list(range(total + 1)) and {c[0] for c in calls} == {"exact evaluation"}
    assert all(c[2] == total for c in calls) and ev.method == "exact"
    with pytest.raises(ValueError, match="on_progress"):
        exact_scores(game, SPECS, RandomPolicy(7), on_progress=3)
