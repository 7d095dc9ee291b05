"""``bench --set ALG.KEY=VALUE``: the overrides checked against each algorithm's settings before
any run starts, so a typo is one error instead of a grid of "error" records."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

from ..cli_support import did_you_mean
from ..validation import in_range, positive_int

__all__ = ["check_overrides", "settings_of"]

_POSITIVE_INTS = {"steps", "samples_per_pair", "max_states", "envs", "rollouts", "episodes", "edge_steps", "episode_cap"}
_UNIT = {"exploration", "learning_rate", "discount"}
_SEARCH = ("high-nash", "high-nash-planned", "high-nash-exact")
"""The harness' names of HIGHNASHSEARCH: their settings are ``SearchConfig``'s."""


def _config(algorithm: str) -> Any:
    """The settings dataclass of ``algorithm`` (its fields are the settings, with their defaults)."""
    if algorithm in _SEARCH:
        from ..search import SearchConfig

        return SearchConfig
    from ..baselines.config import MAQRMConfig, NVIConfig

    return NVIConfig if algorithm == "nvi" else MAQRMConfig


def settings_of(algorithm: str) -> dict[str, Any]:
    """The settings an algorithm takes (name → default) as the harness passes them."""
    return {f.name: f.default for f in dataclasses.fields(_config(algorithm))}


def _check_value(algorithm: str, key: str, value: Any, default: Any) -> None:
    where = f"--set {algorithm}.{key}"
    if key in _POSITIVE_INTS and not (
        key == "samples_per_pair" and value in ("pac", "adaptive") and algorithm in _SEARCH
    ):
        positive_int(where, value)
    elif key in _UNIT:
        in_range(where, value, 0.0, 1.0)
    elif isinstance(default, bool):
        if not isinstance(value, bool):
            raise ValueError(f"{where} must be true or false, got {value!r}")
    elif isinstance(default, (int, float)) or key in {"epsilon", "delta", "p", "max_pac_samples", "step_timeout"}:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{where} must be a finite number, got {value!r}")
    elif isinstance(default, str) and not isinstance(value, str):
        raise ValueError(f"{where} must be a string, got {value!r}")


def check_overrides(overrides: Mapping[str, Mapping[str, Any]]) -> None:
    """Raise ``ValueError`` for an unknown setting (with the closest name) or a value of the wrong
    kind; HIGHNASHSEARCH's settings are checked together as its ``SearchConfig``."""
    for algorithm, values in overrides.items():
        known = settings_of(algorithm)
        for key, value in values.items():
            if key not in known:
                raise ValueError(
                    f"--set {algorithm}.{key}: {algorithm} has no setting {key!r}{did_you_mean(key, known)}; "
                    f"its settings: {', '.join(sorted(known))}"
                )
            _check_value(algorithm, key, value, known[key])
        if algorithm in ("nvi", "maqrm") and values:
            _config(algorithm)(**values).checked(None)  # the algorithm's own checks, before any run
        if algorithm in _SEARCH and values:
            from ..search import SearchConfig
            from ..validation import check_nash_factors, optional_positive_int, positive_number

            config = SearchConfig(**values)  # type: ignore[arg-type]
            check_nash_factors(config.epsilon, config.delta, config.p)
            positive_number("max_pac_samples", config.max_pac_samples)
            optional_positive_int("max_candidates", config.max_candidates)
