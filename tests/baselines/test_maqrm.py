"""MAQRM (Alg. 8): learning, counting, determinism, the vectorized simulator, bad input."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import games
from marl_spec.baselines.maqrm import maqrm
from marl_spec.evaluation import exact_scores
from marl_spec.markov.adapters import DeepCopyAdapter
from marl_spec.markov.sampler import Sampler
from marl_spec.policy import policy_from_json
from marl_spec.spectrl.predicates import Atom
from marl_spec.spectrl.reward_machine import reward_machine
from tests.certificate.random_games import TableGame


def _alg8_verbatim(game, specs, seed: int, steps: int, exploration: float, alpha: float, gamma: float):
    """Alg. 8 with one episode at a time, written plainly: a dict of Q-rows per agent and, at each
    step and for each agent in turn, its draws (tie-breaking noise over its actions, then the
    exploration coin, then the random action it calls for). Returns the greedy table (rows in first
    visit order) and the sampler."""
    rng = np.random.default_rng(seed)
    sampler = Sampler(game, rng=rng, require_restore=False)
    agents, sizes = list(sampler.agents), sampler.action_sizes
    machines = [reward_machine(specs[a]) for a in agents]
    q_tables: list[dict] = [{} for _ in agents]
    s0, horizon = sampler.index(sampler.reset()), game.horizon

    def row(i: int, sid: int, qs: tuple[int, ...]) -> np.ndarray:
        return q_tables[i].setdefault((sid, qs), np.zeros(sizes[i]))

    for _ in range(steps // horizon):
        sid, qs = s0, tuple(rm.initial for rm in machines)
        for t in range(horizon):
            acts = []
            for i in range(len(agents)):
                values = row(i, sid, qs)
                u = rng.random(sizes[i] + 1)
                a = int(np.argmax(u[: sizes[i]] * (values >= values.max())))
                if u[sizes[i]] < exploration:
                    a = int(rng.integers(sizes[i], size=(1,))[0])
                acts.append(a)
            nxt = int(sampler.sample_batch(np.array([sid]), np.array([sampler.joint_actions.index(tuple(acts))]))[0])
            state, after = sampler.state_of(sid), sampler.state_of(nxt)
            stepped = [rm.step(q, state) for rm, q in zip(machines, qs)]
            q_next = tuple(q for q, _ in stepped)
            for i, (rm, (q, r)) in enumerate(zip(machines, stepped)):
                values = row(i, sid, qs)
                if t == horizon - 1:  # the terminal update also reads s_H
                    target = r + rm.reward(q, after)
                else:
                    target = r + gamma * row(i, nxt, q_next).max()
                values[acts[i]] += alpha * (target - values[acts[i]])
            sid, qs = nxt, q_next
    greedy = {key: tuple(int(q_tables[i][key].argmax()) for i in range(len(agents))) for key in q_tables[0]}
    return greedy, sampler


def test_one_episode_at_a_time_is_alg8_verbatim_draw_for_draw_with_unequal_action_sets() -> None:
    # agents with 3 and 2 actions: the stacked Q-tables pad the smaller one, and no draw moves
    game = TableGame(4, states=6, actions=3, branching=3, horizon=4)
    game.action_space = lambda agent: gymnasium.spaces.Discrete(3 if agent == "a0" else 2)
    specs = game.specs()
    # a1's task can be lost again (its machine pays −1 then), so some Q-values turn negative and a
    # padded column that were 0 instead of −∞ would be greedy
    specs["a1"] = specs["a1"].ensuring(Atom("not_5", lambda s: -1.0 if s == 5 else 1.0))
    expected, sampler = _alg8_verbatim(game, specs, seed=5, steps=4_000, exploration=0.2, alpha=0.3, gamma=0.9)
    result = maqrm(
        game, specs, seed=5, steps=4_000, envs=1, exploration=0.2, learning_rate=0.3, discount=0.9, rollouts=1
    )
    assert result.stats["q_rows"] == len(expected)
    for (sid, qs), action in expected.items():
        if any(action):
            key = (None, sampler.state_of(sid), qs)
            assert result.policy.table[key] == {action: 1.0}
    assert sum(1 for a in expected.values() if any(a)) == len(result.policy.table)
    assert {a[1] for a in expected.values()} <= {0, 1} and any(a[0] == 2 for a in expected.values())


def test_vectorized_simulator_samples_the_true_model() -> None:
    sc = games.scenario("intersection", 1)
    sampler = Sampler(sc.game, rng=np.random.default_rng(3))
    s0 = sampler.initial_state
    joint = (1, 1, 1)
    aid = sampler.joint_actions.index(joint)
    n = 40_000
    ids = sampler.sample_batch(np.full(n, sampler.index(s0)), np.full(n, aid))
    assert sampler.steps == n
    freq: dict[object, float] = {}
    for sid in ids.tolist():
        s = sampler.state_of(sid)
        freq[s] = freq.get(s, 0.0) + 1.0 / n
    for s, p in sc.game.transition_distribution(s0, joint).items():
        assert abs(freq.get(s, 0.0) - p) < 4 * np.sqrt(p * (1 - p) / n) + 1e-3


def test_maqrm_single_lane_learns_the_cooperative_optimum_and_counts_its_budget() -> None:
    sc = games.scenario("single-lane", 1)
    result = maqrm(sc.game, sc.specs, seed=0, steps=600_000)
    h = sc.game.horizon
    assert result.samples["training"] == (600_000 // h) * h
    assert result.samples["evaluation"] == 500 * h
    assert result.samples["total"] == result.samples["training"] + result.samples["evaluation"]
    ev = exact_scores(sc.game, sc.specs, result.policy)
    # single lane φ1 lets every car reach its goal (cooperative optimum 1): the learners find it
    assert ev.welfare > 0.95
    assert abs(ev.welfare - result.welfare) < 0.05  # MC estimate of the same greedy policy


def test_maqrm_is_reproducible_and_round_trips_through_json() -> None:
    sc = games.scenario("intersection", 1)
    a = maqrm(sc.game, sc.specs, seed=7, steps=100_000)
    b = maqrm(sc.game, sc.specs, seed=7, steps=100_000)
    assert a.scores == b.scores and a.policy.table == b.policy.table
    loaded = policy_from_json(a.policy.to_json(), sc.game)
    assert exact_scores(sc.game, sc.specs, loaded).scores == pytest.approx(
        exact_scores(sc.game, sc.specs, a.policy).scores
    )


def test_maqrm_without_a_vectorized_simulator_gives_the_same_kind_of_result() -> None:
    sc = games.scenario("single-lane", 1)
    # states keyed by the game's own snapshot, so the specs' predicates can read them
    adapter = DeepCopyAdapter(
        games.scenario("single-lane", 1).game, horizon=sc.game.horizon, key=lambda env: env.snapshot()
    )
    result = maqrm(adapter, sc.specs, seed=0, steps=20_000, envs=8, rollouts=20)
    assert result.stats["vectorized_simulator"] is False
    assert result.samples["training"] == (20_000 // sc.game.horizon) * sc.game.horizon


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"steps": 0}, "steps"),
        ({"exploration": 1.5}, "exploration"),
        ({"learning_rate": 0.0}, "learning_rate"),
        ({"discount": -1}, "discount"),
        ({"envs": 0}, "envs"),
    ],
)
def test_bad_settings_are_refused(kwargs: dict[str, object], match: str) -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises(ValueError, match=match):
        maqrm(sc.game, sc.specs, **kwargs)


def test_maqrm_learns_the_obvious_policy_on_a_one_agent_reachability_task() -> None:
    from games.gridworld.env import GridworldEnv
    from marl_spec import parse_spec

    game = GridworldEnv(starts=((0, 0),), horizon=10)
    specs = {"agent_0": parse_spec("achieve at(0, (3, 3))", game.predicates)}
    result = maqrm(game, specs, seed=0, steps=1_000_000)
    ev = exact_scores(game, specs, result.policy)
    # one agent: its exact best response is the optimal value; the greedy policy reaches it
    assert ev.best_response["agent_0"] > 0.9
    assert ev.scores["agent_0"] >= ev.best_response["agent_0"] - 0.02
