"""Finite-state joint policies: the interface every algorithm returns and every evaluator reads.

A ``JointPolicy`` has a memory that carries everything it needs. Convention (the same as
the reward machines'): ``initial_memory()`` has read nothing; ``action_distribution(m, s_t, t)``
reads s_t (when m is the initial memory) and returns a distribution over joint actions
(tuples in ``agents`` order); ``next_memory(m, s_t, a_t, s_{t+1}, t)`` is the memory having
read s₀ … s_{t+1}. An outside evaluator can therefore compute exact values by dynamic
programming over (state, memory, t).

Serialized policies carry a ``"type"``; every policy class registers its loader under that
name (``register_policy``), and ``policy_from_json`` is a lookup in that registry. A type
whose module has not been imported yet can be named beforehand (``defer_policy_types``: the
package face does so for the built-in ones); it is imported when first loaded.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Hashable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Protocol, TypeVar, runtime_checkable

if TYPE_CHECKING:
    import numpy as np

from .errors import PolicyFormatError
from .jsonio import MAX_JSON_DEPTH, json_depth_exceeds
from .types import AgentID, EnvState, JointActionTuple

__all__ = [
    "INITIAL_MEMORY", "JointPolicy", "DeterministicPolicy", "as_tuple", "sample_from",
    "register_policy", "policy_from_json", "policy_types", "check_policy_specs",
    "TimelessMemory", "BatchedNextMemories", "LumpedNextMemories", "TracksRewardMachines", "memory_is_timeless",
    "PunishedMemory", "ReadsNext", "IndexedPolicy", "IndexablePolicy", "ReportsDeviator",
]

INITIAL_MEMORY: tuple[Any, ...] = ("init",)
"""The memory of a policy that has read nothing yet."""


@runtime_checkable
class JointPolicy(Protocol):
    """A finite-state joint policy.

    Optional capabilities, each a Protocol of its own that the exact evaluator
    (``marl_spec.evaluation``) and the certificate's robust DP (``marl_spec.certificate.robust_dp``)
    test with ``isinstance`` to share work (a policy without them is evaluated and certified all
    the same, with the same values): ``TimelessMemory``, ``BatchedNextMemories``,
    ``LumpedNextMemories`` and ``TracksRewardMachines``.
    """

    agents: list[AgentID]

    def initial_memory(self) -> Hashable:
        """The memory before anything has been read."""
        ...

    def action_distribution(self, memory: Hashable, state: EnvState, t: int) -> Mapping[JointActionTuple, float]:
        """The distribution over joint actions (tuples in ``agents`` order) after reading s_t = ``state``."""
        ...

    def next_memory(
        self, memory: Hashable, state: EnvState, joint_action: Mapping[AgentID, int] | Sequence[int], next_state: EnvState, t: int
    ) -> Hashable:
        """The memory after reading s_t, the joint action a_t and s_{t+1}."""
        ...

    def sample(self, memory: Hashable, state: EnvState, t: int, rng: np.random.Generator) -> dict[AgentID, int]:
        """One joint action ``{agent: action}`` drawn from ``action_distribution`` with ``rng``."""
        ...

    def to_json(self) -> dict[str, Any]:
        """Plain JSON that ``policy_from_json`` reads back."""
        ...


@runtime_checkable
class DeterministicPolicy(Protocol):
    """A deterministic finite-state joint policy σ whose memory update α ignores the action (§6.5.1).

    This is what VERIFYNASH runs on the estimated model (``nash.punishment.support_graph``) and
    what π ⋈ τ follows while nobody deviates: π_ρ of §6.4.3 (``learning.policies.PathPolicy``)
    and any other candidate policy with these methods.

    Optional capabilities, each a Protocol of its own: ``PunishedMemory`` (read by ``NashPolicy``),
    ``ReadsNext`` and ``IndexablePolicy`` (read by ``nash.punishment.support_graph``).
    """

    agents: list[AgentID]
    joint_actions: list[JointActionTuple]

    def initial_memory(self) -> Hashable:
        """The memory before s₀ has been read."""
        ...

    def read_first(self, memory: Hashable, state: EnvState) -> Hashable:
        """The memory after reading ``state`` if ``memory`` is the initial memory (else ``memory``)."""
        ...

    def action_index(self, memory: Hashable, state: EnvState) -> int:
        """σ(s, m) as an index into ``joint_actions``."""
        ...

    def action(self, memory: Hashable, state: EnvState) -> JointActionTuple:
        """σ(s, m) as a joint-action tuple."""
        ...

    def advance(self, memory: Hashable, state: EnvState, next_state: EnvState) -> Hashable:
        """α(m, s, s'): the memory after reading ``next_state``."""
        ...

    def to_json(self) -> dict[str, Any]:
        """Plain JSON that ``policy_from_json`` reads back."""
        ...


@runtime_checkable
class TimelessMemory(Protocol):
    """A policy that says whether ``next_memory`` depends on t: where ``memory_ignores_time`` is
    True, the evaluators share the successors of a node across time steps."""

    memory_ignores_time: bool


@runtime_checkable
class BatchedNextMemories(Protocol):
    """``next_memory`` for several next states of one (memory, state, joint action) at once."""

    def next_memories(
        self, memory: Hashable, state: EnvState, joint_action: Sequence[int], next_states: Sequence[EnvState], t: int
    ) -> list[Hashable]:
        """The same as ``[next_memory(memory, state, joint_action, s2, t) for s2 in next_states]``, faster."""
        ...


@runtime_checkable
class LumpedNextMemories(Protocol):
    """``next_memories`` up to memories that no single agent's values tell apart.

    Its values (an agent's J along the policy's own run, its best deviation against the others)
    are those of ``next_memories``; the robust DP and the exact evaluator's values use it to keep
    fewer nodes (``NashPolicy`` drops the punishers' reward-machine states once someone has
    deviated). Not for looking up the nodes of memories met in play.
    """

    def lumped_next_memories(
        self, memory: Hashable, state: EnvState, joint_action: Sequence[int], next_states: Sequence[EnvState], t: int
    ) -> list[Hashable]:
        """Like ``next_memories``, with memories no one-deviator value tells apart returned as one."""
        ...


@runtime_checkable
class TracksRewardMachines(Protocol):
    """A policy whose memory tracks the state of every agent's reward machine ℛ_j.

    Where ``machines[j]`` is the very machine being evaluated, the DPs keep one value per node
    instead of one per state of ℛ_j.
    """

    machines: Sequence[Any]
    """ℛ_j per agent (``spectrl.reward_machine.RewardMachine``), in ``agents`` order."""

    def reward_machine_state(self, memory: Hashable, j: int) -> int:
        """The state of ℛ_j that ``memory`` has read (before the current state)."""
        ...


@runtime_checkable
class PunishedMemory(Protocol):
    """A deterministic policy that says which memory π ⋈ τ keeps for it once somebody has deviated
    (without it: the memory frozen where the deviation happened; see ``NashPolicy``)."""

    def punished_memory(self, memory: Hashable) -> Hashable:
        """The memory kept from the deviation on, given the memory at the deviation."""
        ...


@runtime_checkable
class ReadsNext(Protocol):
    """A deterministic policy whose α needs no current state once that state has been read."""

    def read_next(self, memory: Hashable, next_state: EnvState) -> Hashable:
        """α for a memory that has read its state already: the memory after reading ``next_state``."""
        ...


@runtime_checkable
class IndexedPolicy(Protocol):
    """σ and α of a deterministic policy in array operations, over the indices of a list of
    states and integer memory ids 0 … ``num_memories`` − 1."""

    num_memories: int

    def first(self, s: int) -> int:
        """The memory id after reading state index ``s`` from the initial memory (``read_first``)."""
        ...

    def action(self, m: np.ndarray, s: np.ndarray) -> np.ndarray:
        """σ's joint-action index per (memory id, state index) (``action_index``)."""
        ...

    def advance(self, m: np.ndarray, s: np.ndarray, s2: np.ndarray) -> np.ndarray:
        """α: the memory id after reading state index ``s2`` from (memory id, state index ``s``)."""
        ...

    def memory(self, mid: int) -> Hashable:
        """The policy memory of id ``mid``."""
        ...


@runtime_checkable
class IndexablePolicy(Protocol):
    """A deterministic policy that answers for whole arrays at once (``PlannedPolicy`` does,
    with ``search.planned_policy.IndexedPlan``)."""

    def indexed(self, states: Sequence[EnvState]) -> IndexedPolicy:
        """σ and α over the indices of ``states``."""
        ...


@runtime_checkable
class ReportsDeviator(Protocol):
    """A joint policy whose memory records who deviated first (``NashPolicy``)."""

    def deviator(self, memory: Hashable) -> AgentID | None:
        """The earliest deviator recorded in ``memory`` (None while nobody has deviated)."""
        ...


def memory_is_timeless(policy: object) -> bool:
    """Whether ``policy`` declares that its ``next_memory`` ignores t (``TimelessMemory``)."""
    return isinstance(policy, TimelessMemory) and bool(policy.memory_ignores_time)


def as_tuple(agents: Sequence[AgentID], joint_action: Mapping[AgentID, int] | Sequence[int]) -> JointActionTuple:
    """A joint action as a tuple in ``agents`` order (accepts a dict or a sequence)."""
    if isinstance(joint_action, Mapping):
        return tuple(int(joint_action[a]) for a in agents)
    return tuple(int(a) for a in joint_action)


def sample_from(dist: Mapping[JointActionTuple, float], rng: np.random.Generator) -> JointActionTuple:
    """One joint action drawn from ``dist`` with ``rng`` (no draw when it is a point mass)."""
    items = list(dist.items())
    if len(items) == 1:
        return items[0][0]
    import numpy as np

    probs = np.array([p for _, p in items])
    k = int(rng.choice(len(items), p=probs / probs.sum()))
    return items[k][0]


P = TypeVar("P", bound=type)

_REGISTRY: dict[str, Callable[[Mapping[str, Any], Any], Any]] = {}
_DEFERRED: dict[str, str] = {}

def register_policy(cls: P) -> P:
    """Class decorator: ``policy_from_json`` loads ``{"type": cls.json_type, ...}`` with ``cls.from_json``.

    Raises:
        ValueError: another class already registered the same ``json_type``.
    """
    name = cls.json_type  # type: ignore[attr-defined]
    known = _REGISTRY.get(name)
    if known is not None and getattr(known, "__self__", None) is not cls:
        raise ValueError(f"policy type {name!r} is already registered by {known!r}")
    _REGISTRY[name] = cls.from_json  # type: ignore[attr-defined]
    return cls


def defer_policy_types(modules: Mapping[str, str]) -> None:
    """Name policy types before their modules are imported: ``json_type`` → the module (absolute
    name) whose import registers it. ``policy_from_json`` imports the module on first use."""
    _DEFERRED.update(modules)


def policy_types() -> list[str]:
    """The ``"type"`` names ``policy_from_json`` loads: the registered ones and those deferred (the
    package face ``marl_spec`` defers the built-in policy classes, so they are always known)."""
    return sorted(set(_REGISTRY) | set(_DEFERRED))


def policy_from_json(data: Mapping[str, Any], predicates: Any, *, specs: Any = None) -> Any:
    """Load any registered policy from its ``to_json`` output (``PathPolicy``, ``NashPolicy``, ``TimedPolicy``, …).

    Args:
        data: the policy's JSON object (``result_json["policy"]`` of a result file), or a whole
            result record holding one under ``"policy"``.
        predicates: the game, or its predicate registry: stored predicates and specs are text,
            re-resolved by name on load, so the game must be configured as when it was saved.
            When it is a game that validates states (``policy_schema.StateValidation``), every
            state the policy holds must be one of the game's.
        specs: the specs (agent → spec or spec text, or one per agent in order) the policy is
            to be played for: a policy that records its specs (NashPolicy, TimedPolicy) must have
            been computed for these (a φ4 policy is no policy for φ1).

    Returns:
        The policy, in the ``JointPolicy`` interface.

    Raises:
        PolicyFormatError: not a policy, an unknown ``"type"``, another format version, a
            malformed entry, an altered file or one nested more than ``MAX_JSON_DEPTH`` levels
            deep; the message names the JSON path.
        SpecError: stored predicate or spec text that does not parse against ``predicates``.

    Example (``sc`` a scenario, ``result`` a ``SearchResult``)::

        policy = policy_from_json(result.to_json()["policy"], sc.game, specs=sc.specs)
    """
    from .policy_schema import check_policy_json

    if json_depth_exceeds(data):  # before any recursive walk (checksum, states as tuples)
        raise PolicyFormatError("policy", f"policy: nested more than {MAX_JSON_DEPTH} levels deep")
    if isinstance(data, Mapping) and "type" not in data and "policy" in data:  # a whole result record
        if not isinstance(data["policy"], Mapping):
            raise PolicyFormatError("policy", f"the result record holds no policy (status {data.get('status', '?')!r})")
        data = data["policy"]
    for module in sorted(set(_DEFERRED.values())):  # every deferred type: its loader and its schema
        importlib.import_module(module)  # (a NashPolicy's schema check reads the type of its π)
    _DEFERRED.clear()
    kind = data.get("type") if isinstance(data, Mapping) else None
    loader = _REGISTRY.get(kind) if isinstance(kind, str) else None
    if loader is None:
        check_policy_json(data, predicates)  # raises, naming what is wrong
        raise PolicyFormatError("policy.type", f"policy.type: unknown policy type {kind!r}; expected one of {', '.join(policy_types())}")
    if specs is not None:
        check_policy_specs(data, specs, predicates)
    return loader(data, predicates)


def check_policy_specs(data: Mapping[str, Any], specs: Any, predicates: Any) -> None:
    """The policy JSON ``data`` records the specs ``specs`` (agent → spec or text, or a sequence
    in agent order), compared as parsed specs (as text when ``predicates`` is None); nothing to
    compare when it records none.

    Raises:
        PolicyFormatError: ``policy.specs[i]``: the policy was computed for another spec.
        SpecError: a spec text does not parse against ``predicates``.
    """
    from .spectrl.parser import parse_spec

    stored = data.get("specs")
    if not isinstance(stored, list):
        return
    agents = list(specs) if isinstance(specs, Mapping) else None
    wanted = list(specs.values()) if isinstance(specs, Mapping) else list(specs)
    if len(stored) != len(wanted):
        raise PolicyFormatError("policy.specs", f"policy.specs: the policy is for {len(stored)} agents' specs, "
                                f"the game and specs given have {len(wanted)}")

    def canonical(spec: Any) -> str:  # as parsed when there are predicates to parse with, else as written
        return str(parse_spec(spec, predicates)) if isinstance(spec, str) and predicates is not None else str(spec)

    for i, (theirs, ours) in enumerate(zip(stored, wanted)):
        if not isinstance(theirs, str):
            raise PolicyFormatError(f"policy.specs[{i}]", f"policy.specs[{i}]: expected spec text, got {theirs!r:.60}")
        if theirs != str(ours) and canonical(theirs) != canonical(ours):
            who = f"{agents[i]}'s" if agents is not None else f"agent {i}'s"
            raise PolicyFormatError(
                f"policy.specs[{i}]", f"policy.specs[{i}]: the policy was computed for {who} spec {_cut(theirs)}, "
                f"not for {_cut(str(ours))}: load it with the scenario it was computed for",
            )


def _cut(text: str, limit: int = 100) -> str:
    return repr(text) if len(text) <= limit else repr(text[:limit]) + "…"
