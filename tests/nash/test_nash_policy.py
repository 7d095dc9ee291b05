"""π ⋈ τ (``nash.nash_policy.NashPolicy``): π while nobody deviates, τ[j] once j has, and on the
true model the deviator's best response against it is worth exactly VERIFYNASH's dev_j.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import numpy as np
import pytest

from marl_spec.evaluation import exact_scores
from marl_spec.markov.estimate import exact_model
from marl_spec.markov.sampler import Sampler
from marl_spec.nash.matrix_game import ZeroSumSolver
from marl_spec.nash.nash_policy import NashPolicy
from marl_spec.nash.punishment import PunishmentGames
from marl_spec.policy import INITIAL_MEMORY, LumpedNextMemories, TracksRewardMachines
from marl_spec.search import Candidate
from marl_spec.search.verify import nash_policy_of, verify_candidate
from marl_spec.spectrl.reward_machine import reward_machine

from ..certificate.random_games import HashedPlan, TableGame

def _policy(seed: int = 4, punishments: list[dict[Any, Any]] | None = None) -> tuple[NashPolicy, HashedPlan, Any]:
    game = TableGame(seed, states=5, actions=3, horizon=3)
    specs = game.specs()
    plan = HashedPlan(seed, 3)
    machines = [reward_machine(specs[a]) for a in game.possible_agents]
    return NashPolicy(plan, machines, punishments or [{}, {}]), plan, game


def _other(action: int) -> int:
    return (action + 1) % 3


def test_nobody_deviating_is_pi_and_memory_follows_pi() -> None:
    policy, plan, game = _policy()
    memory = policy.initial_memory()
    state = 0
    pm = plan.read_first(INITIAL_MEMORY, state)
    for t, next_state in enumerate([1, 3, 2]):
        sigma = plan.action(pm, state)
        assert policy.action_distribution(memory, state, t) == {sigma: 1.0}
        memory = policy.next_memory(memory, state, sigma, next_state, t)
        assert policy.deviator(memory) is None
        pm, state = plan.advance(pm, state, next_state), next_state
        assert memory[0] == pm  # type: ignore[index]


def test_a_deviator_is_punished_by_tau_at_its_own_reward_machine_state() -> None:
    policy, plan, _ = _policy()
    state, next_state = 0, 2
    pm = plan.read_first(INITIAL_MEMORY, state)
    sigma = plan.action(pm, state)
    played = (sigma[0], _other(sigma[1]))  # a1 deviates at t = 0
    memory = policy.next_memory(policy.initial_memory(), state, played, next_state, 0)
    assert policy.deviator(memory) == "a1"
    q1 = policy.reward_machine_state(memory, 1)
    assert q1 == policy.machines[1].transition(policy.machines[1].initial, state)
    policy.punishments[1][(1, next_state, q1)] = {(0,): 0.25, (2,): 0.75}
    own = plan.action(pm, next_state)[1]  # a1's entry stays π's, from π's memory frozen at the deviation
    assert policy.action_distribution(memory, next_state, 1) == {(0, own): 0.25, (2, own): 0.75}
    assert not policy.all_pure
    # where τ has no entry (a state M̃ never reached), the coalition falls back to π
    assert policy.action_distribution(memory, 4, 2) == {plan.action(pm, 4): 1.0}
    later = policy.next_memory(memory, next_state, (2, 0), 1, 1)
    assert policy.deviator(later) == "a1" and later[0] == memory[0]  # type: ignore[index]


def test_simultaneous_deviators_go_to_the_smallest_index() -> None:
    policy, plan, _ = _policy()
    sigma = plan.action(plan.read_first(INITIAL_MEMORY, 0), 0)
    both = (_other(sigma[0]), _other(sigma[1]))
    assert policy.deviator(policy.next_memory(policy.initial_memory(), 0, both, 1, 0)) == "a0"
    as_dict = {"a0": sigma[0], "a1": both[1]}
    assert policy.deviator(policy.next_memory(policy.initial_memory(), 0, as_dict, 1, 0)) == "a1"


class _ForgettingPlan(HashedPlan):
    """A plan that says what it keeps once somebody has deviated (``PunishedMemory``)."""

    def punished_memory(self, memory: Hashable) -> Hashable:
        return (0, 0)


def test_a_plan_with_punished_memory_replaces_its_memory_at_the_deviation() -> None:
    game = TableGame(4, states=5, actions=3, horizon=3)
    specs = game.specs()
    plan = _ForgettingPlan(4, 3)
    policy = NashPolicy(plan, [reward_machine(specs[a]) for a in game.possible_agents], [{}, {}])
    sigma = plan.action(plan.read_first(INITIAL_MEMORY, 0), 0)
    memory = policy.next_memory(policy.initial_memory(), 0, (_other(sigma[0]), sigma[1]), 1, 0)
    assert memory[0] == (0, 0) and policy.deviator(memory) == "a0"  # type: ignore[index]


def test_batched_and_lumped_next_memories_agree_with_next_memory() -> None:
    policy, plan, _ = _policy()
    assert isinstance(policy, LumpedNextMemories) and isinstance(policy, TracksRewardMachines)
    sigma = plan.action(plan.read_first(INITIAL_MEMORY, 0), 0)
    start = policy.initial_memory()
    nexts = [0, 1, 2, 3, 4]
    for played in (sigma, (sigma[0], _other(sigma[1]))):
        one_by_one = [policy.next_memory(start, 0, played, s2, 0) for s2 in nexts]
        assert policy.next_memories(start, 0, played, nexts, 0) == one_by_one
        lumped = policy.lumped_next_memories(start, 0, played, nexts, 0)
        if played == sigma:
            assert lumped == one_by_one
        else:  # a1 deviated: only a1's reward-machine state is kept
            assert all(m[2] == 1 and m[1][0] == 0 and m[1][1] == o[1][1] for m, o in zip(lumped, one_by_one))


@pytest.mark.parametrize("seed", [2, 4, 9])
def test_on_the_true_model_a_best_response_to_pi_join_tau_is_worth_dev_j(seed: int) -> None:
    game = TableGame(seed, states=4, actions=3, branching=3, horizon=3)
    model = exact_model(Sampler(game, rng=np.random.default_rng(seed)), horizon=game.horizon)
    specs = game.specs()
    machines = [reward_machine(specs[a]) for a in game.possible_agents]
    punishment = PunishmentGames.solve(model, machines, ZeroSumSolver())
    verdict = verify_candidate(Candidate("test", 0, HashedPlan(seed, 3), 0.0, {}), punishment, epsilon=1.0, delta=0.0)
    policy = nash_policy_of(verdict, punishment)
    ev = exact_scores(game, specs, policy)
    for j, agent in enumerate(game.possible_agents):
        assert ev.scores[agent] == pytest.approx(verdict.scores[j], abs=1e-9)
        assert ev.best_response[agent] == pytest.approx(verdict.deviations[j], abs=1e-9)
    assert max(ev.best_response[a] - ev.scores[a] for a in game.possible_agents) > 1e-6  # deviating pays here
