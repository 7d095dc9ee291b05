"""OpenSpiel games as marl_spec games: ``from_openspiel("pathfinding", {...}, predicates=..., horizon=...)``.

``from_openspiel`` wraps a pyspiel game in ``OpenSpielGame``, a game of the protocol
(``marl_spec.markov.protocols``): ``reset``/``step``, ``snapshot``/``restore``, ``horizon``,
``initial_state``, ``predicates`` and the exact model ``transition_distribution``.

- **Snapshots** are *keys* of pyspiel states: by default ``observation_key`` (the terminal flag,
  the player to move and the non-zero entries of player 0's observation tensor), for games of
  perfect information with an observation tensor; ``state_key`` overrides it. The adapter keeps
  the first pyspiel state seen under each key, and ``restore`` resumes from a clone of it, so a
  key must hold everything the dynamics read: ``assert_markov`` checks this.
- **Moves.** A simultaneous node takes every player's action; a node where one player moves
  (a turn-based game) takes the mover's action and ignores the others'. An action that is not
  legal in the state is replaced by the player's first legal action (``applied_actions``).
- **Chance** nodes reached by a move are expanded from ``chance_outcomes()``, recursively, so
  every snapshot is a decision or terminal node. A game whose *first* node is a chance node
  resolves it on the first step, whatever the joint action. Only deterministic and explicit
  stochastic chance are supported (sampled chance has no ``chance_outcomes``).
- **Terminal** states are absorbing. Rewards are 0: specs define the goals.
- **Predicates** are functions of the *pyspiel state*: ``f(state, *args) -> bool | float`` (> 0,
  or True, means it holds); the arguments after the state are the predicate's arguments in spec
  text, e.g. ``def at_goal(state, player)`` is written ``at_goal(player_0)``. A
  ``PredicateFactory`` is taken as it is (it then reads snapshot keys).

pyspiel is an optional dependency (``pip install "marl-spec[openspiel]"``); this module imports
it only when a game is made.
"""

from __future__ import annotations

import importlib
import inspect
import itertools
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np

from ..errors import DependencyNotInstalled, GameCapabilityError, GameModelError, PredicateArgumentError
from ..spectrl.predicates import PredicateFactory
from ..types import AgentID, EnvState
from ..validation import positive_int, shown

__all__ = [
    "PYSPIEL_MISSING", "OpenSpielGame", "agent_index", "assert_markov", "from_openspiel", "import_pyspiel",
    "observation_key", "plane_cells",
]

PYSPIEL_MISSING = 'OpenSpiel games need pyspiel (the open-spiel package); pip install "marl-spec[openspiel]"'

StateKey = Callable[[Any], EnvState]
"""A pyspiel state → its snapshot key (hashable, immutable, complete)."""
StatePredicate = Callable[..., Any]
"""``f(pyspiel_state, *args) -> bool | float``: holds when True or > 0."""

_TOLERANCE = 1e-9


def import_pyspiel() -> Any:
    """The ``pyspiel`` module.

    Raises:
        DependencyNotInstalled: pyspiel is not installed (the message gives the pip command).
    """
    try:
        return importlib.import_module("pyspiel")
    except ImportError as exc:
        raise DependencyNotInstalled(PYSPIEL_MISSING) from exc


def observation_key(state: Any) -> tuple[int, int, tuple[int, ...], tuple[float, ...]]:
    """The default snapshot key: ``(terminal, player to move, indices, values)``, where indices and
    values are the non-zero entries of player 0's flattened observation tensor."""
    obs = np.asarray(state.observation_tensor(0), dtype=np.float64)
    nonzero = np.flatnonzero(obs)
    return (
        int(state.is_terminal()),
        int(state.current_player()),
        tuple(int(i) for i in nonzero),
        tuple(float(v) for v in obs[nonzero]),
    )


def plane_cells(state: Any, plane: int, player: int = 0) -> list[tuple[int, int]]:
    """The (row, column) cells where plane ``plane`` of ``player``'s 3-D observation tensor is
    non-zero (in pathfinding, plane p holds player p; in markov_soccer, planes 0-3 hold a, A, b, B)."""
    shape = state.get_game().observation_tensor_shape()
    if len(shape) != 3:
        raise GameCapabilityError(f"plane_cells needs a 3-D observation tensor (planes, rows, columns), got shape {shape}")
    obs = np.asarray(state.observation_tensor(player), dtype=np.float64).reshape(shape)
    return [(int(r), int(c)) for r, c in zip(*np.nonzero(obs[plane]))]


def agent_index(name: Any, num_players: int) -> int:
    """The player number of an agent written in spec text (``player_1`` → 1).

    Raises:
        PredicateArgumentError: ``name`` is no agent of a game with ``num_players`` players.
    """
    names = [f"player_{p}" for p in range(num_players)]
    if name not in names:
        raise PredicateArgumentError(f"expected an agent, one of {names}; got {shown(name)}")
    return names.index(name)


def _check_supported(game: Any, has_key: bool) -> None:
    """Raise ``GameCapabilityError`` when the adapter cannot represent ``game``."""
    pyspiel = import_pyspiel()
    kind = game.get_type()
    dynamics = (pyspiel.GameType.Dynamics.SIMULTANEOUS, pyspiel.GameType.Dynamics.SEQUENTIAL)
    chance = (pyspiel.GameType.ChanceMode.DETERMINISTIC, pyspiel.GameType.ChanceMode.EXPLICIT_STOCHASTIC)
    name = kind.short_name
    if kind.dynamics not in dynamics:
        raise GameCapabilityError(f"{name}: dynamics {kind.dynamics} not supported; supported: simultaneous and turn-based games")
    if kind.chance_mode not in chance:
        raise GameCapabilityError(
            f"{name}: chance mode {kind.chance_mode} not supported; supported: deterministic and explicit stochastic chance"
        )
    if has_key:
        return
    perfect = kind.information == pyspiel.GameType.Information.PERFECT_INFORMATION
    if not (perfect and kind.provides_observation_tensor):
        raise GameCapabilityError(
            f"{name}: the default snapshot key reads player 0's observation tensor, which needs a game of perfect "
            f"information with an observation tensor; pass state_key=lambda state: <hashable full state>"
        )


def _factory(name: str, fn: StatePredicate, game: OpenSpielGame) -> PredicateFactory:
    """A ``PredicateFactory`` whose atoms evaluate ``fn`` on the pyspiel state of a snapshot key
    (each value computed once per key and arguments)."""
    params = tuple(list(inspect.signature(fn).parameters)[1:])

    def build(*args: Any) -> Callable[[EnvState], float]:
        cache: dict[EnvState, float] = {}

        def value(key: EnvState) -> float:
            if key not in cache:
                cache[key] = _quantity(fn(game.pyspiel_state(key), *args))
            return cache[key]

        try:
            value(game.initial_state)  # bad arguments fail when the spec is parsed
        except PredicateArgumentError:
            raise
        except (ValueError, TypeError, KeyError, IndexError) as exc:
            raise PredicateArgumentError(f"predicate {name}{args!r}: {exc}") from exc
        return value

    return PredicateFactory(name, params, build, (fn.__doc__ or "").strip().split("\n")[0])


def _quantity(value: Any) -> float:
    """A predicate's value as a number: True → 1, False → -1, a number as it is."""
    if isinstance(value, (bool, np.bool_)):
        return 1.0 if value else -1.0
    return float(value)


class OpenSpielGame:
    """A pyspiel game as a game of the protocol (made by ``from_openspiel``; see the module doc).

    Agents are ``player_0`` … ``player_{n-1}``; each has ``Discrete(game.num_distinct_actions())``
    actions. ``step`` samples the next snapshot from ``transition_distribution`` with
    ``np_random``, and truncates every agent ``horizon`` steps after ``reset`` or ``restore``.
    """

    def __init__(
        self,
        game: Any,
        *,
        predicates: Mapping[str, StatePredicate | PredicateFactory],
        horizon: int,
        state_key: StateKey | None = None,
    ) -> None:
        _check_supported(game, state_key is not None)
        self.game = game
        self.horizon = positive_int("horizon", horizon)
        self.possible_agents: list[AgentID] = [f"player_{p}" for p in range(game.num_players())]
        self.agents: list[AgentID] = []
        self.metadata: dict[str, Any] = {"name": f"openspiel_{game.get_type().short_name}", "render_modes": []}
        self._key: StateKey = state_key or observation_key
        self._states: dict[EnvState, Any] = {}
        self._models: dict[tuple[EnvState, tuple[int, ...]], dict[EnvState, float]] = {}
        self.initial_state: EnvState = self.register(game.new_initial_state())
        self.np_random = np.random.default_rng()
        self._current, self._t = self.initial_state, 0
        self.predicates = {name: self._predicate(name, fn) for name, fn in predicates.items()}

    def _predicate(self, name: str, fn: StatePredicate | PredicateFactory) -> PredicateFactory:
        if isinstance(fn, PredicateFactory):
            return fn
        if not callable(fn):
            raise TypeError(f"predicate {name!r} must be a callable (state, *args) or a PredicateFactory, got {shown(fn)}")
        return _factory(name, fn, self)

    # -- snapshot keys and their pyspiel states ------------------------------------------
    def key_of(self, state: Any) -> EnvState:
        """The snapshot key of a pyspiel state (``state_key`` or ``observation_key``)."""
        key = self._key(state)
        try:
            hash(key)
        except TypeError as exc:
            raise GameCapabilityError(f"state_key must return a hashable value, got {shown(key)}") from exc
        return key

    def register(self, state: Any) -> EnvState:
        """The key of ``state``, keeping a clone of it when the key is new (``restore`` resumes from it)."""
        key = self.key_of(state)
        if key not in self._states:
            self._states[key] = state.clone()
        return key

    def pyspiel_state(self, key: EnvState) -> Any:
        """A clone of the pyspiel state kept under ``key``.

        Raises:
            GameCapabilityError: ``key`` was never reached through this game.
        """
        state = self._states.get(key)
        if state is None:
            raise GameCapabilityError(f"unknown snapshot {shown(key)}: only states reached through this game can be restored")
        return state.clone()

    # -- the model ------------------------------------------------------------------------
    def applied_actions(self, state: Any, joint_action: Sequence[int]) -> list[int]:
        """The actions played in a decision node: each player's own if legal, else its first legal action."""
        if state.is_simultaneous_node():
            return [_legal(state, p, joint_action[p]) for p in range(self.game.num_players())]
        mover = state.current_player()
        return [_legal(state, mover, joint_action[mover])]

    def successors(self, state: Any, joint_action: Sequence[int]) -> list[tuple[Any, float]]:
        """The decision or terminal pyspiel states that follow ``state`` under ``joint_action``, with
        their probabilities (chance nodes expanded; a terminal state is its own successor)."""
        if state.is_terminal():
            return [(state, 1.0)]
        if state.is_chance_node():
            return _expand(state, 1.0)
        child = state.clone()
        actions = self.applied_actions(state, joint_action)
        if state.is_simultaneous_node():
            child.apply_actions(actions)
        else:
            child.apply_action(actions[0])
        return _expand(child, 1.0)

    def transition_distribution(self, state: EnvState, joint_action: Any) -> dict[EnvState, float]:
        """P(state, joint_action, ·) over snapshot keys (a joint action in agent order, or a dict)."""
        joint = self._joint(joint_action)
        cached = self._models.get((state, joint))
        if cached is None:
            cached = {}
            for child, prob in self.successors(self.pyspiel_state(state), joint):
                key = self.register(child)
                cached[key] = cached.get(key, 0.0) + prob
            self._models[(state, joint)] = cached
        return dict(cached)

    def _joint(self, joint_action: Any) -> tuple[int, ...]:
        if isinstance(joint_action, Mapping):
            joint_action = [joint_action[a] for a in self.possible_agents]
        joint = tuple(int(a) for a in joint_action)
        if len(joint) != len(self.possible_agents):
            raise ValueError(f"a joint action needs {len(self.possible_agents)} actions, got {shown(joint_action)}")
        return joint

    # -- the PettingZoo surface -------------------------------------------------------------
    def action_space(self, agent: AgentID) -> gymnasium.spaces.Discrete:
        """``Discrete(num_distinct_actions)`` for every agent."""
        return gymnasium.spaces.Discrete(self.game.num_distinct_actions())

    def observation_space(self, agent: AgentID) -> gymnasium.spaces.Space[Any]:
        """A ``Box`` of the observation tensor's shape (or of shape (0,) for a game without one)."""
        shape = tuple(self.game.observation_tensor_shape()) if self.game.get_type().provides_observation_tensor else (0,)
        return gymnasium.spaces.Box(-np.inf, np.inf, shape=shape, dtype=np.float32)

    def snapshot(self) -> EnvState:
        """The current snapshot key."""
        return self._current

    def restore(self, state: EnvState) -> dict[AgentID, Any]:
        """Resume from snapshot ``state`` (one reached through this game), every agent live."""
        self.pyspiel_state(state)  # unknown keys fail here
        self._current, self._t = state, 0
        self.agents = list(self.possible_agents)
        return self._observations()

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[AgentID, Any], dict[AgentID, Any]]:
        """Back to ``initial_state``; ``seed`` reseeds ``np_random``."""
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        return self.restore(self.initial_state), {a: {} for a in self.possible_agents}

    def step(self, actions: Mapping[AgentID, int]) -> tuple[dict[AgentID, Any], ...]:
        """One joint action: the next snapshot is drawn from ``transition_distribution``."""
        if not self.agents:
            raise GameCapabilityError("the episode is over (all agents truncated at the horizon); reset or restore first")
        dist = self.transition_distribution(self._current, {a: actions.get(a, 0) for a in self.possible_agents})
        keys = list(dist)
        self._current = keys[self.np_random.choice(len(keys), p=np.array(list(dist.values())) / sum(dist.values()))]
        self._t += 1
        live = list(self.agents)
        done = self._t >= self.horizon
        if done:
            self.agents = []
        flags = {a: done for a in live}
        return self._observations(live), {a: 0.0 for a in live}, {a: False for a in live}, flags, {a: {} for a in live}

    def _observations(self, agents: list[AgentID] | None = None) -> dict[AgentID, Any]:
        state = self._states[self._current]
        tensor = self.game.get_type().provides_observation_tensor and not state.is_chance_node()
        return {
            a: np.asarray(state.observation_tensor(self.possible_agents.index(a)), dtype=np.float32) if tensor else self._current
            for a in (self.agents if agents is None else agents)
        }


def _legal(state: Any, player: int, action: int) -> int:
    legal = state.legal_actions(player)
    if not legal:
        raise GameModelError(f"player {player} has no legal action in a decision node:\n{state}")
    return action if action in legal else legal[0]


def _expand(state: Any, prob: float) -> list[tuple[Any, float]]:
    """``state`` with probability ``prob`` if it is no chance node, else its chance outcomes' expansions."""
    if not state.is_chance_node():
        return [(state, prob)]
    out: list[tuple[Any, float]] = []
    for outcome, p in state.chance_outcomes():
        if p > 0:
            out.extend(_expand(state.child(outcome), prob * p))
    return out


def from_openspiel(
    game_or_name: Any,
    params: Mapping[str, Any] | None = None,
    *,
    predicates: Mapping[str, StatePredicate | PredicateFactory],
    horizon: int,
    state_key: StateKey | None = None,
) -> OpenSpielGame:
    """An OpenSpiel game as a game of the protocol.

    Args:
        game_or_name: a ``pyspiel.Game``, or the short name of one (``"pathfinding"``).
        params: the game's parameters, with a name only (e.g. ``{"grid": "a.A\\n...", "horizon": 1000}``).
        predicates: name → ``f(pyspiel_state, *args) -> bool | float`` (or a ``PredicateFactory``).
        horizon: H. Leave the game's own horizon parameter far beyond H: a step counter that the key
            does not hold makes the snapshots non-Markov.
        state_key: pyspiel state → hashable key (default ``observation_key``).

    Raises:
        DependencyNotInstalled: pyspiel is missing.
        GameCapabilityError: the game is of a kind the adapter does not support (the message says which are).
    """
    pyspiel = import_pyspiel()
    if isinstance(game_or_name, str):
        game = pyspiel.load_game(game_or_name, dict(params or {}))
    elif params:
        raise ValueError("params are only for a game given by name; a loaded pyspiel game has its parameters")
    else:
        game = game_or_name
    return OpenSpielGame(game, predicates=predicates, horizon=horizon, state_key=state_key)


def _joint_actions(game: OpenSpielGame) -> list[tuple[int, ...]]:
    n = game.game.num_distinct_actions()
    return list(itertools.product(range(n), repeat=len(game.possible_agents)))


def _keyed(game: OpenSpielGame, pairs: list[tuple[Any, float]]) -> dict[EnvState, float]:
    out: dict[EnvState, float] = {}
    for state, prob in pairs:
        key = game.key_of(state)
        out[key] = out.get(key, 0.0) + prob
    return out


def _same(p: Mapping[EnvState, float], q: Mapping[EnvState, float]) -> bool:
    return all(abs(p.get(k, 0.0) - q.get(k, 0.0)) <= _TOLERANCE for k in set(p) | set(q))


def assert_markov(game: OpenSpielGame, *, depth: int = 4, histories: int = 4) -> int:
    """Check that the successors of a snapshot do not depend on how it was reached.

    Explores the pyspiel game breadth first from its initial state for ``depth`` joint steps,
    keeping up to ``histories`` distinct pyspiel states (different histories) per snapshot key.
    Each later state under a key is compared with the first one: for every joint action, the two
    distributions of successor keys must agree.

    Returns:
        The number of (state, joint action) comparisons made.

    Raises:
        GameModelError: names the first mismatch: the key, the joint action, the two histories
            and the two distributions.
    """
    depth, histories = positive_int("depth", depth), positive_int("histories", histories)
    kept: dict[EnvState, list[Any]] = {}
    frontier = [game.game.new_initial_state()]
    compared = 0
    for _ in range(depth + 1):
        fresh = [s for s in frontier if _keep(game, kept, s, histories)]
        compared += sum(_compare(game, kept[game.key_of(s)][0], s) for s in fresh)
        frontier = [c for s in fresh if not s.is_terminal() for j in _joint_actions(game) for c, _ in game.successors(s, j)]
    return compared


def _keep(game: OpenSpielGame, kept: dict[EnvState, list[Any]], state: Any, histories: int) -> bool:
    """Keep ``state`` under its key if it has a history not kept yet and there is room."""
    same = kept.setdefault(game.key_of(state), [])
    if len(same) >= histories or any(s.history() == state.history() for s in same):
        return False
    same.append(state)
    return True


def _compare(game: OpenSpielGame, first: Any, other: Any) -> int:
    """Compare the successor distributions of two states under every joint action (0 if the same state)."""
    if first is other:
        return 0
    for joint in _joint_actions(game):
        p, q = _keyed(game, game.successors(first, joint)), _keyed(game, game.successors(other, joint))
        if not _same(p, q):
            raise GameModelError(
                f"the snapshot key is not Markov: key {shown(game.key_of(first), 200)} under joint action {joint} "
                f"has successors {shown(p, 400)} after history {first.history()} but {shown(q, 400)} after "
                f"history {other.history()}"
            )
    return len(_joint_actions(game))
