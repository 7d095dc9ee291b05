"""The SPECTRL text syntax and its parser.

Grammar (``ensuring`` binds tightest, then ``;``, then ``or``; binary operators are
left-associative; ``&`` binds tighter than ``|``)::

    spec    ::= seqspec ("or" seqspec)*
    seqspec ::= ensspec (";" ensspec)*
    ensspec ::= primary ("ensuring" pred)*
    primary ::= "achieve" pred | "(" spec ")"
    pred    ::= conj ("|" conj)*
    conj    ::= patom ("&" patom)*
    patom   ::= NAME [ "(" [arg ("," arg)*] ")" ] | "(" pred ")"
    arg     ::= INT | FLOAT | NAME | STRING | "[" [arg ("," arg)*] "]" | "(" arg ("," arg)* [","] ")"

Predicate names are resolved, at parse time, through a registry of named
``PredicateFactory`` objects that the game supplies; ``#`` starts a comment.

Example:
    >>> from marl_spec.spectrl.predicates import predicate
    >>> @predicate("at", "cell")
    ... def at(cell):
    ...     return lambda s: 1.0 if s == cell else -1.0
    >>> spec = parse_spec("achieve at(3) ; achieve at(0)", {"at": at})
    >>> str(spec), spec.holds([0, 3, 1, 0])
    ('achieve at(3) ; achieve at(0)', True)
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..errors import (
    GameCapabilityError,
    MarlSpecError,
    PredicateArgumentError,
    SpecError,
    SpecSyntaxError,
    UnknownPredicateError,
)
from .ast import Achieve, Choice, Ensuring, Sequencing, Spec
from .limits import MAX_ATOMS, MAX_INT_DIGITS, MAX_NESTING, MAX_TEXT_LENGTH, check_size
from .predicates import Conj, Disj, ListArg, Predicate, PredicateFactory

__all__ = ["parse_spec", "parse_predicate", "resolve_registry"]

_TOKEN_RE = re.compile(
    r"""
    (?P<ws>[ \t\r\n]+|\#[^\n]*)
  | (?P<float>-?[0-9]+\.[0-9]*(?:[eE][-+]?[0-9]+)?|-?[0-9]+[eE][-+]?[0-9]+)
  | (?P<int>-?[0-9]+)
  | (?P<name>[A-Za-z_][A-Za-z_0-9]*)
  | (?P<string>"(?:[^"\\\n]|\\.)*")
  | (?P<punct>[()\[\],&|;])
    """,
    re.VERBOSE,
)

_KEYWORDS = {"achieve", "ensuring", "or"}


@dataclass(frozen=True)
class _Token:
    kind: str  # name, keyword, int, float, string, punct, eof
    text: str
    line: int
    column: int


def _tokenize(text: str) -> list[_Token]:
    tokens: list[_Token] = []
    pos = 0
    line, line_start = 1, 0
    while pos < len(text):
        match = _TOKEN_RE.match(text, pos)
        column = pos - line_start + 1
        if match is None:
            bad = text[pos]
            raise SpecSyntaxError(text, line, column, bad, "a name, number, keyword or one of ( ) [ ] , & | ;")
        kind = match.lastgroup or ""
        value = match.group()
        if kind != "ws":
            if kind == "name" and value in _KEYWORDS:
                kind = "keyword"
            tokens.append(_Token(kind, value, line, column))
        newlines = value.count("\n")
        if newlines:
            line += newlines
            line_start = pos + value.rindex("\n") + 1
        pos = match.end()
    column = pos - line_start + 1
    tokens.append(_Token("eof", "", line, column))
    return tokens


def resolve_registry(predicates: Any) -> Mapping[str, PredicateFactory]:
    """Accept a registry mapping, or any object (e.g. a game) with a ``predicates`` mapping.

    Raises:
        GameCapabilityError: (a ``TypeError``) neither, or an entry that is not a ``PredicateFactory``.
    """
    if isinstance(predicates, Mapping):
        registry = predicates
    elif hasattr(predicates, "predicates") and isinstance(predicates.predicates, Mapping):
        registry = predicates.predicates
    else:
        raise GameCapabilityError(
            "predicates must be a mapping name -> PredicateFactory, or an object with a "
            f"`predicates` mapping (such as a game); got {type(predicates).__name__}"
        )
    for name, factory in registry.items():
        if not isinstance(factory, PredicateFactory):
            raise GameCapabilityError(f"registry entry {name!r} is a {type(factory).__name__}, not a PredicateFactory")
    return registry


class _Parser:
    def __init__(self, text: str, registry: Mapping[str, PredicateFactory]) -> None:
        self.text = text
        self.tokens = _tokenize(text)
        self.pos = 0
        self.registry = registry
        self.depth = 0

    # -- helpers
    @property
    def tok(self) -> _Token:
        return self.tokens[self.pos]

    def error(self, expected: str) -> SpecSyntaxError:
        tok = self.tok
        return SpecSyntaxError(self.text, tok.line, tok.column, tok.text, expected)

    def at(self, kind: str, text: str | None = None) -> bool:
        tok = self.tok
        return tok.kind == kind and (text is None or tok.text == text)

    def open(self) -> None:
        """Consume an opening bracket, refusing more than ``MAX_NESTING`` open at once."""
        if self.depth >= MAX_NESTING:
            raise self.error(f"at most {MAX_NESTING} nested brackets (the nesting limit)")
        self.depth += 1
        self.pos += 1

    def close(self, text: str, expected: str) -> None:
        self.expect("punct", text, expected)
        self.depth -= 1

    def expect(self, kind: str, text: str, expected: str) -> _Token:
        if not self.at(kind, text):
            raise self.error(expected)
        tok = self.tok
        self.pos += 1
        return tok

    # -- specs
    def parse(self) -> Spec:
        if self.at("eof"):
            raise self.error("a specification (starting with 'achieve' or '(')")
        spec = self.spec()
        if not self.at("eof"):
            raise self.error("'or', ';', 'ensuring' or end of input")
        check_size(spec)
        return spec

    def spec(self) -> Spec:
        result = self.seqspec()
        while self.at("keyword", "or"):
            self.pos += 1
            result = Choice(result, self.seqspec())
        return result

    def seqspec(self) -> Spec:
        result = self.ensspec()
        while self.at("punct", ";"):
            self.pos += 1
            result = Sequencing(result, self.ensspec())
        return result

    def ensspec(self) -> Spec:
        result = self.primary()
        while self.at("keyword", "ensuring"):
            self.pos += 1
            result = Ensuring(result, self.pred())
        return result

    def primary(self) -> Spec:
        if self.at("keyword", "achieve"):
            self.pos += 1
            return Achieve(self.pred())
        if self.at("punct", "("):
            self.open()
            inner = self.spec()
            self.close(")", "')' closing the parenthesised specification")
            return inner
        raise self.error("a specification: 'achieve <predicate>' or '(' <spec> ')'")

    # -- predicates
    def pred(self) -> Predicate:
        result = self.conj()
        while self.at("punct", "|"):
            self.pos += 1
            result = Disj(result, self.conj())
        return result

    def conj(self) -> Predicate:
        result = self.patom()
        while self.at("punct", "&"):
            self.pos += 1
            result = Conj(result, self.patom())
        return result

    def patom(self) -> Predicate:
        if self.at("punct", "("):
            self.open()
            inner = self.pred()
            self.close(")", "')' closing the parenthesised predicate")
            return inner
        if not self.at("name"):
            raise self.error("a predicate name or '('")
        name_tok = self.tok
        self.pos += 1
        args: list[Any] = []
        if self.at("punct", "("):
            self.open()
            if not self.at("punct", ")"):
                args.append(self.arg())
                while self.at("punct", ","):
                    self.pos += 1
                    args.append(self.arg())
            self.close(")", "',' or ')' in the argument list of " + repr(name_tok.text))
        factory = self.registry.get(name_tok.text)
        if factory is None:
            raise UnknownPredicateError(name_tok.text, self.registry.keys(), name_tok.line, name_tok.column)
        where = f"line {name_tok.line}, column {name_tok.column}: "
        if len(args) != factory.arity:
            raise PredicateArgumentError(
                f"{where}predicate {factory.signature()} takes {factory.arity} argument(s), got {len(args)}"
            )
        try:
            return factory(*args)
        except PredicateArgumentError as exc:
            raise PredicateArgumentError(f"{where}{exc}") from None
        except MarlSpecError:
            raise
        except Exception as exc:  # noqa: BLE001 - a game's builder choking on an argument is bad input
            raise PredicateArgumentError(
                f"{where}predicate {factory.signature()} rejects the arguments {args!r}: {type(exc).__name__}: {exc}"
            ) from None

    def arg(self) -> Any:
        tok = self.tok
        if tok.kind == "int":
            digits = tok.text.lstrip("-")
            if len(digits) > MAX_INT_DIGITS:
                raise self.error(f"an integer of at most {MAX_INT_DIGITS} digits (this one has {len(digits)})")
            if len(digits) > 1 and digits[0] == "0":
                raise self.error(f"an integer without leading zeros (write {int(digits)}, not {digits})")
            if tok.text == "-0":
                raise self.error("an integer written canonically (write 0, not -0)")
            self.pos += 1
            return int(tok.text)
        if tok.kind == "float":
            value = float(tok.text)
            if not math.isfinite(value) or len(tok.text) > 2 * MAX_INT_DIGITS:
                raise self.error(f"a finite number of at most {2 * MAX_INT_DIGITS} characters")
            self.pos += 1
            return value
        if tok.kind == "name":
            self.pos += 1
            return tok.text
        if tok.kind == "string":
            self.pos += 1
            return re.sub(r"\\(.)", r"\1", tok.text[1:-1])
        if self.at("punct", "["):
            self.open()
            items: list[Any] = []
            if not self.at("punct", "]"):
                items.append(self.arg())
                while self.at("punct", ","):
                    self.pos += 1
                    items.append(self.arg())
            self.close("]", "',' or ']' in a list argument")
            return ListArg(items)
        if self.at("punct", "("):
            self.open()
            items = [self.arg()]
            while self.at("punct", ","):
                self.pos += 1
                if self.at("punct", ")"):
                    break
                items.append(self.arg())
            self.close(")", "',' or ')' in a tuple argument")
            return tuple(items)
        raise self.error("a predicate argument (number, name, string, [list] or (tuple))")


def parse_spec(text: str, predicates: Any) -> Spec:
    """Parse SPECTRL text into a ``Spec``, resolving predicate names through ``predicates``.

    Args:
        text: the specification, e.g. ``"achieve crossed(0) ensuring no_collision"``.
        predicates: a mapping name → ``PredicateFactory`` (or a game with a ``predicates`` mapping).

    Returns:
        The parsed specification; ``parse_spec(str(s), predicates) == s``.

    Raises:
        SpecSyntaxError: malformed text (line, column, offending token, what was expected).
        UnknownPredicateError: a name not in the registry (lists the known ones).
        PredicateArgumentError: wrong arity or an argument the predicate rejects.
        SpecError: ``text`` is not a str, or the spec is too large to use (the message gives its
            size; limits in ``marl_spec.spectrl.limits``).
    """
    _check_text(text, "spec")
    spec = _Parser(text, resolve_registry(predicates)).parse()
    atoms = len(spec.atoms())
    if atoms > MAX_ATOMS:
        raise SpecError(
            f"the specification has {atoms} distinct atomic predicates; at most {MAX_ATOMS} can be used "
            "(its reward machine's label alphabet has 2^atoms letters)"
        )
    return spec


def _check_text(text: Any, what: str) -> None:
    if not isinstance(text, str):
        raise SpecError(f"{what} text must be a str, got {type(text).__name__}")
    if len(text) > MAX_TEXT_LENGTH:
        raise SpecError(f"{what} text too large to use: {len(text)} characters (at most {MAX_TEXT_LENGTH})")


def parse_predicate(text: str, predicates: Any) -> Predicate:
    """Parse a predicate ``b`` alone (the ``pred`` rule: what follows ``achieve`` or ``ensuring``).

    Args:
        text: the predicate, e.g. ``"crossed(0) & no_collision"``.
        predicates: a mapping name → ``PredicateFactory`` (or a game with a ``predicates`` mapping).

    Returns:
        The predicate (an ``Atom``, or ``&`` / ``|`` combinations of atoms).

    Raises:
        SpecSyntaxError: malformed text, or text left over after the predicate.
        UnknownPredicateError: a name not in the registry.
        PredicateArgumentError: wrong arity or an argument the predicate rejects.
        SpecError: ``text`` is not a str, or the predicate is too large to use.
    """
    _check_text(text, "predicate")
    parser = _Parser(text, resolve_registry(predicates))
    if parser.at("eof"):
        raise parser.error("a predicate")
    pred = parser.pred()
    if not parser.at("eof"):
        raise parser.error("'&', '|' or end of input")
    check_size(pred, "predicate")
    return pred
