"""Deviation thresholds: what a plan's continuation values must reach for no agent to gain by deviating.

With W^j_t(s, a, q_j) the punishment values of ``nash.minmax`` (independent of the candidate),
A^j_t(x, a) = max_{a'_j ≠ a_j} W^j_t(s, (a'_j, a_−j), q_j) is the best one-shot deviation at
node x = (t, s, q⃗). The incentive constraint h^j(x) = A^j_t(x, σ(x)) − E[J^j_{t+1}] ≤ m is a
threshold θ^j_t(x, a) = A^j_t(x, a) − m on E[J^j_{t+1}], per (node, joint action) pair
(``incentive_thresholds``). With ``PlannerConfig.confidence`` β > 0 a second, pessimistic set
raises every W^j by β standard errors and uses the whole margin ε − δ. ``pair_samples`` gives
n(s, a) and the Good–Turing unseen mass the backup's smoothing and confidence bounds read.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from ...markov.empirical import EmpiricalGame
from ...nash.minmax import PunisherValues
from .reachability import Layer

__all__ = ["best_deviation_values", "best_other", "incentive_thresholds", "pair_samples"]


def best_deviation_values(top: PunisherValues, action_sizes: Sequence[int]) -> npt.NDArray[np.float64]:
    """A^j_t(s, a, q) = max_{a'_j ≠ a_j} W^j_t(s, (a'_j, a_−j), q), shape (H, |S̃|, |A|, |Q_j|).

    −∞ when agent j has a single action (it cannot deviate).
    """
    after = np.moveaxis(top.after, 2, -1)  # (H, S, Q, A)
    return np.moveaxis(best_other(after, action_sizes, top.agent), -1, 2)


def best_other(w: npt.NDArray[np.float64], action_sizes: Sequence[int], j: int) -> npt.NDArray[np.float64]:
    """max_{a'_j ≠ a_j} w[..., (a'_j, a_−j)] for every joint action a of the last axis (−∞ if |A_j| = 1)."""
    sizes = tuple(int(x) for x in action_sizes)
    if sizes[j] < 2:
        return np.full(w.shape, -np.inf)
    lead = w.shape[:-1]
    v = np.moveaxis(w.reshape(*lead, *sizes), len(lead) + j, 0)  # j's action first
    out = np.empty(w.shape)
    out_j = np.moveaxis(out.reshape(*lead, *sizes), len(lead) + j, 0)
    # the maximum over a'_j ≠ a_j is the larger of the maxima over a'_j < a_j and over a'_j > a_j
    n_j = sizes[j]
    before = [v[0]]
    for k in range(1, n_j - 1):
        before.append(np.maximum(before[-1], v[k]))
    after = v[n_j - 1].copy()
    out_j[n_j - 1] = before[n_j - 2]
    for k in range(n_j - 2, 0, -1):
        np.maximum(before[k - 1], after, out=out_j[k])
        np.maximum(after, v[k], out=after)
    out_j[0] = after
    return out

def incentive_thresholds(
    model: EmpiricalGame, layers: Sequence[Layer], tops: Sequence[PunisherValues], samples: npt.NDArray[np.float64],
    m: float, m_full: float, beta: float,
) -> tuple[list[npt.NDArray[np.float64]], list[npt.NDArray[np.float64]]]:
    """The incentive thresholds A^j_t(x, a) − m on E[J^j_{t+1}] per layer and (node, joint action) pair,
    and (β > 0) the pessimistic ones: every deviation's W^j raised by β standard errors, less the whole
    margin ``m_full``."""
    n = len(tops)
    theta, theta_p = [], []
    raise_w = [_deviation_errors(model, top, samples, beta) for top in tops] if beta > 0 else None
    for t, layer in enumerate(layers[:-1]):
        after = [tops[j].after[t][layer.s, :, layer.q[:, j]] for j in range(n)]
        theta.append(np.stack([best_other(w, model.action_sizes, j).ravel() for j, w in enumerate(after)], axis=1) - m)
        if raise_w is not None:
            high = [w + raise_w[j][t][layer.s, :, layer.q[:, j]] for j, w in enumerate(after)]
            worst = [best_other(w, model.action_sizes, j).ravel() for j, w in enumerate(high)]
            theta_p.append(np.stack(worst, axis=1) - m_full)
    return theta, theta_p


def _deviation_errors(
    model: EmpiricalGame, top: PunisherValues, samples: npt.NDArray[np.float64], beta: float
) -> npt.NDArray[np.float64]:
    """β standard errors of W^j_t(s, a, q) = E_P̃(s, a)[V^⊤_{t+1}(s', δ(q, s))], shape (H, |S̃|, |A|, |Q_j|)."""
    horizon, num_s, num_a, num_q = top.after.shape
    out = np.zeros(top.after.shape)
    if beta <= 0:
        return out
    idx = np.broadcast_to(top.next_q.T[:, None, :], (num_s, num_a, num_q))
    scale = beta / np.sqrt(np.maximum(samples, 1.0)).reshape(num_s, num_a, 1)
    for t in range(horizon):
        mean_sq = np.asarray(model.matrix @ top.values[t + 1] ** 2).reshape(num_s, num_a, num_q)
        sq = np.take_along_axis(mean_sq, idx, axis=2)
        out[t] = np.sqrt(np.maximum(sq - top.after[t] ** 2, 0.0)) * scale
    return out


def pair_samples(model: EmpiricalGame) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Per model row s·|A| + a: the samples n(s, a) and the Good–Turing unseen mass (outcomes seen once / n);
    on the true model (``model.exact``) n = ∞ and nothing is unseen."""
    counts = [c for row in model.counts for c in row]
    if model.exact:
        return np.full(len(counts), np.inf), np.zeros(len(counts))
    total = np.array([float(c.sum()) for c in counts])
    once = np.array([float(np.count_nonzero(c == 1)) for c in counts])
    return total, np.minimum(once / np.maximum(total, 1.0), 1.0)
