"""Generated inputs at every boundary, one class at a time: counts, enums and flags, the game's
own attributes, nested JSON, output paths, and records or policies of another game, spec or path.
Each must end in a clear marl_spec error (naming what is wrong) or in correct behaviour: never a
crash, never a silent acceptance."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import stat
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import games
from marl_spec.bench.records import inspect_record
from marl_spec.bench.runner import record_path
from marl_spec.cli_support import CliError, check_output_file, comma_list, parse_count
from marl_spec.errors import MarlSpecError, PolicyFormatError
from marl_spec.jsonio import MAX_JSON_DEPTH, JSONFileError, read_json_file, write_json_atomic
from marl_spec.policy import policy_from_json
from marl_spec.policy_schema import seal
from marl_spec.run_result import run_record
from marl_spec.search import SearchConfig, high_nash_search
from marl_spec.search.config import CANDIDATE_SOURCES, MODELS, validate_search_arguments
from marl_spec.validation import MAX_COUNT, check_game_and_specs
from marl_spec.viz.common import load_policy_record

FUZZ = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
SL = games.scenario("single-lane", 1)
COUNTS = ("edge_steps", "rollouts", "episode_cap", "max_states")


def _validate(**fields: Any) -> None:
    validate_search_arguments(SL.game, SL.specs, dataclasses.replace(SearchConfig(), **fields))


# --- counts ------------------------------------------------------------------------------------

not_a_count = st.one_of(
    st.integers(max_value=0), st.integers(min_value=MAX_COUNT + 1, max_value=2**200),
    st.floats(allow_nan=True, allow_infinity=True), st.booleans(), st.text(max_size=5), st.none(),
    st.lists(st.integers(1, 5), max_size=2), st.integers(-(2**63), 0).map(np.int64),
)
a_count = st.integers(1, MAX_COUNT).flatmap(lambda n: st.sampled_from([n, np.int64(n), np.uint64(n)]))


@FUZZ
@given(name=st.sampled_from(COUNTS), value=not_a_count)
def test_counts_out_of_range_or_of_another_type_are_refused_by_name(name: str, value: Any) -> None:
    assume(not (name == "edge_steps" and value is None))  # None: the game's own default
    with pytest.raises((ValueError, TypeError), match=name):
        _validate(**{name: value})


@FUZZ
@given(name=st.sampled_from(COUNTS), value=a_count)
def test_counts_in_range_are_taken_numpy_integers_too(name: str, value: Any) -> None:
    _validate(**{name: value})


@FUZZ
@given(text=st.one_of(st.text(max_size=12), st.from_regex(r"-?[0-9_]{1,30}(\.[0-9]*)?(e[0-9]{1,4})?", fullmatch=True)))
def test_count_text_is_a_whole_number_in_ascii_digits_or_nothing(text: str) -> None:
    value = parse_count(text)
    if value is not None:  # what it reads is what was written: no "1_000", no "٣", no fraction
        assert "_" not in text and text.strip().isascii()
        assert float(text) == value and value == int(value)


# --- enums and flags -----------------------------------------------------------------------------

@FUZZ
@given(name=st.sampled_from(["candidates", "model"]),
       value=st.one_of(st.text(max_size=10), st.integers(), st.none(), st.booleans(),
                       st.lists(st.text(max_size=3), max_size=2)))
def test_enums_take_only_their_names(name: str, value: Any) -> None:
    assume(value not in (CANDIDATE_SOURCES if name == "candidates" else MODELS))
    with pytest.raises((ValueError, TypeError), match=name):
        _validate(**{name: value})


@FUZZ
@given(value=st.one_of(st.integers(), st.text(max_size=6), st.floats(), st.none(), st.lists(st.booleans(), max_size=2)))
def test_flags_are_real_booleans(value: Any) -> None:
    with pytest.raises((ValueError, TypeError), match="certify"):
        _validate(certify=value)


@FUZZ
@given(items=st.lists(st.sampled_from(["agent_0", "agent_1", "", " "]), min_size=1, max_size=4))
def test_comma_lists_refuse_empty_entries(items: list[str]) -> None:
    text = ",".join(items)
    if all(item.strip() for item in items):
        assert comma_list(text, "--active", "agent_0") == [item.strip() for item in items]
    else:
        with pytest.raises(CliError, match="--active"):
            comma_list(text, "--active", "agent_0")


# --- the game's own attributes -----------------------------------------------------------------

class _With:
    """A built-in game with one attribute replaced."""

    def __init__(self, game: Any, **attrs: Any) -> None:
        self.__dict__["_game"] = game
        self.__dict__.update(attrs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__["_game"], name)


@FUZZ
@given(horizon=st.one_of(st.integers(max_value=0), st.integers(min_value=10**7), st.floats(), st.none(), st.booleans(),
                         st.text(max_size=4), st.just(np.float64(20.0))))
def test_a_game_horizon_that_is_no_step_count_is_refused_by_name(horizon: Any) -> None:
    with pytest.raises(MarlSpecError, match="horizon"):
        check_game_and_specs(_With(SL.game, horizon=horizon), SL.specs, "HIGHNASHSEARCH")


@FUZZ
@given(agents=st.one_of(st.none(), st.text(max_size=5),
                        st.lists(st.sampled_from(["agent_0", "agent_1", "agent_2", "x", 0]), max_size=4)))
def test_game_agents_that_are_not_the_specs_agents_are_refused(agents: Any) -> None:
    # the specs' agents in any order are the same agents (specs and actions are keyed by name)
    assume(not (isinstance(agents, list) and sorted(map(str, agents)) == ["agent_0", "agent_1", "agent_2"]
                and all(isinstance(a, str) for a in agents)))
    with pytest.raises((MarlSpecError, ValueError, TypeError), match="agents|possible_agents"):
        check_game_and_specs(_With(SL.game, possible_agents=agents), SL.specs, "HIGHNASHSEARCH")


# --- nested JSON ---------------------------------------------------------------------------------

json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=False), st.text(max_size=5)),
    lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=4), inner, max_size=3)),
    max_leaves=12,
)


@FUZZ
@given(depth=st.integers(MAX_JSON_DEPTH + 1, 20_000), inside=json_values, as_object=st.booleans())
def test_json_nested_too_deep_is_refused_naming_the_file(depth: int, inside: Any, as_object: bool,
                                                          tmp_path: Path) -> None:
    opening, closing = ('{"a": ', "}") if as_object else ("[", "]")
    path = tmp_path / "deep.json"
    path.write_text(opening * depth + json.dumps(inside) + closing * depth)
    with pytest.raises(JSONFileError, match="nested more than") as info:
        read_json_file(path, "record")
    assert info.value.path == str(path)


@FUZZ
@given(data=json_values)
def test_any_json_is_a_policy_or_a_policy_format_error(data: Any) -> None:
    with pytest.raises(PolicyFormatError):
        policy_from_json(data, SL.game)


# --- output paths ----------------------------------------------------------------------------------

@FUZZ
@given(kind=st.sampled_from(["blank", "folder", "fifo", "null device", "the input", "the input via ..", "new file",
                             "new folder", "existing file"]),
       name=st.from_regex(r"[a-z]{1,8}\.json", fullmatch=True))
def test_output_paths_are_checked_before_work_and_special_files_kept(kind: str, name: str, tmp_path: Path) -> None:
    source = tmp_path / "input.json"
    source.write_text("{}")
    target: str
    if kind == "blank":
        target = " "
    elif kind == "folder":
        target = str(tmp_path)
    elif kind == "fifo":
        target = str(tmp_path / ("fifo-" + name))
        if not os.path.exists(target):
            os.mkfifo(target)
    elif kind == "null device":
        target = os.devnull
    elif kind == "the input":
        target = str(source)
    elif kind == "the input via ..":
        target = f"{tmp_path}/../{tmp_path.name}/input.json"
    elif kind == "new folder":
        target = str(tmp_path / "sub" / name)
    else:
        target = str(tmp_path / name)
        if kind == "existing file":
            Path(target).write_text("old")
    good = kind in ("new file", "new folder", "existing file")
    if good:
        assert check_output_file(target, inputs=[source]) == Path(target)
        write_json_atomic(target, {"ok": True})
        assert json.loads(Path(target).read_text()) == {"ok": True}
        return
    with pytest.raises(CliError, match="--out"):
        check_output_file(target, inputs=[source])
    if kind in ("fifo", "null device"):  # the library refuses them too, and leaves them as they are
        mode = os.stat(target).st_mode
        with pytest.raises(OSError, match="special file"):
            write_json_atomic(target, {"ok": True})
        assert os.stat(target).st_mode == mode and not stat.S_ISREG(mode)


# --- records and policies of another game, spec or path ------------------------------------------------

SMALL = {"edge_steps": 3000, "rollouts": 50, "samples_per_pair": 200, "candidates": "paths"}


@pytest.fixture(scope="module")
def records() -> dict[int, dict[str, Any]]:
    """Intersection φ1 and φ4 with their policies (the same game and agents, other specs)."""
    out = {}
    for k in (1, 4):
        sc = games.scenario("intersection", k)
        result = high_nash_search(sc.game, sc.specs, seed=0, **SMALL)
        out[k] = run_record(result, game=sc.name, spec=sc.k, variant=sc.variant, seed=0, settings=SMALL,
                            include_policy=True)
    return out


@FUZZ
@given(policy_of=st.sampled_from([1, 4]), labelled=st.sampled_from([1, 4, 2, 0, True, 1.0, None, "1"]))
def test_a_record_loads_only_as_the_scenario_its_policy_was_computed_for(policy_of: int, labelled: Any,
                                                                         records: dict[int, dict[str, Any]]) -> None:
    record = {**records[policy_of], "spec": labelled}
    if type(labelled) is int and labelled == policy_of:
        _, sc, _ = load_policy_record(record, use="check")
        assert sc.k == policy_of
        return
    with pytest.raises(ValueError, match="spec field|computed for|agents"):  # PolicyFormatError is a ValueError
        load_policy_record(record, use="check")


def _leaves(obj: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out, stack = [], [(obj, prefix)]
    while stack:
        item, where = stack.pop()
        if isinstance(item, dict):
            stack.extend((v, where + (k,)) for k, v in item.items() if k not in ("format", "checksum"))
        elif isinstance(item, list):
            stack.extend((v, where + (i,)) for i, v in enumerate(item[:4]))
        else:
            out.append(where)
    return out


@FUZZ
@given(data=st.data(), other=st.sampled_from(["7", None, [7], {"a": 7}, "x", -1, 1.5, []]))
def test_a_resealed_policy_with_a_leaf_of_another_type_is_refused(data: st.DataObject, other: Any,
                                                                  records: dict[int, dict[str, Any]]) -> None:
    policy = copy.deepcopy(records[1]["policy"])
    path = data.draw(st.sampled_from(sorted(_leaves(policy), key=repr)))
    holder = policy
    for key in path[:-1]:
        holder = holder[key]
    old = holder[path[-1]]
    assume(type(other) is not type(old) and not (isinstance(old, float) and type(other) is int))
    assume(not (old is None and type(other) is int))  # an optional index (a monitor's stay) may be set
    assume(not (other is None and "predicates" in path))  # a monitor predicate null is ⊤: another policy, well formed
    holder[path[-1]] = other
    inner = policy["path_policy"]
    policy["path_policy"] = seal({k: v for k, v in inner.items() if k not in ("format", "checksum")})
    policy = seal({k: v for k, v in policy.items() if k not in ("format", "checksum")})
    with pytest.raises((PolicyFormatError, MarlSpecError)):
        policy_from_json(policy, games.scenario("intersection", 1).game)


run_ids = st.tuples(st.sampled_from(["intersection", "gridworld", "single-lane"]), st.integers(1, 6),
                    st.sampled_from(["high-nash", "nvi", "maqrm"]), st.integers(0, 12))


@FUZZ
@given(own=run_ids, at=run_ids)
def test_a_bench_record_counts_only_at_its_own_path(own: tuple[str, int, str, int], at: tuple[str, int, str, int],
                                                    tmp_path: Path) -> None:
    record = {"game": own[0], "spec": own[1], "algorithm": own[2], "seed": own[3], "status": "ok", "welfare": 1.0}
    path = record_path(tmp_path, *at)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record))
    data, problem = inspect_record(path)
    if own == at:
        assert data == record and problem is None
    else:
        assert data is None and problem is not None and "sits at the path of" in problem
    assert not math.isnan(len(str(problem)))


@FUZZ
@given(data=st.data())
def test_a_result_record_field_of_another_kind_is_refused_by_name(data: st.DataObject,
                                                                  records: dict[int, dict[str, Any]]) -> None:
    from marl_spec.search import SearchResult

    record = records[1]
    typed = {"welfare": 0.5, "found": True, "seed": 0, "samples_per_pair": 200, "verdict": "x", "scores": {"a": 0.5},
             "samples": {"total": 5}, "wall_time": 1.0, "certified_delta": 0.01}
    name = data.draw(st.sampled_from(sorted(typed)))
    other = data.draw(st.sampled_from(["high", None, [1], {"a": "b"}, True, 1.5, 7]))
    assume(type(other) is not type(typed[name]) and not (isinstance(typed[name], float) and type(other) is int))
    assume(not (name == "seed" and other is None))  # a run without a seed
    key = {"welfare": "welfare_estimate", "scores": "scores_estimate", "samples": "samples_by_phase",
           "wall_time": "algorithm_wall_time"}.get(name, name)
    if name == "found":
        bad = {**SearchResult.from_json(record, games.scenario("intersection", 1).game).to_json(include_policy=False),
               "found": other}
    else:
        bad = {**record, key: other, "policy": None}
    with pytest.raises(ValueError, match=f"field {name} must be"):
        SearchResult.from_json(bad)
