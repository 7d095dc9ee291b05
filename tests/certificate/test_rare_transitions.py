"""Games built to fool point estimates: a rare transition (probability 0.01-0.05) that opens a
deviation. A plan checked on M̃ alone (``sample_budget="verify"``) can be far from an equilibrium
there; the default (``"certify"``) either certifies, and then the real gain is ≤ ε̄ ≤ ε, or says
"not certified". ε̄ bounds the exact ε_min on every run (the certificate's theorem, with
probability ≥ 1 − p; docs/certificate.md)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from marl_spec import high_nash_search
from marl_spec.evaluation import exact_scores

from .random_games import RareShortcutRace

EPSILON = 0.05


def _race(game_seed: int) -> RareShortcutRace:
    """A race of length 3-5, horizon 8-12 and shortcut probability 0.01-0.05, drawn from ``game_seed``."""
    gen = np.random.default_rng(game_seed)
    length, horizon, rare = int(gen.integers(3, 6)), int(gen.integers(8, 13)), float(gen.uniform(0.01, 0.05))
    return RareShortcutRace(length=length, horizon=horizon, rare=rare, seed=game_seed)


def _search(game: RareShortcutRace, seed: int, **options: object) -> tuple[object, float | None]:
    result = high_nash_search(game, game.specs(), seed=seed, **options)
    eps_min = exact_scores(game, game.specs(), result.policy).epsilon_min if result.policy is not None else None
    return result, eps_min


@pytest.mark.parametrize("game_seed", [5, 19])
def test_a_plan_checked_on_the_estimate_is_fooled_and_the_default_does_not_claim_it(game_seed: int) -> None:
    game = _race(game_seed)
    cheap, cheap_gain = _search(game, game_seed, sample_budget="verify")
    assert cheap.found and cheap_gain is not None and cheap_gain > EPSILON  # passes on M̃, not an ε-equilibrium
    assert cheap.verdict.startswith("not certified") and cheap.epsilon_bound >= cheap_gain
    default, gain = _search(game, game_seed)
    assert default.config["sample_budget"] == "certify"
    assert default.found and gain is not None and default.epsilon_bound >= gain
    if default.verdict == "PAC-certified":
        assert gain <= default.epsilon_bound <= EPSILON
    else:
        assert default.verdict.startswith(f"not certified: ε̄ = {default.epsilon_bound:.3g} > ε = {EPSILON:g}")
        assert "estimation samples to certify" in default.verdict


def test_the_default_certifies_a_short_race_and_the_real_gain_is_within_the_bound() -> None:
    game = RareShortcutRace(length=2, horizon=5, rare=0.05, seed=1)
    result, gain = _search(game, 1)
    assert result.verdict == "PAC-certified"
    assert gain is not None and gain <= result.epsilon_bound <= EPSILON


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(length=st.integers(2, 3), horizon=st.integers(4, 8), rare=st.floats(0.01, 0.05), seed=st.integers(0, 10_000))
def test_every_certified_result_is_an_epsilon_equilibrium_of_the_real_game(length: int, horizon: int, rare: float,
                                                                             seed: int) -> None:
    game = RareShortcutRace(length=length, horizon=horizon, rare=rare, seed=seed)
    result, gain = _search(game, seed)
    if not result.found:
        return
    assert gain is not None and result.epsilon_bound is not None
    assert gain <= result.epsilon_bound + 1e-9
    if result.verdict == "PAC-certified":
        assert gain <= EPSILON
