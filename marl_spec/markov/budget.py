"""The state budget of BFS-ESTIMATE (Alg. 5), apart from the estimator so that configurations can
name it without importing the estimator."""

from __future__ import annotations

__all__ = ["DEFAULT_MAX_STATES"]

DEFAULT_MAX_STATES = 100_000
"""BFS-ESTIMATE stops with ``StateBudgetExceeded`` beyond this many states unless told otherwise."""
