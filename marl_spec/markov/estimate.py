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

import numpy as np

from ..errors import StateBudgetExceeded
from ..validation import check_distribution
from .budget import DEFAULT_MAX_STATES
from .empirical import EmpiricalGame
from .sampler import Sampler

__all__ = ["bfs_estimate", "exact_model", "pac_samples_per_pair", "certified_delta"]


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
    s0 = sampler.initial_state
    states = [s0]
    index = {s0: 0}
    next_states: list[list[np.ndarray]] = []
    counts: list[list[np.ndarray]] = []
    queue = deque([0])
    while queue:
        s = queue.popleft()
        state = states[s]
        row_next, row_counts = [], []
        row_hnext: list[np.ndarray] = []
        row_hcounts: list[np.ndarray] = []
        for a in sampler.joint_actions:
            if split:
                first = sampler.sample_counts(state, a, split)
                held = sampler.sample_counts(state, a, samples_per_pair - split)
                observed = dict(first)
                for succ, c in held.items():
                    observed[succ] = observed.get(succ, 0) + c
            else:
                observed = sampler.sample_counts(state, a, samples_per_pair)
            nxt = []
            for succ in observed:
                t = index.get(succ)
                if t is None:
                    if len(states) >= max_states:
                        raise StateBudgetExceeded(
                            f"BFS-ESTIMATE discovered more than max_states={max_states} states "
                            f"(after {sampler.steps - start_steps} samples); raise max_states or use a smaller game"
                        )
                    t = len(states)
                    index[succ] = t
                    states.append(succ)
                    queue.append(t)
                nxt.append(t)
            order = np.argsort(nxt)
            row_next.append(np.asarray(nxt, dtype=np.int64)[order])
            row_counts.append(np.asarray(list(observed.values()), dtype=np.int64)[order])
            if split:
                h_ids = np.asarray([index[x] for x in held], dtype=np.int64)
                h_order = np.argsort(h_ids)
                row_hnext.append(h_ids[h_order])
                row_hcounts.append(np.asarray(list(held.values()), dtype=np.int64)[h_order])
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
            check_distribution(dist, f"{type(game).__name__}.transition_distribution({states[s]!r}, {a!r})")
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
