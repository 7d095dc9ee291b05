"""Robust punishment values: against a brute-force LP recursion, exact on point sets, sound on sampled ones."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from marl_spec.certificate.confidence import ConfidenceSets, confidence_sets
from marl_spec.certificate.robust_dp import value_bounds_of_machine
from marl_spec.certificate.robust_punishment import robust_punisher_values, robust_punishment_games
from marl_spec.markov.empirical import EmpiricalGame
from marl_spec.markov.estimate import bfs_estimate, exact_model
from marl_spec.markov.sampler import Sampler
from marl_spec.nash.matrix_game import ZeroSumSolver
from marl_spec.nash.punishment import PunishmentGames
from marl_spec.spectrl.reward_machine import reward_machine

from .random_games import TableGame


def _sampled(
    seed: int, k: int, *, states: int = 2, horizon: int = 3, rare: float = 0.0
) -> tuple[TableGame, PunishmentGames, ConfidenceSets]:
    game = TableGame(seed, states=states, branching=2, horizon=horizon, rare=rare)
    model = bfs_estimate(Sampler(game, rng=np.random.default_rng(seed)), samples_per_pair=k, horizon=game.horizon,
                         split=max(1, k // 10))
    machines = [reward_machine(game.specs()[a]) for a in game.possible_agents]
    return game, PunishmentGames.solve(model, machines, ZeroSumSolver()), confidence_sets(model, 0.05)


def _lp_max(v: np.ndarray, lo: np.ndarray, hi: np.ndarray, freq: np.ndarray | None, radius: float | None) -> float:
    """max Σ x v over box ∩ simplex, and (where the sets have one) over L1 ball ∩ simplex: the smaller."""
    k = len(v)
    box = linprog(-v, A_eq=np.ones((1, k)), b_eq=[1.0], bounds=list(zip(lo, hi)), method="highs")
    assert box.status == 0
    best = -box.fun
    if freq is not None and radius is not None and np.isfinite(radius):
        c = np.concatenate([-v, np.zeros(k)])
        a_ub = np.block([[np.eye(k), -np.eye(k)], [-np.eye(k), -np.eye(k)], [np.zeros((1, k)), np.ones((1, k))]])
        ball = linprog(c, A_ub=a_ub, b_ub=np.concatenate([freq, -freq, [radius]]),
                       A_eq=np.concatenate([np.ones(k), np.zeros(k)])[None, :], b_eq=[1.0],
                       bounds=[(0, 1)] * k + [(0, None)] * k, method="highs")
        assert ball.status == 0
        best = min(best, -ball.fun)
    return float(best)


def _lp_value(m: np.ndarray) -> float:
    """max_x min_y xᵀ M y as the coalition's LP: min z s.t. M y ≤ z, y in the simplex."""
    rows, cols = m.shape
    res = linprog(np.r_[np.zeros(cols), 1.0], A_ub=np.c_[m, -np.ones(rows)], b_ub=np.zeros(rows),
                  A_eq=np.r_[np.ones(cols), 0.0][None, :], b_eq=[1.0], bounds=[(0, None)] * cols + [(None, None)],
                  method="highs")
    assert res.status == 0
    return float(res.fun)


def brute_force_values(games: PunishmentGames, sets: ConfidenceSets, agent: int) -> np.ndarray:
    """Ū by the recursion of ``certificate.robust_punishment`` written out with one LP per entry."""
    model, rm = games.model, games.machines[agent]
    labels = rm.labels_of(model.states)
    _, hi = value_bounds_of_machine(rm)
    sizes = model.action_sizes
    num_s, num_q, num_a = model.num_states, rm.size, model.num_joint_actions
    values = np.zeros((model.horizon + 1, num_s, num_q))
    for s in range(num_s):
        for q in range(num_q):
            values[model.horizon, s, q] = rm.reward_table[q, labels[s]]
    for t in range(model.horizon - 1, -1, -1):
        for s in range(num_s):
            for q in range(num_q):
                q2 = int(rm.table[q, labels[s]])
                w = np.zeros(num_a)
                for a in range(num_a):
                    i = s * num_a + a
                    cells = sets.cells[sets.ptr[i] : sets.ptr[i + 1]]
                    v = np.r_[values[t + 1, cells, q2], hi[q2]]
                    lo = np.r_[sets.lower[sets.ptr[i] : sets.ptr[i + 1]], sets.rest_lower[i]]
                    up = np.r_[sets.upper[sets.ptr[i] : sets.ptr[i + 1]], sets.rest_upper[i]]
                    freq = (
                        None
                        if sets.freq is None
                        else np.r_[sets.freq[sets.ptr[i] : sets.ptr[i + 1]], sets.rest_freq[i]]
                    )
                    radius = None if sets.radius is None else float(sets.radius[i])
                    w[a] = _lp_max(v, lo, up, freq, radius)
                m = w.reshape(sizes)  # rows: agent 0's actions, columns: agent 1's
                m = m if agent == 0 else m.T
                values[t, s, q] = rm.reward_table[q, labels[s]] + _lp_value(m)
    return values


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), k=st.sampled_from([10, 40, 200]), agent=st.sampled_from([0, 1]))
def test_robust_values_match_brute_force_on_two_states(seed: int, k: int, agent: int) -> None:
    _, games, sets = _sampled(seed, k)
    got = robust_punisher_values(games, sets, agent)
    want = brute_force_values(games, sets, agent)
    assert got.values == pytest.approx(want, abs=1e-7)


def point_sets(model: EmpiricalGame) -> ConfidenceSets:
    """Sets that are M's points (l = u = P, nothing in the rest cell), for an exact model."""
    ptr, cells, probs = [0], [], []
    for row_next, row_counts in zip(model.next_states, model.counts):
        for nxt, cnt in zip(row_next, row_counts):
            cells += nxt.tolist()
            probs += (np.asarray(cnt, dtype=float) / float(np.sum(cnt))).tolist()
            ptr.append(len(cells))
    n = len(ptr) - 1
    prob = np.array(probs)
    return ConfidenceSets(np.array(ptr), np.array(cells, dtype=np.int64), prob, prob, np.zeros(n), np.zeros(n),
                          np.ones(n, dtype=np.int64), 0.0, None)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000))
def test_point_sets_give_the_point_min_max(seed: int) -> None:
    """Sets that are the true model's points: the robust values are the min-max values of M."""
    game = TableGame(seed, states=4, branching=3, horizon=3)
    model = exact_model(Sampler(game, rng=np.random.default_rng(seed)), horizon=game.horizon)
    machines = [reward_machine(game.specs()[a]) for a in game.possible_agents]
    point = PunishmentGames.solve(model, machines, ZeroSumSolver())
    robust = robust_punishment_games(point, point_sets(model))
    for p_top, r_top in zip(point.tops, robust.tops):
        assert r_top.values == pytest.approx(p_top.values, abs=1e-9)


def true_value_against(game: TableGame, games: PunishmentGames, top, agent: int) -> np.ndarray:
    """j's best-response value against τ̄ = ``top``'s strategies on the TRUE model, per (t, s, q) of M̃;
    a successor outside M̃ (τ̄ is not defined there) is valued at the most any run from q' is worth."""
    model, rm = games.model, games.machines[agent]
    labels = rm.labels_of(model.states)
    _, hi = value_bounds_of_machine(rm)
    num_s, num_q = model.num_states, rm.size
    sizes = model.action_sizes
    values = np.zeros((model.horizon + 1, num_s, num_q))
    for s in range(num_s):
        values[model.horizon, s] = rm.reward_table[:, labels[s]]
    for t in range(model.horizon - 1, -1, -1):
        for s in range(num_s):
            for q in range(num_q):
                q2 = int(rm.table[q, labels[s]])
                tau = top.strategy(t, s, q)
                best = -np.inf
                for aj in range(sizes[agent]):
                    total = 0.0
                    for (ac,), y in tau.items():
                        joint = (aj, ac) if agent == 0 else (ac, aj)
                        for succ, prob in game.transition_distribution(model.states[s], joint).items():
                            i = model.index.get(succ)
                            total += y * prob * (hi[q2] if i is None else values[t + 1, i, q2])
                    best = max(best, total)
                values[t, s, q] = rm.reward_table[q, labels[s]] + best
    return values


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), k=st.sampled_from([10, 50, 300]))
def test_robust_values_bound_the_true_value_of_the_robust_punishment(seed: int, k: int) -> None:
    """On (★) (expected: always; allowed: rate ≤ p), j's true best response against τ̄ is worth at most Ū,
    at every step, state and reward-machine state (rare successors included, some never drawn)."""
    game, games, sets = _sampled(seed, k, states=4, rare=0.04)
    robust = robust_punishment_games(games, sets)
    for agent, top in enumerate(robust.tops):
        assert np.all(top.values >= true_value_against(game, games, top, agent) - 1e-9)


def test_sets_of_another_model_are_refused() -> None:
    _, games, _ = _sampled(3, 20)
    _, _, other = _sampled(4, 20, states=4)
    with pytest.raises(ValueError, match="sets of another model"):
        robust_punishment_games(games, other)
