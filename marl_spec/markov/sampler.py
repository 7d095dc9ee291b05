"""The counting sampler: how algorithms see a game (and the only way they do).

Every simulator step any algorithm takes goes through ``Sampler.sample`` (or
``Sampler.sample_counts``, ``Sampler.sample_batch``) and is counted in ``Sampler.steps``;
counts can be split by phase with ``Sampler.phase(name)``.

A draw comes from the game's own sampler when it has one (``FastSampler``, ``IndexedSimulator``),
else, for a game with a ``TransitionModel`` (``samples_from_model``), from the cached distribution
of each (state, joint action): K draws for BFS-ESTIMATE (Alg. 5) are one multinomial, a lockstep
batch is one vector of uniforms. Otherwise each draw is one ``restore`` + ``step``. Either way
every draw counts as one step, and algorithms see next states and counts, never probabilities.
"""

from __future__ import annotations

import itertools
from collections import Counter
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import numpy as np

from ..errors import GameCapabilityError
from ..progress import ProgressCallback, silent
from ..rng import child_seed
from ..types import AgentID, EnvState, JointActionTuple
from ..validation import check_distribution, check_snapshot
from .indexed import IndexedTransitions
from .protocols import fast_sampler, has_indexed_simulator, require_capability, samples_from_model

__all__ = ["Sampler", "joint_actions_of"]


def joint_actions_of(game: Any) -> tuple[list[AgentID], tuple[int, ...]]:
    """The game's agents and each agent's number of actions (Discrete spaces only)."""
    require_capability(game, "possible_agents", "action_space")
    agents = list(game.possible_agents)
    sizes = []
    for agent in agents:
        space = game.action_space(agent)
        n = getattr(space, "n", None)
        if n is None or type(space).__name__ != "Discrete":
            raise GameCapabilityError(
                f"marl_spec needs Discrete action spaces; agent {agent!r} of {type(game).__name__} has {space!r}"
            )
        if int(getattr(space, "start", 0)) != 0:
            raise GameCapabilityError(f"Discrete action spaces must start at 0; agent {agent!r} has start={space.start}")
        sizes.append(int(n))
    return agents, tuple(sizes)


def _checked_model(game: Any) -> Callable[[EnvState, JointActionTuple], Mapping[EnvState, float]]:
    """``game.transition_distribution``, checking each distribution it returns.

    Each must be a probability distribution (``validation.check_distribution``) whose next
    states are the keys ``step`` + ``snapshot`` would give (the protocol's promise, which
    ``games.conformance.model_agreement_test`` checks): they key every table, as sampled ones do.

    Raises (from the returned function):
        GameModelError: probabilities that are negative, not finite or do not sum to 1.
    """

    def distribution(state: EnvState, joint_action: JointActionTuple) -> Mapping[EnvState, float]:
        dist = game.transition_distribution(state, joint_action)
        check_distribution(dist, lambda: f"{type(game).__name__}.transition_distribution({state!r}, {joint_action!r})")
        return dist

    return distribution


class Sampler:
    """Resets, restores and steps a game (or draws from its model), counting every simulator step.

    Args:
        game: a game following ``marl_spec.markov.protocols.RestorableGame``.
        rng: the generator every reset seed is drawn from (and, for a model-sampled game, the
            seed of the generator its draws come from).
        require_restore: check ``snapshot``/``restore`` up front (Assumption 6.1).
        on_progress: the run's progress callback (``marl_spec.progress``); phases that sample report
            through ``report``.

    Attributes:
        agents: the agent order used for joint-action tuples.
        action_sizes: |A_i| per agent.
        joint_actions: all joint actions as tuples, in lexicographic order.
        initial_state: s₀, the snapshot after ``reset``.
        steps: simulator steps taken so far.
        report: the run's progress callback (silent when none was given).
    """

    def __init__(
        self, game: Any, *, rng: np.random.Generator, require_restore: bool = True, who: str = "this algorithm",
        on_progress: ProgressCallback | None = None,
    ) -> None:
        require_capability(game, "reset", "step", "possible_agents", "action_space", "snapshot", who=who)
        if require_restore:
            require_capability(game, "restore", who=who)
        self.game = game
        self.agents, self.action_sizes = joint_actions_of(game)
        self.joint_actions: list[JointActionTuple] = list(itertools.product(*(range(n) for n in self.action_sizes)))
        self.rng = rng
        self.steps = 0
        self.report: ProgressCallback = on_progress if on_progress is not None else silent
        self.by_phase: Counter[str] = Counter()
        self._phase = "other"
        self.game.reset(seed=child_seed(rng))
        self.initial_state: EnvState = self.game.snapshot()
        check_snapshot(game, self.initial_state)
        self._current: EnvState | None = self.initial_state
        self._fast = fast_sampler(game, "sample_transition")
        self._batch = fast_sampler(game, "sample_transitions")
        self._indexed = game.sample_indexed if has_indexed_simulator(game) else None
        self._model = self._model_table() if samples_from_model(game) else None
        self._joint_ids = {a: k for k, a in enumerate(self.joint_actions)}
        self._ids: dict[EnvState, int] = {}
        self._states: list[EnvState] = []
        self._log: list[tuple[EnvState, JointActionTuple, dict[EnvState, int]]] | None = None

    def _model_table(self) -> IndexedTransitions:
        """The cached distributions of a model-sampled game, drawn from with a generator seeded
        from ``rng`` (each (state, joint action) is read from the model once, on first use)."""
        model_rng = np.random.default_rng(child_seed(self.rng))
        return IndexedTransitions(_checked_model(self.game), self.joint_actions, lambda: model_rng)

    @property
    def from_model(self) -> bool:
        """Whether draws come from the game's cached ``transition_distribution`` (``samples_from_model``)."""
        return self._model is not None

    def _joint_id(self, joint_action: JointActionTuple) -> int:
        """The index of ``joint_action`` in ``self.joint_actions``."""
        aid = self._joint_ids.get(joint_action)
        return self._joint_ids[tuple(int(a) for a in joint_action)] if aid is None else aid

    def _count(self, n: int) -> None:
        """Count ``n`` simulator steps (in the current phase); the game's own state is no longer known."""
        self.steps += n
        self.by_phase[self._phase] += n
        self._current = None

    @contextmanager
    def phase(self, name: str) -> Iterator[None]:
        """Attribute the steps taken inside the block to ``name``."""
        previous, self._phase = self._phase, name
        try:
            yield
        finally:
            self._phase = previous

    def counts(self, *phases: str) -> dict[str, int]:
        """Steps taken per phase in ``phases`` (0 for a phase never entered), and ``"total"``: every step."""
        out = {name: int(self.by_phase.get(name, 0)) for name in phases}
        out["total"] = int(self.steps)
        return out

    def sample(self, state: EnvState, joint_action: JointActionTuple) -> EnvState:
        """One step s' ~ P(s, a, ·) from a previously observed state (counted)."""
        if self._fast is not None:
            self._count(1)
            return self._fast(state, joint_action)
        if self._model is not None:
            self._count(1)
            sid = np.array([self._model.state_index(state)], dtype=np.int64)
            aid = np.array([self._joint_id(joint_action)], dtype=np.int64)
            return self._model.state_of(int(self._model.sample_indexed(sid, aid)[0]))
        self.steps += 1
        self.by_phase[self._phase] += 1
        game = self.game
        if self._current != state or not getattr(game, "agents", True):
            game.restore(state)
        game.step(dict(zip(self.agents, (int(a) for a in joint_action))))
        nxt = game.snapshot()
        self._current = nxt
        return nxt

    def sample_counts(self, state: EnvState, joint_action: JointActionTuple, n: int) -> dict[EnvState, int]:
        """``n`` independent steps from (s, a), returned as next-state counts (all ``n`` counted).

        Uses the game's batch sampler ``sample_transitions(state, joint_action, n)`` when it has
        one (e.g. a multinomial draw from its own table, like a vectorized env); else, for a
        model-sampled game (``from_model``), one multinomial draw from the pair's cached
        ``transition_distribution``; else ``n`` single steps. These are the K draws per pair of
        BFS-ESTIMATE (Alg. 5).
        """
        if n <= 0:
            return {}
        if self._batch is not None:
            self._count(n)
            out = dict(self._batch(state, joint_action, n))
        elif self._model is not None:
            self._count(n)
            out = self._model.sample_counts(state, self._joint_id(joint_action), n)
        else:
            counts: Counter[EnvState] = Counter()
            for _ in range(n):
                counts[self.sample(state, joint_action)] += 1
            out = dict(counts)
        if self._log is not None and self._phase == "estimation":
            self._log.append((state, tuple(int(x) for x in joint_action), out))
        return out

    def log_draws(self) -> list[tuple[EnvState, JointActionTuple, dict[EnvState, int]]]:
        """From now on, record every batch of ``sample_counts`` in the phase "estimation" as
        (state, joint action, next-state counts), in the order drawn; returns the (growing) record.

        The order matters to a bound that pools batches: a batch's draws come after every batch
        before it, so what the earlier ones showed cannot depend on them (``certificate.factored``).
        """
        if self._log is None:
            self._log = []
        return self._log

    # -- integer-indexed, vectorized sampling (for learners that keep numpy tables) -------
    @property
    def vectorized(self) -> bool:
        """Whether the game has a native vectorized simulator (``sample_indexed``)."""
        return self._indexed is not None

    def index(self, state: EnvState) -> int:
        """The integer id of a state (assigned on first sight; the game's own ids if it has them)."""
        if self._indexed is not None:
            return int(self.game.state_index(state))
        if self._model is not None:
            return self._model.state_index(state)
        sid = self._ids.get(state)
        if sid is None:
            sid = self._ids[state] = len(self._states)
            self._states.append(state)
        return sid

    def state_of(self, index: int) -> EnvState:
        """The state with id ``index``."""
        if self._indexed is not None:
            return self.game.state_of(int(index))
        if self._model is not None:
            return self._model.state_of(int(index))
        return self._states[int(index)]

    def sample_batch(self, states: np.ndarray, joint_actions: np.ndarray) -> np.ndarray:
        """One step from each (state id, joint-action id) pair; ``len(states)`` steps counted.

        Joint-action ids index ``self.joint_actions``. Uses the game's ``sample_indexed`` when it
        has one (a vectorized simulator); else, for a model-sampled game (``from_model``), the
        same kind of draw from the cached ``transition_distribution``; else one ``sample`` per pair.
        """
        n = len(states)
        if self._indexed is not None:
            self._count(n)
            return self._indexed(states, joint_actions)
        if self._model is not None:
            self._count(n)
            return self._model.sample_indexed(states, joint_actions)
        out = np.empty(n, dtype=np.int64)
        for k, (sid, aid) in enumerate(zip(states.tolist(), joint_actions.tolist())):
            out[k] = self.index(self.sample(self._states[sid], self.joint_actions[aid]))
        return out

    def reset(self) -> EnvState:
        """Start an episode at s₀ (no step is counted)."""
        self._current = None
        return self.initial_state

    def joint_action_dict(self, joint_action: JointActionTuple) -> Mapping[AgentID, int]:
        return dict(zip(self.agents, joint_action))
