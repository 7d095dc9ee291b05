"""π ⋈ τ's robust DP graph listed from VERIFYNASH's support graph (``certificate.support_problem``):
the bounds, pair weights and occupancies of the generic forward pass, rows with a shared body solved once."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from marl_spec.certificate.occupancy import verification_occupancy
from marl_spec.certificate.robust_dp import RobustProblem, robust_bounds
from marl_spec.certificate.support_problem import robust_problem_of
from marl_spec.nash.punishment import PunishmentGames
from marl_spec.search.verify import nash_policy_of

from .random_games import verified_on_a_factored_estimate, verified_on_an_estimate


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), actions=st.sampled_from([2, 3]), base=st.sampled_from([5, 20, 2000]))
def test_the_robust_graph_listed_from_the_support_graph_gives_the_forward_pass_bounds(
    seed: int, actions: int, base: int
) -> None:
    """``robust_problem_of`` (π ⋈ τ's nodes from VERIFYNASH's support graph) and ``RobustProblem.build``
    (the forward pass over any policy) give the same L_j, U_j, pair weights and occupancies."""
    punishment, verdict, sets = verified_on_an_estimate(seed, actions, base)
    model, machines = punishment.model, punishment.machines
    policy = nash_policy_of(verdict, punishment)
    generic = RobustProblem.build(model, sets, policy)
    listed = robust_problem_of(verdict.support, punishment, sets, policy)
    for want, got in zip(robust_bounds(model, sets, policy, machines, problem=generic),
                         robust_bounds(model, sets, policy, machines, problem=listed)):
        assert got.on_policy == pytest.approx(want.on_policy, abs=1e-12)
        assert got.deviation == pytest.approx(want.deviation, abs=1e-12)
        np.testing.assert_allclose(got.pair_weight, want.pair_weight, atol=1e-9)
    for want, got in zip(verification_occupancy(generic, sets), verification_occupancy(listed, sets)):
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), atol=1e-12)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), base=st.sampled_from([5, 12, 40]))
def test_with_composed_cells_the_listed_graph_bounds_what_pi_join_tau_does(seed: int, base: int) -> None:
    """On factored sets with composed cells (successors no pair showed), π ⋈ τ built for those sets
    punishes wherever the listed graph assumes it does, so the listed bounds hold for that very
    policy: U_j at least, and L_j at most, what the forward pass over the policy gives (the listed
    graph moves π's own composed cells into the rest cell, where the forward pass follows the
    policy there). Without composed cells the two are equal (the property above)."""
    punishment, verdict, sets = verified_on_a_factored_estimate(seed, base)
    model, machines = punishment.model, punishment.machines
    policy = nash_policy_of(verdict, punishment, sets)
    generic = RobustProblem.build(model, sets, policy)
    listed = robust_problem_of(verdict.support, punishment, sets, policy)
    for want, got in zip(robust_bounds(model, sets, policy, machines, problem=generic, weights=False),
                         robust_bounds(model, sets, policy, machines, problem=listed, weights=False)):
        assert got.deviation >= want.deviation - 1e-12
        assert got.on_policy <= want.on_policy + 1e-12


def test_composed_cells_occur_in_the_factored_test_games() -> None:
    """(The property above is not vacuous: its games' sets do have composed cells.)"""
    _, _, sets = verified_on_a_factored_estimate(3, 5)
    assert sets.observed is not None and (~sets.observed).sum() > 0


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), actions=st.sampled_from([2, 3]), base=st.sampled_from([5, 20]))
def test_rows_that_share_a_body_give_the_bounds_of_rows_with_their_own(seed: int, actions: int, base: int) -> None:
    """The listed graph's rows of j with one pair and one δ(q_j, s) share their successors; solving
    each such body once gives the bounds of every row solved alone, and the pair weights and
    occupancies (read row by row) are those of rows that each list their own successors."""
    _check_shared_bodies(*verified_on_an_estimate(seed, actions, base))


def test_rows_share_bodies_on_a_small_game() -> None:
    """(The property above, on a game where j's deviations at on-policy nodes and on ⊤ nodes meet
    the same ⊤ successors: some rows do share a body.)"""
    punishment, verdict, sets = verified_on_an_estimate(1, 3, 20)
    listed = _check_shared_bodies(punishment, verdict, sets)
    assert sum(len(st.row_node) - (len(st.entry_ptr) - 1) for st in listed.steps) > 0


def _check_shared_bodies(punishment: PunishmentGames, verdict: Any, sets: Any) -> RobustProblem:
    from marl_spec.certificate.robust_dp import rows_of

    model, machines = punishment.model, punishment.machines
    policy = nash_policy_of(verdict, punishment)
    listed = robust_problem_of(verdict.support, punishment, sets, policy)
    alone = RobustProblem(model, listed.graph, listed.layers,
                          [rows_of(step, np.arange(len(step.row_node)))[0] for step in listed.steps], listed.horizon)
    assert listed.entries == alone.entries
    for own in alone.steps:  # a body's entries are the cells of its rows' pair
        _, cells = sets.cells_of(own.row_pair)
        np.testing.assert_array_equal(own.entry_cell, cells)
    # without pair weights the listed graph's bodies are solved once each
    for want, got in zip(robust_bounds(model, sets, policy, machines, problem=alone, weights=False),
                         robust_bounds(model, sets, policy, machines, problem=listed, weights=False)):
        assert got.on_policy == pytest.approx(want.on_policy, abs=1e-12)
        assert got.deviation == pytest.approx(want.deviation, abs=1e-12)
    # with them every row is solved on its own: the same arrays, so the same bits
    for want, got in zip(robust_bounds(model, sets, policy, machines, problem=alone),
                         robust_bounds(model, sets, policy, machines, problem=listed)):
        assert (got.on_policy, got.deviation) == (want.on_policy, want.deviation)
        np.testing.assert_array_equal(got.pair_weight, want.pair_weight)
    for want, got in zip(verification_occupancy(alone, sets), verification_occupancy(listed, sets)):
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), atol=1e-12)
    return listed
