"""Argument checks shared by every algorithm: one wording for every bad setting.

Each check raises ``ValueError`` naming the argument, the range expected and the value given,
or ``GameCapabilityError`` naming what the game lacks, before any sample is taken. Specs are
checked against the game they are used on: every predicate must come from the game's own
registry and accept its arguments there (so a spec written for a game with more agents, or
for another game, is refused by name), and must evaluate on the game's first state.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from typing import Any

from .errors import GameCapabilityError, GameModelError, MarlSpecError, PredicateArgumentError, SpecError
from .spectrl.ast import Spec
from .spectrl.limits import check_size
from .types import AgentID

__all__ = [
    "MAX_COUNT",
    "MAX_HORIZON",
    "check_callback",
    "check_distribution",
    "check_flag",
    "check_game_and_specs",
    "check_game_attributes",
    "check_nash_factors",
    "check_policy",
    "check_seed",
    "check_snapshot",
    "check_sources",
    "check_specs_on_state",
    "in_range",
    "is_count",
    "optional_positive_int",
    "positive_int",
    "positive_number",
    "shown",
]

_NUMBER = (numbers.Real,)
"""Python and NumPy numbers (booleans are refused separately)."""


MAX_COUNT = 10**12
"""The largest count any argument takes (samples, steps, rollouts, states, ...): far beyond what
a run can spend, and small enough that sums of counts stay exact in 64-bit integers."""

MAX_HORIZON = 100_000
"""The largest horizon H a game may declare (every algorithm keeps tables per step t)."""


def shown(value: Any, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters (an integer too long to print is described)."""
    try:
        text = repr(value)
    except ValueError:  # an int beyond Python's digit limit for str()
        text = f"an integer of {value.bit_length()} bits"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def is_count(value: Any, high: int = MAX_COUNT) -> bool:
    """Whether ``value`` is an integer in [1, ``high``]: Python or NumPy integers, booleans refused."""
    return not isinstance(value, bool) and isinstance(value, numbers.Integral) and 1 <= value <= high


def positive_int(name: str, value: Any, *, what: str = "", high: int = MAX_COUNT) -> int:
    """``value`` as an int if it is an integer in [1, ``high``] (``is_count``), else ``ValueError``
    naming ``name`` and the range."""
    if not is_count(value, high):
        raise ValueError(f"{name} must be a positive integer{what}, got {shown(value)} (accepted: 1 to {high:,})")
    return int(value)


def check_flag(name: str, value: Any) -> bool:
    """``value`` if it is ``True`` or ``False`` (NumPy booleans too), else ``ValueError``: a string
    such as ``'no'`` or a number such as ``1`` is refused rather than read by its truth."""
    import numpy as np  # here, so that importing this module stays light

    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {type(value).__name__} {shown(value)}")  # noqa: TRY004
    return bool(value)


def in_range(name: str, value: Any, low: float, high: float, *, low_open: bool = False) -> float:
    """``value`` as a float if it is a finite number in [low, high] (or (low, high]), else ``ValueError``."""
    ok = (
        isinstance(value, numbers.Real)  # Python and NumPy numbers
        and not isinstance(value, bool)
        and math.isfinite(value)
        and (value > low if low_open else value >= low)
        and value <= high
    )
    if not ok:
        raise ValueError(f"{name} must be in {'(' if low_open else '['}{low}, {high}], got {shown(value)}")
    return float(value)


def optional_positive_int(name: str, value: Any, *, what: str = "") -> int | None:
    """None, or ``value`` as an int ≥ 1 (``positive_int``)."""
    return None if value is None else positive_int(name, value, what=what)


def positive_number(name: str, value: Any) -> float:
    """``value`` as a float if it is a finite number > 0 (booleans, NaN and ∞ refused), else ``ValueError``."""
    if isinstance(value, bool) or not isinstance(value, _NUMBER) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {shown(value)}")
    return float(value)


def check_nash_factors(epsilon: Any, delta: Any, p: Any) -> None:
    """ε ∈ (0, 1], 0 < δ < ε, p ∈ (0, 1] (J_i are probabilities, so no ε above 1 means anything)."""
    in_range("epsilon", epsilon, 0.0, 1.0, low_open=True)
    if isinstance(delta, bool) or not isinstance(delta, _NUMBER) or not math.isfinite(delta) or not 0 < delta < epsilon:
        raise ValueError(f"delta must satisfy 0 < delta < epsilon = {epsilon}, got {delta!r}")
    in_range("p", p, 0.0, 1.0, low_open=True)


def check_seed(seed: Any) -> None:
    """A seed is None, a ``numpy.random.Generator`` or an int ≥ 0 (booleans refused)."""
    import numpy as np  # here, so that importing this module stays light

    if seed is None or isinstance(seed, np.random.Generator):
        return
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"seed must be an int >= 0, a numpy Generator or None, got {shown(seed)}")


def check_callback(name: str, value: Any) -> None:
    """None or a callable."""
    if value is not None and not callable(value):
        raise ValueError(f"{name} must be callable (or None), got {type(value).__name__} {value!r}")


def check_snapshot(game: Any, state: Any) -> None:
    """``snapshot()`` must return a hashable value (states key every table)."""
    try:
        hash(state)
    except TypeError as exc:
        raise GameCapabilityError(
            f"{type(game).__name__}.snapshot() must return a hashable, immutable state (e.g. a tuple); "
            f"it returned a {type(state).__name__}: {exc}"
        ) from None


def check_specs_on_state(specs: Mapping[AgentID, Spec], state: Any) -> None:
    """Every atom of every spec evaluates to a number on ``state`` (the game's first state)."""
    for agent, spec in specs.items():
        for atom in spec.atoms():
            try:
                value = float(atom.robustness(state))
                atom.holds(state)
            except MarlSpecError:
                raise
            except Exception as exc:  # noqa: BLE001 - a predicate that cannot read this game's states
                raise SpecError(
                    f"spec of {agent!r}: predicate {atom} fails on the game's first state "
                    f"({type(exc).__name__}: {exc}); was the spec written for another game or another number of agents?"
                ) from None
            if math.isnan(value):
                raise SpecError(f"spec of {agent!r}: predicate {atom} is NaN on the game's first state")


def _check_atoms_against_registry(game: Any, agent: AgentID, spec: Spec) -> None:
    registry = getattr(game, "predicates", None)
    if not isinstance(registry, Mapping) or not registry:  # no registry to hold the spec against
        return
    for atom in spec.atoms():
        origin = getattr(atom, "factory", None)
        if origin is None:  # built by hand, not through a registry
            continue
        own = registry.get(atom.name)
        same = own is not None and getattr(own.build, "__code__", own.build) is getattr(origin.build, "__code__", origin.build)
        if not same:
            raise SpecError(
                f"spec of {agent!r} uses predicate {atom}, which {type(game).__name__} "
                + ("defines differently" if own is not None else f"does not define (it has {', '.join(sorted(registry))})")
                + ": parse the spec with this game's registry (parse_spec(text, game))"
            )
        try:
            own(*atom.args)
        except PredicateArgumentError as exc:
            raise PredicateArgumentError(f"spec of {agent!r}, predicate {atom}: {exc}") from None


def check_policy(game: Any, policy: Any, who: str) -> None:
    """``policy`` has the ``JointPolicy`` methods and acts for exactly the game's agents, in order."""
    missing = [m for m in ("initial_memory", "action_distribution", "next_memory") if not callable(getattr(policy, m, None))]
    if missing:
        raise ValueError(
            f"{who} needs a JointPolicy (initial_memory, action_distribution, next_memory); "
            f"{type(policy).__name__} lacks {', '.join(missing)}"
        )
    agents = list(getattr(game, "possible_agents", []))
    theirs = getattr(policy, "agents", None)
    if theirs is None or list(theirs) != agents:
        raise ValueError(f"the policy's agents {theirs!r} are not the game's agents {agents} (in that order)")


def check_distribution(dist: Any, what: str | Callable[[], str], tolerance: float = 1e-6) -> None:
    """``dist`` is a mapping outcome → probability: non-negative, finite, summing to 1 (±tolerance).

    ``what`` names the distribution in the error, or makes that name when there is an error (a
    model's distributions are checked by the thousand, and their names can be long to write).
    """
    if not isinstance(dist, Mapping) or not dist:
        raise GameModelError(f"{_named(what)} must be a non-empty mapping outcome -> probability, got {dist!r}"[:300])
    total = 0.0
    for outcome, prob in dist.items():
        if isinstance(prob, bool) or not isinstance(prob, _NUMBER) or not math.isfinite(prob) or prob < 0:
            raise GameModelError(
                f"{_named(what)}: probability of {outcome!r} must be a finite number >= 0, got {prob!r}"[:300])
        total += float(prob)
    if abs(total - 1.0) > tolerance:
        raise GameModelError(f"{_named(what)}: probabilities sum to {total:.6g}, not 1"[:300])


def _named(what: str | Callable[[], str]) -> str:
    return what() if callable(what) else what


def _check_agents(game: Any) -> list[AgentID]:
    """The game's ``possible_agents``: a non-empty list or tuple of distinct, hashable names."""
    kind = type(game).__name__
    agents = getattr(game, "possible_agents", None)
    if agents is None:
        raise GameCapabilityError(f"{kind} has no possible_agents: is it a PettingZoo ParallelEnv?")
    if not isinstance(agents, (list, tuple)):
        raise GameCapabilityError(f"{kind}.possible_agents must be a list of agent names, got {type(agents).__name__} {shown(agents)}")
    if not agents:
        raise GameModelError(f"{kind}.possible_agents is empty: a game needs at least one agent")
    try:
        distinct = len(set(agents)) == len(agents)
    except TypeError:
        raise GameCapabilityError(f"{kind}.possible_agents must hold hashable agent names, got {shown(agents)}") from None
    if not distinct:
        raise GameModelError(f"{kind}.possible_agents names an agent twice: {shown(agents)}")
    return list(agents)


def _check_horizon(game: Any, who: str) -> int:
    """The game's ``horizon`` H: an integer in [1, ``MAX_HORIZON``] (booleans, floats and strings refused)."""
    kind = type(game).__name__
    if not hasattr(game, "horizon"):
        raise GameCapabilityError(f"{who} needs a `horizon` attribute H; {kind} has none")
    horizon = game.horizon
    if isinstance(horizon, bool) or not isinstance(horizon, numbers.Integral):
        raise GameCapabilityError(
            f"{kind}.horizon must be an integer H >= 1 (the steps of a trajectory), got {type(horizon).__name__} {shown(horizon)}"
        )
    if not 1 <= horizon <= MAX_HORIZON:
        raise GameModelError(f"{kind}.horizon must be an integer in [1, {MAX_HORIZON:,}], got {shown(horizon)}")
    return int(horizon)


def check_game_attributes(game: Any, who: str) -> tuple[list[AgentID], int]:
    """(agents, H) after checking the game's own attributes, once, on entry.

    Raises:
        GameCapabilityError: ``possible_agents`` or ``horizon`` missing or of the wrong type.
        GameModelError: no agent, an agent named twice, or H outside [1, ``MAX_HORIZON``].
    """
    return _check_agents(game), _check_horizon(game, who)


_SOURCE_ATTRIBUTES = ("name", "needs_model", "accepted_on_model", "seconds", "candidates")
"""What a candidate source has (``marl_spec.search.candidates.CandidateSource``)."""


def check_sources(sources: Any) -> list[Any] | None:
    """None, or ``sources`` as a list after checking it is a list or tuple of candidate sources:
    objects with a ``name`` (str), ``needs_model`` and ``accepted_on_model`` (bool), ``seconds``
    (a real number) and a callable ``candidates`` (subclassing ``CandidateSource`` supplies
    ``accepted_on_model`` = False and ``seconds`` = 0.0).

    Raises:
        TypeError: naming ``sources`` and the first entry that is not a source.
        ValueError: ``sources`` is empty (a search with no source has no candidate).
    """
    if sources is None:
        return None
    if not isinstance(sources, (list, tuple)):
        raise TypeError(f"sources must be a list of candidate sources (CandidateSource), got {type(sources).__name__} {shown(sources)}")
    if not sources:
        raise ValueError("sources is empty: give at least one candidate source, or None for those `candidates` names")
    for k, src in enumerate(sources):
        problem = _source_problem(src)
        if problem:
            raise TypeError(f"sources[{k}] is not a candidate source (CandidateSource): {type(src).__name__} {shown(src)} {problem}")
    return list(sources)


def _source_problem(src: Any) -> str:
    """What ``src`` lacks of a candidate source (empty when it is one)."""
    if isinstance(src, type):
        return "is a class: pass an instance of it"
    if not isinstance(getattr(src, "name", None), str):
        return "has no str `name`"
    if not isinstance(getattr(src, "needs_model", None), bool):
        return "has no bool `needs_model`"
    if not isinstance(getattr(src, "accepted_on_model", None), bool):
        return "has no bool `accepted_on_model` (subclass CandidateSource for the default False)"
    seconds = getattr(src, "seconds", None)
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)):
        return "has no real `seconds` (subclass CandidateSource for the default 0.0)"
    if not callable(getattr(src, "candidates", None)):
        return "has no callable `candidates(context)`"
    return ""


def check_game_and_specs(game: Any, specs: Mapping[AgentID, Spec], who: str) -> list[AgentID]:
    """The game's agents, after checking that ``specs`` gives exactly one ``Spec`` per agent and
    that the game has what every algorithm needs (``possible_agents`` and a horizon H, both
    checked by ``check_game_attributes``).

    Args:
        game: the game.
        specs: agent → Spec.
        who: the algorithm's name, for the messages ("HIGHNASHSEARCH", "NVI", ...).

    Raises:
        GameCapabilityError: no ``possible_agents`` or no ``horizon``, or one of the wrong type.
        GameModelError: no agent, an agent named twice, or H outside [1, ``MAX_HORIZON``].
        ValueError: specs not a mapping, unknown or missing agents, or a value that is not a Spec.
        SpecError: a spec too large to use, or with a predicate the game does not define (or defines
            differently: a spec parsed for another game).
        PredicateArgumentError: a predicate argument this game rejects (e.g. agent 3 of 3 agents).
    """
    agents, _ = check_game_attributes(game, who)
    if not isinstance(specs, Mapping):
        raise ValueError(f"specs must map each agent to its Spec, got {type(specs).__name__}")  # noqa: TRY004
    unknown = [a for a in specs if a not in agents]
    missing = [a for a in agents if a not in specs]
    if unknown or missing:
        raise ValueError(
            f"specs must name exactly the game's agents {list(agents)}"
            + (f"; unknown: {unknown}" if unknown else "")
            + (f"; missing: {missing}" if missing else "")
        )
    for agent, spec in specs.items():
        if not isinstance(spec, Spec):
            raise ValueError(f"spec of {agent!r} must be a Spec (use parse_spec), got {type(spec).__name__}")  # noqa: TRY004
        check_size(spec, f"spec of {agent!r}")
        _check_atoms_against_registry(game, agent, spec)
    return agents
