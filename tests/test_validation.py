"""Bad input gets one clear error, the same wording in every algorithm, before any sample."""

from __future__ import annotations

import numpy as np
import pytest

import games
from marl_spec import GameCapabilityError
from marl_spec.baselines.maqrm import maqrm
from marl_spec.baselines.nvi import nash_value_iteration
from marl_spec.search import high_nash_search
from marl_spec.validation import check_game_and_specs, in_range, positive_int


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
    with pytest.raises(ValueError, match=r"specs must name exactly the game's agents .*; unknown: \['ghost'\]; missing: \["):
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
