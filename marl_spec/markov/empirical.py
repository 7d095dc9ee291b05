"""The estimated Markov game M̃ = (S̃, A, s₀, P̃, H) that BFS-ESTIMATE returns (Alg. 5).

States are integer-indexed (``index[snapshot] -> int``, ``states[int] -> snapshot``);
joint actions are integer-indexed in lexicographic order of the agents' actions. Counts
are kept, not just frequencies; ``matrix`` is P̃ as a sparse matrix of shape
(|S̃|·|A|, |S̃|) with row ``s·|A| + a``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from ..arrays import ranges
from ..types import AgentID, EnvState, JointActionTuple

__all__ = ["EmpiricalGame"]


@dataclass
class EmpiricalGame:
    """M̃ estimated from samples.

    Attributes:
        agents: agent order of joint-action tuples.
        action_sizes: |A_i| per agent.
        joint_actions: every joint action tuple; index = position.
        states: S̃ as snapshots; ``states[0]`` is s₀.
        horizon: H.
        samples_per_pair: K.
        next_states / counts: per (s, a) index pair, the observed successors and their counts.
        num_samples: total simulator steps spent.
        heldout_next / heldout_counts: per pair, the successors and counts of the *held-out* draws
            (the last batch drawn for the pair, after its earlier draws fixed the cells of the
            confidence sets; ``marl_spec.certificate``), or None when the estimate kept no split.
            ``counts`` always include them: P̃ uses every draw.
        levels: the per-pair sample totals the estimation may use, fixed before any draw
            (a pair's total is always one of them when ``heldout_next`` is set).
        exact: whether this is the true model M itself (``markov.estimate.exact_model``): ``counts``
            then hold P(s, a, ·) as floats, no draw was taken (``samples_per_pair`` = ``num_samples`` = 0)
            and there is no estimation error.
    """

    agents: list[AgentID]
    action_sizes: tuple[int, ...]
    joint_actions: list[JointActionTuple]
    states: list[EnvState]
    horizon: int
    samples_per_pair: int
    next_states: list[list[npt.NDArray[np.int64]]]
    counts: list[list[npt.NDArray[np.int64] | npt.NDArray[np.float64]]]
    num_samples: int
    index: dict[EnvState, int] = field(default_factory=dict)
    heldout_next: list[list[npt.NDArray[np.int64]]] | None = None
    heldout_counts: list[list[npt.NDArray[np.int64]]] | None = None
    levels: tuple[int, ...] = ()
    exact: bool = False
    _matrix: sp.csr_matrix | None = None
    _flat: tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64]] | None = None

    def __post_init__(self) -> None:
        if not self.index:
            self.index = {s: i for i, s in enumerate(self.states)}

    @property
    def num_states(self) -> int:
        """|S̃|, the number of states discovered."""
        return len(self.states)

    @property
    def num_joint_actions(self) -> int:
        """|A|, the number of joint actions."""
        return len(self.joint_actions)

    @property
    def initial_state(self) -> EnvState:
        """s₀ (the snapshot ``states[0]``)."""
        return self.states[0]

    def joint_action_index(self, joint_action: Sequence[int]) -> int:
        """Index of a joint-action tuple (mixed radix over ``action_sizes``)."""
        idx = 0
        for a, n in zip(joint_action, self.action_sizes):
            idx = idx * n + int(a)
        return idx

    def probabilities(self, state: EnvState, joint_action: Sequence[int]) -> dict[EnvState, float]:
        """P̃(s, a, ·) as {next snapshot: probability}."""
        s = self.index[state]
        a = self.joint_action_index(joint_action)
        nxt, cnt = self.next_states[s][a], self.counts[s][a]
        total = cnt.sum()
        return {self.states[int(t)]: float(c) / total for t, c in zip(nxt, cnt)}

    def successors(
        self, rows: npt.NDArray[np.int64]
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        """Every observed successor of the pairs ``rows`` (row s·|A| + a), row after row and each
        row's successors in increasing state order: (position in ``rows``, successor, P̃(s, a, s'))."""
        src, at = self._entries(rows)
        _, successor, probability = self._flat_rows()
        return src, successor[at], probability[at]

    def successor_states(self, rows: npt.NDArray[np.int64]) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """``successors`` without the probabilities: (position in ``rows``, successor)."""
        src, at = self._entries(rows)
        return src, self._flat_rows()[1][at]

    def _entries(self, rows: npt.NDArray[np.int64]) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """The successors of ``rows`` as (position in ``rows``, entry of the flat rows)."""
        ptr = self._flat_rows()[0]
        lo = ptr[rows]
        sizes = ptr[rows + 1] - lo
        return np.repeat(np.arange(len(rows), dtype=np.int64), sizes), ranges(lo, sizes)

    def _flat_rows(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64]]:
        """Every pair's successors and P̃, row after row: (row offsets, successors, probabilities)."""
        if self._flat is None:
            na = self.num_joint_actions
            nxt = [self.next_states[s][a] for s in range(self.num_states) for a in range(na)]
            cnt = [self.counts[s][a] for s in range(self.num_states) for a in range(na)]
            ptr = np.zeros(len(nxt) + 1, dtype=np.int64)
            ptr[1:] = np.cumsum([len(x) for x in nxt])
            self._flat = (ptr, np.concatenate(nxt).astype(np.int64), np.concatenate([c / c.sum() for c in cnt]))
        return self._flat

    @property
    def matrix(self) -> sp.csr_matrix:
        """P̃ as a CSR matrix, rows s·|A| + a, columns next-state indices."""
        if self._matrix is None:
            rows, cols, vals = [], [], []
            na = self.num_joint_actions
            for s in range(self.num_states):
                for a in range(na):
                    cnt = self.counts[s][a]
                    rows.append(np.full(len(cnt), s * na + a))
                    cols.append(self.next_states[s][a])
                    vals.append(cnt / cnt.sum())
            self._matrix = sp.csr_matrix(
                (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                shape=(self.num_states * na, self.num_states),
            )
        return self._matrix
