"""Where VERIFYNASH's values depend on M̃: the occupancy of the processes it compares (Alg. 6).

Alg. 6 compares, per agent j, Ĵ_j (π's own run) with dev_j (j deviating, then punished by τ[j]).
By the simulation lemma the error of such a value on M̃ is at most Σ_{t,s,a} d_t(s, a) ·
‖P̃(s, a, ·) − P(s, a, ·)‖₁ over the occupancy d of its process; ``sample_budget="verify"``
(``search.estimation.refinements``) samples where d × the width of the confidence set is largest. The
processes, each of mass ≤ 1 per step:

- π ⋈ τ's own run (π's: nobody deviates);
- per agent j, a mixture of j's deviations: the first at a step t₀ uniform over the H steps, to an
  alternative a_j uniform over j's other actions, and afterwards j playing uniformly against τ
  (the deviation that pays in the real game need not be the one M̃ favours).

Transitions follow the held-out frequencies on the cells of the confidence sets C; the mass of the
rest cell is not followed. Two computations of the same occupancies:

- ``candidate_occupancy`` (what the search uses): for π ⋈ τ of a verified candidate, from what
  VERIFYNASH already holds:
  π's support graph (nodes (t, s, m, q⃗)) and, once j has deviated, the ⊤ states (t, s, q_j) of the
  punishment game with τ[j] from ``PunisherValues`` (Thm. 6.8: punishment depends on nothing
  else). Array operations per step over (s, q_j); no policy call, no node table;
- ``verification_occupancy``: over the rows of the robust DP's graph (``robust_dp``), for any joint
  policy. The search does not call it: it is the reference the tests check ``candidate_occupancy``
  (and a brute-force walk over histories) against.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..nash.punishment import PunishmentGames, SupportGraph
from .confidence import ConfidenceSets
from .robust_dp import RobustProblem

__all__ = ["Occupancy", "candidate_occupancy", "verification_occupancy"]

Occupancy = tuple[npt.NDArray[np.float64], list[npt.NDArray[np.float64]]]
"""(d_run, [d_j per agent]): occupancies summed over t, arrays over the pairs s·|A| + a of M̃."""


def _cell_freq(sets: ConfidenceSets) -> npt.NDArray[np.float64]:
    return sets.freq if sets.freq is not None else 0.5 * (sets.lower + sets.upper)


def verification_occupancy(problem: RobustProblem, sets: ConfidenceSets) -> Occupancy:
    """The occupancies of the module docstring for the policy of ``problem`` (any joint policy):
    vectorized over the rows of each step of the robust DP's graph. Kept as the tests' oracle for
    ``candidate_occupancy`` (the search calls that one)."""
    model, graph, horizon = problem.model, problem.graph, problem.horizon
    sizes = model.action_sizes
    n_nodes = len(graph.node_state)
    freq = _cell_freq(sets)
    num_pairs = model.num_states * model.num_joint_actions
    d = np.zeros(num_pairs)
    d_dev = [np.zeros(num_pairs) for _ in sizes]
    run = np.zeros(n_nodes)
    run[graph.root] = 1.0
    deviated = [np.zeros(n_nodes) for _ in sizes]
    for t in range(horizon):
        st, entry_row = problem.on_policy_rows(t)
        w = run[st.row_node] * st.row_prob
        np.add.at(d, st.row_pair, w)
        nxt = np.zeros(n_nodes)
        np.add.at(nxt, st.entry_node, w[entry_row] * freq[st.entry_cell])
        for j, n_j in enumerate(sizes):
            if n_j < 2:
                continue
            dst, dev_entry_row, marg, _, _ = problem.deviation_rows(j, t)
            start = (dst.row_prob == 0) * run[dst.row_node] / ((n_j - 1) * horizon)
            wj = marg * (start + deviated[j][dst.row_node] / n_j)
            np.add.at(d_dev[j], dst.row_pair, wj)
            new = np.zeros(n_nodes)
            np.add.at(new, dst.entry_node, wj[dev_entry_row] * freq[dst.entry_cell])
            deviated[j] = new
        run = nxt
    return d, d_dev


def candidate_occupancy(support: SupportGraph, punishment: PunishmentGames, sets: ConfidenceSets) -> Occupancy:
    """The occupancies of the module docstring for π ⋈ τ, π the candidate whose support graph in M̃
    is ``support`` (``CandidateVerdict.support``) and τ PUNSTRAT's on ``punishment``.

    Equal to ``verification_occupancy`` on the robust DP's graph of
    ``nash_policy_of(verdict, punishment)``:
    while nobody deviates π ⋈ τ walks π's support, and once j has deviated the coalition plays
    τ[j](t, s, q_j), so j's deviation mass lives on the ⊤ states (t, s, q_j), an array per step.
    """
    model = punishment.model
    horizon, sizes = model.horizon, model.action_sizes
    num_s, num_a = model.num_states, model.num_joint_actions
    num_pairs = num_s * num_a
    strides = [int(np.prod(sizes[k + 1 :], dtype=np.int64)) for k in range(len(sizes))]
    freq = _cell_freq(sets)
    d_run = np.zeros(num_pairs)
    d_dev = [np.zeros(num_pairs) for _ in sizes]
    offsets = [punisher.coalition_offsets(sizes) for punisher in punishment.deviated_values]
    # j's deviation mass over (s, q_j) at step t
    deviated = [np.zeros(num_s * punisher.next_q.shape[0]) for punisher in punishment.deviated_values]
    w = np.ones(1)
    for t in range(horizon):
        s, a, q = support.state[t], support.action[t], support.machine[t]
        pairs = s * num_a + a
        d_run += np.bincount(pairs, weights=w, minlength=num_pairs)
        src, tgt = support.source[t], support.target[t]
        cell = sets.cell_index(pairs[src], support.state[t + 1][tgt], num_s)
        f = np.where(cell >= 0, freq[cell], 0.0)
        w_next = np.bincount(tgt, weights=w[src] * f, minlength=len(support.state[t + 1]))
        for j, (n_j, stride, punisher) in enumerate(zip(sizes, strides, punishment.deviated_values)):
            if n_j < 2:
                continue
            nq = punisher.next_q.shape[0]
            # j deviating now, from π's run: each alternative with weight 1/((n_j − 1) H)
            own = (a // stride) % n_j
            alt = np.arange(n_j)
            pick = own[:, None] != alt[None, :]
            node = np.broadcast_to(np.arange(len(s))[:, None], pick.shape)[pick]
            r_pair = [pairs[node] + (alt[None, :] - own[:, None])[pick] * stride]
            r_w = [w[node] / ((n_j - 1) * horizon)]
            r_s, r_q = [s[node]], [q[j][node]]
            # j deviated before: every a_j with weight 1/n_j against τ[j](t, s, q_j)
            x = deviated[j]
            nz = np.flatnonzero(x)
            xs, xq = np.divmod(nz, nq)
            pos, act, prob = punisher.play(t, xs, xq)
            c_s, c_q, c_base = xs[pos], xq[pos], offsets[j][act]
            c_w = x[nz][pos] * prob / n_j
            for b in range(n_j):
                r_pair.append(c_s * num_a + c_base + b * stride)
                r_w.append(c_w)
                r_s.append(c_s)
                r_q.append(c_q)
            pj, wj, sj, qj = (np.concatenate(v) for v in (r_pair, r_w, r_s, r_q))
            d_dev[j] += np.bincount(pj, weights=wj, minlength=num_pairs)
            row, cell = sets.cells_of(pj)
            s2, f2 = sets.cells[cell], freq[cell]
            q2 = punisher.next_q[qj[row], sj[row]]
            deviated[j] = np.bincount(s2 * nq + q2, weights=wj[row] * f2, minlength=num_s * nq)
        w = w_next
    return d_run, d_dev
