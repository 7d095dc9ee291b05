"""Bad input gets one clear error, the same wording in every algorithm, before any sample.

The checks of each class (counts, flags, the game's own attributes, candidate sources) are run
on generated inputs of that class, not on a list of single values."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import games
from marl_spec import GameCapabilityError, GameModelError
from marl_spec.baselines.maqrm import maqrm
from marl_spec.baselines.nvi import nash_value_iteration
from marl_spec.search import high_nash_search
from marl_spec.validation import (
    MAX_COUNT,
    MAX_HORIZON,
    check_flag,
    check_game_and_specs,
    check_game_attributes,
    check_sources,
    in_range,
    positive_int,
)


@pytest.mark.parametrize("value", [0, -3, 1.5, True, "2", None])
def test_positive_int_refuses_non_positive_and_non_integers(value: object) -> None:
    with pytest.raises(ValueError, match=r"^steps must be a positive integer, got "):
        positive_int("steps", value)


def test_positive_int_accepts_numpy_integers() -> None:
    assert positive_int("k", np.int64(7)) == 7 and isinstance(positive_int("k", np.int64(7)), int)


def test_in_range_bounds_open_and_closed() -> None:
    assert in_range("exploration", 0, 0.0, 1.0) == 0.0
    with pytest.raises(ValueError, match=r"learning_rate must be in \(0.0, 1.0\], got 0"):
        in_range("learning_rate", 0, 0.0, 1.0, low_open=True)
    for bad in (1.01, float("nan"), False, "0.5"):
        with pytest.raises(ValueError, match="must be in"):
            in_range("discount", bad, 0.0, 1.0)


ALGORITHMS = {
    "HIGHNASHSEARCH": lambda game, specs: high_nash_search(game, specs),
    "NVI": lambda game, specs: nash_value_iteration(game, specs),
    "MAQRM": lambda game, specs: maqrm(game, specs),
}


@pytest.mark.parametrize("name", list(ALGORITHMS))
def test_every_algorithm_names_missing_and_unknown_agents_alike(name: str) -> None:
    sc = games.scenario("single-lane", 1)
    specs = dict(sc.specs)
    first = next(iter(specs))
    spec = specs.pop(first)
    specs["ghost"] = spec
    with pytest.raises(
        ValueError, match=r"specs must name exactly the game's agents .*; unknown: \['ghost'\]; missing: \["
    ):
        ALGORITHMS[name](sc.game, specs)
    with pytest.raises(ValueError, match=r"must be a Spec \(use parse_spec\), got str"):
        ALGORITHMS[name](sc.game, {a: "achieve reach" for a in sc.specs})


def test_a_game_without_horizon_is_named() -> None:
    class NoHorizon:
        possible_agents = ("a",)

    sc = games.scenario("single-lane", 1)
    with pytest.raises(GameCapabilityError, match="NVI needs a `horizon` attribute H; NoHorizon has none"):
        check_game_and_specs(NoHorizon(), {"a": next(iter(sc.specs.values()))}, "NVI")
    with pytest.raises(GameCapabilityError, match="possible_agents"):
        check_game_and_specs(object(), {}, "NVI")


# --- every count bounded, every flag a bool, the game's own attributes: generated inputs --------

NUMPY_INTEGERS = (np.int8, np.int16, np.int32, np.int64, np.uint8, np.uint16, np.uint32, np.uint64)

not_a_count = st.one_of(
    st.integers(max_value=0),
    st.integers(min_value=MAX_COUNT + 1, max_value=10**60),
    st.just(2**63),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=5),
    st.none(),
    st.lists(st.integers(1, 5), max_size=2),
)


@settings(max_examples=200, deadline=None)
@given(value=not_a_count)
def test_a_count_outside_its_range_or_of_another_kind_is_refused_naming_the_range(value: object) -> None:
    with pytest.raises(
        ValueError, match=r"^samples_per_pair must be a positive integer, got .* \(accepted: 1 to 1,000,000,000,000\)$"
    ):
        positive_int("samples_per_pair", value)


@settings(max_examples=100, deadline=None)
@given(data=st.data())
def test_numpy_integers_in_range_are_counts(data: st.DataObject) -> None:
    kind = data.draw(st.sampled_from(NUMPY_INTEGERS))
    value = data.draw(st.integers(1, min(MAX_COUNT, int(np.iinfo(kind).max))))
    got = positive_int("k", kind(value))
    assert got == value and type(got) is int


@settings(max_examples=100, deadline=None)
@given(value=st.one_of(
    st.text(max_size=6), st.integers(), st.floats(), st.none(), st.lists(st.booleans(), max_size=2),
    st.sampled_from(["no", "False", "false", "0", "", "yes"]),
))
def test_a_flag_is_only_a_real_bool(value: object) -> None:
    with pytest.raises(ValueError, match=r"^certify must be True or False, got "):
        check_flag("certify", value)


def test_real_bools_are_flags() -> None:
    assert check_flag("certify", True) is True and check_flag("certify", np.bool_(False)) is False


class _Game:
    """A game that is only its attributes."""

    def __init__(self, agents: object, horizon: object) -> None:
        self.possible_agents = agents
        self.horizon = horizon


bad_horizons = st.one_of(
    st.integers(max_value=0),
    st.integers(min_value=MAX_HORIZON + 1, max_value=10**40),
    st.floats(),
    st.booleans(),
    st.none(),
    st.text(max_size=4),
    st.sampled_from(["20", 1.5, float("nan"), np.float64(3.0)]),
)


@settings(max_examples=150, deadline=None)
@given(horizon=bad_horizons)
def test_a_bad_horizon_is_named_on_entry(horizon: object) -> None:
    with pytest.raises((GameCapabilityError, GameModelError), match=r"^_Game\.horizon must be an integer"):
        check_game_attributes(_Game(["a"], horizon), "NVI")


@settings(max_examples=50, deadline=None)
@given(horizon=st.integers(1, MAX_HORIZON), kind=st.sampled_from((int, np.int64, np.int32)))
def test_an_integer_horizon_in_range_is_taken_as_an_int(horizon: int, kind: type) -> None:
    agents, h = check_game_attributes(_Game(("a", "b"), kind(horizon)), "NVI")
    assert agents == ["a", "b"] and h == horizon and type(h) is int


bad_agent_lists = st.one_of(
    st.just([]),
    st.just(()),
    st.text(max_size=5),
    st.integers(),
    st.builds(
        lambda names: names + names[:1], st.lists(st.text(min_size=1, max_size=3), min_size=1, max_size=3, unique=True)
    ),
    st.lists(st.lists(st.integers(), max_size=1), min_size=1, max_size=2),
    st.builds(set, st.lists(st.text(max_size=2), max_size=2)),
)


@settings(max_examples=100, deadline=None)
@given(agents=bad_agent_lists)
def test_bad_possible_agents_are_named_on_entry(agents: object) -> None:
    with pytest.raises((GameCapabilityError, GameModelError), match=r"_Game\.possible_agents"):
        check_game_attributes(_Game(agents, 5), "NVI")


class _Source:
    name = "mine"
    needs_model = False
    accepted_on_model = False
    seconds = 0.0

    def candidates(self, context: object) -> list:
        return []


not_a_source = st.one_of(
    st.none(), st.integers(), st.text(max_size=3), st.builds(object), st.just(_Source), st.just(len),
    st.builds(lambda: type("NoFlag", (), {"name": "x", "needs_model": "no", "candidates": lambda self, c: []})()),
)


@settings(max_examples=100, deadline=None)
@given(sources=st.one_of(
    st.text(max_size=4), st.integers(), st.builds(dict), st.builds(_Source),
    st.lists(not_a_source, min_size=1, max_size=3).map(lambda xs: [_Source(), *xs]),
))
def test_sources_that_are_not_candidate_sources_are_refused_naming_sources(sources: object) -> None:
    with pytest.raises(TypeError, match=r"^sources(\[\d+\])? "):
        check_sources(sources)


@pytest.mark.parametrize("member", ["accepted_on_model", "seconds"])
def test_a_source_without_a_declared_member_is_refused_naming_it(member: str) -> None:
    members = {"name": "x", "needs_model": False, "accepted_on_model": False, "seconds": 0.0,
               "candidates": lambda self, c: []}
    del members[member]
    source = type("Partial", (), members)()
    with pytest.raises(TypeError, match=rf"^sources\[0\] .*`{member}`"):
        check_sources([source])
    assert check_sources([_Source()])[0].name == "mine"


def test_candidate_sources_pass() -> None:
    assert check_sources(None) is None
    assert len(check_sources((_Source(), _Source()))) == 2  # type: ignore[arg-type]
