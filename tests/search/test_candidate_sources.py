"""The candidate-source seam of HIGHNASHSEARCH: merging, a source that runs after BFS-ESTIMATE,
and VERIFYNASH on a candidate that is not a path policy."""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import numpy as np
import pytest

import games
from marl_spec.nash.punishment import PunishmentGames
from marl_spec.search import (
    Candidate,
    CandidateContext,
    CandidateSource,
    PathCandidates,
    PlannedCandidates,
    high_nash_search,
    merge_candidates,
    punishment_strategy,
    verify_candidate,
)
from marl_spec.types import EnvState
from marl_spec.validation import check_sources

SMALL = {"edge_steps": 4000, "rollouts": 200, "samples_per_pair": 400, "candidates": "paths"}


class ConstantPolicy:
    """Every agent plays action 0 forever: a one-memory ``DeterministicPolicy``."""

    def __init__(self, agents: list[str], joint_actions: list[tuple[int, ...]]) -> None:
        self.agents = agents
        self.joint_actions = joint_actions

    def initial_memory(self) -> Hashable:
        return ("init",)

    def read_first(self, memory: Hashable, state: EnvState) -> Hashable:
        return 0

    def action_index(self, memory: Hashable, state: EnvState) -> int:
        return 0

    def action(self, memory: Hashable, state: EnvState) -> tuple[int, ...]:
        return self.joint_actions[0]

    def advance(self, memory: Hashable, state: EnvState, next_state: EnvState) -> Hashable:
        return 0

    def to_json(self) -> dict[str, Any]:
        return {"type": "ConstantPolicy"}


class ConstantSource(CandidateSource):
    """A source that needs M̃ (as planned candidates do) and proposes ``ConstantPolicy`` first."""

    name = "constant"
    needs_model = True

    def __init__(self) -> None:
        self.context: CandidateContext | None = None
        self.steps_seen = -1

    def candidates(self, context: CandidateContext) -> list[Candidate]:
        self.context = context
        self.steps_seen = context.sampler.steps
        policy = ConstantPolicy(list(context.agents), list(context.sampler.joint_actions))
        return [Candidate("constant", 0, policy, welfare=2.0, scores={a: 1.0 for a in context.agents},
                          record={"note": "all wait"})]


def _cand(source: str, rank: int, welfare: float) -> Candidate:
    return Candidate(source, rank, policy=None, welfare=welfare, scores={})  # type: ignore[arg-type]


def test_merge_orders_by_welfare_then_source_then_rank() -> None:
    a = [_cand("a", 0, 0.9), _cand("a", 1, 0.5), _cand("a", 2, 0.5)]
    b = [_cand("b", 0, 0.7), _cand("b", 1, 0.5)]
    merged = merge_candidates([a, b])
    assert [(c.source, c.rank) for c in merged] == [("a", 0), ("b", 0), ("a", 1), ("a", 2), ("b", 1)]
    assert merge_candidates([a]) == a


def test_sources_follow_the_protocol() -> None:
    assert isinstance(PathCandidates(), CandidateSource)
    assert isinstance(ConstantSource(), CandidateSource)
    assert isinstance(PlannedCandidates(), CandidateSource)


def test_a_subclass_of_candidate_source_inherits_the_declared_defaults() -> None:
    source = ConstantSource()
    assert source.accepted_on_model is False and source.seconds == 0.0
    assert check_sources([source]) == [source]
    assert PlannedCandidates().accepted_on_model is True


@pytest.fixture(scope="module")
def with_and_without() -> tuple[Any, Any, Any, ConstantSource]:
    sc = games.scenario("intersection", 1)
    plain = high_nash_search(sc.game, sc.specs, seed=3, **SMALL)
    source = ConstantSource()
    sc = games.scenario("intersection", 1)
    both = high_nash_search(sc.game, sc.specs, seed=3, sources=[PathCandidates(), source], **SMALL)
    return sc, plain, both, source


def test_a_late_source_sees_the_model_and_is_verified_in_welfare_order(with_and_without: Any) -> None:
    sc, plain, both, source = with_and_without
    ctx = source.context
    assert ctx is not None and ctx.model is not None and ctx.deviated_values is not None and ctx.labels is not None
    assert len(ctx.deviated_values) == len(ctx.labels) == len(sc.game.possible_agents)
    # it ran after BFS-ESTIMATE and took no simulator step of its own
    assert source.steps_seen == both.samples["total"] == plain.samples["total"]
    first = both.candidates[0]
    assert first["source"] == "constant" and first["note"] == "all wait" and first["rank"] == 0
    # nobody moves, so nobody's spec holds; a car alone on the road gains by driving: rejected
    assert all(v == 0.0 for v in first["scores"].values())
    assert not first["accepted"] and max(first["deviations"].values()) > 0.05


def test_adding_a_rejected_source_leaves_the_path_verification_unchanged(with_and_without: Any) -> None:
    _, plain, both, _ = with_and_without
    rest = [{k: v for k, v in rec.items() if k != "rank"} for rec in both.candidates[1:]]
    assert rest == [{k: v for k, v in rec.items() if k != "rank"} for rec in plain.candidates]
    assert [rec["rank"] for rec in both.candidates] == list(range(len(both.candidates)))
    assert both.found == plain.found and both.welfare == plain.welfare and both.deviations == plain.deviations
    assert both.stats["candidates_enumerated"] == plain.stats["candidates_enumerated"] + 1


def test_verify_candidate_and_punstrat_on_a_policy_that_is_not_a_path_policy(with_and_without: Any) -> None:
    sc, _, both, source = with_and_without
    ctx = source.context
    assert ctx is not None and ctx.model is not None and ctx.labels is not None and ctx.deviated_values is not None
    punishment = ctx.punishment
    assert isinstance(punishment, PunishmentGames) and punishment.machines == ctx.machines
    cand = ConstantSource().candidates(ctx)[0]
    verdict = verify_candidate(cand, punishment, epsilon=0.05, delta=0.01)
    assert verdict.record(list(ctx.agents), 0) == both.candidates[0]
    assert verdict.memory_states == 1
    with pytest.raises(ValueError, match="accepted"):
        punishment_strategy(verdict, punishment)
    # with a margin wide enough every candidate passes, and PUNSTRAT wraps the constant policy
    lenient = verify_candidate(cand, punishment, epsilon=2.0, delta=0.01)
    assert lenient.accepted
    nash = punishment_strategy(lenient, punishment)
    s0 = ctx.model.states[0]
    assert nash.action_distribution(nash.initial_memory(), s0, 0) == {cand.policy.action(0, s0): 1.0}
    assert np.isclose(lenient.welfare, 0.0)
