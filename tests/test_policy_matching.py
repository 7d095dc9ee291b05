"""Policies and records matched to their game, spec and path: a policy resealed with states the game
does not have, a φ4 policy loaded for φ1, a record whose spec field does not match the policy it
holds, and a benchmark record copied to another run's path are all refused by name."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

import games
from marl_spec.bench.records import inspect_record, path_identity
from marl_spec.bench.runner import record_path
from marl_spec.errors import PolicyFormatError
from marl_spec.policy import policy_from_json
from marl_spec.policy_schema import StateValidation, seal
from marl_spec.run_result import run_record
from marl_spec.search import SearchResult, high_nash_search
from marl_spec.viz.common import load_policy_record

SMALL = {"edge_steps": 3000, "rollouts": 50, "samples_per_pair": 200, "candidates": "paths"}


def _record(k: int) -> dict[str, Any]:
    sc = games.scenario("intersection", k)
    result = high_nash_search(sc.game, sc.specs, seed=0, **SMALL)
    assert result.found
    return run_record(result, game=sc.name, spec=sc.k, variant=sc.variant, seed=0, settings=SMALL, include_policy=True)


@pytest.fixture(scope="module")
def records() -> dict[int, dict[str, Any]]:
    """Intersection φ1 and φ4 (the same game, the same three agents, other specs), about a second."""
    return {1: _record(1), 4: _record(4)}


def _reseal(policy: dict[str, Any]) -> dict[str, Any]:
    """The policy sealed again after an edit, as a hand editor who knows the format would."""
    inner = policy["path_policy"]
    policy["path_policy"] = seal({k: v for k, v in inner.items() if k not in ("format", "checksum")})
    return seal({k: v for k, v in policy.items() if k not in ("format", "checksum")})


def test_the_built_in_games_validate_states() -> None:
    for name, k in (("intersection", 1), ("gridworld", 1), ("single-lane", 1)):
        game = games.scenario(name, k).game
        assert isinstance(game, StateValidation)
        assert game.validate_state(game.initial_state) == game.initial_state


@pytest.mark.parametrize("where", ["punishment", "path table"])
def test_a_resealed_policy_with_states_of_no_such_game_is_refused(
    where: str, records: dict[int, dict[str, Any]]
) -> None:
    sc = games.scenario("intersection", 1)
    policy = copy.deepcopy(records[1]["policy"])
    if where == "punishment":
        table = next(t for t in policy["punishments"] if t)
        table[0][1] = [999, -5, 7]  # positions no car of the Intersection can be at
        wanted = "policy.punishments["
    else:
        edges = policy["path_policy"]["edges"]
        rows = next(e["table"] for e in edges if e["table"])
        rows[0][0] = ["not", "a", "state"]
        wanted = "policy.path_policy.edges["
    policy = _reseal(policy)
    with pytest.raises(PolicyFormatError, match="not a state of the game") as info:
        policy_from_json(policy, sc.game)
    assert info.value.path.startswith(wanted)
    policy_from_json(records[1]["policy"], sc.game)  # the policy as written loads


def test_a_policy_of_another_spec_is_refused(records: dict[int, dict[str, Any]]) -> None:
    phi1, phi4 = games.scenario("intersection", 1), games.scenario("intersection", 4)
    policy_from_json(records[4]["policy"], phi4.game, specs=phi4.specs)
    policy_from_json(records[4]["policy"], phi4.game, specs=[str(s) for s in phi4.specs.values()])
    with pytest.raises(PolicyFormatError, match=r"policy.specs\[\d\]: the policy was computed for agent_\d's spec"):
        policy_from_json(records[4]["policy"], phi1.game, specs=phi1.specs)
    with pytest.raises(PolicyFormatError, match="for 3 agents' specs"):
        policy_from_json(records[4]["policy"], phi1.game, specs=list(phi1.specs.values())[:2])


def test_a_record_whose_spec_field_is_not_its_policys_is_refused(
    records: dict[int, dict[str, Any]], tmp_path: Path
) -> None:
    moved = {**records[4], "spec": 1}  # a φ4 record relabelled φ1
    with pytest.raises(PolicyFormatError, match="the result names Intersection φ1.*computed for"):
        load_policy_record(moved, use="check")
    with pytest.raises(PolicyFormatError, match="computed for"):  # its own specs field against its policy
        SearchResult.from_json({**records[4], "specs": records[1]["specs"]}, games.scenario("intersection", 1).game)
    _, sc, _ = load_policy_record(records[4], use="check")
    assert sc.k == 4


@pytest.mark.parametrize("spec", [True, 1.9, None, "1", [1]])
def test_a_record_spec_of_the_wrong_kind_is_refused(spec: Any, records: dict[int, dict[str, Any]]) -> None:
    with pytest.raises(ValueError, match="spec field must be the spec number k"):
        load_policy_record({**records[1], "spec": spec}, use="check")


def test_path_identity_reads_the_layout_of_record_path() -> None:
    assert path_identity(record_path("out", "intersection", 4, "high-nash", 7)) == ("intersection", 4, "high-nash", 7)
    for other in ("out/x.json", "runs/g/phi01/a/seed1.json", "runs/g/phi1/a/seed01.json", "runs/g/phi1/a/seed1.txt"):
        assert path_identity(other) is None


@pytest.mark.parametrize("moved_to", [("intersection", 1, "high-nash", 1), ("gridworld", 1, "high-nash", 0),
                                      ("intersection", 2, "high-nash", 0), ("intersection", 1, "nvi", 0)])
def test_a_bench_record_copied_to_another_runs_path_is_not_counted_there(moved_to: tuple[str, int, str, int],
                                                                        tmp_path: Path) -> None:
    record = {"game": "intersection", "spec": 1, "algorithm": "high-nash", "seed": 0, "status": "ok", "welfare": 1.0,
              "epsilon_min": 0.0, "samples": 10}
    home = record_path(tmp_path, "intersection", 1, "high-nash", 0)
    home.parent.mkdir(parents=True)
    home.write_text(json.dumps(record))
    assert inspect_record(home) == (record, None)
    away = record_path(tmp_path, *moved_to)
    away.parent.mkdir(parents=True, exist_ok=True)
    away.write_text(json.dumps(record))
    data, problem = inspect_record(away)
    assert data is None and problem is not None and "sits at the path of" in problem


@pytest.mark.parametrize("seed", [True, 0.0, "0", None])
def test_a_bench_record_seed_of_the_wrong_kind_is_corrupt(seed: Any, tmp_path: Path) -> None:
    path = record_path(tmp_path, "intersection", 1, "high-nash", 0)
    path.parent.mkdir(parents=True)
    path.write_text(
        json.dumps({"game": "intersection", "spec": 1, "algorithm": "high-nash", "seed": seed, "status": "ok"})
    )
    data, problem = inspect_record(path)
    assert data is None and problem is not None and "seed" in problem
