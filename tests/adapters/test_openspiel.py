"""OpenSpiel games through ``marl_spec.adapters.openspiel``: the search on pathfinding and markov_soccer
agrees with exact evaluation, snapshots are Markov and restorable, and pyspiel stays optional."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

import marl_spec
from games.conformance import distribution_sums_to_one, model_agreement_test, reachable_states, restorable_game_test
from marl_spec.adapters.openspiel import (
    PYSPIEL_MISSING,
    agent_index,
    assert_markov,
    from_openspiel,
    plane_cells,
)
from marl_spec.errors import DependencyNotInstalled, GameCapabilityError, GameModelError, PredicateArgumentError
from marl_spec.jsonio import from_jsonable, to_jsonable

needs_pyspiel = pytest.mark.skipif(importlib.util.find_spec("pyspiel") is None, reason="pyspiel is not installed")

GRID = "a.B\n...\nb.A\n"
"""Player 0 starts top left and goes to bottom right (A); player 1 goes from bottom left to top right (B)."""


def at_goal(state: Any, player: str) -> bool:
    """the player stands on its destination"""
    n = state.get_game().num_players()
    p = agent_index(player, n)
    return plane_cells(state, p) == plane_cells(state, 2 * n + p)  # planes: players, starts, destinations


def pathfinding(**kwargs: Any) -> marl_spec.adapters.OpenSpielGame:
    return from_openspiel("pathfinding", {"grid": GRID}, predicates={"at_goal": at_goal}, horizon=8, **kwargs)


def scored(state: Any, player: str) -> bool:
    """the player has scored a goal"""
    return state.is_terminal() and state.returns()[agent_index(player, 2)] > 0


def has_ball(state: Any, player: str) -> bool:
    """the player holds the ball"""
    return not state.is_terminal() and bool(plane_cells(state, 2 * agent_index(player, 2) + 1))


def _sound(game: Any, texts: dict[str, str]) -> tuple[Any, Any]:
    specs = {agent: marl_spec.parse_spec(text, game) for agent, text in texts.items()}
    result = marl_spec.high_nash_search(game, specs, seed=0)
    assert result.found, result.summary()
    exact = marl_spec.evaluate(game, specs, result.policy, exact=True)
    assert exact.epsilon_min <= result.epsilon_bound, (exact.epsilon_min, result.epsilon_bound)
    return result, exact


@needs_pyspiel
def test_default_search_on_pathfinding_agrees_with_exact_evaluation() -> None:
    game = pathfinding()
    result, exact = _sound(game, {a: f"achieve at_goal({a})" for a in game.possible_agents})
    assert result.welfare == pytest.approx(1.0) and exact.welfare == pytest.approx(1.0)
    assert result.verdict_text().startswith("PAC-certified"), result.summary()


@needs_pyspiel
def test_default_search_on_markov_soccer_agrees_with_exact_evaluation() -> None:
    # the first node is a chance node (where the ball appears); moves are resolved in a random order
    game = from_openspiel(
        "markov_soccer", {"grid": "....\nAO.B\n...."}, predicates={"scored": scored, "has_ball": has_ball}, horizon=10
    )
    assert assert_markov(game, depth=3, histories=2) > 0
    _sound(game, {"player_0": "achieve scored(player_0)", "player_1": "achieve has_ball(player_1)"})


@needs_pyspiel
def test_assert_markov_passes_on_pathfinding_and_catches_a_key_that_forgets() -> None:
    assert assert_markov(pathfinding(), depth=3) > 0
    forgetful = pathfinding(state_key=lambda state: tuple(plane_cells(state, 0)))  # player 1's position is lost
    with pytest.raises(GameModelError, match=r"not Markov: key \(\(0, 0\),\) under joint action .* after history"):
        assert_markov(forgetful, depth=3)


@needs_pyspiel
def test_snapshot_restore_and_the_model() -> None:
    game = pathfinding()
    restorable_game_test(game)
    states = reachable_states(game)
    assert len(states) == 72 and distribution_sums_to_one(game, states) == 72 * 25
    contested = next(s for s in states if len(game.transition_distribution(s, (1, 2))) == 2)  # both step into one cell
    assert sorted(game.transition_distribution(contested, (1, 2)).values()) == [0.5, 0.5]
    assert model_agreement_test(game, contested, (1, 2), n=2000) > 1e-3
    for key in list(states)[:5]:
        game.restore(key)
        assert game.snapshot() == key and game.key_of(game.pyspiel_state(key)) == key
        assert from_jsonable(to_jsonable(key)) == key  # keys survive result JSON
    with pytest.raises(GameCapabilityError, match="unknown snapshot"):
        game.restore((0, 0, (), ()))


@needs_pyspiel
def test_turn_based_games_take_the_movers_action_and_replace_illegal_ones() -> None:
    win = {"win": lambda state, player: state.is_terminal() and state.returns()[agent_index(player, 2)] > 0}
    game = from_openspiel("tic_tac_toe", predicates=win, horizon=9)
    s0 = game.initial_state
    assert game.transition_distribution(s0, (4, 0)) == game.transition_distribution(s0, (4, 8))  # player 1 waits
    (after,) = game.transition_distribution(s0, (4, 0))
    (again,) = game.transition_distribution(after, (4, 4))  # cell 4 is taken: player 1 plays its first legal action
    assert game.pyspiel_state(again).history() == [4, 0]
    assert assert_markov(game, depth=3, histories=2) > 0


@needs_pyspiel
def test_predicate_arguments_fail_when_the_spec_is_parsed() -> None:
    with pytest.raises(PredicateArgumentError, match="player_7"):
        marl_spec.parse_spec("achieve at_goal(player_7)", pathfinding())


@needs_pyspiel
def test_unsupported_games_say_what_is_supported() -> None:
    with pytest.raises(GameCapabilityError, match="perfect information.*state_key"):
        from_openspiel("kuhn_poker", predicates={}, horizon=3)
    with pytest.raises(GameCapabilityError, match="supported: simultaneous and turn-based"):
        from_openspiel("mfg_crowd_modelling", predicates={}, horizon=3)


def test_a_missing_pyspiel_raises_dependency_not_installed(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pyspiel", None)  # import pyspiel now raises ImportError
    with pytest.raises(DependencyNotInstalled, match=r'pip install "marl-spec\[openspiel\]"'):
        from_openspiel("pathfinding", predicates={}, horizon=5)
    assert 'pip install "marl-spec[openspiel]"' in PYSPIEL_MISSING


def test_the_adapters_import_without_pyspiel() -> None:
    code = "import sys; sys.modules['pyspiel'] = None; import marl_spec.adapters, marl_spec.adapters.openspiel"
    subprocess.run([sys.executable, "-c", code], check=True)


@needs_pyspiel
def test_the_example_runs() -> None:
    root = Path(__file__).resolve().parents[2]
    cmd = [
        sys.executable,
        str(root / "examples" / "openspiel_pathfinding.py"),
        "--grid",
        "a.B/.../b.A",
        "--horizon",
        "8",
    ]
    out = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=120, check=True).stdout
    assert "no mismatch" in out and "exact: welfare 1.000, epsilon_min 0.0000" in out
