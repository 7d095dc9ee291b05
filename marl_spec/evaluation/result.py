"""The record of one evaluation: J_i, best-response values and ε_min (§6.7).

    J_i(π)   = Pr_{ζ ~ D_π}[ζ₀:H ⊨ φ_i]
    ε_min(π) = max_i  J_i(π₋ᵢ, br_i(π)) − J_i(π)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["Evaluation"]


@dataclass
class Evaluation:
    """J_i, best-response values and ε_min of a joint policy."""

    welfare: float
    scores: dict[str, float]
    best_response: dict[str, float]
    epsilon_min: float
    method: str
    samples: int = 0
    details: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {f: getattr(self, f) for f in self.__dataclass_fields__}

    @classmethod
    def of(cls, scores: dict[str, float], best_response: dict[str, float], method: str, **extra: Any) -> Evaluation:
        """From J_i and J_i(π₋ᵢ, br_i): welfare = mean J_i, ε_min = max(0, max_i gain_i)."""
        gains = [best_response[a] - scores[a] for a in scores]
        return cls(
            welfare=sum(scores.values()) / len(scores), scores=scores, best_response=best_response,
            epsilon_min=max(0.0, max(gains)), method=method, **extra,
        )
