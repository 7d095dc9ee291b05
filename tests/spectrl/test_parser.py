"""The text syntax: round trips, precedence, and errors that point at the problem."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from marl_spec import PredicateArgumentError, SpecSyntaxError, UnknownPredicateError, parse_spec
from marl_spec.spectrl.ast import Achieve, Choice, Ensuring, Sequencing
from marl_spec.spectrl.predicates import Conj, Disj, ListArg, PredicateFactory

from ..strategies import NUM_ATOMS, atom_family, specs_over


def _registry() -> dict[str, PredicateFactory]:
    def at(cell):  # noqa: ANN001
        return lambda s: 1.0 if s == cell else -1.0

    def before(i, others):  # noqa: ANN001
        return lambda s: 1.0

    reg = {
        "at": PredicateFactory("at", ("cell",), at),
        "before": PredicateFactory("before", ("agent", "others"), before),
        "safe": PredicateFactory("safe", (), lambda: (lambda s: 1.0)),
        "crossed": PredicateFactory("crossed", ("agent",), lambda a: (lambda s: 1.0)),
    }
    for k in range(NUM_ATOMS):
        reg[f"p{k}"] = PredicateFactory(f"p{k}", (), lambda: (lambda s: 1.0))
    return reg


REG = _registry()


def test_precedence_ensuring_then_sequence_then_or() -> None:
    spec = parse_spec("achieve p0 ; achieve p1 ensuring p2 or achieve p3", REG)
    assert isinstance(spec, Choice)
    assert isinstance(spec.left, Sequencing)
    assert isinstance(spec.left.second, Ensuring)
    pred = parse_spec("achieve p0 | p1 & p2", REG).reach
    assert isinstance(pred, Disj) and isinstance(pred.right, Conj)


def test_arguments_lists_tuples_names() -> None:
    spec = parse_spec("achieve before(blue, [2, 3]) & at((3, 3)) ensuring safe", REG)
    assert isinstance(spec, Ensuring)
    atom = spec.spec.reach.left
    assert atom.args == ("blue", (2, 3)) and isinstance(atom.args[1], ListArg)
    assert str(spec) == "achieve before(blue, [2, 3]) & at((3, 3)) ensuring safe"


@pytest.mark.parametrize(
    "text",
    [
        "(achieve p0 ensuring p1) ; achieve p2",
        "achieve p0 ; (achieve p1 ; achieve p2)",
        "(achieve p0 or achieve p1) ensuring safe",
        "achieve (p0 | p1) & p2",
        "achieve p0 or (achieve p1 or achieve p2)",
        "(achieve p0 ; achieve p1) ensuring p2 ensuring p3",
    ],
)
def test_round_trip_of_tricky_texts(text: str) -> None:
    spec = parse_spec(text, REG)
    assert parse_spec(str(spec), REG) == spec


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_round_trip_random_specs(data: st.DataObject) -> None:
    spec = data.draw(specs_over(data.draw(atom_family()), max_leaves=6))
    assert parse_spec(str(spec), REG) == spec


def test_comments_and_newlines() -> None:
    spec = parse_spec("achieve p0   # first\n ; achieve p1", REG)
    assert spec == Sequencing(Achieve(REG["p0"]()), Achieve(REG["p1"]()))


@pytest.mark.parametrize(
    ("text", "line", "column", "token", "expected"),
    [
        ("achieve", 1, 8, "", "a predicate name"),
        ("achieve p0 ;", 1, 13, "", "a specification"),
        ("achieve p0 ensuring", 1, 20, "", "a predicate name"),
        ("(achieve p0", 1, 12, "", "')'"),
        ("achieve p0 p1", 1, 12, "p1", "'or', ';', 'ensuring'"),
        ("achieve p0 ;\n  achive p1", 2, 3, "achive", "a specification"),
        ("achieve at(3", 1, 13, "", "',' or ')'"),
        ("achieve p0 $", 1, 12, "$", "a name, number"),
        ("", 1, 1, "", "a specification"),
    ],
)
def test_syntax_errors_point_at_the_problem(text: str, line: int, column: int, token: str, expected: str) -> None:
    with pytest.raises(SpecSyntaxError) as info:
        parse_spec(text, REG)
    err = info.value
    assert (err.line, err.column, err.token) == (line, column, token)
    assert expected in err.expected
    assert f"line {line}, column {column}" in str(err)


def test_unknown_predicate_names_it_and_the_known_ones() -> None:
    with pytest.raises(UnknownPredicateError) as info:
        parse_spec("achieve crosed(1)", REG)
    assert info.value.name == "crosed"
    assert "crossed" in info.value.known
    assert "crosed" in str(info.value) and "crossed" in str(info.value)


@pytest.mark.parametrize("text", ["achieve at(1, 2)", "achieve at", "achieve safe(1)"])
def test_wrong_arity_is_an_error(text: str) -> None:
    with pytest.raises(PredicateArgumentError, match="argument"):
        parse_spec(text, REG)


def test_registry_must_hold_factories() -> None:
    with pytest.raises(TypeError, match="PredicateFactory"):
        parse_spec("achieve p0", {"p0": lambda s: 1.0})
