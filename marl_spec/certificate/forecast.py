"""How many samples a certificate would need to reach ε: a projection from its own formula.

A pair's n held-out draws fix the width of its rest cell at zero count (Clopper-Pearson,
``confidence``): w(n) = 1 − α^{1/n}, with α the smallest per-cell failure a nearly deterministic
pair gets, p / (2 · max_pairs) / |levels| / 4 (two cells, two sides). The measured ε̄ is read as
m such rest cells along the way, ε̄ = 1 − (1 − w(n))^m; the bound falls to ε once
1 − (1 − w(n*))^m ≤ ε, i.e. at n* = ``samples_needed``(1 − (1 − ε)^{1/m}, α) held-out draws per
pair (``per_pair_rest``). Cells whose mass lies away from 0 and 1 shrink like 1/√n instead:
n · (ε̄/ε)² (``per_pair_sqrt``). Totals: per-pair draws / 0.9 (a tenth fixes the cells) times the
pairs the run estimated. A projection, not a measurement: it assumes the frequencies stay, and it
spreads the draws like the run's held-out ones (for adaptive runs, the mean per pair).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .confidence import samples_needed

__all__ = ["SampleForecast", "forecast_samples"]


@dataclass(frozen=True)
class SampleForecast:
    """The projection of ``forecast_samples`` (module docstring).

    Attributes:
        alpha: the per-cell failure α of a nearly deterministic pair.
        heldout_per_pair: n, the mean held-out draws per estimated pair.
        width: w(n), the rest-cell width at zero count.
        pairs: estimated pairs.
        loose_cells: m, ε̄ read as that many rest cells (None when ε̄ = 1).
        per_pair_rest / per_pair_sqrt: held-out draws per pair that reach ε in either regime.
        total_rest / total_sqrt: the estimation samples that makes (None when ε̄ = 1).
    """

    alpha: float
    heldout_per_pair: float
    width: float
    pairs: int
    loose_cells: float | None = None
    per_pair_rest: int | None = None
    per_pair_sqrt: int | None = None
    total_rest: int | None = None
    total_sqrt: int | None = None


def forecast_samples(
    epsilon_bound: float, *, heldout_samples: int, pairs: int, p: float, max_pairs: int, levels: int, epsilon: float
) -> SampleForecast | None:
    """The samples ε̄ would need to fall to ``epsilon`` (None when it already does or nothing was held out).

    Args:
        epsilon_bound: ε̄ of the certificate.
        heldout_samples, pairs: its held-out draws and estimated pairs.
        p: its failure probability.
        max_pairs: the label budget of its union bound (state budget × |A|).
        levels: the sample totals a pair could reach (1 for a fixed K).
        epsilon: the target ε.
    """
    if epsilon_bound <= epsilon or pairs <= 0 or heldout_samples <= 0:
        return None
    n = heldout_samples / pairs
    alpha = p / (2.0 * max_pairs) / levels / 4.0
    w = 1.0 - alpha ** (1.0 / n)
    if epsilon_bound >= 1.0 - 1e-12:
        return SampleForecast(alpha, n, w, pairs)
    m = math.log1p(-epsilon_bound) / math.log1p(-w)
    n_rest = samples_needed(1.0 - (1.0 - epsilon) ** (1.0 / m), alpha)
    n_sqrt = int(math.ceil(n * (epsilon_bound / epsilon) ** 2))
    return SampleForecast(
        alpha, n, w, pairs, loose_cells=m, per_pair_rest=n_rest, per_pair_sqrt=n_sqrt,
        total_rest=int(math.ceil(n_rest / 0.9)) * pairs, total_sqrt=int(math.ceil(n_sqrt / 0.9)) * pairs,
    )
