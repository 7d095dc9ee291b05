"""Every public entry point refuses a bad argument by name, before any expensive work.

One test per class of defect: ranges of ε, δ, p; booleans as numbers; seeds; callables;
optional integers; NaN guards; specs held against the game (agent count, another game's
predicates); snapshot hashability; capabilities that are present but not callable; the
evaluators' specs, policy and true model.
"""

from __future__ import annotations

import math
import sys

import pytest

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
from marl_spec.search import high_nash_search

SEARCH = sys.modules["marl_spec.search.high_nash_search"]


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if the search starts enumerating: validation must come first."""

    def boom(*args: object, **kwargs: object) -> None:
        raise AssertionError("enumeration ran before the arguments were checked")

    for name in ("estimate_model", "estimate_adaptively"):
        monkeypatch.setattr(SEARCH, name, boom)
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
