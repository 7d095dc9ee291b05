"""Every public entry point refuses a bad argument by name, before any expensive work.

One test per class of defect: ranges of ε, δ, p; booleans as numbers; seeds; callables;
optional integers; NaN guards; specs held against the game (agent count, another game's
predicates); snapshot hashability; capabilities that are present but not callable; the
evaluators' specs, policy and true model.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import games
from marl_spec import (
    GameCapabilityError,
    GameModelError,
    MarlSpecError,
    PredicateArgumentError,
    SpecError,
    evaluate,
    exact_scores,
    parse_spec,
)
from marl_spec.baselines.maqrm import maqrm
from marl_spec.baselines.nvi import nash_value_iteration
from marl_spec.learning.policies import INITIAL_MEMORY
from marl_spec.search import SearchConfig, high_nash_search
from marl_spec.search.config import validate_search_arguments
from marl_spec.search.estimation import AdaptiveEstimation, ExactModel, FixedSamples, PacSamples
from marl_spec.validation import MAX_COUNT, MAX_HORIZON

SEARCH = sys.modules["marl_spec.search.high_nash_search"]


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if the search starts enumerating: validation must come first."""

    def boom(*args: object, **kwargs: object) -> None:
        raise AssertionError("enumeration ran before the arguments were checked")

    for estimator in (AdaptiveEstimation, ExactModel, FixedSamples, PacSamples):  # the estimation stage
        monkeypatch.setattr(estimator, "estimate", boom)
    for source in (SEARCH.PathCandidates, SEARCH.PlannedCandidates):
        monkeypatch.setattr(source, "candidates", boom)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"epsilon": 1.5}, r"epsilon must be in \(0.0, 1.0\], got 1.5"),
        ({"epsilon": 5, "delta": 4}, r"epsilon must be in \(0.0, 1.0\], got 5"),
        ({"epsilon": float("nan")}, "epsilon must be in"),
        ({"epsilon": True}, "epsilon must be in"),
        ({"delta": True}, "delta must satisfy"),
        ({"delta": float("nan")}, "delta must satisfy"),
        ({"p": False}, "p must be in"),
        ({"rollouts": True}, "rollouts must be a positive integer, got True"),
        ({"seed": -1}, "seed must be an int >= 0, a numpy Generator or None, got -1"),
        ({"seed": True}, "seed must be an int"),
        ({"seed": 1.5}, "seed must be an int"),
        ({"on_progress": 5}, "on_progress must be callable"),
        ({"max_candidates": "x"}, "max_candidates must be a positive integer, got 'x'"),
        ({"max_candidates": 0}, "max_candidates must be a positive integer"),
        ({"max_pac_samples": float("nan")}, "max_pac_samples must be a finite number > 0, got nan"),
        ({"max_pac_samples": math.inf}, "max_pac_samples must be a finite number > 0"),
        ({"samples_per_pair": True}, "samples_per_pair"),
        ({"sample_budget": "soon"}, 'sample_budget must be "verify", "certify" or a positive number of samples'),
        ({"sample_budget": 0}, "sample_budget must be"),
        ({"sample_budget": True}, "sample_budget must be"),
        ({"sample_budget": "certify", "samples_per_pair": 2000}, 'applies to samples_per_pair="adaptive" only'),
        ({"sample_budget": 10**6, "candidates": "paths"}, "this run uses K = 2000 per pair"),
    ],
)
def test_search_arguments_are_refused_by_name_before_any_work(kwargs: dict, message: str, no_work: None) -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises(ValueError, match=message):
        high_nash_search(sc.game, sc.specs, **kwargs)


def _specs_for_fewer_agents() -> tuple[object, dict]:
    """Specs of a 4-agent Single Lane that name agent 3, on the 3-agent game."""
    big = games.make("single-lane", n_agents=4)
    small = games.make("single-lane", n_agents=3)
    specs = {a: parse_spec("achieve reached(3)", big) for a in small.possible_agents}
    return small, specs


ALGORITHMS = {
    "high-nash": lambda game, specs: high_nash_search(game, specs),
    "nvi": lambda game, specs: nash_value_iteration(game, specs),
    "maqrm": lambda game, specs: maqrm(game, specs),
    "exact": lambda game, specs: exact_scores(game, specs, _StayPolicy(game)),
    "learned": lambda game, specs: evaluate(game, specs, _StayPolicy(game), exact=False),
}


@pytest.mark.parametrize("name", sorted(ALGORITHMS))
def test_specs_naming_an_agent_the_game_lacks_are_refused(name: str, no_work: None) -> None:
    game, specs = _specs_for_fewer_agents()
    with pytest.raises(PredicateArgumentError, match=r"spec of 'agent_0', predicate reached\(3\): .*out of range"):
        ALGORITHMS[name](game, specs)


@pytest.mark.parametrize("name", sorted(ALGORITHMS))
def test_specs_of_another_game_are_refused(name: str, no_work: None) -> None:
    lane = games.scenario("single-lane", 1).game
    grid = games.scenario("gridworld", 1)
    specs = {a: next(iter(grid.specs.values())) for a in lane.possible_agents}  # same agent names, other game
    with pytest.raises(SpecError, match="does not define .*parse the spec with this game's registry"):
        ALGORITHMS[name](lane, specs)


class _ListSnapshot:
    """A game whose snapshot is a list (unhashable)."""

    def __init__(self) -> None:
        self.inner = games.scenario("single-lane", 1).game
        self.possible_agents = self.inner.possible_agents
        self.horizon = self.inner.horizon

    def __getattr__(self, name: str) -> object:
        return getattr(self.inner, name)

    def snapshot(self) -> list:
        return list(self.inner.snapshot())


def test_an_unhashable_snapshot_is_named_on_the_first_state(no_work: None) -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises(GameCapabilityError, match=r"snapshot\(\) must return a hashable, immutable state .* list"):
        high_nash_search(_ListSnapshot(), sc.specs)


def test_a_capability_that_is_not_callable_is_missing(no_work: None) -> None:
    sc = games.scenario("single-lane", 1)
    game = games.scenario("single-lane", 1).game
    game.restore = None  # type: ignore[method-assign]
    with pytest.raises(GameCapabilityError, match="restore"):
        high_nash_search(game, sc.specs)


class _StayPolicy:
    """Every agent plays action 0, forever."""

    def __init__(self, game: object) -> None:
        self.agents = list(game.possible_agents)  # type: ignore[attr-defined]

    def initial_memory(self) -> object:
        return INITIAL_MEMORY

    def action_distribution(self, memory: object, state: object, t: int) -> dict:
        return {tuple(0 for _ in self.agents): 1.0}

    def next_memory(self, memory: object, state: object, joint_action: object, next_state: object, t: int) -> object:
        return memory

    def sample(self, memory: object, state: object, t: int, rng: object) -> dict:
        return dict.fromkeys(self.agents, 0)


def test_evaluators_check_specs_and_policy() -> None:
    sc = games.scenario("single-lane", 1)
    policy = _StayPolicy(sc.game)
    for run in (lambda s, p: exact_scores(sc.game, s, p), lambda s, p: evaluate(sc.game, s, p, exact=False)):
        with pytest.raises(ValueError, match="must be a Spec"):
            run({a: "achieve reached(0)" for a in sc.specs}, policy)
        with pytest.raises(ValueError, match="missing"):
            run({}, policy)
        with pytest.raises(ValueError, match="needs a JointPolicy .* lacks initial_memory"):
            run(sc.specs, None)
        other = _StayPolicy(sc.game)
        other.agents = ["x", "y", "z"]
        with pytest.raises(ValueError, match="policy's agents"):
            run(sc.specs, other)
    with pytest.raises(ValueError, match="exact must be True, False or None"):
        evaluate(sc.game, sc.specs, policy, exact="yes")  # type: ignore[arg-type]
    assert exact_scores(sc.game, sc.specs, policy).method == "exact"


def test_a_transition_distribution_that_does_not_sum_to_one_is_refused() -> None:
    sc = games.scenario("single-lane", 1)

    class Halved(type(sc.game)):  # type: ignore[misc]
        def transition_distribution(self, state: object, joint_action: object) -> dict:
            return {s: p / 2 for s, p in super().transition_distribution(state, joint_action).items()}

    game = Halved()
    with pytest.raises(GameModelError, match="sum to 0.5, not 1"):
        exact_scores(game, sc.specs, _StayPolicy(game))


def test_every_refusal_is_a_library_error_or_a_value_error() -> None:
    assert issubclass(GameModelError, MarlSpecError) and issubclass(GameModelError, ValueError)


def test_a_registry_that_is_not_one_is_a_library_error() -> None:
    with pytest.raises(GameCapabilityError, match="predicates must be a mapping"):
        parse_spec("achieve reached(0)", None)
    with pytest.raises(GameCapabilityError, match="not a PredicateFactory"):
        parse_spec("achieve reached(0)", {"reached": len})


# --- generated inputs of each class, through the public entry points ----------------------------

huge = st.one_of(st.integers(min_value=MAX_COUNT + 1, max_value=10**40), st.just(2**63), st.just(10**30))
not_a_flag = st.one_of(
    st.sampled_from(["no", "False", "", "0"]),
    st.integers(),
    st.floats(allow_nan=False),
    st.lists(st.booleans(), min_size=1, max_size=2),
)
SETTLE = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@SETTLE
@given(
    name=st.sampled_from(["samples_per_pair", "edge_steps", "rollouts", "episode_cap", "max_states", "max_candidates"]),
    value=huge,
)
def test_search_counts_beyond_the_bound_are_refused_by_name(name: str, value: int, no_work: None) -> None:
    sc = games.scenario("single-lane", 1)
    extra = {"candidates": "paths"} if name == "samples_per_pair" else {}
    with pytest.raises(ValueError, match=rf"^{name} must be a positive integer.*\(accepted: 1 to 1,000,000,000,000\)$"):
        high_nash_search(sc.game, sc.specs, **{name: value}, **extra)


@SETTLE
@given(value=st.one_of(huge, st.integers(max_value=0), st.floats(), st.booleans(), st.text(max_size=4)))
def test_a_sample_budget_outside_its_range_is_refused(value: object, no_work: None) -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises(
        ValueError, match=r'^sample_budget must be "verify", "certify" or a positive number of samples \(1 to'
    ):
        high_nash_search(sc.game, sc.specs, sample_budget=value)


@SETTLE
@given(value=not_a_flag)
def test_certify_takes_only_a_bool(value: object, no_work: None) -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises(ValueError, match="^certify must be True or False"):
        high_nash_search(sc.game, sc.specs, certify=value)


def test_a_learning_rate_of_zero_is_refused(no_work: None) -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises(ValueError, match=r"learning_rate must be in \(0.0, 1.0\], got 0"):
        high_nash_search(sc.game, sc.specs, learning_rate=0)


@pytest.mark.parametrize("kind", [np.int64, np.int32, np.uint16])
def test_numpy_integers_are_counts_of_the_search(kind: type) -> None:
    sc = games.scenario("single-lane", 1)
    config = SearchConfig(samples_per_pair=kind(50), rollouts=kind(10), sample_budget=None, max_candidates=kind(1))
    validate_search_arguments(sc.game, sc.specs, config)


not_sources = st.one_of(
    st.text(max_size=4), st.integers(), st.none().map(lambda _: [None]), st.builds(lambda: [object()]),
    st.lists(st.one_of(st.integers(), st.text(max_size=2), st.none()), min_size=1, max_size=3),
)


@settings(max_examples=50, deadline=None)
@given(sources=not_sources)
def test_sources_are_checked_by_the_search_settings(sources: object) -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises(TypeError, match=r"^sources"):
        validate_search_arguments(sc.game, sc.specs, SearchConfig(), sources=sources)


class _Horizon:
    """Single Lane with another horizon."""

    def __init__(self, horizon: object) -> None:
        self.inner = games.scenario("single-lane", 1).game
        self.possible_agents = self.inner.possible_agents
        self.horizon = horizon

    def __getattr__(self, name: str) -> object:
        return getattr(self.inner, name)


bad_horizons = st.one_of(
    st.integers(max_value=0), st.integers(min_value=MAX_HORIZON + 1, max_value=10**30), st.floats(), st.booleans(),
    st.none(), st.text(max_size=3), st.sampled_from([1.5, "20", float("nan")]),
)


@SETTLE
@given(name=st.sampled_from(sorted(ALGORITHMS)), horizon=bad_horizons)
def test_every_algorithm_names_a_bad_horizon_on_entry(name: str, horizon: object, no_work: None) -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises((GameCapabilityError, GameModelError), match=r"_Horizon\.horizon must be an integer"):
        ALGORITHMS[name](_Horizon(horizon), sc.specs)


@settings(max_examples=40, deadline=None)
@given(argument=st.sampled_from(["episodes", "br_steps", "seed"]),
       value=st.one_of(st.integers(max_value=-1), huge, st.floats(), st.booleans(), st.text(max_size=3)))
def test_exact_evaluation_checks_the_learned_settings_too(argument: str, value: object) -> None:
    if argument == "seed" and isinstance(value, int) and not isinstance(value, bool) and value >= 0:
        return  # any int >= 0 is a seed
    sc = games.scenario("single-lane", 1)
    with pytest.raises(ValueError, match=f"^{argument} must be"):
        evaluate(sc.game, sc.specs, _StayPolicy(sc.game), exact=True, **{argument: value})
