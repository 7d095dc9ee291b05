"""BFS-ESTIMATE (Alg. 5) and the sample sizes of Lemma 6.9 / Thm. 6.10.

Breadth-first over the states seen so far: from each, every joint action is sampled K
times through the counting sampler (Assumption 6.1: the sampler restores the state), new
states join the queue, and P̃(s, a, s') = N[s'] / K.

Line 2 of Alg. 5 sets

    K = ⌈ 2 |S|² |M|² |Q|² H⁴ / δ² · log(2 |S|² |A| / p) ⌉

so that, with probability ≥ 1 − p, every |P̃ − P| ≤ δ / (2|S||M||Q|H²) (Lemma 6.9) and every
punishment-game value is within δ of the truth (Thm. 6.10). ``certified_delta`` inverts
it: the precision a given K actually certifies.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Hashable, Iterable, Mapping
from typing import Any

import numpy as np

from ..errors import StateBudgetExceeded
from ..validation import check_distribution
from .budget import DEFAULT_MAX_STATES
from .empirical import EmpiricalGame
from .sampler import Sampler

__all__ = ["bfs_estimate", "exact_model", "pac_samples_per_pair", "certified_delta", "heldout_split", "add_draws"]


def pac_samples_per_pair(
    *, delta: float, p: float, num_states: int, memory_states: int, rm_states: int, horizon: int, joint_actions: int
) -> int:
    """K of Alg. 5, line 2, for precision δ and failure probability p.

    Args:
        delta: the precision δ of the punishment-game values.
        p: the failure probability.
        num_states: |S| (states of the game).
        memory_states: |M| (memory states of the candidate policy).
        rm_states: |Q| = max_j |Q_j| (reward-machine states).
        horizon: H.
        joint_actions: |A|.

    Returns:
        K, samples per (state, joint action); astronomically large for any real game
        (about 1.4·10¹⁶ for Intersection φ1).
    """
    s, m, q, h, a = num_states, memory_states, rm_states, horizon, joint_actions
    return int(math.ceil(2 * s**2 * m**2 * q**2 * h**4 / delta**2 * math.log(2 * s**2 * a / p)))


def certified_delta(
    *, samples_per_pair: int, p: float, num_states: int, memory_states: int, rm_states: int, horizon: int, joint_actions: int
) -> float:
    """The δ that K samples per pair certify at failure probability p (line 2 inverted).

    Takes the same sizes as ``pac_samples_per_pair``. Values are probabilities, so a result
    ≥ 1 certifies nothing; with K = 2000 it is typically 10⁴-10⁵.
    """
    s, m, q, h, a = num_states, memory_states, rm_states, horizon, joint_actions
    return math.sqrt(2 * s**2 * m**2 * q**2 * h**4 * math.log(2 * s**2 * a / p) / samples_per_pair)


def bfs_estimate(
    sampler: Sampler, *, samples_per_pair: int, horizon: int, max_states: int = DEFAULT_MAX_STATES,
    split: int = 0, levels: tuple[int, ...] | None = None,
) -> EmpiricalGame:
    """Estimate M̃ by BFS from s₀ with K samples per (state, joint action) (Alg. 5).

    Args:
        sampler: the counting sampler of the game.
        samples_per_pair: K.
        horizon: H (stored with the model).
        max_states: stop with ``StateBudgetExceeded`` when more states than this are discovered.
        split: when > 0, each pair's K draws are taken as ``split`` first draws and K − split
            held-out ones (kept in ``heldout_next``/``heldout_counts``): the first fix the cells of
            the pair's confidence set, the held-out ones estimate their masses
            (``marl_spec.certificate.confidence``). P̃ uses all K either way.
        levels: the per-pair totals later refinement may reach (default: K alone); recorded in
            the model for the certificate's failure-probability split.

    Returns:
        The estimated game; ``num_samples`` = |S̃| · |A| · K steps.

    Raises:
        StateBudgetExceeded: the game has more reachable states than ``max_states``.
    """
    if samples_per_pair < 1:
        raise ValueError(f"samples_per_pair must be ≥ 1, got {samples_per_pair}")
    if not 0 <= split < samples_per_pair:
        raise ValueError(f"split must be in [0, samples_per_pair) = [0, {samples_per_pair}), got {split}")
    heldout_next: list[list[np.ndarray]] = []
    heldout_counts: list[list[np.ndarray]] = []
    start_steps = sampler.steps
    found = _Discovery(sampler, max_states, start_steps)
    states, index = found.states, found.index
    next_states: list[list[np.ndarray]] = []
    counts: list[list[np.ndarray]] = []
    while found.queue:
        s = found.queue.popleft()
        row_next, row_counts = [], []
        row_hnext: list[np.ndarray] = []
        row_hcounts: list[np.ndarray] = []
        for a in sampler.joint_actions:
            observed, held = _draws(sampler, states[s], a, samples_per_pair, split)
            ids, cs = _sorted_row([found.id_of(succ) for succ in observed], observed.values())
            row_next.append(ids)
            row_counts.append(cs)
            if held is not None:
                ids, cs = _sorted_row([index[x] for x in held], held.values())
                row_hnext.append(ids)
                row_hcounts.append(cs)
        next_states.append(row_next)
        counts.append(row_counts)
        if split:
            heldout_next.append(row_hnext)
            heldout_counts.append(row_hcounts)
        sampler.report("estimation", s + 1, len(states))
    return EmpiricalGame(
        agents=list(sampler.agents),
        action_sizes=sampler.action_sizes,
        joint_actions=list(sampler.joint_actions),
        states=states,
        horizon=horizon,
        samples_per_pair=samples_per_pair,
        next_states=next_states,
        counts=counts,
        num_samples=sampler.steps - start_steps,
        index=index,
        heldout_next=heldout_next if split else None,
        heldout_counts=heldout_counts if split else None,
        levels=tuple(levels) if levels else (samples_per_pair,),
    )



class _Discovery:
    """The states BFS-ESTIMATE has found (BFS order from s₀, and their index) and those still to expand."""

    def __init__(self, sampler: Sampler, max_states: int, start_steps: int) -> None:
        self.sampler, self.max_states, self.start_steps = sampler, max_states, start_steps
        self.states = [sampler.initial_state]
        self.index = {sampler.initial_state: 0}
        self.queue = deque([0])

    def id_of(self, state: Hashable) -> int:
        """The index of ``state``, a new one (queued for expansion) if it was not found before.

        Raises:
            StateBudgetExceeded: it would be state number ``max_states`` + 1.
        """
        t = self.index.get(state)
        if t is None:
            if len(self.states) >= self.max_states:
                raise StateBudgetExceeded(
                    f"BFS-ESTIMATE discovered more than max_states={self.max_states} states "
                    f"(after {self.sampler.steps - self.start_steps} samples); raise max_states or use a smaller game"
                )
            t = len(self.states)
            self.index[state] = t
            self.states.append(state)
            self.queue.append(t)
        return t


def _draws(
    sampler: Sampler, state: Hashable, joint_action: Any, samples_per_pair: int, split: int
) -> tuple[dict[Hashable, int], dict[Hashable, int] | None]:
    """K draws of (state, joint action): all outcomes counted, and (``split`` > 0) the held-out
    K − split drawn after the first ``split`` (None without a split)."""
    if not split:
        return sampler.sample_counts(state, joint_action, samples_per_pair), None
    first = sampler.sample_counts(state, joint_action, split)
    held = sampler.sample_counts(state, joint_action, samples_per_pair - split)
    observed = dict(first)
    for succ, c in held.items():
        observed[succ] = observed.get(succ, 0) + c
    return observed, held


def _sorted_row(ids: list[int], counts: Iterable[int]) -> tuple[np.ndarray, np.ndarray]:
    """A pair's successors and their counts as arrays, by successor index."""
    order = np.argsort(ids)
    return np.asarray(ids, dtype=np.int64)[order], np.asarray(list(counts), dtype=np.int64)[order]

def exact_model(sampler: Sampler, *, horizon: int, max_states: int = DEFAULT_MAX_STATES) -> EmpiricalGame:
    """M itself: BFS from s₀ over the game's ``transition_distribution``, no simulator step.

    The states are those reachable from s₀ under any joint actions, in BFS order as in
    ``bfs_estimate``; each pair's ``counts`` are P(s, a, ·), so every value computed on the model
    (punishment games, planner, VERIFYNASH) is exact.

    Args:
        sampler: the counting sampler of a game with ``transition_distribution`` (for s₀, the
            agents and the joint actions; it takes no step).
        horizon: H (stored with the model).
        max_states: stop with ``StateBudgetExceeded`` when more states than this are reachable.

    Returns:
        The model with ``exact=True``, ``samples_per_pair`` = ``num_samples`` = 0 and no held-out draws.

    Raises:
        StateBudgetExceeded: the game has more reachable states than ``max_states``.
        GameModelError: a ``transition_distribution`` that is not a probability distribution.
    """
    game = sampler.game
    states = [sampler.initial_state]
    index = {states[0]: 0}
    next_states: list[list[np.ndarray]] = []
    probs: list[list[np.ndarray]] = []
    queue = deque([0])
    while queue:
        s = queue.popleft()
        row_next, row_probs = [], []
        for a in sampler.joint_actions:
            dist = game.transition_distribution(states[s], a)
            check_distribution(dist, lambda: f"{type(game).__name__}.transition_distribution({states[s]!r}, {a!r})")
            ids, ps = [], []
            for succ, q in dist.items():
                if q <= 0.0:
                    continue
                t = index.get(succ)
                if t is None:
                    if len(states) >= max_states:
                        raise StateBudgetExceeded(
                            f"the exact model has more than max_states={max_states} reachable states; "
                            "raise max_states or use a smaller game"
                        )
                    t = index[succ] = len(states)
                    states.append(succ)
                    queue.append(t)
                ids.append(t)
                ps.append(float(q))
            if any(a > b for a, b in itertools.pairwise(ids)):  # successors in increasing state order
                order = sorted(range(len(ids)), key=ids.__getitem__)
                ids, ps = [ids[k] for k in order], [ps[k] for k in order]
            row_next.append(np.array(ids, dtype=np.int64))
            row_probs.append(np.array(ps, dtype=np.float64))
        next_states.append(row_next)
        probs.append(row_probs)
        sampler.report("exact model", s + 1, len(states))
    return EmpiricalGame(
        agents=list(sampler.agents), action_sizes=sampler.action_sizes, joint_actions=list(sampler.joint_actions),
        states=states, horizon=horizon, samples_per_pair=0, next_states=next_states, counts=probs,
        num_samples=0, index=index, exact=True,
    )


def heldout_split(samples_per_pair: int) -> int:
    """Draws of a pair's K that fix the cells of its confidence set: a tenth, at least one; K = 1: none
    (``bfs_estimate(split=…)``; the other K − split draws are held out and count the cells)."""
    return max(1, samples_per_pair // 10) if samples_per_pair > 1 else 0


class _Rows:
    """The per-pair rows of an estimate being extended: all draws, and the held-out ones, by state id."""

    def __init__(self, sampler: Sampler, model: EmpiricalGame, max_states: int) -> None:
        if model.heldout_next is None or model.heldout_counts is None:
            raise ValueError(
                "add_draws extends an estimate with held-out draws; this one kept none "
                "(estimate it with bfs_estimate(split=heldout_split(K)))"
            )
        self.sampler, self.max_states = sampler, max_states
        self.states = list(model.states)
        self.index = dict(model.index)
        self.next = [list(r) for r in model.next_states]
        self.counts = [list(r) for r in model.counts]
        self.held_next = [list(r) for r in model.heldout_next]
        self.held_counts = [list(r) for r in model.heldout_counts]
        self.new: deque[int] = deque()  # states first seen among the new draws, in the order seen

    def draw(self, s: int, a: int, n: int) -> dict[int, int]:
        """``n`` draws of pair (s, a) as {successor id: count}; a new successor gets the next id."""
        out: dict[int, int] = {}
        for succ, c in self.sampler.sample_counts(self.states[s], self.sampler.joint_actions[a], n).items():
            t = self.index.get(succ)
            if t is None:
                if len(self.states) >= self.max_states:
                    raise StateBudgetExceeded(
                        f"adaptive BFS-ESTIMATE discovered more than max_states={self.max_states} states; "
                        "raise max_states or use a smaller game"
                    )
                t = self.index[succ] = len(self.states)
                self.states.append(succ)
                for rows in (self.next, self.counts, self.held_next, self.held_counts):
                    rows.append([])
                self.new.append(t)
            out[t] = out.get(t, 0) + int(c)
        return out

    def prior(self, s: int, a: int) -> dict[int, int]:
        """The draws pair (s, a) has so far, {successor id: count}."""
        return {int(k): int(v) for k, v in zip(self.next[s][a].tolist(), self.counts[s][a].tolist())}

    def store(self, s: int, a: int, prior: dict[int, int], held: dict[int, int]) -> None:
        """Pair (s, a) with ``prior`` cell-fixing draws and ``held`` held-out ones (sorted by id)."""
        total = dict(prior)
        for k, c in held.items():
            total[k] = total.get(k, 0) + c
        keys = sorted(total)
        self.next[s][a] = np.array(keys, dtype=np.int64)
        self.counts[s][a] = np.array([total[k] for k in keys], dtype=np.int64)
        held_keys = sorted(held)
        self.held_next[s][a] = np.array(held_keys, dtype=np.int64)
        self.held_counts[s][a] = np.array([held[k] for k in held_keys], dtype=np.int64)


def add_draws(
    sampler: Sampler, model: EmpiricalGame, extra: Mapping[tuple[int, int], int], *, growth: int,
    new_pair_samples: int, max_states: int = DEFAULT_MAX_STATES,
) -> EmpiricalGame:
    """M̃ with ``extra[(s, a)]`` more draws of each pair (s, a), its held-out split moved up.

    A pair refined to the total N keeps its draws up to the level N // ``growth`` as cell-fixing ones
    and holds out the last N − N // growth, drawn after them (a jump of several levels first draws up
    to the level below the target, so that the held-out batch is counted on cells that many draws
    fixed). A state first seen among the new draws is estimated as BFS-ESTIMATE does, breadth-first:
    ``new_pair_samples`` draws per joint action, ``heldout_split`` of them fixing its cells. ``model``
    itself is left as it was.

    Raises:
        ValueError: ``model`` kept no held-out draws, or ``new_pair_samples`` < 2 (no split).
        StateBudgetExceeded: more than ``max_states`` states were discovered.
    """
    split = heldout_split(new_pair_samples)
    if split < 1:
        raise ValueError(f"new_pair_samples must be at least 2 (a held-out split), got {new_pair_samples}")
    rows = _Rows(sampler, model, max_states)
    start = sampler.steps
    for (s, a), n in sorted(extra.items()):
        if n <= 0:
            continue
        prior = rows.prior(s, a)
        now = sum(prior.values())
        stage = (now + n) // growth
        if stage > now:
            for k, c in rows.draw(s, a, stage - now).items():
                prior[k] = prior.get(k, 0) + c
        rows.store(s, a, prior, rows.draw(s, a, now + n - max(stage, now)))
    num_a = len(sampler.joint_actions)
    while rows.new:
        s = rows.new.popleft()
        for table in (rows.next, rows.counts, rows.held_next, rows.held_counts):
            table[s] = [np.zeros(0, dtype=np.int64)] * num_a
        for a in range(num_a):
            first = rows.draw(s, a, split)
            rows.store(s, a, first, rows.draw(s, a, new_pair_samples - split))
    return EmpiricalGame(
        agents=list(model.agents), action_sizes=model.action_sizes, joint_actions=list(model.joint_actions),
        states=rows.states, horizon=model.horizon, samples_per_pair=model.samples_per_pair,
        next_states=rows.next, counts=rows.counts, num_samples=model.num_samples + sampler.steps - start,
        index=rows.index, heldout_next=rows.held_next, heldout_counts=rows.held_counts, levels=model.levels,
    )
