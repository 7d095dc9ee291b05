"""The settings of one HIGHNASHSEARCH run (Alg. 3) and their checks.

Every default is written once, here or in the learner it belongs to (``QLearningConfig`` for
the edge-learning settings); ``high_nash_search``'s keyword defaults and the CLI flags read them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..errors import GameCapabilityError
from ..learning.config import QLearningConfig
from ..markov.budget import DEFAULT_MAX_STATES
from ..markov.protocols import has_transition_model
from ..spectrl.ast import Spec
from ..types import AgentID
from ..validation import (
    MAX_COUNT,
    check_flag,
    check_game_and_specs,
    check_nash_factors,
    check_sources,
    in_range,
    is_count,
    optional_positive_int,
    positive_int,
    positive_number,
    shown,
)
from .estimation.rule import AdaptiveRule
from .planner.config import PlannerConfig

__all__ = ["SearchConfig", "validate_search_arguments", "resolved_samples_per_pair", "resolved_sample_budget"]


def _opt(default: Any, help: str) -> Any:
    return field(default=default, metadata={"help": help})


_Q = QLearningConfig

CANDIDATE_SOURCES = ("paths", "planned", "both")
"""The values of ``SearchConfig.candidates``."""

MODELS = ("sampled", "exact")
"""The values of ``SearchConfig.model``."""

SAMPLE_BUDGETS = ("verify", "certify")
"""The named values of ``SearchConfig.sample_budget`` (otherwise a number of samples)."""

PUBLISHED_SAMPLES_PER_PAIR = 2000
"""K of BFS-ESTIMATE in the published runs (§6.7): the default for path candidates."""


@dataclass(frozen=True)
class SearchConfig:
    """Every setting of one HIGHNASHSEARCH run (defaults: the published ones, §6.7); the CLI flags are
    generated from these fields."""

    epsilon: float = _opt(0.05, "Nash factor, 0 < ε ≤ 1")
    delta: float = _opt(0.01, "precision δ of the deviation estimates, 0 < δ < ε")
    p: float = _opt(0.05, "failure probability p of the PAC guarantee, 0 < p ≤ 1")
    edge_steps: int | None = _opt(
        None,
        "Q-learning steps per product edge (default: the game's default_edge_steps if it has one, else "
        f"{_Q.edge_steps})",
    )
    rollouts: int = _opt(_Q.rollouts, "rollouts per edge-success estimate and per candidate welfare estimate")
    samples_per_pair: int | str | None = _opt(
        None,
        'K of BFS-ESTIMATE per (state, joint action), "pac" (Alg. 5, line 2) or "adaptive" (sample where the '
        'verification of the best candidate needs it); default: 2000 (published) for candidates="paths", '
        '"adaptive" otherwise',
    )
    sample_budget: str | int | None = _opt(
        None,
        'what samples_per_pair="adaptive" samples for: "certify" (the default: sample until ε̄ ≤ ε, up to '
        '120 × the first BFS-ESTIMATE, where ε̄ is loosest; PAC-certified where that is in reach, otherwise '
        'the verdict says "not certified"), "verify" (the cheap mode: at most 4 × the first BFS-ESTIMATE, '
        'placed on the pairs π\'s run and its deviations play; enough for verification on M̃, ε̄ reported but '
        'mostly above ε) or a total number of estimation samples',
    )
    candidates: str = _opt(
        "planned",
        'candidate source: "paths" (PRIORITIZEDENUMERATION, Alg. 4: the reproduction), "planned" (plans on '
        'M̃ that keep deviations unprofitable, no Q-learning) or "both" (merged by welfare on M̃)',
    )
    model: str = _opt(
        "sampled",
        'what the search plans and verifies on: "sampled" (M̃ from BFS-ESTIMATE\'s samples, Alg. 5) or "exact" '
        "(the true model M from the game's transition_distribution, no simulator step: the verdict, the welfare "
        "and ε_min are exact)",
    )
    exploration: float = _opt(_Q.exploration, "ε-greedy exploration of edge Q-learning")
    learning_rate: float = _opt(_Q.learning_rate, "Q-learning rate")
    discount: float = _opt(_Q.discount, "Q-learning discount")
    episode_cap: int = _opt(_Q.episode_cap, "steps after which an edge episode is cut off")
    max_states: int = _opt(DEFAULT_MAX_STATES, "BFS-ESTIMATE stops with StateBudgetExceeded beyond this many states")
    max_pac_samples: float = _opt(1e9, 'samples_per_pair="pac" refuses to spend more simulator steps than this')
    max_candidates: int | None = _opt(None, "verify at most this many candidates (default: all)")
    certify: bool = _opt(
        True,
        "bound the real game's ε_min from the samples (ε̄, marl_spec.certificate): each pair's first tenth "
        "of draws fixes the cells of its confidence set, the rest count them",
    )
    estimation: AdaptiveRule = field(
        default_factory=AdaptiveRule,
        metadata={"help": 'the rule of samples_per_pair="adaptive" (search.estimation.rule.AdaptiveRule)'},
    )
    planner: PlannerConfig = field(
        default_factory=PlannerConfig,
        metadata={"help": 'the settings of the planned candidates (search.planner.PlannerConfig); margin_fraction None '
                          'is resolved by the model: 0.5 on M̃ from samples, 1.0 for model="exact"'},
    )

    @property
    def qlearning(self) -> QLearningConfig:
        """The settings of LearnEdgePolicy (Alg. 4, line 9) within this run (``edge_steps`` None:
        ``QLearningConfig``'s; the search sets the game's default first)."""
        return QLearningConfig(
            edge_steps=_Q.edge_steps if self.edge_steps is None else self.edge_steps, exploration=self.exploration, learning_rate=self.learning_rate,
            discount=self.discount, episode_cap=self.episode_cap, rollouts=self.rollouts,
        )


def validate_search_arguments(
    game: Any, specs: Mapping[AgentID, Spec], config: SearchConfig, *, sources: Any = None
) -> None:
    """Raise ``ValueError`` naming the bad argument (0 < ε ≤ 1, 0 < δ < ε, 0 < p ≤ 1, every count an
    integer in [1, ``MAX_COUNT``], ``certify`` a bool, ``model`` one of ``MODELS``, the ``estimation``
    and ``planner`` settings, specs per agent), ``TypeError`` for ``sources`` that are not candidate
    sources or an ``estimation``/``planner`` of the wrong type, ``GameCapabilityError`` for
    ``model="exact"`` on a game without ``transition_distribution``."""
    check_nash_factors(config.epsilon, config.delta, config.p)
    positive_number("max_pac_samples", config.max_pac_samples)
    optional_positive_int("max_candidates", config.max_candidates)
    optional_positive_int("edge_steps", config.edge_steps)
    for name in ("rollouts", "episode_cap", "max_states"):
        positive_int(name, getattr(config, name))
    _check_model(game, config)
    _check_sample_settings(config)
    if not isinstance(config.estimation, AdaptiveRule):
        raise TypeError(f"estimation must be an AdaptiveRule, got {type(config.estimation).__name__}")
    config.estimation.validate()
    if not isinstance(config.planner, PlannerConfig):
        raise TypeError(f"planner must be a PlannerConfig, got {type(config.planner).__name__}")
    config.planner.validate()
    if config.candidates not in CANDIDATE_SOURCES:
        raise ValueError(f"candidates must be one of {', '.join(map(repr, CANDIDATE_SOURCES))}, got {shown(config.candidates)}")
    for name in ("exploration", "discount"):
        in_range(name, getattr(config, name), 0.0, 1.0)
    in_range("learning_rate", config.learning_rate, 0.0, 1.0, low_open=True)  # a rate of 0 learns nothing
    check_flag("certify", config.certify)
    check_sources(sources)
    check_game_and_specs(game, specs, "HIGHNASHSEARCH")


def _check_model(game: Any, config: SearchConfig) -> None:
    """``model`` is one of ``MODELS``; ``"exact"`` needs ``transition_distribution`` and takes no K."""
    if config.model not in MODELS:
        raise ValueError(f"model must be one of {', '.join(map(repr, MODELS))}, got {shown(config.model)}")
    if config.model != "exact":
        return
    for name in ("samples_per_pair", "sample_budget"):
        if getattr(config, name) is not None:
            raise ValueError(f'{name} applies to model="sampled" only; model="exact" draws no sample')
    if not has_transition_model(game):
        raise GameCapabilityError(
            f'model="exact" needs transition_distribution(state, joint_action) (the true model); '
            f'{type(game).__name__} has none — use model="sampled"'
        )


def _check_sample_settings(config: SearchConfig) -> None:
    """``samples_per_pair`` and ``sample_budget``: a name they accept, or a count in [1, ``MAX_COUNT``]."""
    k = config.samples_per_pair
    if not (k is None or (isinstance(k, str) and k in ("pac", "adaptive"))):
        positive_int("samples_per_pair", k, what=', "pac" or "adaptive"')
    b = config.sample_budget
    if not (b is None or (isinstance(b, str) and b in SAMPLE_BUDGETS) or is_count(b)):
        raise ValueError(
            f'sample_budget must be "verify", "certify" or a positive number of samples (1 to {MAX_COUNT:,}), got {shown(b)}'
        )
    if b is not None and b != "verify" and resolved_samples_per_pair(config) != "adaptive":
        raise ValueError(
            f'sample_budget={shown(b)} applies to samples_per_pair="adaptive" only, but this run uses K = '
            f'{resolved_samples_per_pair(config)!r} per pair; drop sample_budget or set samples_per_pair="adaptive"'
        )


DEFAULT_SAMPLE_BUDGET = "certify"
"""What adaptive estimation samples for unless told otherwise: a PAC certificate (ε̄ ≤ ε)."""


def resolved_sample_budget(config: SearchConfig) -> str | int | None:
    """``sample_budget`` as the run uses it: ``"certify"`` for adaptive estimation unless set; None
    (nothing to budget) for a fixed or PAC K."""
    if resolved_samples_per_pair(config) != "adaptive":
        return None
    return DEFAULT_SAMPLE_BUDGET if config.sample_budget is None else config.sample_budget


def resolved_samples_per_pair(config: SearchConfig) -> int | str:
    """K as the run uses it: 0 for ``model="exact"`` (no draw), else the published 2000 for path
    candidates, ``"adaptive"`` otherwise, unless set."""
    if config.model == "exact":
        return 0
    if config.samples_per_pair is not None:
        return config.samples_per_pair
    return PUBLISHED_SAMPLES_PER_PAIR if config.candidates == "paths" else "adaptive"
