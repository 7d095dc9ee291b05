"""The shape every algorithm's result shares, and the run record built from it.

``SearchResult`` (HIGHNASHSEARCH) and ``BaselineResult`` (NVI, MAQRM) extend ``RunResult``;
``run_summary`` is the part of a run record (the CLI's result file, the harness' record) that
comes from the result itself.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, Self

from .policy import policy_from_json
from .version import __version__

__all__ = ["RunResult", "run_summary"]


@dataclass(kw_only=True)
class RunResult:
    """What every algorithm returns.

    Attributes:
        algorithm: "high-nash", "nvi" or "maqrm" (the harness' spelling).
        found: whether the algorithm produced a policy it stands behind.
        policy: the joint policy (a ``JointPolicy``), or None.
        welfare: mean of ``scores``.
        scores: the algorithm's own estimate of J_i per agent.
        samples: simulator steps per phase and ``total``.
        wall_time, cpu_time: seconds.
        config: the settings as a dict; seed: the seed (None for a Generator).
        stats: sizes and solver counters.
        game: the game's name; specs: agent → its spec as text.
    """

    algorithm: str
    found: bool
    policy: Any
    welfare: float
    scores: dict[str, float]
    samples: dict[str, int]
    wall_time: float
    cpu_time: float
    config: dict[str, Any]
    seed: int | None
    stats: dict[str, Any] = field(default_factory=dict)
    game: str = ""
    specs: dict[str, str] = field(default_factory=dict)

    @property
    def status(self) -> str:
        """"ok" when ``found``, else "no-equilibrium" (the harness' status words)."""
        return "ok" if self.found else "no-equilibrium"

    def verdict_text(self) -> str:
        """The algorithm's one-word-or-so verdict (by default ``status``)."""
        return self.status

    def to_json(self, *, include_policy: bool = True) -> dict[str, Any]:
        """Plain JSON: every field, ``"status"`` and ``"version"``, and the policy unless
        ``include_policy=False`` (``marl_spec.policy_from_json`` reads it back)."""
        data = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "policy"}
        data["status"] = self.status
        data["version"] = __version__
        data["policy"] = self.policy.to_json() if (include_policy and self.policy is not None) else None
        return data

    @classmethod
    def from_json(cls, data: Mapping[str, Any], predicates: Any = None) -> Self:
        """The result back from ``to_json`` output (or a result file ``marl-search`` wrote).

        Args:
            data: the JSON object; keys that are not fields of the class (``status``, ``version``,
                and what the CLI and the harness add, e.g. ``exact``) are ignored.
            predicates: the game, or its predicate registry, to load the policy with
                (``marl_spec.policy_from_json``); needed only when ``data`` holds a policy.

        Raises:
            ValueError: a field is missing, or the data hold a policy and ``predicates`` is None.

        Example (``sc`` a scenario)::

            result = SearchResult.from_json(json.loads(path.read_text()), sc.game)
        """
        names = [f for f in fields(cls) if f.init]
        missing = [f.name for f in names if f.name not in data and f.default is MISSING
                   and f.default_factory is MISSING]
        if missing:
            raise ValueError(f"not a {cls.__name__} record: no field(s) {', '.join(missing)}")
        values = {f.name: data[f.name] for f in names if f.name in data}
        policy = data.get("policy")
        if policy is not None:
            if predicates is None:
                raise ValueError(
                    f"the record holds a policy: pass the game (or its predicates) as "
                    f"{cls.__name__}.from_json(data, game) to load it"
                )
            policy = policy_from_json(policy, predicates)
        values["policy"] = policy
        return cls(**values)


def run_summary(result: RunResult) -> dict[str, Any]:
    """The fields of a run record that come from the result: status, the algorithm's own
    welfare and scores, samples (total and per phase), the algorithm's times, stats and verdict."""
    return {
        "status": result.status,
        "welfare_estimate": float(result.welfare),
        "scores_estimate": dict(result.scores),
        "samples": int(result.samples["total"]),
        "samples_by_phase": dict(result.samples),
        "algorithm_wall_time": float(result.wall_time),
        "algorithm_cpu_time": float(result.cpu_time),
        "stats": result.stats,
        "verdict": result.verdict_text(),
    }
