"""Min-max value iteration (§6.5.4) on tiny hand-built zero-sum Markov games."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from marl_spec import achieve, reward_machine
from marl_spec.markov.empirical import EmpiricalGame
from marl_spec.nash.minmax import solve_deviated_game
from marl_spec.spectrl.predicates import Atom

goal = Atom("goal", lambda s: 1.0 if s == 2 else -1.0)


def _model(transitions: dict[int, dict[tuple[int, int], dict[int, float]]], horizon: int) -> EmpiricalGame:
    """An EmpiricalGame over states 0..n-1 with two players (2 actions each); counts = probs × 1000."""
    n = len(transitions)
    joint = list(itertools.product(range(2), range(2)))
    nxt, cnt = [], []
    for s in range(n):
        row_n, row_c = [], []
        for a in joint:
            dist = transitions[s][a]
            keys = sorted(dist)
            row_n.append(np.array(keys, dtype=np.int64))
            row_c.append(np.array([round(dist[k] * 1000) for k in keys], dtype=np.int64))
        nxt.append(row_n)
        cnt.append(row_c)
    return EmpiricalGame(["dev", "pun"], (2, 2), joint, list(range(n)), horizon, 1000, nxt, cnt, 0)


def _turn_based() -> dict[int, dict[tuple[int, int], dict[int, float]]]:
    # state 0: the deviator picks 1 (safe, to 1) or 0 (gamble: goal w.p. 0.3, else trap 3)
    # state 1: the coalition picks: action 0 sends to goal w.p. 0.8, action 1 w.p. 0.4 (else trap)
    # 2 (goal) and 3 (trap) absorb
    t: dict[int, dict[tuple[int, int], dict[int, float]]] = {s: {} for s in range(4)}
    for a, b in itertools.product(range(2), range(2)):
        t[0][(a, b)] = {1: 1.0} if a == 1 else {2: 0.3, 3: 0.7}
        t[1][(a, b)] = {2: 0.8, 3: 0.2} if b == 0 else {2: 0.4, 3: 0.6}
        t[2][(a, b)] = {2: 1.0}
        t[3][(a, b)] = {3: 1.0}
    return t


def _play(model: EmpiricalGame, rm, horizon: int, choice: dict) -> float:  # noqa: ANN001
    """The deviator's expected total reward from (s0, q0) at t = 0 when (t, s, q) → ``choice``'s
    joint action (default (0, 0)), by forward DP over distributions."""
    dist = {(0, rm.initial): 1.0}
    total = 0.0
    for t in range(horizon + 1):
        new: dict[tuple[int, int], float] = {}
        for (s, q), p in dist.items():
            total += p * rm.reward(q, s)
            if t == horizon:
                continue
            for s2, ps in model.probabilities(s, choice.get((t, s, q), (0, 0))).items():
                key = (s2, rm.transition(q, s))
                new[key] = new.get(key, 0.0) + p * ps
        dist = new
    return total


def _min_max(model: EmpiricalGame, rm, horizon: int, points: list) -> float:  # noqa: ANN001
    """min over the coalition's choices at ``points`` of max over the deviator's (deterministic)."""
    best = np.inf
    for pun in itertools.product(range(2), repeat=len(points)):
        worst = max(
            _play(model, rm, horizon, {pt: (d, c) for pt, d, c in zip(points, dev, pun)})
            for dev in itertools.product(range(2), repeat=len(points))
        )
        best = min(best, worst)
    return best


def _brute_force(model: EmpiricalGame, rm, horizon: int) -> float:  # noqa: ANN001
    """min over deterministic coalition policies of max over deterministic deviator policies."""
    points = [(t, s, q) for t in range(horizon) for s in range(model.num_states) for q in range(rm.size)]
    return _min_max(model, rm, horizon, points)


def test_value_iteration_equals_brute_force_on_turn_based_game() -> None:
    horizon = 2
    model = _model(_turn_based(), horizon)
    rm = reward_machine(achieve(goal))
    top = solve_deviated_game(model, rm, agent=0)
    # by hand: at t=0 in state 0, the safe move leads to state 1 where the coalition picks 0.4 → 0.4;
    # the gamble gives 0.3 → the deviator takes the safe move: value 0.4
    assert top.values[0, 0, rm.initial] == pytest.approx(0.4)
    # full enumeration over every (t, s, q) is 2^16 policies per side at H = 2: enumerate the
    # decision points reachable from s0 instead (elsewhere no choice changes the value)
    assert top.values[0, 0, rm.initial] == pytest.approx(_brute_force_small(model, rm, horizon))
    assert top.strategy(1, 1, rm.initial) == {(1,): 1.0}  # the coalition punishes with the 0.4 branch


def _brute_force_small(model: EmpiricalGame, rm, horizon: int) -> float:  # noqa: ANN001
    """Brute force over deterministic Markov policies on the states actually reachable."""
    q0 = rm.initial
    return _min_max(model, rm, horizon, [(0, 0, q0), (1, 1, q0)])  # the only choices that matter within H = 2


def test_one_shot_matching_pennies_markov_game_has_value_one_half() -> None:
    # from state 0 the goal is reached iff the two actions match: value 1/2, mixed punishment
    t: dict[int, dict[tuple[int, int], dict[int, float]]] = {s: {} for s in range(4)}
    for a, b in itertools.product(range(2), range(2)):
        t[0][(a, b)] = {2: 1.0} if a == b else {3: 1.0}
        t[1][(a, b)] = {1: 1.0}
        t[2][(a, b)] = {2: 1.0}
        t[3][(a, b)] = {3: 1.0}
    model = _model(t, horizon=1)
    rm = reward_machine(achieve(goal))
    top = solve_deviated_game(model, rm, agent=0)
    assert top.values[0, 0, rm.initial] == pytest.approx(0.5)
    strat = top.strategy(0, 0, rm.initial)
    assert strat == {(0,): pytest.approx(0.5), (1,): pytest.approx(0.5)}
    assert top.non_saddle >= 1


def test_full_brute_force_on_a_one_step_game() -> None:
    model = _model(_turn_based(), horizon=1)
    rm = reward_machine(achieve(goal))
    top = solve_deviated_game(model, rm, agent=0)
    assert top.values[0, 0, rm.initial] == pytest.approx(_brute_force(model, rm, 1))
