"""The nodes (s, m) of a joint policy on a game's true model, integer-indexed, with the answers the
exact DP (``evaluation.exact``) needs from the policy and the model, each computed once:

- the model's distribution P(· | s, a) per (s, a): a block of successor state ids and probabilities;
- the policy's action distribution π(· | m, s, t) per (node, t): an id per distinct distribution;
- the successor nodes (s', next_memory(m, s, a, s', t)) of (node, a): one ``next_memories`` call
  (or |supp P(· | s, a)| ``next_memory`` calls) each, not kept (the agents' best responses
  hardly share any, as one agent's deviations lead to nodes the others never reach).

Everything is held in flat numpy arrays (``Buffer``, ``Table``), never per node in Python objects.
"""

from __future__ import annotations

import itertools
from collections.abc import Hashable
from typing import Any

import numpy as np

from ..arrays import ranges
from ..markov.protocols import ModelledGame, RestorableGame, declared_initial_state
from ..markov.sampler import joint_actions_of
from ..policy import BatchedNextMemories, JointPolicy, LumpedNextMemories, memory_is_timeless
from ..types import EnvState
from ..validation import check_distribution

__all__ = ["Buffer", "PolicyGraph", "Table", "initial_state", "ranges"]

_STRIDE = 1 << 32
"""Node key = memory id · 2³² + state id."""



def initial_state(game: RestorableGame) -> EnvState:
    """s₀: the game's ``initial_state`` or, failing that, the snapshot after a reset."""
    s0 = declared_initial_state(game)
    if s0 is not None:
        return s0
    game.reset()
    return game.snapshot()


class Buffer:
    """A growable 1-d array (amortized O(1) per appended entry)."""

    def __init__(self, dtype: Any) -> None:
        self._data = np.empty(256, dtype=dtype)
        self.size = 0

    def extend(self, values: Any) -> None:
        values = np.asarray(values, dtype=self._data.dtype)
        end = self.size + len(values)
        if end > len(self._data):
            grown = np.empty(max(end, 2 * len(self._data)), dtype=self._data.dtype)
            grown[: self.size] = self._data[: self.size]
            self._data = grown
        self._data[self.size : end] = values
        self.size = end

    @property
    def array(self) -> np.ndarray:
        return self._data[: self.size]


class Table:
    """A 2-d integer table whose row count grows on demand; −1 marks an empty cell."""

    def __init__(self, columns: int, dtype: Any = np.int32) -> None:
        self.array = np.full((256, columns), -1, dtype=dtype)

    def ensure(self, rows: int) -> np.ndarray:
        if rows > len(self.array):
            grown = np.full((max(rows, 2 * len(self.array)), self.array.shape[1]), -1, dtype=self.array.dtype)
            grown[: len(self.array)] = self.array
            self.array = grown
        return self.array


class _NodeIndex:
    """Node ids by integer key (memory id · 2³² + state id): vectorized lookup and creation."""

    def __init__(self) -> None:
        self._keys = np.empty(0, dtype=np.int64)  # sorted
        self._ids = np.empty(0, dtype=np.int64)
        self.state = Buffer(np.int64)  # per node id: its state id
        self.memory = Buffer(np.int64)  # and memory id

    @property
    def size(self) -> int:
        return self.state.size

    def find(self, keys: np.ndarray) -> np.ndarray:
        """The node id of each key (−1 where unknown)."""
        if not len(self._keys):
            return np.full(len(keys), -1, dtype=np.int64)
        pos = np.minimum(np.searchsorted(self._keys, keys), len(self._keys) - 1)
        return np.where(self._keys[pos] == keys, self._ids[pos], -1)

    def ids(self, keys: np.ndarray) -> np.ndarray:
        """The node id of each key, new nodes numbered in the order of their keys."""
        out = self.find(keys)
        new = out < 0
        if new.any():
            fresh, inverse = np.unique(keys[new], return_inverse=True)
            ids = np.arange(self.size, self.size + len(fresh), dtype=np.int64)
            self.state.extend(fresh % _STRIDE)
            self.memory.extend(fresh // _STRIDE)
            keys_all, ids_all = np.concatenate([self._keys, fresh]), np.concatenate([self._ids, ids])
            order = np.argsort(keys_all, kind="stable")
            self._keys, self._ids = keys_all[order], ids_all[order]
            out[new] = ids[inverse]
        return out


class PolicyGraph:
    """Integer-indexed nodes (s, m) of a policy on the true model, with memoized answers.

    Shared by the agents of one evaluation: the node ids, the policy's action distributions per
    (node, t) (``signatures``: one id per distinct distribution) and the model's distributions
    per (s, joint action). Successors (``successors``) are not kept: the agents hardly share
    any, as one agent's deviations lead to nodes the others never reach.
    """

    def __init__(self, game: ModelledGame, policy: JointPolicy, horizon: int, *, lumped: bool = False) -> None:
        """``lumped``: use the policy's ``lumped_next_memories`` where it has one
        (``LumpedNextMemories``: memories no one-deviator value tells apart made one node: right
        for values, not for looking up the nodes of memories met in play)."""
        self.game = game
        self.policy = policy
        self.horizon = horizon
        _, sizes = joint_actions_of(game)
        self.sizes = tuple(int(n) for n in sizes)
        self.joints: list[tuple[int, ...]] = list(itertools.product(*(range(n) for n in self.sizes)))
        self.joint_ids = {a: j for j, a in enumerate(self.joints)}
        self.n_joints = len(self.joints)
        self.timeless = memory_is_timeless(policy)
        self._batch = (  # optional batch form of next_memory
            policy.lumped_next_memories if lumped and isinstance(policy, LumpedNextMemories)
            else policy.next_memories if isinstance(policy, BatchedNextMemories) else None
        )
        self.states: list[EnvState] = []
        self._state_ids: dict[EnvState, int] = {}
        self.memories: list[Hashable] = []
        self._memory_ids: dict[Hashable, int] = {}
        self.nodes = _NodeIndex()
        # the model: per (s, a) a block of successor state ids and probabilities
        self._models = Table(self.n_joints, np.int64)  # (state id, joint id) → block start
        self._model_succ: dict[int, list[EnvState]] = {}
        self.model_sids = Buffer(np.int64)
        self.model_probs = Buffer(np.float64)
        self.model_len = Buffer(np.int64)  # at a block's start: its length
        # action distributions: an id per (node, t), the distinct distributions
        self._sig = Table(horizon)
        self._sig_ids: dict[Any, int] = {}
        self.dists: list[tuple[list[int], list[float]]] = []  # (joint ids, probabilities)
        root_key = self._memory_id(policy.initial_memory()) * _STRIDE + self._state_id(initial_state(game))
        self.root = int(self.nodes.ids(np.array([root_key], dtype=np.int64))[0])

    @property
    def num_nodes(self) -> int:
        return self.nodes.size

    def node_id(self, state: EnvState, memory: Hashable) -> int | None:
        """The id of node (state, memory), None if it was never reached."""
        sid, mid = self._state_ids.get(state), self._memory_ids.get(memory)
        if sid is None or mid is None:
            return None
        nid = int(self.nodes.find(np.array([mid * _STRIDE + sid], dtype=np.int64))[0])
        return None if nid < 0 else nid

    def node_states(self) -> np.ndarray:
        return self.nodes.state.array

    def _state_id(self, s: EnvState) -> int:
        sid = self._state_ids.get(s)
        if sid is None:
            sid = self._state_ids[s] = len(self.states)
            self.states.append(s)
        return sid

    def _memory_id(self, m: Hashable) -> int:
        mid = self._memory_ids.get(m)
        if mid is None:
            mid = self._memory_ids[m] = len(self.memories)
            self.memories.append(m)
        return mid

    def signatures(self, nids: np.ndarray, t: int) -> np.ndarray:
        """The id of π(· | m, s, t) at each node of ``nids`` (equal distributions share an id)."""
        table = self._sig.ensure(self.num_nodes)
        sig = table[nids, t]
        missing = sig < 0
        if missing.any():
            todo = np.unique(nids[missing])
            distribution, ids, states, memories = self.policy.action_distribution, self._sig_ids, self.states, self.memories
            found = []
            for sid, mid in zip(self.nodes.state.array[todo].tolist(), self.nodes.memory.array[todo].tolist()):
                key = tuple(distribution(memories[mid], states[sid], t).items())
                k = ids.get(key)
                if k is None:
                    k = ids[key] = self._new_distribution(key)
                found.append(k)
            table[todo, t] = found
            sig = table[nids, t]
        return sig

    def _new_distribution(self, items: tuple[tuple[Any, float], ...]) -> int:
        joints, probs = [], []
        for a, p in items:
            if p > 0:
                j = self.joint_ids.get(tuple(a))
                if j is None:
                    raise ValueError(f"the policy's action_distribution gave {a!r}, not a joint action of the game (sizes {self.sizes})")
                joints.append(j)
                probs.append(float(p))
        self.dists.append((joints, probs))
        return len(self.dists) - 1

    def _model_blocks(self, sids: np.ndarray, js: np.ndarray) -> np.ndarray:
        """The model block start of each (s, a), read from ``transition_distribution`` on first use."""
        starts = self._models.ensure(len(self.states))[sids, js]
        missing = starts < 0
        if missing.any():
            for key in np.unique(sids[missing] * self.n_joints + js[missing]).tolist():
                sid, j = divmod(key, self.n_joints)
                joint = self.joints[j]
                model = self.game.transition_distribution(self.states[sid], joint)
                check_distribution(model, f"transition_distribution(s, {joint})")
                succ = list(model)
                start = self.model_sids.size
                self.model_sids.extend([self._state_id(s2) for s2 in succ])
                self.model_probs.extend(np.fromiter(model.values(), dtype=np.float64, count=len(model)))
                self.model_len.extend([len(succ)] + [0] * (len(succ) - 1))
                self._models.ensure(len(self.states))[sid, j] = start
                self._model_succ[start] = succ
            starts = self._models.array[sids, js]
        return starts

    def successors(self, nids: np.ndarray, js: np.ndarray, t: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(count, successor node ids end to end, P(s' | s, a) end to end) after playing joint
        action js[k] at node nids[k] at step t: one ``next_memories`` call each."""
        batch, next_memory, states, memories = self._batch, self.policy.next_memory, self.states, self.memories
        joints, memory_id, known, succ_of = self.joints, self._memory_id, self._memory_ids.get, self._model_succ
        sids = self.nodes.state.array[nids]
        starts = self._model_blocks(sids, js)
        uniform, varied = [], []  # uniform: the one next memory id, or −1 (then in varied)
        for sid, mid, j, start in zip(sids.tolist(), self.nodes.memory.array[nids].tolist(), js.tolist(), starts.tolist()):
            m, s, joint, succ = memories[mid], states[sid], joints[j], succ_of[start]
            nexts = batch(m, s, joint, succ, t) if batch is not None else [next_memory(m, s, joint, s2, t) for s2 in succ]
            first = nexts[0]
            if nexts.count(first) == len(nexts):  # one memory for every s' (typical once punishing)
                k = known(first)
                uniform.append(memory_id(first) if k is None else k)
            else:
                uniform.append(-1)
                ks = [known(m2) for m2 in nexts]
                varied.extend([memory_id(m2) for m2 in nexts] if None in ks else ks)
        lens = self.model_len.array[starts]
        entry_memory = np.repeat(np.asarray(uniform, dtype=np.int64), lens)
        entry_memory[entry_memory < 0] = varied
        entries = ranges(starts, lens)
        return lens, self.nodes.ids(entry_memory * _STRIDE + self.model_sids.array[entries]), self.model_probs.array[entries]
