"""Random small stochastic games with a true model, and random memoryful joint policies.

The games follow the protocol (reset/step/snapshot/restore, Discrete action spaces) and expose
``transition_distribution`` for exact evaluation and ``sample_transitions`` for fast sampling;
``true_model`` a game's true successors with point confidence sets at P;
``HashedPlan`` a deterministic candidate policy with memory; ``verified_on_an_estimate`` such a
candidate verified on an estimate of a random game.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Hashable
from typing import Any

import gymnasium
import numpy as np

from marl_spec import achieve
from marl_spec.certificate.confidence import ConfidenceSets, confidence_sets
from marl_spec.markov.empirical import EmpiricalGame
from marl_spec.markov.estimate import bfs_estimate, heldout_split
from marl_spec.markov.sampler import Sampler
from marl_spec.nash.matrix_game import ZeroSumSolver
from marl_spec.nash.punishment import PunishmentGames
from marl_spec.policy import INITIAL_MEMORY
from marl_spec.search.candidates import Candidate
from marl_spec.search.verify import CandidateVerdict, verify_candidate
from marl_spec.spectrl.predicates import Atom
from marl_spec.spectrl.reward_machine import reward_machine


class ModelSampling:
    """``sample_transitions`` as one multinomial draw from the game's own ``transition_distribution``."""

    np_random: np.random.Generator

    def transition_distribution(self, s: Any, a: tuple[int, int]) -> dict[Any, float]:
        raise NotImplementedError

    def sample_transitions(self, s: Any, a: tuple[int, int], n: int) -> dict[Any, int]:
        dist = self.transition_distribution(s, a)
        keys = list(dist)
        counts = self.np_random.multinomial(n, [dist[k] for k in keys])
        return {k: int(c) for k, c in zip(keys, counts) if c}


class TableGame(ModelSampling):
    """States 0 … n−1, two agents; P(s, a, ·) drawn at random with at most ``branching``
    successors (some pairs deterministic, some with a rare successor)."""

    possible_agents = ["a0", "a1"]

    def __init__(self, seed: int, *, states: int = 5, actions: int = 2, branching: int = 3, horizon: int = 3,
                 rare: float = 0.0) -> None:
        gen = np.random.default_rng(seed)
        self.horizon = horizon
        self.initial_state = 0
        self.n_actions = actions
        self.table: dict[tuple[int, tuple[int, int]], dict[int, float]] = {}
        for s in range(states):
            for a0 in range(actions):
                for a1 in range(actions):
                    k = int(gen.integers(1, branching + 1))
                    succ = gen.choice(states, size=k, replace=False)
                    w = gen.dirichlet(np.ones(k))
                    if rare and k > 1 and gen.random() < 0.5:
                        w = np.full(k, (1.0 - rare) / (k - 1))
                        w[0] = rare
                    self.table[(s, (a0, a1))] = {int(x): float(p) for x, p in zip(succ, w)}
        self.goals = {agent: set(gen.choice(states, size=max(1, states // 3), replace=False).tolist())
                      for agent in self.possible_agents}
        self.np_random = np.random.default_rng(seed + 1)
        self.state = 0
        self.agents = list(self.possible_agents)

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return gymnasium.spaces.Discrete(self.n_actions)

    def transition_distribution(self, s: int, a: tuple[int, int]) -> dict[int, float]:
        return dict(self.table[(s, tuple(int(x) for x in a))])

    def reset(self, seed: int | None = None, options: Any = None) -> tuple[dict[str, Any], dict[str, Any]]:
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        self.state = 0
        self.agents = list(self.possible_agents)
        return {a: self.state for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, int]) -> Any:
        dist = self.table[(self.state, (int(actions["a0"]), int(actions["a1"])))]
        keys = list(dist)
        self.state = int(keys[int(self.np_random.choice(len(keys), p=[dist[k] for k in keys]))])
        return {a: self.state for a in self.agents}, {}, {}, {}, {}

    def snapshot(self) -> int:
        return self.state

    def restore(self, state: int) -> None:
        self.state = int(state)
        self.agents = list(self.possible_agents)

    def specs(self) -> dict[str, Any]:
        """achieve(goal_i) for each agent."""
        out = {}
        for agent, goal in self.goals.items():
            g = frozenset(goal)
            out[agent] = achieve(Atom(f"goal_{agent}", lambda s, g=g: 1.0 if s in g else -1.0))
        return out


class RandomPolicy:
    """A joint policy with memory (the last joint action and a counter), mixed at random."""

    agents = ["a0", "a1"]
    memory_ignores_time = False

    def __init__(self, seed: int, actions: int = 2, mixed: bool = True) -> None:
        self.seed, self.actions, self.mixed = seed, actions, mixed

    def initial_memory(self) -> Hashable:
        return (-1, 0)

    def action_distribution(self, memory: Hashable, state: Any, t: int) -> dict[tuple[int, int], float]:
        gen = np.random.default_rng([self.seed, int(state), t, memory[0] + 1, memory[1]])  # type: ignore[index]
        joints = [(a, b) for a in range(self.actions) for b in range(self.actions)]
        if not self.mixed:
            return {joints[int(gen.integers(len(joints)))]: 1.0}
        w = gen.dirichlet(np.ones(len(joints)))
        return {j: float(p) for j, p in zip(joints, w)}

    def next_memory(self, memory: Hashable, state: Any, joint_action: Any, next_state: Any, t: int) -> Hashable:
        a = tuple(int(x) for x in (joint_action.values() if isinstance(joint_action, dict) else joint_action))
        return (a[0] * self.actions + a[1], min(memory[1] + 1, 2))  # type: ignore[index]

    def sample(self, memory: Hashable, state: Any, t: int, rng: np.random.Generator) -> dict[str, int]:
        dist = self.action_distribution(memory, state, t)
        keys = list(dist)
        a = keys[int(rng.choice(len(keys), p=[dist[k] for k in keys]))]
        return dict(zip(self.agents, a))

    def to_json(self) -> dict[str, Any]:
        return {"type": "random-test-policy", "seed": self.seed}


class PairStateGame(ModelSampling):
    """What the two-agent games below share: a state of two ints, a model ``transition_distribution``
    (in the subclass), and the protocol's sampling, reset, step, snapshot and restore read from it."""

    possible_agents = ["a0", "a1"]
    initial_state: tuple[int, int] = (0, 0)
    np_random: np.random.Generator
    state: tuple[int, int]

    def reset(self, seed: int | None = None, options: Any = None) -> tuple[dict[str, Any], dict[str, Any]]:
        if seed is not None:
            self.np_random = np.random.default_rng(seed)
        self.state = self.initial_state
        self.agents = list(self.possible_agents)
        return {a: self.state for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, int]) -> Any:
        dist = self.transition_distribution(self.state, (int(actions["a0"]), int(actions["a1"])))
        keys = list(dist)
        self.state = keys[int(self.np_random.choice(len(keys), p=[dist[k] for k in keys]))]
        return {a: self.state for a in self.agents}, {}, {}, {}, {}

    def snapshot(self) -> tuple[int, int]:
        return self.state

    def restore(self, state: tuple[int, int]) -> None:
        self.state = (int(state[0]), int(state[1]))
        self.agents = list(self.possible_agents)



class RareShortcutRace(PairStateGame):
    """Two agents race along their own lane of ``length`` cells; each wants to arrive while the
    other has not (``first_i``). Actions: 0 wait, 1 move (one cell with probability ``move``, else
    stay), 2 shortcut (straight to the end with probability ``rare``, else stay). The shortcut is a
    rare transition: with a few dozen samples per pair most pairs never show it succeed, so a model
    estimated from them undervalues it, while in the real game an agent left waiting gains about
    ``rare`` per step by trying it until the other arrives."""

    possible_agents = ["a0", "a1"]

    def __init__(
        self, *, length: int = 4, horizon: int = 10, rare: float = 0.03, move: float = 0.9, seed: int = 0
    ) -> None:
        self.length, self.horizon, self.rare, self.move = length, horizon, rare, move
        self.initial_state = (0, 0)
        self.np_random = np.random.default_rng(seed)
        self.state = self.initial_state
        self.agents = list(self.possible_agents)

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return gymnasium.spaces.Discrete(3)

    def _moves(self, x: int, a: int) -> dict[int, float]:
        if x >= self.length or a == 0:
            return {x: 1.0}
        if a == 1:
            return {x + 1: self.move, x: 1.0 - self.move}
        return {self.length: self.rare, x: 1.0 - self.rare}

    def transition_distribution(self, s: tuple[int, int], a: tuple[int, int]) -> dict[tuple[int, int], float]:
        out: dict[tuple[int, int], float] = {}
        for x0, p0 in self._moves(int(s[0]), int(a[0])).items():
            for x1, p1 in self._moves(int(s[1]), int(a[1])).items():
                out[(x0, x1)] = out.get((x0, x1), 0.0) + p0 * p1
        return out

    def specs(self) -> dict[str, Any]:
        """achieve first_i: agent i at the end while the other is not."""
        end = self.length
        return {
            agent: achieve(Atom(f"first_{i}", lambda s, i=i: 1.0 if s[i] >= end and s[1 - i] < end else -1.0))
            for i, agent in enumerate(self.possible_agents)
        }


class FactoredTableGame(PairStateGame):
    """Two agents, each moving on its own chain of ``parts`` positions: P_i(x' | x, a_i) drawn at
    random (some rows deterministic, some with a rare outcome), the state the pair of positions.
    Declares ``FactoredTransitions`` with keys (x_i, a_i). With ``coupled=True`` agent 1's move also
    reads agent 0's position, and the declaration is false."""

    possible_agents = ["a0", "a1"]

    def __init__(self, seed: int, *, parts: int = 3, actions: int = 2, horizon: int = 3, rare: float = 0.0,
                 coupled: bool = False) -> None:
        gen = np.random.default_rng(seed)
        self.horizon, self.n_actions, self.coupled = horizon, actions, coupled
        self.initial_state = (0, 0)
        self.rows: dict[tuple[int, int, int, int], dict[int, float]] = {}
        for i in range(2):
            for x in range(parts):
                for a in range(actions):
                    for other in range(parts if (coupled and i == 1) else 1):
                        k = int(gen.integers(1, 3))
                        succ = gen.choice(parts, size=k, replace=False)
                        w = np.array([1.0 - rare, rare]) if (rare and k == 2) else gen.dirichlet(np.ones(k))
                        self.rows[(i, x, a, other)] = {int(s): float(p) for s, p in zip(succ, w)}
        self.goals = {agent: set(map(tuple, gen.integers(0, parts, size=(2, 2)).tolist()))
                      for agent in self.possible_agents}
        self.np_random = np.random.default_rng(seed + 1)
        self.state = self.initial_state
        self.agents = list(self.possible_agents)

    def action_space(self, agent: str) -> gymnasium.spaces.Discrete:
        return gymnasium.spaces.Discrete(self.n_actions)

    def _row(self, i: int, s: tuple[int, int], a: int) -> dict[int, float]:
        return self.rows[(i, int(s[i]), int(a), int(s[0]) if (self.coupled and i == 1) else 0)]

    def transition_distribution(self, s: tuple[int, int], a: tuple[int, int]) -> dict[tuple[int, int], float]:
        return {(x0, x1): p0 * p1
                for x0, p0 in self._row(0, s, a[0]).items() for x1, p1 in self._row(1, s, a[1]).items()}

    def state_parts(self, s: tuple[int, int]) -> tuple[int, int]:
        return (int(s[0]), int(s[1]))

    def factor_keys(self, s: tuple[int, int], a: tuple[int, int]) -> tuple[tuple[int, int], tuple[int, int]]:
        return ((int(s[0]), int(a[0])), (int(s[1]), int(a[1])))

    def specs(self) -> dict[str, Any]:
        """achieve(goal_i) for each agent."""
        out = {}
        for agent, goal in self.goals.items():
            g = frozenset(goal)
            out[agent] = achieve(Atom(f"goal_{agent}", lambda s, g=g: 1.0 if tuple(s) in g else -1.0))
        return out


def true_model(game: TableGame) -> tuple[EmpiricalGame, ConfidenceSets]:
    """M̃ with the true successors of every pair and confidence sets that are points (l = u = P):
    the robust DP must then be the exact DP. Only the sets carry P (the model counts each successor
    once); ``markov.estimate.exact_model`` is the true model itself."""
    joint = [(a, b) for a in range(game.n_actions) for b in range(game.n_actions)]
    states, index, queue = [0], {0: 0}, deque([0])
    rows: dict[int, list[dict[int, float]]] = {}
    while queue:
        s = queue.popleft()
        rows[s] = []
        for a in joint:
            dist = game.transition_distribution(states[s], a)
            out = {}
            for x, p in dist.items():
                if x not in index:
                    index[x] = len(states)
                    states.append(x)
                    queue.append(index[x])
                out[index[x]] = p
            rows[s].append(out)
    nxt = [[np.array(sorted(r), dtype=np.int64) for r in rows[s]] for s in range(len(states))]
    cnt = [[np.array([1] * len(r), dtype=np.int64) for r in rows[s]] for s in range(len(states))]
    model = EmpiricalGame(
        list(game.possible_agents), (game.n_actions,) * 2, joint, states, game.horizon, 1, nxt, cnt, 0, index)
    ptr, cells, probs = [0], [], []
    for s in range(len(states)):
        for r in rows[s]:
            keys = sorted(r)
            cells += keys
            probs += [r[k] for k in keys]
            ptr.append(len(cells))
    n_pairs = len(ptr) - 1
    sets = ConfidenceSets(
        np.array(ptr), np.array(cells, dtype=np.int64), np.array(probs), np.array(probs),
        np.zeros(n_pairs), np.zeros(n_pairs), np.ones(n_pairs, dtype=np.int64), 0.0, None,
    )
    return model, sets


class HashedPlan:
    """A deterministic candidate with memory (steps read, capped at 3; the parity of the last state)."""

    agents = ["a0", "a1"]

    def __init__(self, seed: int, actions: int = 2) -> None:
        self.seed = seed
        self.joint_actions = [(a, b) for a in range(actions) for b in range(actions)]

    def initial_memory(self) -> Hashable:
        return INITIAL_MEMORY

    def read_first(self, memory: Hashable, state: Any) -> Hashable:
        return (1, int(state) % 2) if memory == INITIAL_MEMORY else memory

    def action_index(self, memory: Hashable, state: Any) -> int:
        gen = np.random.default_rng([self.seed, int(state), *memory])  # type: ignore[misc]
        return int(gen.integers(len(self.joint_actions)))

    def action(self, memory: Hashable, state: Any) -> tuple[int, ...]:
        return self.joint_actions[self.action_index(memory, state)]

    def advance(self, memory: Hashable, state: Any, next_state: Any) -> Hashable:
        return (min(memory[0] + 1, 3), int(next_state) % 2)  # type: ignore[index]

    def to_json(self) -> dict[str, Any]:
        return {"type": "hashed-test-plan", "seed": self.seed}


def verified_on_an_estimate(
    seed: int, actions: int, base: int
) -> tuple[PunishmentGames, CandidateVerdict, ConfidenceSets]:
    """A random table game estimated with ``base`` draws per pair (a tenth fixing the cells, the rest
    held out), its punishment games, a ``HashedPlan`` candidate's verdict and the confidence sets."""
    game = TableGame(seed, states=6, actions=actions, branching=3, horizon=4, rare=0.1)
    sampler = Sampler(game, rng=np.random.default_rng(seed))
    model = bfs_estimate(sampler, samples_per_pair=base, horizon=game.horizon, split=heldout_split(base),
                         levels=(base,))
    specs = game.specs()
    punishment = PunishmentGames.solve(model, [reward_machine(specs[a]) for a in game.possible_agents], ZeroSumSolver())
    verdict = verify_candidate(
        Candidate("test", 0, HashedPlan(seed, actions), 0.0, {}), punishment, epsilon=0.05, delta=0.01
    )
    return punishment, verdict, confidence_sets(model, 0.05)


class PairHashedPlan(HashedPlan):
    """``HashedPlan`` on the pair states of ``FactoredTableGame`` (state (x0, x1) read as 10·x0 + x1)."""

    def read_first(self, memory: Hashable, state: Any) -> Hashable:
        return super().read_first(memory, 10 * int(state[0]) + int(state[1]))

    def action_index(self, memory: Hashable, state: Any) -> int:
        return super().action_index(memory, 10 * int(state[0]) + int(state[1]))

    def action(self, memory: Hashable, state: Any) -> tuple[int, ...]:
        return self.joint_actions[self.action_index(memory, state)]

    def advance(self, memory: Hashable, state: Any, next_state: Any) -> Hashable:
        return super().advance(memory, state, 10 * int(next_state[0]) + int(next_state[1]))


def verified_on_a_factored_estimate(seed: int, base: int) -> tuple[PunishmentGames, CandidateVerdict, ConfidenceSets]:
    """``verified_on_an_estimate`` on a ``FactoredTableGame`` (four parts per agent, a rare outcome),
    with the factored sets of its draws: few draws per pair leave products of factor cells that no
    pair showed, so the sets have composed cells."""
    from marl_spec.certificate.factored import factored_confidence_sets

    game = FactoredTableGame(seed, parts=4, horizon=4, rare=0.03)
    sampler = Sampler(game, rng=np.random.default_rng(seed))
    log = sampler.log_draws()
    with sampler.phase("estimation"):
        model = bfs_estimate(sampler, samples_per_pair=base, horizon=game.horizon, split=heldout_split(base),
                             levels=(base,))
    specs = game.specs()
    punishment = PunishmentGames.solve(model, [reward_machine(specs[a]) for a in game.possible_agents], ZeroSumSolver())
    verdict = verify_candidate(
        Candidate("test", 0, PairHashedPlan(seed, 2), 0.0, {}), punishment, epsilon=0.05, delta=0.01
    )
    return punishment, verdict, factored_confidence_sets(model, log, game, 0.05, seed=seed)
