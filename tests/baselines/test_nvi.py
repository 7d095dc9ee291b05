"""NVI (Alg. 7): step-game selection (BEST-NASH-GENERAL-SUM) against hand-solved games, the
worker timeout, and end-to-end runs checked exactly on the true model."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

import games
from marl_spec import DependencyNotInstalled, GameCapabilityError
from marl_spec.baselines import BaselineResult, general_sum, nash_value_iteration
from marl_spec.baselines.general_sum import StepGameSolver
from marl_spec.evaluation import exact_scores
from marl_spec.nash.normal_form import max_regret, pure_equilibria
from marl_spec.policy import policy_from_json

pygambit = pytest.importorskip("pygambit")  # the nvi extra; the test command installs it

# -- solvers injected into the worker process (module level so the worker can unpickle them) --


def _sleepy(payoffs):
    time.sleep(60)
    return []


def _failing(payoffs):
    raise RuntimeError("solver exploded")


@pytest.fixture(scope="module")
def solver():
    with StepGameSolver(timeout=10.0) as s:
        yield s


def _deviation_gain(payoffs: np.ndarray, strategies) -> float:
    return max_regret(payoffs, strategies)


# -- step-game selection -----------------------------------------------------------------------


def test_coordination_game_picks_the_higher_welfare_pure_equilibrium(solver) -> None:
    a = np.array([[1.0, 0.0], [0.0, 2.0]])  # (0,0) → (1,1), (1,1) → (2,2); miscoordination → 0
    sol = solver.solve(np.stack([a, a]))
    assert sol.distribution() == {(1, 1): 1.0}
    assert sol.values.tolist() == [2.0, 2.0]
    assert sol.complete and sol.method == "pure"
    # pygambit lists the (1,1)-payoff equilibrium first: the selection is ours
    game = pygambit.Game.from_arrays(a, a)
    first = pygambit.nash.enumpure_solve(game).equilibria[0]
    assert [float(first[s]) for s in next(iter(game.players)).strategies] == [1.0, 0.0]


def test_matching_pennies_has_value_zero_and_the_uniform_mixture(solver) -> None:
    a = np.array([[1.0, -1.0], [-1.0, 1.0]])
    sol = solver.solve(np.stack([a, -a]))
    assert sol.method == "enummixed" and sol.complete
    np.testing.assert_allclose(sol.values, [0.0, 0.0], atol=1e-12)
    for s in sol.strategies:
        np.testing.assert_allclose(s, [0.5, 0.5], atol=1e-12)
    assert sol.distribution() == pytest.approx({(0, 0): 0.25, (0, 1): 0.25, (1, 0): 0.25, (1, 1): 0.25})


def test_a_mixed_equilibrium_that_beats_every_pure_one_is_found(solver) -> None:
    # a matching-pennies block with constant sum 4 plus an outside option (2,2) → (0,0), the only
    # pure equilibrium; the mixed one on the block has welfare 4
    u1 = np.array([[3, 1, -1], [1, 3, -1], [-1, -1, 0]], dtype=float)
    u2 = np.array([[1, 3, -1], [3, 1, -1], [-1, -1, 0]], dtype=float)
    game = np.stack([u1, u2])
    assert pure_equilibria(game) == [(2, 2)]
    sol = solver.solve(game)
    assert sol.welfare == pytest.approx(4.0)
    np.testing.assert_allclose(sol.strategies[0], [0.5, 0.5, 0.0], atol=1e-12)
    assert _deviation_gain(game, sol.strategies) < 1e-9


def test_three_players_best_welfare_equilibrium_is_not_pygambits_first(solver) -> None:
    # pure coordination: all play 0 → 1 each, all play 1 → 2 each
    game = np.zeros((3, 2, 2, 2))
    game[:, 0, 0, 0] = 1.0
    game[:, 1, 1, 1] = 2.0
    sol = solver.solve(game)
    assert sol.distribution() == {(1, 1, 1): 1.0}
    assert _deviation_gain(game, sol.strategies) == 0.0
    # a generic game whose best equilibrium is mixed, the third of the three enumpoly lists
    game = np.array(
        [
            [[[-0.24, -0.49], [-0.09, 0.31]], [[-0.8, -0.24], [-0.73, 0.32]]],
            [[[0.66, -0.25], [-0.26, 0.08]], [[-0.57, -0.51], [-0.34, -0.09]]],
            [[[-0.84, 0.51], [0.16, -0.4]], [[-0.84, 0.53], [-0.74, -0.73]]],
        ]
    )
    gbt = pygambit.Game.from_arrays(*game)
    listed = pygambit.nash.enumpoly_solve(gbt, use_strategic=True).equilibria
    welfare = [sum(float(eq.payoff(p)) for p in gbt.players) for eq in listed]
    assert len(listed) == 3 and int(np.argmax(welfare)) == 2
    sol = solver.solve(game)
    assert sol.method == "enumpoly" and sol.complete
    assert sol.welfare == pytest.approx(max(welfare), abs=1e-6)
    assert _deviation_gain(game, sol.strategies) < 1e-6
    np.testing.assert_allclose(sol.strategies[0], [1.0, 0.0], atol=1e-6)


def test_an_indifferent_player_is_fixed_to_each_pure_action_in_turn(solver) -> None:
    # player 0's payoff is constant (in NVI: an agent whose outcome is decided); it selects the
    # game of players 1, 2: a0 = 0 → "pennies" with constant sum 5 (mixed only, welfare 5),
    # a0 = 1 → a prisoner's dilemma (pure (D, D), welfare 2). enumpoly would face a continuum.
    game = np.zeros((3, 2, 2, 2))
    game[1, 0], game[2, 0] = [[4, 1], [1, 4]], [[1, 4], [4, 1]]
    game[1, 1], game[2, 1] = [[3, 0], [5, 1]], [[3, 5], [0, 1]]
    sol = solver.solve(game)
    assert sol.restricted and sol.complete and sol.method == "enummixed+indifferent"
    assert sol.welfare == pytest.approx(5.0)
    np.testing.assert_allclose(sol.strategies[0], [1.0, 0.0])
    np.testing.assert_allclose(sol.strategies[1], [0.5, 0.5], atol=1e-9)
    assert _deviation_gain(game, sol.strategies) < 1e-9


def test_pure_enumeration_agrees_with_pygambit_enumpure() -> None:
    rng = np.random.default_rng(4)
    for _ in range(40):
        shape = tuple(int(m) for m in rng.integers(1, 4, size=int(rng.integers(2, 4))))
        game = rng.integers(0, 3, size=(len(shape), *shape)).astype(float)  # many ties
        gbt = pygambit.Game.from_arrays(*game)
        theirs = sorted(
            tuple(int(np.argmax([float(eq[s]) for s in p.strategies])) for p in gbt.players)
            for eq in pygambit.nash.enumpure_solve(gbt).equilibria
        )
        assert sorted(pure_equilibria(game)) == theirs


def test_constant_and_dominance_games_need_no_solver(solver) -> None:
    calls = solver.worker_calls
    assert solver.solve(np.full((3, 2, 2, 2), 0.5)).method == "constant"
    pd = np.array([[[3.0, 0.0], [5.0, 1.0]], [[3.0, 5.0], [0.0, 1.0]]])  # prisoner's dilemma
    sol = solver.solve(pd)
    assert sol.method == "dominance" and sol.distribution() == {(1, 1): 1.0}
    assert solver.worker_calls == calls
    # identical games are solved once
    solved = solver.solved
    solver.solve(pd.copy())
    assert solver.solved == solved


# -- without pygambit (the nvi extra) -----------------------------------------------------------


def test_without_pygambit_pure_and_iesds_games_are_solved_and_mixed_ones_fail_at_once(monkeypatch) -> None:
    monkeypatch.setattr(general_sum, "pygambit_available", lambda: False)
    with StepGameSolver(timeout=5.0) as s:
        coordination = np.array([[1.0, 0.0], [0.0, 2.0]])
        assert s.solve(np.stack([coordination, coordination])).method == "pure"
        pd = np.array([[[3.0, 0.0], [5.0, 1.0]], [[3.0, 5.0], [0.0, 1.0]]])
        assert s.solve(pd).method == "dominance"
        assert s.stats()["step_game_solver"] == "numpy constant/IESDS/pure"
        pennies = np.array([[1.0, -1.0], [-1.0, 1.0]])
        with pytest.raises(DependencyNotInstalled, match=r'pip install "marl-spec\[nvi\]"'):
            s.solve(np.stack([pennies, -pennies]))
        assert s.worker_calls == 0 and s.stats()["worker_starts"] == 0  # refused before any worker ran


def test_the_result_names_the_step_game_solvers_that_ran(solver) -> None:
    pennies = np.array([[1.0, -1.0], [-1.0, 1.0]])
    solver.solve(np.stack([pennies, -pennies]))
    assert solver.stats()["step_game_solver"] == "numpy constant/IESDS/pure + pygambit enummixed/enumpoly"


# -- timeouts and failures -----------------------------------------------------------------------


def test_a_hung_solver_is_cut_off_counted_and_the_fallback_used() -> None:
    pennies = np.array([[1.0, -1.0], [-1.0, 1.0]])
    with StepGameSolver(timeout=0.3, mixed_solver=_sleepy) as s:
        start = time.perf_counter()
        sol = s.solve(np.stack([pennies, -pennies]))
        assert time.perf_counter() - start < 8  # cut off (plus worker start), not 60 s
        assert not sol.complete and sol.note == "timeout"
        assert sol.method == "logit-fallback" and sol.is_equilibrium
        for strategy in sol.strategies:
            np.testing.assert_allclose(strategy, [0.5, 0.5], atol=1e-6)
        # a game with a pure equilibrium below the welfare bound: the hung search falls back to it
        chicken = np.array([[[0.0, 7.0], [2.0, 6.0]], [[0.0, 2.0], [7.0, 6.0]]])
        sol = s.solve(chicken)
        assert sol.method == "pure-fallback" and not sol.complete and sol.welfare == 9.0
        assert s.timeouts == 2 and s.incomplete == 2
        assert s.stats()["incomplete_reasons"] == {"timeout": 2}
        assert s.stats()["worker_starts"] == 2  # killed after the first timeout, restarted for the second
    with StepGameSolver(timeout=0.3, mixed_solver=_failing, fallback_solver=_sleepy) as s:
        sol = s.solve(np.stack([pennies, -pennies]))
        assert sol.method == "joint-action-fallback" and not sol.is_equilibrium
        assert s.errors == 1 and s.timeouts == 1


def test_nvi_continues_after_step_game_timeouts() -> None:
    sc = games.scenario("single-lane", 4)
    result = nash_value_iteration(
        sc.game, sc.specs, seed=1, samples_per_pair=100, step_timeout=0.1, solver_budget=0.25, mixed_solver=_sleepy
    )
    st = result.stats
    assert st["timeouts"] >= 1 and st["incomplete_step_games"] >= 1
    assert st["incomplete_reasons"].get("timeout", 0) >= 1
    assert st["incomplete_reasons"].get("budget", 0) >= 1  # after 0.25 s the enumeration is skipped
    assert sum(st["step_games_by_method"].values()) == st["step_games"]
    assert result.policy is not None


# -- end to end ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def intersection_1():
    sc = games.scenario("intersection", 1)
    events = []
    result = nash_value_iteration(
        sc.game, sc.specs, seed=5, samples_per_pair=200, on_progress=lambda *e: events.append(e)
    )
    return sc, result, events


def test_intersection_phi1_is_an_equilibrium_on_the_true_model(intersection_1) -> None:
    sc, result, events = intersection_1
    assert result.algorithm == "nvi" and result.found and result.status == "ok"
    ev = exact_scores(sc.game, sc.specs, result.policy)
    # σ is an exact subgame-perfect equilibrium of M̃; on the true model a deviation can only gain
    # through the estimation error of P̃ (K = 200: ≈ 0.015 per 0.95/0.05 transition), so a
    # tolerance well below the Nash factor 0.05 used elsewhere: 0.02 (measured: ~1e-4)
    assert ev.epsilon_min <= 0.02
    assert ev.welfare <= 2 / 3 + 1e-9  # the cooperative optimum (§6.7.1)
    assert ev.welfare == pytest.approx(1 / 3, abs=0.05)  # the EW car goes first (thesis: 0.32)
    assert result.welfare == pytest.approx(ev.welfare, abs=0.05)
    assert result.welfare == pytest.approx(np.mean(list(result.scores.values())))
    model_states = result.stats["model_states"]
    assert model_states == 48
    assert result.samples == {"estimation": 48 * 8 * 200, "total": 48 * 8 * 200}
    # progress: one report per state BFS-ESTIMATE expands (total: the states discovered so far), then per layer
    estimation = [e for e in events if e[0] == "estimation"]
    assert [d for _, d, _ in estimation] == list(range(1, model_states + 1)) and estimation[-1][2] == model_states
    assert all(d <= t <= model_states for _, d, t in estimation)
    assert [e for e in events if e[0] != "estimation"][-1] == ("backward-induction", 20, 20)
    assert result.stats["incomplete_step_games"] == 0
    assert result.stats["step_games"] == sum(result.stats["step_games_by_method"].values())


def test_same_seed_same_result(intersection_1) -> None:
    sc, result, _ = intersection_1
    again = nash_value_iteration(sc.game, sc.specs, seed=5, samples_per_pair=200)
    assert again.scores == result.scores
    assert again.policy.table == result.policy.table
    assert again.stats["step_games_by_method"] == result.stats["step_games_by_method"]


def test_json_round_trip_gives_the_same_action_distributions(intersection_1) -> None:
    sc, result, _ = intersection_1
    data = json.loads(json.dumps(result.to_json()))  # the whole result is plain JSON
    assert data["algorithm"] == "nvi" and data["stats"]["step_games"] == result.stats["step_games"]
    loaded = policy_from_json(data["policy"], sc.game)
    assert loaded.table == result.policy.table
    back = BaselineResult.from_json(data, sc.game)
    assert json.loads(json.dumps(back.to_json())) == data
    assert policy_from_json(data, sc.game).table == result.policy.table  # a whole record works too
    memory = loaded.initial_memory()
    sc.game.reset(seed=0)
    state = sc.game.snapshot()
    for t in range(3):
        assert loaded.action_distribution(memory, state, t) == result.policy.action_distribution(memory, state, t)
    assert exact_scores(sc.game, sc.specs, loaded).scores == pytest.approx(
        exact_scores(sc.game, sc.specs, result.policy).scores
    )


def test_default_samples_come_from_the_game() -> None:
    sc = games.scenario("intersection", 1)
    sc.game.default_nvi_samples = 10
    result = nash_value_iteration(sc.game, sc.specs, seed=0)
    assert result.config["samples_per_pair"] == 10
    assert result.samples["estimation"] == result.stats["model_states"] * 8 * 10


# -- argument errors -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"samples_per_pair": 0}, "samples_per_pair"),
        ({"samples_per_pair": 2.5}, "samples_per_pair"),
        ({"step_timeout": 0}, "step_timeout"),
        ({"solver_budget": -1}, "solver_budget"),
        ({"max_states": 0}, "max_states"),
    ],
)
def test_bad_arguments_name_themselves(kwargs, name) -> None:
    sc = games.scenario("intersection", 1)
    with pytest.raises(ValueError, match=name):
        nash_value_iteration(sc.game, sc.specs, **kwargs)


def test_a_game_without_restore_is_refused() -> None:
    sc = games.scenario("intersection", 1)

    class NoRestore:
        def __init__(self, game) -> None:
            self._game = game
            self.possible_agents = game.possible_agents
            self.horizon = game.horizon

        def reset(self, seed=None, options=None):
            return self._game.reset(seed=seed, options=options)

        def step(self, actions):
            return self._game.step(actions)

        def action_space(self, agent):
            return self._game.action_space(agent)

        def snapshot(self):
            return self._game.snapshot()

    with pytest.raises(GameCapabilityError, match="restore"):
        nash_value_iteration(NoRestore(sc.game), sc.specs, samples_per_pair=10)
