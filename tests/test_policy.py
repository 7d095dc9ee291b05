"""The optional policy capabilities of ``marl_spec.policy``: declared as Protocols, found by ``isinstance``.

The built-in policies declare what they offer, and no module of marl_spec looks a capability up
by name (``getattr``/``hasattr`` with a capability's member name): the Protocols are the one
place where the members are written down.
"""

from __future__ import annotations

import ast
from collections.abc import Hashable
from pathlib import Path
from typing import Any

import pytest

import marl_spec
from marl_spec.learning.policies import PathPolicy
from marl_spec.nash.nash_policy import NashPolicy
from marl_spec.policy import (
    BatchedNextMemories,
    IndexablePolicy,
    IndexedPolicy,
    LumpedNextMemories,
    PunishedMemory,
    ReadsNext,
    ReportsDeviator,
    TimelessMemory,
    TracksRewardMachines,
    memory_is_timeless,
)
from marl_spec.search.planned_policy import IndexedPlan, PlannedPolicy

CAPABILITIES = [
    TimelessMemory, BatchedNextMemories, LumpedNextMemories, TracksRewardMachines,
    PunishedMemory, ReadsNext, IndexedPolicy, IndexablePolicy, ReportsDeviator,
]


def _members(protocol: type) -> set[str]:
    return {n for n in vars(protocol) if not n.startswith("_")} | set(getattr(protocol, "__annotations__", {}))


def test_the_built_in_policies_declare_their_capabilities() -> None:
    for method_only in (BatchedNextMemories, LumpedNextMemories, ReportsDeviator):
        assert issubclass(NashPolicy, method_only)
    assert NashPolicy.memory_ignores_time is True and callable(NashPolicy.reward_machine_state)
    assert issubclass(PathPolicy, ReadsNext) and not issubclass(PathPolicy, IndexablePolicy)
    assert issubclass(PlannedPolicy, IndexablePolicy) and issubclass(PlannedPolicy, PunishedMemory)
    assert not issubclass(PathPolicy, LumpedNextMemories) and not issubclass(PlannedPolicy, ReadsNext)
    for cls in (NashPolicy, PathPolicy, PlannedPolicy):
        assert cls.memory_ignores_time is True
    assert {"num_memories", "first", "action", "advance", "memory"} <= _members(IndexedPolicy)
    assert all(callable(getattr(IndexedPlan, m)) for m in ("first", "action", "advance", "memory"))


class _Bare:
    """A policy object with no optional member."""

    def next_memory(self, memory: Hashable, state: Any, joint_action: Any, next_state: Any, t: int) -> Hashable:
        return memory


@pytest.mark.parametrize(("flag", "expected"), [(None, False), (False, False), (True, True)])
def test_memory_is_timeless_only_when_declared_true(flag: bool | None, expected: bool) -> None:
    policy = _Bare()
    if flag is not None:
        policy.memory_ignores_time = flag  # type: ignore[attr-defined]
    assert memory_is_timeless(policy) is expected
    assert isinstance(policy, TimelessMemory) is (flag is not None)
    assert not any(isinstance(policy, p) for p in CAPABILITIES if p is not TimelessMemory)


def test_tracking_reward_machines_needs_both_members() -> None:
    policy = _Bare()
    policy.machines = []  # type: ignore[attr-defined]
    assert not isinstance(policy, TracksRewardMachines)
    policy.reward_machine_state = lambda memory, j: 0  # type: ignore[attr-defined]
    assert isinstance(policy, TracksRewardMachines)


def _probes(tree: ast.AST, names: set[str]) -> list[tuple[int, str]]:
    """(line, name) of every ``getattr(x, "name", ...)`` / ``hasattr(x, "name")`` with a name in ``names``."""
    found = []
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("getattr", "hasattr")
                and len(node.args) >= 2 and isinstance(node.args[1], ast.Constant) and node.args[1].value in names):
            found.append((node.lineno, str(node.args[1].value)))
    return found


def test_no_capability_is_probed_by_name() -> None:
    names = set().union(*(_members(p) for p in CAPABILITIES)) - {"action", "advance", "first", "memory", "machines"}
    root = Path(marl_spec.__file__).parent
    offenders = [
        f"{path.relative_to(root.parent)}:{line} {name}"
        for path in sorted(root.rglob("*.py"))
        for line, name in _probes(ast.parse(path.read_text(encoding="utf-8")), names)
    ]
    assert not offenders, "capabilities looked up by name (use isinstance with marl_spec.policy's Protocols): " + (
        ", ".join(offenders))


def test_the_probe_scan_sees_a_probe() -> None:
    tree = ast.parse('x = getattr(policy, "read_next", None)\ny = hasattr(policy, "indexed")')
    assert _probes(tree, {"read_next", "indexed"}) == [(1, "read_next"), (2, "indexed")]
