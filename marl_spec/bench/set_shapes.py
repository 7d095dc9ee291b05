"""Clopper-Pearson boxes against KL balls: how much a deviator's value can rise inside each set.

For one factor stream (k cells, the rest cell included, n held-out draws, failure probability δ
for the whole stream) this prints max_{q ∈ C} q·v − p̂·v, the looseness a robust U_j pays on one
row, for two shapes of C:

- the box the certificate uses (``certificate.factored``): per cell and side a Clopper-Pearson
  bound at δ / (2k), intersected with the simplex;
- the KL ball {q : KL(p̂ ‖ q) ≤ ε} with ε = (log(1/δ) + (k − 1) log(e (1 + n/(k − 1)))) / n, for
  which Pr[KL(p̂ ‖ P) > ε] ≤ δ (Jonsson et al., 2020: the KL concentration of categorical
  distributions), its maximum by the dual of Filippi et al. (2010, KL-UCRL): q_i ∝ p̂_i / (ν − v_i).

v puts value 1 on the rarest cell and 0 elsewhere (a deviation that pays only through a rare
outcome). ``python -m marl_spec.bench.set_shapes`` prints the table that docs/certificate.md quotes.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import numpy.typing as npt
from scipy.optimize import brentq

from ..certificate.confidence import clopper_pearson

__all__ = ["box_gap", "kl_gap", "table"]

CASES: list[tuple[float, ...]] = [(0.95, 0.05), (0.5, 0.5), (0.9, 0.07, 0.03), (0.7, 0.2, 0.07, 0.03)]
"""Held-out frequencies p̂ of the cells (the last is the rarest)."""


def box_gap(freq: npt.ArrayLike, n: int, v: npt.ArrayLike, delta: float) -> float:
    """max over the Clopper-Pearson box ∩ simplex of q·v, minus p̂·v."""
    p, v = np.asarray(freq, dtype=float), np.asarray(v, dtype=float)
    k = len(p)
    counts = np.rint(p * n).astype(np.int64)
    lo, hi = clopper_pearson(counts, np.full(k, n, dtype=np.int64), np.full(k, delta / (2 * k)))
    q, slack = lo.copy(), 1.0 - float(lo.sum())
    for i in np.argsort(-v, kind="stable"):  # fill the best cells first
        take = min(float(hi[i] - lo[i]), slack)
        q[i] += take
        slack -= take
    return float(q @ v - p @ v)


def kl_gap(freq: npt.ArrayLike, n: int, v: npt.ArrayLike, delta: float) -> float:
    """max over the KL ball (module docstring) of q·v, minus p̂·v."""
    p, v = np.asarray(freq, dtype=float), np.asarray(v, dtype=float)
    k = len(p)
    eps = (math.log(1.0 / delta) + (k - 1) * math.log(math.e * (1.0 + n / (k - 1)))) / n
    top = float(v.max())

    def q_of(nu: float) -> npt.NDArray[np.float64]:
        q = p / (nu - v)
        return q / q.sum()

    def kl(q: npt.NDArray[np.float64]) -> float:
        return float(np.sum(p * np.log(p / q)))

    nu = brentq(lambda x: kl(q_of(x)) - eps, top + 1e-12, top + 1e6)
    return float(q_of(nu) @ v - p @ v)


def table(delta: float = 1e-4, sizes: tuple[int, ...] = (100, 1000, 10000)) -> str:
    """The comparison as a Markdown table."""
    lines = ["| cells p̂ | held-out n | box: max q·v − p̂·v | KL ball: max q·v − p̂·v | KL / box |",
             "|---|---|---|---|---|"]
    for freq in CASES:
        v = np.zeros(len(freq))
        v[-1] = 1.0
        for n in sizes:
            box, ball = box_gap(freq, n, v, delta), kl_gap(freq, n, v, delta)
            lines.append(f"| {', '.join(f'{x:g}' for x in freq)} | {n} | {box:.4f} | {ball:.4f} | {ball / box:.2f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.stdout.write(f"δ = 1e-4 per stream, v = 1 on the rarest cell\n\n{table()}")
