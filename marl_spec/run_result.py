"""The shape every algorithm's result shares, and the one run record built from it.

``SearchResult`` (HIGHNASHSEARCH) and ``BaselineResult`` (NVI, MAQRM) extend ``RunResult``.
``run_record`` builds the JSON record of one run, the same for ``marl-search run`` (its result
file, with the policy) and for the benchmark harness (``results/runs/``, without it):

- who: ``game``, ``spec``, ``variant``, ``algorithm``, ``seed``, ``version``, ``host``,
  ``settings`` (the keyword arguments the algorithm was given);
- what the algorithm says (``run_summary``): ``status``, ``welfare_estimate``,
  ``scores_estimate``, ``samples`` (the total), ``samples_by_phase``, ``algorithm_wall_time``,
  ``algorithm_cpu_time``, ``stats``, ``verdict``, and ``specs``;
- what the evaluator measured: ``welfare``, ``scores``, ``epsilon_min``, ``epsilon_min_method``
  (None without an evaluation), ``best_response``, ``evaluation_time``, ``evaluation_samples``
  and, where it applies, ``evaluation_note``; ``welfare_estimate_of_best_candidate`` when no
  equilibrium was found;
- ``wall_time`` and ``cpu_time`` of the whole run (algorithm and evaluation);
- the rest of the result's fields (``config``; for HIGHNASHSEARCH ``deviations``, ``candidates``,
  ``certified_delta``, …) and ``policy`` (None unless asked for).

``RunResult.from_json`` reads both this record and ``RunResult.to_json`` output.
"""

from __future__ import annotations

import platform
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import TYPE_CHECKING, Any, Self

from .policy import JointPolicy, policy_from_json
from .validation import shown
from .version import __version__

if TYPE_CHECKING:
    from .evaluation.result import Evaluation

__all__ = ["RunResult", "check_field_kind", "record_identity", "record_scenario", "run_record", "run_summary"]

_IN_RECORD_AS = {
    "welfare": "welfare_estimate",
    "scores": "scores_estimate",
    "samples": "samples_by_phase",
    "wall_time": "algorithm_wall_time",
    "cpu_time": "algorithm_cpu_time",
}
"""Result fields that a run record keeps under another name (its own ``welfare``, ``scores``,
``samples``, ``wall_time`` and ``cpu_time`` are the evaluator's and the whole run's)."""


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
    policy: JointPolicy | None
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
            data: the JSON object: ``to_json`` output, or a run record (``run_record``: a result
                file of ``marl-search run`` or a benchmark record); keys that are not fields of the
                class are ignored.
            predicates: the game, or its predicate registry, to load the policy with
                (``marl_spec.policy_from_json``); needed only when ``data`` holds a policy.

        Raises:
            ValueError: a field is missing (e.g. the record of a run that timed out) or of the
                wrong kind (``"welfare": "high"``, ``"found": 1``), or the data hold a policy and
                ``predicates`` is None.

        Example (``sc`` a scenario)::

            result = SearchResult.from_json(json.loads(path.read_text()), sc.game)
        """
        if "samples_by_phase" in data:  # a run record (``run_record``)
            data = _result_fields(data)
        names = [f for f in fields(cls) if f.init]
        missing = [f.name for f in names if f.name not in data and f.default is MISSING
                   and f.default_factory is MISSING]
        if missing:
            raise ValueError(f"not a {cls.__name__} record: no field(s) {', '.join(missing)}")
        values = {f.name: data[f.name] for f in names if f.name in data}
        for f in names:
            if f.name in values and f.name != "policy":
                check_field_kind(cls.__name__, f.name, str(f.type), values[f.name])
        policy = data.get("policy")
        if policy is not None:
            if predicates is None:
                raise ValueError(
                    f"the record holds a policy: pass the game (or its predicates) as "
                    f"{cls.__name__}.from_json(data, game) to load it"
                )
            specs = data.get("specs")  # a policy that records its specs must be the record's
            policy = policy_from_json(policy, predicates, specs=specs if isinstance(specs, Mapping) else None)
        values["policy"] = policy
        return cls(**values)


_KINDS: dict[str, tuple[type, ...]] = {
    "str": (str,), "bool": (bool,), "int": (int,), "float": (int, float), "dict": (dict,), "list": (list,),
    "None": (type(None),),
}


def _of_kind(kind: str, value: Any) -> bool | None:
    """Whether ``value`` is of the annotation ``kind`` (``"float | None"``, ``"dict[str, int]"``);
    None when the annotation names a type this check does not know (a policy class, ``Any``)."""
    base, _, inner = kind.partition("[")
    types = _KINDS.get(base.strip())
    if types is None:
        return None
    if isinstance(value, bool) and bool not in types:  # true is no count, no number
        return False
    if not isinstance(value, types):
        return False
    if base.strip() == "dict" and inner:
        value_kind = inner.rsplit("]", 1)[0].split(",", 1)[-1].strip()
        return all(isinstance(k, str) and _of_kind(value_kind, v) is not False for k, v in value.items())
    return True


def check_field_kind(owner: str, name: str, annotation: str, value: Any) -> None:
    """``value`` fits the field's annotation (its alternatives ``a | b``, one level into a
    ``dict[str, T]``; annotations naming other types are not checked).

    Raises:
        ValueError: naming the field, what it must be and what it is.
    """
    verdicts = [_of_kind(kind.strip(), value) for kind in annotation.split(" | ")]
    if False in verdicts and not any(verdicts) and None not in verdicts:
        raise ValueError(f"not a {owner} record: field {name} must be {annotation}, got {shown(value)}")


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


def _result_fields(record: Mapping[str, Any]) -> dict[str, Any]:
    """The result's fields back from a run record (the inverse of ``run_record``'s renaming)."""
    if record.get("status") not in ("ok", "no-equilibrium"):
        raise ValueError(f"the record of a run with status {record.get('status')!r} holds no result")
    data = {k: v for k, v in record.items() if k not in _IN_RECORD_AS}
    for name, key in _IN_RECORD_AS.items():
        if key in record:
            data[name] = record[key]
    data["found"] = record["status"] == "ok"
    return data


def record_identity(
    *, game: str, spec: int, variant: str | None, algorithm: str, seed: int, settings: Mapping[str, Any]
) -> dict[str, Any]:
    """The fields that say which run a record is of (every record has them, also "timeout" and
    "error" ones): the scenario (game, φk, variant), algorithm, seed, version, host and settings."""
    return {
        "game": game, "spec": spec, "variant": variant, "algorithm": algorithm, "seed": seed,
        "version": __version__, "host": platform.node(), "settings": dict(settings),
    }


def run_record(
    result: RunResult,
    *,
    game: str,
    spec: int,
    variant: str | None,
    seed: int,
    settings: Mapping[str, Any],
    algorithm: str | None = None,
    evaluation: Evaluation | None = None,
    evaluation_time: float | None = None,
    evaluation_note: str | None = None,
    wall_time: float | None = None,
    cpu_time: float | None = None,
    include_policy: bool = False,
) -> dict[str, Any]:
    """The JSON record of one run (the module docstring lists its fields).

    Args:
        result: what the algorithm returned.
        game, spec, variant: the scenario (its catalogue name, e.g. "intersection", and φk).
        seed: the run's seed.
        settings: the keyword arguments the algorithm was called with.
        algorithm: the record's algorithm name (default: ``result.algorithm``).
        evaluation: the returned policy's evaluation (``marl_spec.evaluation.Evaluation``), or None.
        evaluation_time: its seconds; evaluation_note: why it is not the exact one, if it is not.
        wall_time, cpu_time: seconds of the whole run (default: the algorithm's alone).
        include_policy: keep the policy (``marl-search run``: yes; benchmark records: no).
    """
    record = record_identity(
        game=game, spec=spec, variant=variant, algorithm=algorithm or result.algorithm, seed=seed, settings=settings
    )
    record.update(run_summary(result))
    record["specs"] = dict(result.specs)
    record.update(welfare=None, scores=None, epsilon_min=None, epsilon_min_method=None)
    if evaluation is not None:
        if evaluation_note:
            record["evaluation_note"] = evaluation_note
        record.update(
            welfare=evaluation.welfare, scores=evaluation.scores, best_response=evaluation.best_response,
            epsilon_min=evaluation.epsilon_min, epsilon_min_method=evaluation.method, evaluation_time=evaluation_time,
            evaluation_samples=evaluation.samples,
        )
    elif not result.found:
        record["welfare_estimate_of_best_candidate"] = float(result.welfare)
    record["wall_time"] = float(result.wall_time if wall_time is None else wall_time)
    record["cpu_time"] = float(result.cpu_time if cpu_time is None else cpu_time)
    own = result.to_json(include_policy=include_policy)
    shared = {"found", "status", "version", "game", "specs", "seed", "algorithm", "stats", *_IN_RECORD_AS}
    record.update({k: v for k, v in own.items() if k not in shared and k not in record})
    return record


def record_scenario(data: Mapping[str, Any]) -> tuple[str, int, str | None]:
    """(game, spec number k, variant) of a result record, each of its own kind.

    Raises:
        ValueError: naming the field that is missing or of the wrong kind (a spec ``true``,
            ``1.9`` or ``null`` is no spec number).
    """
    missing = [k for k in ("game", "spec") if k not in data]
    if missing:
        raise ValueError(f"the result JSON has no {', '.join(missing)} field(s); was it written by marl-search run?")
    game, k, variant = data["game"], data["spec"], data.get("variant")
    if not isinstance(game, str) or not game:
        raise ValueError(f"the result JSON's game field must be a game name, got {shown(game)}")
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise ValueError(f"the result JSON's spec field must be the spec number k (an integer >= 1), got {shown(k)}")
    if variant is not None and not isinstance(variant, str):
        raise ValueError(f"the result JSON's variant field must be a variant name or null, got {shown(variant)}")
    return game, k, variant
