"""Reward machines of SPECTRL specifications (§6.5.5, Thm. 6.7).

φ → NFA over labels L(s) = {p ∈ 𝒫₀ | ⟦p⟧(s)} → DFA by subset construction (complete;
the empty subset is the dead state) → minimized (Moore partition refinement) → reward
machine with δ_r(s, q) = +1 when reading s moves q from outside F into F, −1 when it
moves q out of F, 0 otherwise.

Convention used everywhere in marl_spec: the machine reads the states s₀ … s_t one at a
time, q₀ = initial and q_{k+1} = δ_u(s_k, q_k); the reward earned while reading s_k is
δ_r(s_k, q_k). Then ``total(s₀ … s_t)`` = Σ_{k=0}^{t} δ_r(s_k, q_k) = 1(s₀ … s_t ⊨ φ)
(Thm. 6.7 with its index shift explicit: q_{t+1} is the state after reading s_t).

NFA per operator (each transition reads one state and is guarded by a predicate on it):
    achieve b:     w --¬b--> w,  w --b--> a,  a --⊤--> a;  initial {w}, accepting {a}
    φ ensuring b:  every transition of N_φ additionally guarded by b
    φ₁ ; φ₂:       N₁ ⊔ N₂ plus (q, g, init₂) for every (q, g, f) with f accepting in N₁;
                   accepting = accepting of N₂ (φ₂ starts reading at s_{i+1})
    φ₁ or φ₂:      N₁ ⊔ N₂ with both initial sets (no merged initial state, so a branch
                   whose safety fails is really dropped)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..arrays import unique_rows
from ..errors import SpecError
from ..types import EnvState
from .ast import Achieve, Choice, Ensuring, Sequencing, Spec
from .limits import MAX_ATOMS
from .predicates import Atom, Predicate

__all__ = ["JointLabeller", "RewardMachine", "reward_machine", "MAX_ATOMS"]



@dataclass
class _NFA:
    initial: set[int]
    accepting: set[int]
    transitions: list[tuple[int, npt.NDArray[np.bool_], int]]  # (src, guard over labels, dst)
    num_states: int


class _NFABuilder:
    def __init__(self, atoms: Sequence[Atom]) -> None:
        self.atoms = tuple(atoms)
        self.num_labels = 1 << len(self.atoms)
        labels = np.arange(self.num_labels)
        self.atom_truth = {a: ((labels >> k) & 1).astype(bool) for k, a in enumerate(self.atoms)}
        self.count = 0
        self.all_true = np.ones(self.num_labels, dtype=bool)

    def guard(self, pred: Predicate) -> npt.NDArray[np.bool_]:
        """The set of labels satisfying ``pred`` as a boolean vector."""
        from ..spectrl.predicates import Conj, Disj, Top

        if isinstance(pred, Atom):
            return self.atom_truth[pred]
        if isinstance(pred, Conj):
            return self.guard(pred.left) & self.guard(pred.right)
        if isinstance(pred, Disj):
            return self.guard(pred.left) | self.guard(pred.right)
        if isinstance(pred, Top):
            return self.all_true
        raise SpecError(f"unsupported predicate {pred!r}")

    def fresh(self) -> int:
        self.count += 1
        return self.count - 1

    def build(self, spec: Spec) -> _NFA:
        if isinstance(spec, Achieve):
            w, a = self.fresh(), self.fresh()
            g = self.guard(spec.reach)
            trans = [(w, ~g, w), (w, g, a), (a, self.all_true, a)]
            return _NFA({w}, {a}, trans, 0)
        if isinstance(spec, Ensuring):
            n = self.build(spec.spec)
            b = self.guard(spec.safe)
            return _NFA(n.initial, n.accepting, [(s, g & b, d) for s, g, d in n.transitions], 0)
        if isinstance(spec, Sequencing):
            n1 = self.build(spec.first)
            n2 = self.build(spec.second)
            trans = n1.transitions + n2.transitions
            for init2 in n2.initial:
                trans += [(s, g, init2) for s, g, d in n1.transitions if d in n1.accepting]
            return _NFA(set(n1.initial), set(n2.accepting), trans, 0)
        if isinstance(spec, Choice):
            n1 = self.build(spec.left)
            n2 = self.build(spec.right)
            return _NFA(n1.initial | n2.initial, n1.accepting | n2.accepting, n1.transitions + n2.transitions, 0)
        raise SpecError(f"not a SPECTRL specification: {spec!r}")


class RewardMachine:
    """ℛ_φ = (Q, δ_u, δ_r, q₀) compiled from a SPECTRL specification (§6.5.5).

    States are ints ``0 … num_states-1``; ``initial`` is q₀; ``accepting`` is F; ``dead``
    is the state from which F is unreachable (``None`` if there is none). Transitions are
    a table over labels: bit k of a label is the truth of ``atoms[k]``.

    Example:
        >>> from marl_spec.spectrl.predicates import Atom
        >>> from marl_spec.spectrl.ast import achieve
        >>> goal = Atom("goal", lambda s: 1.0 if s == 2 else -1.0)
        >>> rm = reward_machine(achieve(goal))
        >>> rm.total([0, 1, 2]), rm.total([0, 1])
        (1, 0)
    """

    def __init__(
        self,
        spec: Spec | None,
        atoms: tuple[Atom, ...],
        table: npt.NDArray[np.int64],
        initial: int,
        accepting: frozenset[int],
        nfa_states: int,
        subset_states: int,
    ) -> None:
        self.spec = spec
        self.atoms = atoms
        self.table = table
        self.initial = initial
        self.accepting = accepting
        self.num_states = int(table.shape[0])
        self.nfa_states = nfa_states
        self.subset_states = subset_states
        acc = np.zeros(self.num_states, dtype=bool)
        acc[list(accepting)] = True
        self._accepting_mask = acc
        # reward_table[q, label] = δ_r for reading a state with that label in q
        self.reward_table = acc[table].astype(np.int64) - acc[:, None].astype(np.int64)
        dead = [
            q for q in range(self.num_states) if not acc[q] and bool(np.all(table[q] == q))
        ]
        self.dead: int | None = dead[0] if dead else None

    @property
    def states(self) -> range:
        """The machine states Q as ``range(num_states)``."""
        return range(self.num_states)

    @property
    def size(self) -> int:
        """Number of states of the minimized, complete DFA (the dead state included)."""
        return self.num_states

    def label(self, state: EnvState) -> int:
        """L(s) as a bitmask over ``atoms``."""
        bits = 0
        for k, atom in enumerate(self.atoms):
            if atom.holds(state):
                bits |= 1 << k
        return bits

    def labels_of(self, states: Sequence[EnvState]) -> np.ndarray:
        """L(s) for every state of ``states`` (e.g. the states of M̃), as an int64 array."""
        return np.array([self.label(s) for s in states], dtype=np.int64)

    def transition(self, q: int, state: EnvState) -> int:
        """δ_u(s, q): the machine state after reading s in q."""
        return int(self.table[q, self.label(state)])

    def reward(self, q: int, state: EnvState) -> int:
        """δ_r(s, q) ∈ {−1, 0, +1}."""
        return int(self.reward_table[q, self.label(state)])

    def step(self, q: int, state: EnvState) -> tuple[int, int]:
        """(δ_u(s, q), δ_r(s, q)) with one labelling."""
        lab = self.label(state)
        return int(self.table[q, lab]), int(self.reward_table[q, lab])

    def is_accepting(self, q: int) -> bool:
        """Whether ``q`` is in F (the spec holds on what has been read)."""
        return bool(self._accepting_mask[q])

    def run(self, states: Sequence[EnvState]) -> int:
        """The machine state after reading s₀ … s_t from q₀."""
        q = self.initial
        for s in states:
            q = self.transition(q, s)
        return q

    def total(self, states: Sequence[EnvState]) -> int:
        """Σ_{k=0}^{t} δ_r(s_k, q_k) over s₀ … s_t; equals 1(s₀ … s_t ⊨ φ) (Thm. 6.7)."""
        q, total = self.initial, 0
        for s in states:
            q, r = self.step(q, s)
            total += r
        return total

    def __repr__(self) -> str:
        return (
            f"RewardMachine({self.num_states} states, {len(self.accepting)} accepting, "
            f"{len(self.atoms)} atoms, spec={self.spec})"
        )


def _determinize(nfa: _NFA, nfa_size: int, num_labels: int) -> tuple[npt.NDArray[np.int64], int, set[int]]:
    """Subset construction; the empty subset is kept as the (dead) completion state."""
    by_src: dict[int, list[tuple[npt.NDArray[np.bool_], int]]] = {}
    for s, g, d in nfa.transitions:
        by_src.setdefault(s, []).append((g, d))
    start = frozenset(nfa.initial)
    index = {start: 0}
    order = [start]
    rows: list[list[int]] = []
    k = 0
    while k < len(order):
        subset = order[k]
        succ = np.zeros((num_labels, nfa_size), dtype=bool)
        for s in subset:
            for g, d in by_src.get(s, []):
                succ[:, d] |= g
        uniq, inverse = unique_rows(succ)
        targets = []
        for row in uniq:
            nxt = frozenset(np.flatnonzero(row).tolist())
            if nxt not in index:
                index[nxt] = len(order)
                order.append(nxt)
            targets.append(index[nxt])
        rows.append([targets[i] for i in np.asarray(inverse).reshape(-1)])
        k += 1
    table = np.array(rows, dtype=np.int64)
    accepting = {i for i, subset in enumerate(order) if subset & nfa.accepting}
    return table, 0, accepting


def _minimize(table: npt.NDArray[np.int64], initial: int, accepting: set[int]) -> tuple[npt.NDArray[np.int64], int, set[int]]:
    """Moore partition refinement, then renumber blocks with q₀ first (BFS order)."""
    n = table.shape[0]
    block = np.array([1 if q in accepting else 0 for q in range(n)], dtype=np.int64)
    while True:
        signature = np.concatenate([block[:, None], block[table]], axis=1)
        _, new_block = unique_rows(signature)
        new_block = np.asarray(new_block).reshape(-1)
        if len(set(new_block.tolist())) == len(set(block.tolist())):
            block = new_block
            break
        block = new_block
    # renumber reachable blocks in BFS order from the initial block
    order = [int(block[initial])]
    seen = {order[0]: 0}
    rep = {}
    for q in range(n):
        rep.setdefault(int(block[q]), q)
    k = 0
    rows = []
    while k < len(order):
        b = order[k]
        row = []
        for target in block[table[rep[b]]]:
            t = int(target)
            if t not in seen:
                seen[t] = len(order)
                order.append(t)
            row.append(seen[t])
        rows.append(row)
        k += 1
    new_accepting = {seen[int(block[q])] for q in accepting if int(block[q]) in seen}
    return np.array(rows, dtype=np.int64), 0, new_accepting


def reward_machine(spec: Spec) -> RewardMachine:
    """Compile ℛ_φ (§6.5.5): NFA → subset construction → minimization → rewards ±1.

    Args:
        spec: a SPECTRL specification with at most ``MAX_ATOMS`` distinct atoms.

    Returns:
        The reward machine; ``total(s₀ … s_t) == 1(s₀ … s_t ⊨ φ)``.

    Raises:
        SpecError: too many atoms for an explicit label alphabet.
    """
    if not isinstance(spec, Spec):
        raise SpecError(f"reward_machine expects a Spec, got {type(spec).__name__}")
    atoms = spec.atoms()
    if len(atoms) > MAX_ATOMS:
        raise SpecError(
            f"the specification has {len(atoms)} distinct atomic predicates; reward machines support "
            f"at most {MAX_ATOMS} (the label alphabet has 2^atoms letters)"
        )
    builder = _NFABuilder(atoms)
    nfa = builder.build(spec)
    table, initial, accepting = _determinize(nfa, builder.count, builder.num_labels)
    subset_states = table.shape[0]
    table, initial, accepting = _minimize(table, initial, accepting)
    return RewardMachine(spec, atoms, table, initial, frozenset(accepting), builder.count, subset_states)


class JointLabeller:
    """(L₁(s), …, L_n(s)) of several reward machines, computed once per state (a cache that grows
    with the states read), and every machine's step δ_u^i(s, q_i) from it.

    Args:
        machines: ℛ₁ … ℛ_n, in agent order.
    """

    def __init__(self, machines: Sequence[RewardMachine]) -> None:
        self.machines = tuple(machines)
        self._cache: dict[EnvState, tuple[int, ...]] = {}

    def labels(self, state: EnvState) -> tuple[int, ...]:
        """(L₁(s), …, L_n(s)) as bitmasks."""
        labels = self._cache.get(state)
        if labels is None:
            labels = self._cache[state] = tuple(rm.label(state) for rm in self.machines)
        return labels

    def advance(self, qs: Sequence[int], state: EnvState) -> tuple[int, ...]:
        """(δ_u¹(s, q₁), …, δ_uⁿ(s, q_n)): every machine after reading ``state``."""
        return tuple(int(rm.table[q, lab]) for rm, q, lab in zip(self.machines, qs, self.labels(state)))

