"""Hostile spec text: every input ends in a spec or a located, bounded library error.

Regression cases per defect class (end of input after a newline, deep nesting, huge and
non-ASCII numbers, agent names and integers not written canonically, oversized specs, non-str
input), then a fuzz run of random and mutated
texts against the three built-in games' registries.
"""

from __future__ import annotations

import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import games
from marl_spec import (
    MarlSpecError,
    PredicateArgumentError,
    SpecError,
    SpecSyntaxError,
    parse_predicate,
    parse_spec,
    reward_machine,
)
from marl_spec.spectrl.limits import MAX_DEPTH, MAX_NESTING, MAX_TEXT_LENGTH

GAMES = {name: games.scenario(name, 1) for name in ("single-lane", "intersection", "gridworld")}
SEEDS = [str(s) for sc in GAMES.values() for s in sc.specs.values()]
GAME = GAMES["intersection"].game


@pytest.mark.parametrize(
    ("text", "line", "column"),
    [
        ("achieve\n", 2, 1),
        ("achieve crossed(0) &\n", 2, 1),
        ("\n", 2, 1),
        ("\n\n  ", 3, 3),
        ("achieve crossed(0)\n;\n", 3, 1),
    ],
)
def test_end_of_input_after_a_newline_is_located(text: str, line: int, column: int) -> None:
    with pytest.raises(SpecSyntaxError, match="found end of input") as info:
        parse_spec(text, GAME)
    assert (info.value.line, info.value.column) == (line, column)


@pytest.mark.parametrize(
    "text",
    [
        "(" * 300 + "achieve crossed(0)" + ")" * 300,
        "achieve " + "(" * 400 + "crossed(0)" + ")" * 400,
        "achieve crossed(" + "[" * 400 + "0" + "]" * 400 + ")",
    ],
)
def test_deep_nesting_is_a_located_syntax_error(text: str) -> None:
    with pytest.raises(SpecSyntaxError, match=f"at most {MAX_NESTING} nested brackets") as info:
        parse_spec(text, GAME)
    assert info.value.line == 1 and info.value.column > MAX_NESTING
    assert len(str(info.value)) < 400  # the message quotes a window of the line, not all of it


@pytest.mark.parametrize("digits", ["０", "१", "٣", "𝟎"])
def test_only_ascii_digits_are_numbers(digits: str) -> None:
    with pytest.raises(SpecSyntaxError, match="column 17"):
        parse_spec(f"achieve crossed({digits})", GAME)


def test_an_agent_name_with_non_ascii_digits_is_refused_and_strings_round_trip() -> None:
    with pytest.raises(MarlSpecError, match="agent"):
        parse_spec('achieve crossed("agent_٠")', GAME)
    spec = parse_spec('achieve crossed("agent_0")', GAME)
    assert parse_spec(str(spec), GAME) == spec


@settings(max_examples=150, deadline=None)
@given(index=st.integers(0, 2), zeros=st.integers(1, 9), quoted=st.booleans())
def test_an_agent_name_is_taken_only_as_the_game_writes_it(index: int, zeros: int, quoted: bool) -> None:
    name = f"agent_{'0' * zeros}{index}"
    with pytest.raises(PredicateArgumentError, match=f"name agent_0..agent_2, got '{name}'"):
        parse_spec(f'achieve crossed({f"{chr(34)}{name}{chr(34)}" if quoted else name})', GAME)
    assert str(parse_spec(f"achieve crossed(agent_{index})", GAME)) == f"achieve crossed(agent_{index})"


@settings(max_examples=150, deadline=None)
@given(value=st.integers(0, 10**6), zeros=st.integers(1, 6), sign=st.sampled_from(["", "-"]))
def test_an_integer_with_leading_zeros_is_a_located_syntax_error(value: int, zeros: int, sign: str) -> None:
    with pytest.raises(SpecSyntaxError, match="column 17: expected an integer without leading zeros"):
        parse_spec(f"achieve crossed({sign}{'0' * zeros}{value})", GAME)


@pytest.mark.parametrize("number", ["9" * 5000, "-" + "1" * 40, "1" * 400 + ".5", "1e999"])
def test_huge_numbers_are_located_syntax_errors(number: str) -> None:
    with pytest.raises(SpecSyntaxError, match="column 17") as info:
        parse_spec(f"achieve crossed({number})", GAME)
    assert len(str(info.value)) < 400


def test_oversized_specs_are_refused_with_their_size_and_never_recurse() -> None:
    long_seq = " ; ".join(["achieve crossed(0)"] * 50_000)
    with pytest.raises(SpecError, match=r"too large to use: \d+ characters"):
        parse_spec(long_seq, GAME)
    for text in (
        " ; ".join(["achieve crossed(0)"] * 2_000),
        "achieve " + " & ".join(["crossed(0)"] * 3_000),
        "achieve crossed(0)" + " ensuring no_collision" * 1_000,
    ):
        with pytest.raises(SpecError, match=r"too large to use: \d+ operators and atoms, nesting height \d+"):
            parse_spec(text, GAME)
    # the deepest spec that is accepted prints, hashes, compares and compiles with only half of
    # Python's usual recursion limit left above the caller
    text = " ; ".join(["achieve crossed(0)"] * (MAX_DEPTH - 2))
    spec = parse_spec(text, GAME)
    limit = sys.getrecursionlimit()
    depth, frame = 0, sys._getframe()
    while frame is not None:
        depth, frame = depth + 1, frame.f_back
    sys.setrecursionlimit(depth + 500)
    try:
        assert parse_spec(str(spec), GAME) == spec and isinstance(hash(spec), int)
        assert reward_machine(spec).size >= 2
    finally:
        sys.setrecursionlimit(limit)


def test_text_that_is_not_a_str_is_a_spec_error() -> None:
    for bad in (None, b"achieve crossed(0)", 3):
        with pytest.raises(SpecError, match="must be a str"):
            parse_spec(bad, GAME)  # type: ignore[arg-type]
        with pytest.raises(SpecError, match="must be a str"):
            parse_predicate(bad, GAME)  # type: ignore[arg-type]
    with pytest.raises(SpecError, match="too large"):
        parse_predicate("x" * (MAX_TEXT_LENGTH + 1), GAME)


# --- fuzz ----------------------------------------------------------------------------------

ALPHABET = st.sampled_from(
    list("()[],&|;#\"\\ \n\t-.0123456789e") + ["achieve ", "ensuring ", " or ", "crossed", "no_collision", "at", "safe",
     "reached", "agent_1", "agent_٠", "０", "𝟘", "\x00", "é", "1" * 40]
)
random_texts = st.lists(ALPHABET, max_size=40).map("".join)


@st.composite
def mutated_texts(draw: st.DrawFn) -> str:
    text = draw(st.sampled_from(SEEDS))
    for _ in range(draw(st.integers(1, 4))):
        pos = draw(st.integers(0, len(text)))
        op = draw(st.sampled_from(("insert", "delete", "repeat", "swap")))
        piece = draw(ALPHABET)
        if op == "insert":
            text = text[:pos] + piece + text[pos:]
        elif op == "delete":
            text = text[:pos] + text[pos + draw(st.integers(1, 6)) :]
        elif op == "repeat":
            text = text[:pos] + text[pos : pos + 8] * draw(st.integers(2, 60)) + text[pos:]
        else:
            text = text[pos:] + text[:pos]
    return text


def _only_library_errors(text: str, name: str) -> None:
    game = GAMES[name].game
    try:
        spec = parse_spec(text, game)
    except MarlSpecError as exc:
        assert len(str(exc)) < 2_000
        return
    assert parse_spec(str(spec), game) == spec
    hash(spec)


@settings(max_examples=1100, deadline=None, suppress_health_check=[HealthCheck.too_slow], database=None)
@given(random_texts, st.sampled_from(sorted(GAMES)))
def test_fuzz_random_texts_raise_only_library_errors(text: str, name: str) -> None:
    _only_library_errors(text, name)


@settings(max_examples=1100, deadline=None, suppress_health_check=[HealthCheck.too_slow], database=None)
@given(mutated_texts(), st.sampled_from(sorted(GAMES)))
def test_fuzz_mutated_catalogue_specs_raise_only_library_errors(text: str, name: str) -> None:
    _only_library_errors(text, name)


@settings(max_examples=10, deadline=None)
@given(extra=st.integers(1, 6))
def test_a_spec_with_more_atoms_than_a_reward_machine_takes_is_refused_at_parse_time(extra: int) -> None:
    from marl_spec.spectrl.limits import MAX_ATOMS

    game = games.make("gridworld")
    atoms = [f"at({a}, ({r}, {c}))" for a in (0, 1) for r in range(4) for c in range(4)][: MAX_ATOMS + extra]
    text = "achieve " + " | ".join(atoms)
    with pytest.raises(SpecError, match=f"has {MAX_ATOMS + extra} distinct atomic predicates; at most {MAX_ATOMS}"):
        parse_spec(text, game)
    assert len(parse_spec("achieve " + " | ".join(atoms[:MAX_ATOMS]), game).atoms()) == MAX_ATOMS


@settings(max_examples=10, deadline=None)
@given(length=st.integers(81, 200_000 // 2))
def test_a_long_unknown_predicate_name_gives_a_short_message(length: int) -> None:
    from marl_spec import UnknownPredicateError

    name = "p" * min(length, 90_000)
    with pytest.raises(UnknownPredicateError) as info:
        parse_spec(f"achieve {name}", GAME)
    assert len(str(info.value)) < 1_000 and f"({len(name)} characters)" in str(info.value)
