"""Policy JSON: schema errors name the JSON path, the format version is checked, and a file
changed after it was written is refused (never loaded with other numbers), and data nested
deeper than any policy is refused before it is walked."""

from __future__ import annotations

import copy
import json
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import games
from marl_spec import MarlSpecError, PolicyFormatError, exact_scores, policy_from_json
from marl_spec.baselines.maqrm import maqrm
from marl_spec.jsonio import MAX_JSON_DEPTH
from marl_spec.policy_schema import FORMAT_VERSION, seal
from marl_spec.search import high_nash_search

SC = games.scenario("intersection", 1)


@pytest.fixture(scope="module")
def nash() -> dict[str, Any]:
    result = high_nash_search(
        SC.game, SC.specs, seed=1, edge_steps=3000, rollouts=50, samples_per_pair=200, candidates="paths"
    )
    assert result.found and not result.punishments_pure  # mixed punishments: distributions to tamper with
    return json.loads(json.dumps(result.policy.to_json()))


@pytest.fixture(scope="module")
def timed() -> dict[str, Any]:
    return json.loads(json.dumps(maqrm(SC.game, SC.specs, seed=0, steps=20_000).policy.to_json()))


def _numbers(data: dict[str, Any]) -> tuple[dict[str, float], dict[str, float]]:
    ev = exact_scores(SC.game, SC.specs, policy_from_json(data, SC.game))
    return ev.scores, ev.best_response


def _resealed(data: dict[str, Any], edit: Any) -> dict[str, Any]:
    """``data`` edited, then sealed again (as a buggy writer would produce it)."""
    out = copy.deepcopy(data)
    edit(out)
    if out.get("type") == "NashPolicy":
        seal(out["path_policy"])
    return seal(out)


def test_a_sealed_policy_round_trips(nash: dict[str, Any], timed: dict[str, Any]) -> None:
    for data in (nash, timed, nash["path_policy"]):
        assert data["format"] == FORMAT_VERSION and len(data["checksum"]) == 64
        policy_from_json(data, SC.game)


def test_probabilities_must_sum_to_one(nash: dict[str, Any], timed: dict[str, Any]) -> None:
    j, r = next((j, r) for j, table in enumerate(nash["punishments"]) for r, row in enumerate(table) if len(row[3]) > 1)

    def triple(d: dict[str, Any]) -> None:
        for entry in d["punishments"][j][r][3]:
            entry[1] *= 3

    with pytest.raises(PolicyFormatError, match=rf"^policy.punishments\[{j}\]\[{r}\]\[3\]") as info:
        policy_from_json(_resealed(nash, triple), SC.game)
    assert info.value.path.startswith(f"policy.punishments[{j}][{r}][3]")

    def spread(d: dict[str, Any]) -> None:  # each entry still a probability, the sum is not 1
        for entry in d["punishments"][j][r][3]:
            entry[1] = 0.9

    with pytest.raises(PolicyFormatError, match=rf"policy.punishments\[{j}\]\[{r}\]\[3\]: probabilities sum to 1.8"):
        policy_from_json(_resealed(nash, spread), SC.game)

    def halve(d: dict[str, Any]) -> None:
        d["table"][0][3][0][1] *= 0.5

    with pytest.raises(PolicyFormatError, match=r"policy.table\[0\]\[3\]: probabilities sum to 0.5"):
        policy_from_json(_resealed(timed, halve), SC.game)

    def negative(d: dict[str, Any]) -> None:
        d["table"][0][3] = [[d["table"][0][3][0][0], -1.0]]

    with pytest.raises(PolicyFormatError, match=r"policy.table\[0\]\[3\]\[0\]\[1\]: expected a probability"):
        policy_from_json(_resealed(timed, negative), SC.game)


@pytest.mark.parametrize(
    ("edit", "path"),
    [
        (lambda d: d["path_policy"].pop("edges"), "policy.path_policy.edges"),
        (lambda d: d["path_policy"].__setitem__("default", 10_000), "policy.path_policy.default"),
        (
            lambda d: d["path_policy"]["joint_actions"][0].__setitem__(0, 7),
            r"policy.path_policy.joint_actions\[0\]\[0\]",
        ),
        (
            lambda d: d["path_policy"]["edges"][0]["table"][0].__setitem__(2, "1"),
            r"policy.path_policy.edges\[0\].table\[0\]\[2\]",
        ),
        (
            lambda d: d["path_policy"]["edges"][0]["monitor"]["tracks"][0].__setitem__("target", 99),
            r"policy.path_policy.edges\[0\].monitor.tracks\[0\].target",
        ),
        (lambda d: d["punishments"].pop(), "policy.punishments"),
        (lambda d: d["punishments"][1][0].__setitem__(0, -1), r"policy.punishments\[1\]\[0\]\[0\]"),
        (lambda d: d["punishments"][1][0][3][0][0].append(0), r"policy.punishments\[1\]\[0\]\[3\]\[0\]\[0\]"),
        (lambda d: d.__setitem__("specs", d["specs"][:1]), "policy.specs"),
        (lambda d: d.__setitem__("all_pure", True), "policy.all_pure"),
        (lambda d: d["path_policy"].__setitem__("agents", ["a", "b", "c"]), "policy.path_policy.agents"),
    ],
)
def test_schema_errors_name_the_json_path(nash: dict[str, Any], edit: Any, path: str) -> None:
    with pytest.raises(PolicyFormatError, match=f"^{path}"):
        policy_from_json(_resealed(nash, edit), SC.game)


def test_format_version_and_type_are_checked(nash: dict[str, Any]) -> None:
    for version in (None, 1, 3, "2", True):
        data = dict(nash, format=version)
        with pytest.raises(PolicyFormatError, match=r"policy.format: this marl_spec reads policy format 2"):
            policy_from_json(data, SC.game)
    with pytest.raises(
        PolicyFormatError,
        match=r"policy.type: expected PathPolicy or NashPolicy or TimedPolicy or PlannedPolicy, got 'Q'",
    ):
        policy_from_json(dict(nash, type="Q"), SC.game)
    # a whole result record is read through its "policy" entry, checked the same way
    assert type(policy_from_json({"algorithm": "high-nash", "policy": nash}, SC.game)).__name__ == "NashPolicy"
    with pytest.raises(PolicyFormatError, match=r"policy.format"):
        policy_from_json({"algorithm": "high-nash", "policy": dict(nash, format=1)}, SC.game)
    with pytest.raises(PolicyFormatError, match="policy: expected a policy JSON object"):
        policy_from_json([nash], SC.game)  # type: ignore[arg-type]


def test_a_changed_action_index_is_caught_by_the_checksum(nash: dict[str, Any]) -> None:
    data = copy.deepcopy(nash)
    row = data["path_policy"]["edges"][0]["table"][0]
    row[2] = (row[2] + 1) % len(data["path_policy"]["joint_actions"])  # still a valid index
    with pytest.raises(PolicyFormatError, match="policy.checksum: does not match the content"):
        policy_from_json(data, SC.game)


# --- fuzz: mutated valid policies load with identical numbers or fail with a library error ----


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node[:6]):  # the first rows of every table are enough
            out += _paths(v, (*prefix, i))
    return out


MUTATIONS = (
    "scale",
    "plus_one",
    "negate",
    "to_string",
    "to_none",
    "to_bool",
    "delete",
    "add_key",
    "duplicate",
    "empty",
)


def _mutate(data: dict[str, Any], path: tuple[Any, ...], how: str, factor: float) -> bool:
    """Apply one mutation in place; False when it does not apply to the node."""
    if not path:
        return False
    parent = data
    for key in path[:-1]:
        parent = parent[key]
    key = path[-1]
    value = parent[key]
    if how == "scale" and isinstance(value, (int, float)) and not isinstance(value, bool):
        parent[key] = value * factor
    elif how == "plus_one" and isinstance(value, (int, float)) and not isinstance(value, bool):
        parent[key] = value + 1
    elif how == "negate" and isinstance(value, (int, float)) and not isinstance(value, bool):
        parent[key] = -value - 1
    elif how == "to_string":
        parent[key] = str(value)
    elif how == "to_none":
        parent[key] = None
    elif how == "to_bool":
        parent[key] = not value
    elif how == "delete":
        del parent[key]
    elif how == "add_key" and isinstance(value, dict):
        value["extra"] = 1
    elif how == "duplicate" and isinstance(value, list) and value:
        value.append(copy.deepcopy(value[0]))
    elif how == "empty" and isinstance(value, (list, dict)):
        value.clear()
    else:
        return False
    return True


@pytest.fixture(scope="module")
def baselines(nash: dict[str, Any], timed: dict[str, Any]) -> dict[str, Any]:
    return {
        "nash": (nash, _paths(nash), _numbers(nash)),
        "timed": (timed, _paths(timed), _numbers(timed)),
    }


@settings(
    max_examples=200,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    database=None,
)
@given(
    which=st.sampled_from(("nash", "timed")), pick=st.integers(0, 10**6), how=st.sampled_from(MUTATIONS),
    factor=st.sampled_from((0.5, 3.0, 0.0, 1e9)), reseal=st.booleans(),
)
def test_fuzz_mutated_policies_fail_clearly_or_keep_their_numbers(
    baselines: dict[str, Any], which: str, pick: int, how: str, factor: float, reseal: bool
) -> None:
    original, paths, numbers = baselines[which]
    data = copy.deepcopy(original)
    if not _mutate(data, paths[1 + pick % (len(paths) - 1)], how, factor):
        return
    if reseal and isinstance(data, dict):  # a writer bug: schema checks alone must hold
        if isinstance(data.get("path_policy"), dict):
            seal(data["path_policy"])
        seal(data)
    try:
        loaded = _numbers(data)
    except MarlSpecError as exc:
        assert len(str(exc)) < 500
        return
    if not reseal:
        assert loaded == numbers  # an unsealed change is never loaded with other numbers


def _nested(depth: int, leaf: Any, kind: str) -> Any:
    """``leaf`` inside ``depth`` lists or objects, built without recursion."""
    for _ in range(depth):
        leaf = [leaf] if kind == "list" else {"x": leaf}
    return leaf


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(depth=st.one_of(st.integers(MAX_JSON_DEPTH + 1, 2_000), st.sampled_from([10_000, 100_000])),
       kind=st.sampled_from(["list", "dict"]), where=st.sampled_from(["state", "record", "top"]))
def test_a_policy_nested_deeper_than_the_limit_is_a_format_error(
    nash: dict[str, Any], depth: int, kind: str, where: str
) -> None:
    data = copy.deepcopy(nash)
    if where == "state":  # a state of the policy's own table, nested
        data["punishments"] = _nested(depth, data["punishments"], kind)
    elif where == "record":  # a whole result record holding the policy
        data = {"status": "ok", "policy": data, "extra": _nested(depth, 0, kind)}
    else:
        data = _nested(depth, data, kind)
    with pytest.raises(PolicyFormatError, match=f"nested more than {MAX_JSON_DEPTH} levels deep"):
        policy_from_json(data, SC.game)
