"""HIGHNASHSEARCH end to end on small settings: verified equilibria checked exactly against the
true model, a rejected top candidate, determinism, and argument errors."""

from __future__ import annotations

import dataclasses
import json

import pytest

import games
from marl_spec import GameCapabilityError
from marl_spec.evaluation import exact_scores
from marl_spec.policy import policy_from_json
from marl_spec.search import PlannerConfig, SearchResult, high_nash_search

SMALL = dict(edge_steps=4000, rollouts=200, samples_per_pair=400, candidates="paths")


@pytest.fixture(scope="module")
def intersection_1():  # noqa: ANN201
    sc = games.scenario("intersection", 1)
    return sc, high_nash_search(sc.game, sc.specs, seed=3, **SMALL)


def test_intersection_phi1_rejects_the_cooperative_optimum_and_returns_a_true_equilibrium(
    intersection_1,  # noqa: ANN001
) -> None:
    sc, result = intersection_1
    assert result.found
    # the top candidates let both NS cars go first (2/3) — the EW car can always rush: rejected
    top = result.candidates[0]
    assert top["welfare"] == pytest.approx(2 / 3, abs=0.02)
    assert not top["accepted"]
    assert top["deviations"]["agent_2"] > top["scores"]["agent_2"] + 0.04
    # the accepted one lets the EW car go first: 1/3 (the thesis' 0.33)
    assert result.welfare == pytest.approx(1 / 3, abs=0.02)
    assert result.candidates[-1]["accepted"]
    # ground truth: π ⋈ τ on the true model is an ε-Nash equilibrium
    ev = exact_scores(sc.game, sc.specs, result.policy)
    assert ev.epsilon_min <= 0.05
    assert ev.welfare == pytest.approx(result.welfare, abs=0.03)
    # without its punishment strategies the same path policy is not (the NS cars could rush)
    bare = exact_scores(sc.game, sc.specs, result.policy.path_policy)
    assert bare.epsilon_min > ev.epsilon_min


def test_policy_json_round_trip_preserves_exact_values(intersection_1) -> None:  # noqa: ANN001
    sc, result = intersection_1
    data = json.loads(json.dumps(result.to_json()))
    policy = policy_from_json(data["policy"], sc.game.predicates)
    a = exact_scores(sc.game, sc.specs, result.policy)
    b = exact_scores(sc.game, sc.specs, policy)
    assert a.scores == pytest.approx(b.scores) and a.best_response == pytest.approx(b.best_response)


def test_search_result_from_json_is_the_inverse_of_to_json(intersection_1) -> None:  # noqa: ANN001
    sc, result = intersection_1
    data = json.loads(json.dumps(result.to_json()))
    back = SearchResult.from_json(data, sc.game)
    assert isinstance(back, SearchResult) and back.verdict == result.verdict and back.welfare == result.welfare
    assert json.loads(json.dumps(back.to_json())) == data
    assert exact_scores(sc.game, sc.specs, back.policy).scores == pytest.approx(
        exact_scores(sc.game, sc.specs, result.policy).scores
    )
    assert SearchResult.from_json(data | {"policy": None}).policy is None  # no game needed without a policy
    with pytest.raises(ValueError, match="pass the game"):
        SearchResult.from_json(data)
    with pytest.raises(ValueError, match="no field"):
        SearchResult.from_json({"algorithm": "high-nash"})


def test_single_lane_phi1_everyone_reaches() -> None:
    sc = games.scenario("single-lane", 1)
    result = high_nash_search(sc.game, sc.specs, seed=0, **SMALL)
    assert result.found and result.verdict.startswith(f"not certified: ε̄ = {result.epsilon_bound:.3g} > ε = 0.05; ")
    assert "equilibrium" not in result.verdict and "estimation samples to certify" in result.verdict
    assert result.welfare == pytest.approx(1.0, abs=0.01)
    ev = exact_scores(sc.game, sc.specs, result.policy)
    assert ev.epsilon_min <= 0.05 and ev.welfare > 0.99
    assert ev.epsilon_min <= result.epsilon_bound <= 1.0  # ε̄ is an upper bound (with probability ≥ 1 − p)
    assert result.certificate is not None and result.certificate["p"] == result.config["p"]
    assert result.samples["total"] == sum(result.samples[k] for k in ("enumeration", "estimation", "evaluation"))


@pytest.mark.parametrize("candidates", ["paths", "planned"])
def test_same_seed_same_result(candidates: str) -> None:
    sc = games.scenario("single-lane", 2)
    settings = dict(edge_steps=1500, rollouts=50, samples_per_pair=100, candidates=candidates)
    a = high_nash_search(sc.game, sc.specs, seed=11, **settings).to_json()
    sc2 = games.scenario("single-lane", 2)
    b = high_nash_search(sc2.game, sc2.specs, seed=11, **settings).to_json()
    for d in (a, b):
        d.pop("wall_time")
        d.pop("cpu_time")
        d["stats"].pop("planner_seconds")  # a time, like the two above
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(epsilon=0.0), r"epsilon must be in \(0.0, 1.0\], got 0.0"),
        ({"epsilon": 1.5}, r"epsilon must be in \(0.0, 1.0\], got 1.5"),
        ({"epsilon": True}, "epsilon must be in"),
        (dict(delta=0.05), "delta must satisfy 0 < delta < epsilon"),
        (dict(delta=-0.01), "delta must satisfy"),
        (dict(p=0.0), r"p must be in \(0.0, 1.0\], got 0.0"),
        (dict(p=1.5), "p must be in"),
        (dict(samples_per_pair="lots"), "samples_per_pair"),
        (dict(edge_steps=0), "edge_steps must be a positive integer"),
    ],
)
def test_bad_arguments_name_the_argument(kwargs: dict, message: str) -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises(ValueError, match=message):
        high_nash_search(sc.game, sc.specs, **kwargs)


class _NoRestore:
    """Single Lane without restore(): the search must refuse it by name."""

    def __init__(self) -> None:
        self._env = games.make("single-lane")
        self.possible_agents = self._env.possible_agents
        self.horizon = self._env.horizon
        self.predicates = self._env.predicates

    def reset(self, seed=None, options=None):  # noqa: ANN001, ANN201
        return self._env.reset(seed=seed, options=options)

    def step(self, actions):  # noqa: ANN001, ANN201
        return self._env.step(actions)

    def action_space(self, agent):  # noqa: ANN001, ANN201
        return self._env.action_space(agent)

    def snapshot(self):  # noqa: ANN201
        return self._env.snapshot()


def test_game_without_restore_is_refused_by_name() -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises(GameCapabilityError, match=r"HIGHNASHSEARCH needs restore\(state\) \(Assumption 6.1"):
        high_nash_search(_NoRestore(), sc.specs)


def test_pac_samples_per_pair_is_refused_when_astronomical() -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises(ValueError, match="max_pac_samples"):
        high_nash_search(sc.game, sc.specs, samples_per_pair="pac", edge_steps=200, rollouts=10)


def test_intersection_phi2_is_certified_by_default_above_the_path_policies() -> None:
    """The blue car waits in the crossing and the black car goes first where blue's first move
    failed: welfare ≈ 0.74, where path policies give 0.50 (§6.8); certified at the default budget."""
    sc = games.scenario("intersection", 2)
    result = high_nash_search(sc.game, sc.specs, seed=0)
    assert result.verdict == "PAC-certified" and result.epsilon_bound <= 0.05
    ev = exact_scores(sc.game, sc.specs, result.policy)
    assert ev.welfare >= 0.70 and ev.epsilon_min <= result.epsilon_bound


def _record(result: SearchResult) -> dict:
    out = result.to_json()
    for key in ("wall_time", "cpu_time"):
        out.pop(key)
    out["stats"].pop("planner_seconds")
    return out


def test_a_search_config_passed_whole_gives_the_run_of_its_fields_as_overrides() -> None:
    from marl_spec.search import SearchConfig

    sc = games.scenario("single-lane", 1)
    config = SearchConfig(epsilon=0.1, samples_per_pair=60, candidates="paths", edge_steps=1500, rollouts=50)
    whole = high_nash_search(sc.game, sc.specs, config, seed=2)
    fields = {"epsilon": 0.1, "samples_per_pair": 60, "candidates": "paths", "edge_steps": 1500, "rollouts": 50}
    assert _record(whole) == _record(high_nash_search(sc.game, sc.specs, seed=2, **fields))
    nested = {"estimation": whole.config["estimation"], "planner": whole.config["planner"]}
    assert whole.config == {**SearchConfig(**fields).__dict__, **nested}
    ran = PlannerConfig(margin_fraction=0.5)  # unset: M̃'s
    assert whole.config["planner"] == {**dataclasses.asdict(ran), "levels": list(ran.levels)}  # as its file holds it
    # overrides replace the config's fields
    assert high_nash_search(sc.game, sc.specs, config, seed=2, epsilon=0.2).config["epsilon"] == 0.2


def test_overrides_are_search_config_fields_and_the_game_default_applies_only_to_an_unset_edge_steps() -> None:
    from marl_spec.search import SearchConfig
    from marl_spec.search.high_nash_search import search_config

    game = games.scenario("gridworld", 1).game  # declares default_edge_steps
    assert search_config(game, None, {}).edge_steps == game.default_edge_steps
    assert search_config(game, SearchConfig(epsilon=0.1), {}).edge_steps == game.default_edge_steps
    assert search_config(game, SearchConfig(edge_steps=7), {}).edge_steps == 7
    assert search_config(game, SearchConfig(edge_steps=7), {"edge_steps": 9}).edge_steps == 9
    with pytest.raises(TypeError, match=r"unknown option\(s\) \['epsilom'\]; valid: \[.*'epsilon'"):
        search_config(game, None, {"epsilom": 0.1})
    with pytest.raises(TypeError, match="config must be a SearchConfig, got dict"):
        search_config(game, {"epsilon": 0.1}, {})  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"estimation has no setting\(s\) \['bse'\]"):
        search_config(game, None, {"estimation": {"bse": 10}})
    assert search_config(game, None, {"estimation": {"base": 10}}).estimation.base == 10
