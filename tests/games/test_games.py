"""Tests of the benchmark games (``games``; definitions in the thesis, §6.7.1 and Tables 6.1-6.3)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import games
from games import conformance
from games.gridworld import GridworldEnv
from games.intersection import IntersectionEnv
from games.single_lane import SingleLaneEnv
from marl_spec import abstract_graph, parse_predicate, parse_spec, reward_machine
from marl_spec.errors import PredicateArgumentError
from marl_spec.markov.sampler import Sampler

with warnings.catch_warnings():  # importing pettingzoo.test loads deprecated classic envs
    warnings.simplefilter("ignore")
    from pettingzoo.test import parallel_api_test

GAME_NAMES = ["single-lane", "intersection", "gridworld"]
ALL_SCENARIOS = games.scenarios()


def scenario_env(name: str, k: int) -> games.TabularParallelEnv:
    return games.scenario(name, k).game


# --- the PettingZoo API ---------------------------------------------------------------------


@pytest.mark.parametrize("name, k", ALL_SCENARIOS)
def test_parallel_api(name: str, k: int, capsys: pytest.CaptureFixture[str]) -> None:
    env = scenario_env(name, k)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=env.horizon + 5)
    assert "Passed Parallel API test" in capsys.readouterr().out
    assert not [str(w.message) for w in caught]


@pytest.mark.parametrize("name", GAME_NAMES)
def test_observations_and_truncation(name: str) -> None:
    env = games.make(name, horizon=3)
    obs, infos = env.reset(seed=1)
    assert set(obs) == set(env.possible_agents) == set(infos)
    assert env.possible_agents == [f"agent_{i}" for i in range(len(env.possible_agents))]
    for agent, o in obs.items():
        assert o.dtype == np.int64 and env.observation_space(agent).contains(o)
        assert env.action_space(agent).n == (5 if name == "gridworld" else 2)
    np.testing.assert_array_equal(env.state(), obs["agent_0"])
    actions = {agent: 1 for agent in env.agents}
    for t in range(3):
        obs, rewards, terms, truncs, infos = env.step(actions)
        assert set(rewards.values()) == {0.0} and not any(terms.values())
        assert all(truncs.values()) == (t == 2)
    assert env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step(actions)
    env.restore(env.snapshot())
    assert env.agents == env.possible_agents and env.steps_taken == 0
    env.step(actions)  # the counter restarted


def test_reset_options_state() -> None:
    env = games.make("intersection")
    obs, _ = env.reset(seed=0, options={"state": (1, 2, 0)})
    assert env.snapshot() == (1, 2, 0)
    np.testing.assert_array_equal(obs["agent_1"], [1, 2, 0])


# --- the exact model ------------------------------------------------------------------------


REACHABLE = [("single-lane", k, 125) for k in range(1, 7)]
REACHABLE += [("intersection", k, n) for k, n in zip(range(1, 6), [48, 225, 225, 64, 720])]
REACHABLE += [("gridworld", 1, 256)]


@pytest.mark.parametrize("name, k, count", REACHABLE)
def test_reachable_states_and_distributions(name: str, k: int, count: int) -> None:
    env = scenario_env(name, k)
    states = conformance.reachable_states(env)
    assert len(states) == count
    assert env.initial_state in states
    checked = conformance.distribution_sums_to_one(env, states)
    assert checked == count * len(conformance.joint_actions(env))


def test_known_distributions() -> None:
    lane = SingleLaneEnv()
    assert lane.transition_distribution((3, 4, 0), (1, 1, 0)) == pytest.approx({(4, 4, 0): 0.95, (3, 4, 0): 0.05})
    cross = IntersectionEnv(ns_starts=(3, 3), ew_starts=(2,))
    dist = cross.transition_distribution((1, 3, 1), {"agent_0": 1, "agent_1": 1, "agent_2": 0})
    assert dist == pytest.approx(
        {(0, 2, 1): 0.95**2, (0, 3, 1): 0.95 * 0.05, (1, 2, 1): 0.05 * 0.95, (1, 3, 1): 0.05**2}
    )
    grid = GridworldEnv()
    dist = grid.transition_distribution(((0, 0), (0, 1)), (4, 0))  # left into the wall: clipped
    assert dist[((0, 0), (0, 1))] == pytest.approx((0.84 + 0.04 + 0.04) * (0.84 + 0.04))
    assert dist[((1, 0), (0, 1))] == pytest.approx(0.04 * (0.84 + 0.04))
    assert len(grid.transition_distribution(((0, 0), (3, 3)), (0, 0))) == 3 * 3


def test_joint_action_validation() -> None:
    env = IntersectionEnv()
    with pytest.raises(ValueError, match="3 entries"):
        env.transition_distribution((3, 3, 2), (1, 1))
    with pytest.raises(ValueError, match="missing"):
        env.transition_distribution((3, 3, 2), {"agent_0": 1})
    with pytest.raises(ValueError, match="0..1"):
        env.transition_distribution((3, 3, 2), (1, 2, 0))
    assert env.transition_distribution((3, 3, 2), np.array([1, 0, 1])) == env.transition_distribution(
        (3, 3, 2), (1, 0, 1)
    )


AGREEMENT = [
    ("single-lane", 1, (1, 2, 3), (1, 1, 1)),
    ("intersection", 5, (2, 3, 2, 3, 4), (1, 1, 0, 1, 1)),
    ("intersection", 1, (1, 1, 1), (1, 0, 1)),
    ("gridworld", 1, ((0, 0), (3, 3)), (1, 4)),
    ("gridworld", 1, ((1, 2), (2, 1)), (2, 3)),
]


@pytest.mark.parametrize("name, k, state, action", AGREEMENT)
@pytest.mark.parametrize("method", ["step", "sample_transition"])
def test_model_agreement(name: str, k: int, state: object, action: tuple[int, ...], method: str) -> None:
    env = scenario_env(name, k)
    p_value = conformance.model_agreement_test(env, state, action, n=4000, seed=7, method=method)
    assert 0.0 < p_value <= 1.0


def test_model_agreement_detects_a_wrong_model() -> None:
    env = SingleLaneEnv(fail_prob=0.05)  # simulates with 0.05 but claims a model with 0.3
    env.transition_distribution = SingleLaneEnv(fail_prob=0.3).transition_distribution  # type: ignore[method-assign]
    with pytest.raises(AssertionError, match="disagree"):
        conformance.model_agreement_test(env, (0, 0, 0), (1, 0, 0), n=4000, seed=0)


def test_sampler_integration() -> None:
    env = scenario_env("intersection", 2)
    sampler = Sampler(env, rng=np.random.default_rng(0))
    s0 = sampler.reset()
    assert s0 == (2, 2, 4, 4)
    nxt = sampler.sample(s0, (1, 1, 1, 1))
    assert nxt in env.transition_distribution(s0, (1, 1, 1, 1))
    assert sampler.steps == 1


# --- snapshot / restore ---------------------------------------------------------------------


@pytest.mark.parametrize("name", GAME_NAMES)
def test_restorable(name: str) -> None:
    env = games.make(name)
    conformance.restorable_game_test(env, steps=8, seed=3)
    state = env.snapshot()
    assert isinstance(state, tuple)
    other = games.make(name)
    other.restore(state)
    assert other.snapshot() == state


def test_snapshot_formats() -> None:
    assert SingleLaneEnv().snapshot() == (0, 0, 0)
    assert IntersectionEnv(ns_starts=(2, 3), ew_starts=(2, 3, 4)).snapshot() == (2, 3, 2, 3, 4)
    grid = GridworldEnv()
    obs = grid.restore([[1, 2], (3, 0)])
    assert grid.snapshot() == ((1, 2), (3, 0))
    np.testing.assert_array_equal(obs["agent_1"], [1, 2, 3, 0])


@pytest.mark.parametrize(
    "env, state, message",
    [
        (SingleLaneEnv(), (0, 0), "3 positions"),
        (SingleLaneEnv(), (0, 0, 5), "0..4"),
        (SingleLaneEnv(), (0, 0, 1.5), "int"),
        (SingleLaneEnv(), 7, "3 positions"),
        (IntersectionEnv(), (4, 0, 0), "0..3"),
        (IntersectionEnv(), (0, -1, 0), "0..3"),
        (GridworldEnv(), ((0, 0),), "2 cells"),
        (GridworldEnv(), ((0, 0), (4, 0)), "4x4 grid"),
        (GridworldEnv(), ((0, 0), (1, 1, 1)), "2 cells"),
        (GridworldEnv(), (0, 0), "2 cells"),
    ],
)
def test_restore_rejects_malformed_states(env: games.TabularParallelEnv, state: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        env.restore(state)


def test_constructor_validation() -> None:
    with pytest.raises(ValueError, match="fail_prob"):
        SingleLaneEnv(fail_prob=1.5)
    with pytest.raises(ValueError, match="horizon"):
        GridworldEnv(horizon=0)
    with pytest.raises(ValueError, match="start"):
        IntersectionEnv(ns_starts=(-1,))


# --- the catalogue --------------------------------------------------------------------------


def test_scenarios_list() -> None:
    assert len(ALL_SCENARIOS) == 16
    assert sorted(ALL_SCENARIOS) == sorted(
        [("single-lane", k) for k in range(1, 7)]
        + [("intersection", k) for k in range(1, 6)]
        + [("gridworld", k) for k in range(1, 6)]
    )


VARIANTS = [(name, k, v) for name, k in ALL_SCENARIOS for v in games.GAMES[name].specs.VARIANTS]


@pytest.mark.parametrize("name, k, variant", VARIANTS)
def test_catalogue_specs(name: str, k: int, variant: str) -> None:
    sc = games.scenario(name, k, variant=variant)
    assert (sc.name, sc.k, sc.variant) == (name, k, variant)
    assert list(sc.specs) == list(sc.text) == sc.game.possible_agents
    assert f"φ{k}" in sc.title
    for agent, spec in sc.specs.items():
        assert parse_spec(str(spec), sc.game.predicates) == spec
        assert parse_spec(sc.text[agent], sc.game) == spec
        graph = abstract_graph(spec)
        assert graph.num_vertices >= 2 and graph.final  # u₀ and at least one final vertex
        machine = reward_machine(spec)
        assert machine.accepting and machine.initial not in machine.accepting  # satisfiable, not by s₀ alone


def test_catalogue_parameters() -> None:
    horizons = [games.scenario("gridworld", k).game.horizon for k in range(1, 6)]
    assert horizons == [20, 20, 30, 40, 45]
    assert games.scenario("gridworld", 3, horizon=20).game.horizon == 20
    assert games.scenario("intersection", 2).game.snapshot() == (2, 2, 4, 4)
    assert games.scenario("intersection", 4).game.snapshot() == (3, 3, 3)
    assert games.scenario("intersection", 5).game.roads == ("NS", "NS", "EW", "EW", "EW")
    assert games.scenario("single-lane", 4).game.horizon == 20
    assert games.scenario("single-lane", 4, fail_prob=0.1).game.fail_prob == 0.1


def test_catalogue_variants() -> None:
    corrected = games.scenario("gridworld", 2).text["agent_1"]
    typo = games.scenario("gridworld", 2, variant="published").text["agent_1"]
    assert "at(1, (0, 3))" in corrected and "at(0, (0, 3))" not in corrected
    assert "at(0, (0, 3))" in typo
    assert games.scenario("gridworld", 2).variant == "corrected"
    published = games.scenario("single-lane", 4).text
    prose = games.scenario("single-lane", 4, variant="prose").text
    assert published["agent_0"] == "(achieve reached(1) ensuring not_reached(0)) ; achieve reached(0)"
    assert prose["agent_0"] == "achieve reached(0) & not_reached(1)"
    assert published["agent_2"] == prose["agent_2"]
    assert games.scenario("single-lane", 3, variant="prose").text == games.scenario("single-lane", 3).text
    assert games.scenario("single-lane", 6, variant="prose").text["agent_2"] == "achieve reached(2) & not_reached(0)"


def test_gridworld_spec_structure() -> None:
    spec = games.scenario("gridworld", 5).specs["agent_0"]
    # φ5 = φ4 ; ..., left-nested sequencing: 2 choices + 4 reach-phases = 5 achieves.
    assert str(spec).count("achieve") == 5
    game = games.scenario("gridworld", 1).game
    traj = [((0, 0), (3, 3)), ((1, 0), (3, 2)), ((2, 0), (2, 2)), ((3, 0), (2, 1))]
    assert games.scenario("gridworld", 2).specs["agent_0"].holds(traj)
    assert not games.scenario("gridworld", 1).specs["agent_0"].holds(traj)
    assert game.horizon == 20


def test_unknown_names_and_numbers() -> None:
    with pytest.raises(ValueError, match="unknown game 'foo'; available: gridworld, intersection, single-lane"):
        games.scenario("foo", 1)
    with pytest.raises(KeyError):
        games.scenario("foo", 1)
    with pytest.raises(ValueError, match=r"single-lane has specs 1\.\.6, not 7"):
        games.scenario("single-lane", 7)
    with pytest.raises(ValueError, match=r"gridworld has specs 1\.\.5, not 0"):
        games.scenario("gridworld", 0)
    with pytest.raises(ValueError, match="available: corrected, published"):
        games.scenario("gridworld", 1, variant="prose")
    with pytest.raises(ValueError, match="unknown game"):
        games.make("chess")
    assert str(games.UnknownScenarioError("plain message")) == "plain message"
    assert isinstance(games.make("single_lane"), SingleLaneEnv)


@pytest.mark.parametrize("env_id", ["single_lane_v0", "single-lane-v0", "Single_Lane_V0"])
def test_make_accepts_the_env_ids_of_the_metadata(env_id: str) -> None:
    assert isinstance(games.make(env_id), SingleLaneEnv)
    for cls in (IntersectionEnv, GridworldEnv):
        assert isinstance(games.make(cls.metadata["name"]), cls)
    with pytest.raises(games.UnknownScenarioError, match="available: gridworld"):
        games.make("single_lane_v9")


# --- render ---------------------------------------------------------------------------------


def test_render_rgb_array_draws_the_state_and_marks_a_collision(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("importlib.util.find_spec", lambda name, *a: None)  # the numpy frame, not the scene
    env = games.make("intersection", render_mode="rgb_array")
    env.reset(seed=0)
    start = env.render()
    assert start.dtype == np.uint8 and start.ndim == 3 and start.shape[2] == 3
    assert tuple(start[0, 0]) == (255, 255, 255)
    env.restore((1, 3, 1))  # car 0 (NS) and car 2 (EW) both in the crossing
    crash = env.render()
    marked = tuple(crash[0, 0])  # the collision colour: the frame's corner, white otherwise
    assert marked != (255, 255, 255) and not np.array_equal(crash, start)
    assert env.collision((1, 3, 1))
    grid = games.make("gridworld")
    grid.reset(seed=0)
    apart = grid.render("rgb_array")
    grid.restore(((1, 1), (1, 1)))
    assert tuple(grid.render("rgb_array")[0, 0]) == marked and tuple(apart[0, 0]) == (255, 255, 255)
    lane = games.make("single-lane", render_mode="rgb_array")
    lane.reset(seed=0)
    before = lane.render()
    lane.restore((4, 0, 0))  # agent 0 at the destination
    assert not np.array_equal(before, lane.render()) and lane.render().shape == before.shape
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        games.make("gridworld").render()
    with pytest.raises(ValueError, match="render_mode must be None or one of"):
        games.make("gridworld", render_mode="human")


def test_intersection_render_uses_highway_envs_scene_when_installed() -> None:
    pytest.importorskip("highway_env")
    env = games.make("intersection", render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().shape == (640, 640, 3)


def test_module_level_make() -> None:
    assert isinstance(games.single_lane.make(), SingleLaneEnv)
    assert isinstance(games.intersection.make(ew_starts=(2, 2)), IntersectionEnv)
    assert isinstance(games.gridworld.make(horizon=45), GridworldEnv)


# --- predicates -----------------------------------------------------------------------------


def pred(env: games.TabularParallelEnv, text: str):  # noqa: ANN201
    return parse_predicate(text, env.predicates)


def test_single_lane_predicates() -> None:
    env = SingleLaneEnv()
    s = (4, 2, 1)
    assert pred(env, "reached(0)").holds(s) and not pred(env, "reached(1)").holds(s)
    assert pred(env, "not_reached(1)").holds(s) and not pred(env, "not_reached(0)").holds(s)
    assert pred(env, "at_mid(1)").holds(s) and not pred(env, "at_mid(2)").holds(s)
    assert pred(env, "before_mid(2)").holds(s) and not pred(env, "before_mid(1)").holds(s)
    assert pred(env, "reached(agent_0)").holds(s)
    assert pred(env, "reached(0)").robustness(s) == 1.0
    assert pred(env, "reached(2)").robustness(s) == -2.0


def test_intersection_predicates() -> None:
    env = IntersectionEnv()  # NS 0, 1; EW 2
    before = pred(env, "before(0, [2])")
    assert before.holds((0, 3, 1)) and before.robustness((0, 3, 1)) == 1.0
    assert not before.holds((0, 3, 0)) and not before.holds((1, 3, 2))
    assert pred(env, "before(agent_2, [agent_0, agent_1])").holds((1, 2, 0))
    assert not pred(env, "before(2, [0, 1])").holds((0, 2, 0))
    no_collision = pred(env, "no_collision")
    assert not no_collision.holds((1, 3, 1)) and no_collision.robustness((1, 3, 1)) == 0.0
    assert no_collision.holds((1, 1, 2))  # same road: no collision
    assert no_collision.holds((0, 3, 1))
    assert env.collision((3, 1, 1)) and not env.collision((1, 1, 0))
    assert pred(env, "crossed(1)").holds((3, 0, 2)) and not pred(env, "crossed(1)").holds((3, 1, 2))
    four = IntersectionEnv(ns_starts=(2,), ew_starts=(2, 4, 4))
    lead = pred(four, "lead(1, [2, 3])")
    assert lead.holds((2, 2, 4, 4))  # 4 > 2 + 1
    assert not lead.holds((2, 2, 3, 4))  # no empty cell ahead of car 2
    assert not lead.holds((2, 1, 2, 4))
    assert lead.holds((2, 0, 1, 1))  # crossed
    assert lead.robustness((2, 2, 4, 4)) == 1.0


def test_gridworld_predicates() -> None:
    env = GridworldEnv()
    start = ((0, 0), (3, 3))
    assert pred(env, "at(0, (3, 3))").robustness(start) == -5.0
    assert pred(env, "at(1, (3, 3))").robustness(start) == 1.0
    assert pred(env, "at(agent_1, (3, 3))").holds(start)
    assert pred(env, "safe").robustness(start) == 6.0
    assert not pred(env, "safe").holds(((1, 1), (1, 1)))
    assert pred(env, "safe").robustness(((1, 1), (1, 2))) == 1.0
    assert env.collision(((2, 2), (2, 2))) and not env.collision(((2, 2), (2, 1)))


@pytest.mark.parametrize(
    "name, text, message",
    [
        ("single-lane", "reached(3)", "out of range"),
        ("single-lane", "reached(agent_7)", "out of range"),
        ("single-lane", "reached(car)", "agent index"),
        ("intersection", "before(0, [0])", "own list"),
        ("intersection", "before(0, 2)", "list of agents"),
        ("intersection", "lead(1, [5])", "out of range"),
        ("gridworld", "at(2, (0, 0))", "out of range"),
        ("gridworld", "at(0, (4, 0))", "outside the 4x4 grid"),
        ("gridworld", "at(0, [1, 1])", r"\(row, col\)"),
        ("gridworld", "at(0, 3)", r"\(row, col\)"),
        ("gridworld", "at(0, (1, 1, 1))", r"\(row, col\)"),
    ],
)
def test_predicate_argument_errors(name: str, text: str, message: str) -> None:
    with pytest.raises(PredicateArgumentError, match=message):
        pred(games.make(name), text)


@pytest.mark.parametrize("name, k", [(n, k) for n, k in ALL_SCENARIOS if n != "gridworld"] + [("gridworld", 5)])
def test_boolean_agrees_with_robustness(name: str, k: int) -> None:
    sc = games.scenario(name, k)
    states = conformance.reachable_states(sc.game)
    for atom in {a for spec in sc.specs.values() for a in spec.atoms()}:
        assert atom.boolean is not None
        for s in states:
            assert atom.holds(s) == (atom.fn(s) > 0), (atom, s)
