"""Shared machinery of the benchmark games (thesis §6.7.1).

All three games are small tabular Markov games with full observability, per-agent
independent noise and no rewards (the SPECTRL specifications define the goals). They share:

- ``TabularParallelEnv``: a PettingZoo ``ParallelEnv`` whose ``step`` samples from the exact
  model ``transition_distribution`` (per-agent marginals multiplied out, equal outcomes
  merged), with ``snapshot``/``restore`` (Assumption 6.1), a fast ``sample_transition`` and
  the integer-indexed simulator of ``marl_spec.markov.indexed`` over the same table;
- helpers resolving predicate arguments (agent indices or names, lists of agents);
- ``UnknownScenarioError``, raised for an unknown game, spec number or variant.
"""

from __future__ import annotations

import bisect
import itertools
import re
from collections.abc import Hashable, Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np
import numpy.typing as npt
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from marl_spec.errors import PredicateArgumentError
from marl_spec.markov.indexed import IndexedTransitions
from marl_spec.spectrl.predicates import ListArg

__all__ = [
    "TabularParallelEnv",
    "OwnComponentMoves",
    "UnknownScenarioError",
    "agent_names",
    "resolve_agent",
    "resolve_agent_list",
    "check_probability",
    "check_horizon",
]

State = Hashable
JointActionTuple = tuple[int, ...]

_AGENT_NAME_RE = re.compile(r"agent_(0|[1-9][0-9]{0,8})\Z")  # as agent_names writes them: ASCII digits, no leading 0


class UnknownScenarioError(ValueError, KeyError):
    """An unknown game name, specification number or variant (the message lists what exists)."""

    def __str__(self) -> str:  # KeyError would print the message with quotes
        return str(self.args[0]) if self.args else ""


def agent_names(n: int) -> list[str]:
    """``["agent_0", ..., "agent_{n-1}"]``, the agent ids of every built-in game."""
    return [f"agent_{i}" for i in range(n)]


def resolve_agent(arg: Any, n: int, what: str = "agent") -> int:
    """The index of an agent written as an int (``0``) or a name (``agent_0``) in spec text.

    Raises:
        PredicateArgumentError: not an agent of a game with ``n`` agents.
    """
    index: int | None = None
    if isinstance(arg, (bool, np.bool_)):
        index = None
    elif isinstance(arg, (int, np.integer)):
        index = int(arg)
    elif isinstance(arg, str):
        match = _AGENT_NAME_RE.match(arg)
        if match is not None:
            index = int(match.group(1))
    if index is None:
        raise PredicateArgumentError(
            f"{what} must be an agent index 0..{n - 1} or a name agent_0..agent_{n - 1}, got {arg!r}"
        )
    if not 0 <= index < n:
        raise PredicateArgumentError(
            f"{what} {arg!r} is out of range: this game has agents 0..{n - 1} (agent_0..agent_{n - 1})"
        )
    return index


def resolve_agent_list(arg: Any, n: int, what: str = "list of agents") -> tuple[int, ...]:
    """The indices of a list of agents written ``[2, 3]`` (a ``ListArg``; tuples are accepted too)."""
    if not isinstance(arg, (ListArg, tuple, list)):
        raise PredicateArgumentError(f"{what} must be a list of agents such as [1, 2], got {arg!r}")
    return tuple(resolve_agent(a, n, what="agent in " + what) for a in arg)


def check_probability(value: Any, name: str) -> float:
    """``value`` as a float in [0, 1] (ValueError otherwise)."""
    try:
        prob = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}") from None
    if not 0.0 <= prob <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
    return prob


def check_horizon(value: Any) -> int:
    """``value`` as a positive int (ValueError otherwise)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < 1:
        raise ValueError(f"horizon must be a positive integer, got {value!r}")
    return int(value)


def _as_int(value: Any) -> int | None:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        return None
    return int(value)


class OwnComponentMoves:
    """For a ``TabularParallelEnv`` whose ``_agent_outcomes(s, i, a_i)`` reads s_i only: each
    agent's factor key is (s_i, a_i), so the certificate pools the draws of every joint pair that
    shares it (``FactoredTransitions``)."""

    def factor_keys(self, state: Any, joint_action: Any) -> tuple[Hashable, ...]:
        """(s_i, a_i) per agent."""
        s = self._validate_state(state)  # type: ignore[attr-defined]
        return tuple((part, a) for part, a in zip(s, self.joint_action_tuple(joint_action)))  # type: ignore[attr-defined]


class TabularParallelEnv(ParallelEnv):  # type: ignore[misc]
    """A finite Markov game with an exact, per-agent factored transition model.

    Subclasses call ``_setup`` from ``__init__`` and implement:

    - ``_validate_state(state)``: the normalized snapshot (ValueError if malformed);
    - ``_agent_outcomes(state, i, action)``: agent i's next component, ``{component: prob}``,
      independent of the other agents given the state (equal outcomes already merged);
    - ``_observe(state)``: the global observation (a numpy int64 array).

    A snapshot is the tuple of the agents' components; ``transition_distribution`` multiplies
    the marginals out, and ``step`` / ``sample_transition`` sample from that same table.
    """

    metadata: dict[str, Any] = {"name": "tabular_v0", "render_modes": ["rgb_array"]}

    possible_agents: list[str]
    agents: list[str]
    horizon: int
    initial_state: State
    predicates: dict[str, Any]

    def _setup(
        self,
        n_agents: int,
        n_actions: int,
        observation_space: gymnasium.spaces.Space[Any],
        horizon: int,
        initial_state: State,
        render_mode: str | None = None,
    ) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.possible_agents = agent_names(n_agents)
        self.agents = []
        self.horizon = check_horizon(horizon)
        self.n_actions = n_actions
        self.action_spaces = {a: gymnasium.spaces.Discrete(n_actions) for a in self.possible_agents}
        self.observation_spaces = {a: observation_space for a in self.possible_agents}
        self.state_space = observation_space
        self._agent_index = {a: i for i, a in enumerate(self.possible_agents)}
        self.np_random: np.random.Generator | None = None
        self.np_random_seed: int | None = None
        self._dist_cache: dict[tuple[State, JointActionTuple], dict[State, float]] = {}
        self._sampling_cache: dict[Any, tuple[list[State], list[float]]] = {}
        self.initial_state = self._validate_state(initial_state)
        self._state: State = self.initial_state
        self._t = 0

    # -- subclass hooks -------------------------------------------------------------------
    def _validate_state(self, state: Any) -> State:
        raise NotImplementedError

    def _agent_outcomes(self, state: Any, i: int, action: int) -> Mapping[Hashable, float]:
        raise NotImplementedError

    def _observe(self, state: Any) -> npt.NDArray[np.int64]:
        raise NotImplementedError

    def _frame(self, state: Any) -> npt.NDArray[np.uint8]:
        """The RGB frame of ``state`` (``render``)."""
        raise NotImplementedError

    # -- spaces ---------------------------------------------------------------------------
    def observation_space(self, agent: str) -> gymnasium.spaces.Space[Any]:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return self.action_spaces[agent]

    # -- the exact model ------------------------------------------------------------------
    def joint_action_tuple(self, joint_action: Any) -> JointActionTuple:
        """A joint action (tuple in agent order, or dict agent -> action) as a validated tuple."""
        n = len(self.possible_agents)
        if isinstance(joint_action, Mapping):
            unknown = [a for a in joint_action if a not in self._agent_index]
            if unknown:
                raise ValueError(f"unknown agent(s) {unknown!r}; agents are {self.possible_agents}")
            missing = [a for a in self.possible_agents if a not in joint_action]
            if missing:
                raise ValueError(f"joint action is missing agent(s) {missing}; every agent must act")
            values = [joint_action[a] for a in self.possible_agents]
        elif isinstance(joint_action, (Sequence, np.ndarray)) and not isinstance(joint_action, str):
            values = list(joint_action)
            if len(values) != n:
                raise ValueError(f"joint action must have {n} entries (one per agent), got {joint_action!r}")
        else:
            raise ValueError(f"joint action must be a tuple of {n} ints or a dict agent -> int, got {joint_action!r}")
        result = []
        for agent, value in zip(self.possible_agents, values):
            action = _as_int(value)
            if action is None or not 0 <= action < self.n_actions:
                raise ValueError(f"action of {agent} must be an int in 0..{self.n_actions - 1}, got {value!r}")
            result.append(action)
        return tuple(result)

    def transition_distribution(self, state: Any, joint_action: Any) -> dict[State, float]:
        """P(s, a, ·) as ``{next_state: prob}`` (the exact model; probabilities sum to 1)."""
        return dict(self._distribution(self._validate_state(state), self.joint_action_tuple(joint_action)))

    def _distribution(self, s: State, a: JointActionTuple) -> dict[State, float]:
        """The cached model for a validated state and joint action (do not mutate)."""
        key = (s, a)
        dist = self._dist_cache.get(key)
        if dist is None:
            outcomes: dict[tuple[Hashable, ...], float] = {(): 1.0}
            for i, action in enumerate(a):
                marginal = self._agent_outcomes(s, i, action)
                extended: dict[tuple[Hashable, ...], float] = {}
                for prefix, p in outcomes.items():
                    for component, q in marginal.items():
                        if q > 0.0:
                            nxt = prefix + (component,)
                            extended[nxt] = extended.get(nxt, 0.0) + p * q
                outcomes = extended
            dist = dict(outcomes)
            self._dist_cache[key] = dist
        return dist

    def state_parts(self, state: Any) -> tuple[Hashable, ...]:
        """Each agent's component of ``state`` (``FactoredTransitions``: the model above is the product
        of ``_agent_outcomes`` over the agents)."""
        return tuple(self._validate_state(state))

    def factor_keys(self, state: Any, joint_action: Any) -> tuple[Hashable, ...]:
        """(s, a_i) per agent: ``_agent_outcomes(s, i, a_i)`` reads the whole state and the agent's own
        action only. A game whose agents' moves read only their own component says so by overriding
        this with (s_i, a_i) (``OwnComponentMoves``)."""
        s = self._validate_state(state)
        return tuple((s, a) for a in self.joint_action_tuple(joint_action))

    def sample_transition(self, state: Any, joint_action: Any) -> State:
        """One next state s' ~ P(s, a, ·), drawn with ``self.np_random`` (distributions cached)."""
        try:
            entry = self._sampling_cache[(state, joint_action)]
        except (KeyError, TypeError):
            entry = self._sampling_entry(state, joint_action)
        outcomes, cumulative = entry
        if len(outcomes) == 1:
            return outcomes[0]
        u = self._rng().random()
        return outcomes[min(bisect.bisect_right(cumulative, u), len(outcomes) - 1)]

    def _sampling_entry(self, state: Any, joint_action: Any) -> tuple[list[State], list[float]]:
        s = self._validate_state(state)
        a = self.joint_action_tuple(joint_action)
        entry = self._sampling_cache.get((s, a))
        if entry is None:
            dist = self._distribution(s, a)
            outcomes = list(dist)
            cumulative = np.cumsum([dist[o] for o in outcomes])
            entry = (outcomes, list(cumulative / cumulative[-1]))
            self._sampling_cache[(s, a)] = entry
        try:
            self._sampling_cache.setdefault((state, joint_action), entry)
        except TypeError:  # an unhashable spelling (list, dict): only the canonical key is cached
            pass
        return entry

    def sample_transitions(self, state: Any, joint_action: Any, n: int) -> dict[State, int]:
        """``n`` independent next states from (s, a) as counts: one multinomial draw from the
        same table ``step`` samples (a vectorized simulator; the caller counts ``n`` steps)."""
        try:
            outcomes, cumulative = self._sampling_cache[(state, joint_action)]
        except (KeyError, TypeError):
            outcomes, cumulative = self._sampling_entry(state, joint_action)
        if len(outcomes) == 1:
            return {outcomes[0]: int(n)}
        probs = np.diff(np.concatenate([[0.0], cumulative]))
        counts = self._rng().multinomial(int(n), probs)
        return {o: int(c) for o, c in zip(outcomes, counts) if c}

    # -- the vectorized simulator (integer-indexed states): ``marl_spec.markov.indexed`` ------
    def _indexed(self) -> IndexedTransitions:
        table = getattr(self, "_indexed_table", None)
        if table is None:
            joint = list(itertools.product(range(self.n_actions), repeat=len(self.possible_agents)))
            table = self._indexed_table = IndexedTransitions(self._distribution, joint, self._rng, self._validate_state)
        return table

    def state_index(self, state: Any) -> int:
        """The integer id of ``state`` (ids are assigned in order of first sight, from 0)."""
        return self._indexed().state_index(state)

    def state_of(self, index: int) -> State:
        """The state with id ``index`` (the inverse of ``state_index``)."""
        return self._indexed().state_of(index)

    def sample_indexed(self, states: npt.NDArray[np.int64], joint_actions: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """One next-state id per (state id, joint-action id) pair, all drawn at once.

        Joint-action ids index ``itertools.product(range(n_actions), repeat=n)`` (lexicographic,
        the order of ``Sampler.joint_actions``). Same table as ``step``; the caller counts
        ``len(states)`` simulator steps.
        """
        return self._indexed().sample_indexed(states, joint_actions)

    def _rng(self) -> np.random.Generator:
        if self.np_random is None:
            self.np_random, self.np_random_seed = seeding.np_random(None)
        return self.np_random

    # -- Assumption 6.1 -------------------------------------------------------------------
    def snapshot(self) -> State:
        """The current state: a plain, hashable tuple (see the game's docstring)."""
        return self._state

    def validate_state(self, state: Any) -> State:
        """``state`` as this game's snapshot; ``ValueError`` saying what is wrong when it is not a
        state of the game (a loaded policy's states are checked with it)."""
        return self._validate_state(state)

    def restore(self, state: Any) -> dict[str, npt.NDArray[np.int64]]:
        """Resume from ``state``: all agents live, step counter 0. Returns the observations."""
        self._state = self._validate_state(state)
        self.agents = list(self.possible_agents)
        self._t = 0
        return self._observations(self.agents)

    # -- the PettingZoo API ---------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, npt.NDArray[np.int64]], dict[str, dict[str, Any]]]:
        """Seed ``np_random`` (if ``seed`` is given or it never was) and restore the initial state.

        ``options={"state": s}`` starts from ``s`` instead of the initial state.
        """
        if seed is not None or self.np_random is None:
            self.np_random, self.np_random_seed = seeding.np_random(seed)
            if seed is not None:
                for i, agent in enumerate(self.possible_agents):
                    self.action_spaces[agent].seed(seed + i)
        start = self.initial_state
        if options and "state" in options:
            start = options["state"]
        observations = self.restore(start)
        return observations, {agent: {} for agent in self.agents}

    def step(
        self, actions: Mapping[str, Any]
    ) -> tuple[
        dict[str, npt.NDArray[np.int64]],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Sample the next state from the exact model; all agents are truncated at step H."""
        if not self.agents:
            raise RuntimeError("the episode is over (all agents truncated at the horizon); call reset() or restore()")
        joint = self.joint_action_tuple(actions)
        self._state = self.sample_transition(self._state, joint)
        self._t += 1
        agents = self.agents
        observations = self._observations(agents)
        truncated = self._t >= self.horizon
        rewards = {agent: 0.0 for agent in agents}
        terminations = {agent: False for agent in agents}
        truncations = {agent: truncated for agent in agents}
        infos: dict[str, dict[str, Any]] = {agent: {} for agent in agents}
        if truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _observations(self, agents: Sequence[str]) -> dict[str, npt.NDArray[np.int64]]:
        obs = self._observe(self._state)
        return {agent: obs.copy() for agent in agents}

    def state(self) -> npt.NDArray[np.int64]:
        """The global state as an array (the same as every agent's observation)."""
        return self._observe(self._state)

    @property
    def steps_taken(self) -> int:
        """Steps since the last ``reset``/``restore``."""
        return self._t

    def render(self, mode: str | None = None) -> npt.NDArray[np.uint8]:
        """The current state as an RGB array (height × width × 3, uint8).

        Args:
            mode: "rgb_array" (the only mode); default: the ``render_mode`` given to the env.

        Raises:
            ValueError: no mode given here nor at construction, or an unknown one.
        """
        mode = self.render_mode if mode is None else mode
        if mode != "rgb_array":
            raise ValueError(
                f"render mode {mode!r} is not supported; use render('rgb_array') or make the env with render_mode='rgb_array'"
            )
        return self._frame(self._state)

    def close(self) -> None:
        return None
