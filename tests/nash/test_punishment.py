"""VERIFYNASH's values (``nash.punishment``) against a brute-force solution of the punishment game.

The reference solves ℳ̃_j^π of Thm. 6.8 by plain recursion over (t, s, memory, q⃗) with dicts and no
sharing. Before anyone deviates everybody plays σ; at any step j may play another action (the
others still play σ at that step, as they have not seen it yet), after which the coalition plays
the min-max strategy of the deviated game on M̃ × ℛ_j. Every stage game of the deviated game is
solved by the deviator's own LP (max v s.t. Mᵀx ≥ v), not by the coalition's LP the library solves.
"""

from __future__ import annotations

import functools
from collections.abc import Hashable
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from marl_spec.markov.empirical import EmpiricalGame
from marl_spec.markov.estimate import bfs_estimate, exact_model
from marl_spec.markov.sampler import Sampler
from marl_spec.nash.matrix_game import ZeroSumSolver
from marl_spec.nash.punishment import PunishmentGames, deviation_values, punishment_tables, support_graph
from marl_spec.policy import INITIAL_MEMORY, ReadsNext
from marl_spec.spectrl.reward_machine import RewardMachine, reward_machine

from ..certificate.random_games import HashedPlan, TableGame


def deviator_value(m: np.ndarray) -> float:
    """max_x min_y xᵀ M y for the row player (the deviator), by its own LP."""
    rows, cols = m.shape
    cost = np.zeros(rows + 1)
    cost[-1] = -1.0
    a_ub = np.hstack([-m.T, np.ones((cols, 1))])
    a_eq = np.concatenate([np.ones(rows), [0.0]])[None, :]
    res = linprog(cost, A_ub=a_ub, b_ub=np.zeros(cols), A_eq=a_eq, b_eq=[1.0],
                  bounds=[(0, None)] * rows + [(None, None)], method="highs")
    assert res.status == 0
    return float(-res.fun)


class Reference:
    """ℳ̃_j^π's values by recursion: ``deviated(j, t, s, q)`` = V^⊤_t, ``follow`` = Ĵ_j, ``best`` = dev_j."""

    def __init__(self, model: EmpiricalGame, policy: HashedPlan, machines: list[RewardMachine]) -> None:
        self.model, self.policy, self.machines = model, policy, machines
        self.sizes = model.action_sizes
        self.deviated = functools.cache(self._deviated)
        self.follow = functools.cache(self._follow)
        self.best = functools.cache(self._best)

    def _step(self, j: int, q: int, s: Any) -> tuple[float, int]:
        rm = self.machines[j]
        lab = rm.label(s)
        return float(rm.reward_table[q, lab]), int(rm.table[q, lab])

    def _joint(self, j: int, own: int, others: tuple[int, ...]) -> tuple[int, ...]:
        joint = list(others)
        joint.insert(j, own)
        return tuple(joint)

    def _deviated(self, j: int, t: int, s: Any, q: int) -> float:
        r, q2 = self._step(j, q, s)
        if t == self.model.horizon:
            return r
        coalition = list(np.ndindex(*[n for k, n in enumerate(self.sizes) if k != j]))
        m = np.array([[sum(p * self.deviated(j, t + 1, s2, q2)
                           for s2, p in self.model.probabilities(s, self._joint(j, a, c)).items())
                       for c in coalition] for a in range(self.sizes[j])])
        return r + deviator_value(m)

    def _sigma(self, memory: Hashable, s: Any) -> tuple[int, ...]:
        return self.policy.joint_actions[self.policy.action_index(memory, s)]

    def _next(self, qs: tuple[int, ...], s: Any) -> tuple[tuple[float, ...], tuple[int, ...]]:
        steps = [self._step(i, q, s) for i, q in enumerate(qs)]
        return tuple(r for r, _ in steps), tuple(q2 for _, q2 in steps)

    def _follow(self, j: int, t: int, s: Any, memory: Hashable, qs: tuple[int, ...]) -> float:
        rewards, qs2 = self._next(qs, s)
        if t == self.model.horizon:
            return rewards[j]
        a = self._sigma(memory, s)
        return rewards[j] + sum(p * self.follow(j, t + 1, s2, self.policy.advance(memory, s, s2), qs2)
                                for s2, p in self.model.probabilities(s, a).items())

    def _best(self, j: int, t: int, s: Any, memory: Hashable, qs: tuple[int, ...]) -> float:
        rewards, qs2 = self._next(qs, s)
        if t == self.model.horizon:
            return rewards[j]
        a = self._sigma(memory, s)
        keep = sum(p * self.best(j, t + 1, s2, self.policy.advance(memory, s, s2), qs2)
                   for s2, p in self.model.probabilities(s, a).items())
        others = a[:j] + a[j + 1 :]
        deviate = [sum(p * self.deviated(j, t + 1, s2, qs2[j])
                       for s2, p in self.model.probabilities(s, self._joint(j, alt, others)).items())
                   for alt in range(self.sizes[j]) if alt != a[j]]
        return rewards[j] + max([keep, *deviate])

    def root(self, fn: Any, j: int) -> float:
        s0 = self.model.states[0]
        return fn(j, 0, s0, self.policy.read_first(INITIAL_MEMORY, s0), tuple(rm.initial for rm in self.machines))


def _setting(seed: int, actions: int, estimated: bool) -> tuple[EmpiricalGame, HashedPlan, list[RewardMachine]]:
    game = TableGame(seed, states=4, actions=actions, branching=3, horizon=3)
    sampler = Sampler(game, rng=np.random.default_rng(seed))
    if estimated:
        model = bfs_estimate(sampler, samples_per_pair=7, horizon=game.horizon)
    else:
        model = exact_model(sampler, horizon=game.horizon)
    specs = game.specs()
    return model, HashedPlan(seed, actions), [reward_machine(specs[a]) for a in game.possible_agents]


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), actions=st.sampled_from([2, 3]), estimated=st.booleans())
def test_deviation_values_are_the_brute_force_min_max(seed: int, actions: int, estimated: bool) -> None:
    model, plan, machines = _setting(seed, actions, estimated)
    punishment = PunishmentGames.solve(model, machines, ZeroSumSolver())
    graph = support_graph(model, plan, machines, punishment.labels)
    devs, scores = deviation_values(graph, model, punishment.deviated_values)
    ref = Reference(model, plan, machines)
    for j, rm in enumerate(machines):
        assert scores[j] == pytest.approx(ref.root(ref.follow, j), abs=1e-9)
        assert devs[j] == pytest.approx(ref.root(ref.best, j), abs=1e-9)
        assert devs[j] >= scores[j] - 1e-12  # following σ is one of j's strategies
        v_top = punishment.deviated_values[j].values[0, 0, rm.initial]
        assert v_top == pytest.approx(ref.deviated(j, 0, model.states[0], rm.initial), abs=1e-9)


@pytest.mark.parametrize("seed", [2, 4])
def test_the_coalition_strategies_hold_the_deviator_to_its_min_max_value(seed: int) -> None:
    model, plan, machines = _setting(seed, 3, False)
    punishment = PunishmentGames.solve(model, machines, ZeroSumSolver())
    graph = support_graph(model, plan, machines, punishment.labels)
    tables = punishment_tables(graph, model, punishment.deviated_values)
    ref = Reference(model, plan, machines)
    assert all(tables) and any(v.mixed for v in punishment.deviated_values)  # mixed punishments among them
    assert 0.0 < ref.root(ref.best, 0) < 1.0  # a game where punishing matters
    for j, table in enumerate(tables):
        for (t, s, q), strategy in table.items():
            state = model.states[s]
            assert sum(strategy.values()) == pytest.approx(1.0)
            r, q2 = ref._step(j, q, state)
            against = [  # j's value of each own action against τ[j](t, s, q), then punished from t + 1
                sum(p_c * p * ref.deviated(j, t + 1, s2, q2) for c, p_c in strategy.items()
                    for s2, p in model.probabilities(state, ref._joint(j, a, c)).items())
                for a in range(model.action_sizes[j])
            ]
            assert r + max(against) == pytest.approx(ref.deviated(j, t, state, q), abs=1e-9)


class _ReadingPlan(HashedPlan):
    """``HashedPlan`` with α on the next state alone (its α never reads the current state)."""

    def read_next(self, memory: Hashable, next_state: Any) -> Hashable:
        return self.advance(memory, None, next_state)


def test_a_policy_that_reads_the_next_state_alone_gets_the_same_values() -> None:
    model, plan, machines = _setting(5, 2, True)
    reading = _ReadingPlan(5, 2)
    assert isinstance(reading, ReadsNext) and not isinstance(plan, ReadsNext)
    punishment = PunishmentGames.solve(model, machines, ZeroSumSolver())
    plain = support_graph(model, plan, machines, punishment.labels)
    fast = support_graph(model, reading, machines, punishment.labels)
    assert deviation_values(plain, model, punishment.deviated_values) == deviation_values(
        fast, model, punishment.deviated_values)
    assert [len(s) for s in plain.state] == [len(s) for s in fast.state]
