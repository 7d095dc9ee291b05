"""Plan extraction: the distinct root options as ``PlannedPolicy`` objects.

A root option's plan is its joint action at every plan node: option 0 of each node of layers
1 … H − 1 the plan can reach, and the other options its exceptions lead to; the policy stores
that as tables (``PlanTables``) keyed by (t, s, q⃗, option).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ...markov.empirical import EmpiricalGame
from ...types import AgentID
from ..planned_policy import PlannedPolicy, PlanTables
from .backup import Options
from .config import PlannerConfig
from .reachability import Layer

__all__ = ["PlannedCandidate", "extract_candidates"]


@dataclass
class PlannedCandidate:
    """One planned candidate: its policy and its values on M̃ as the planner computed them."""

    policy: PlannedPolicy
    target: str
    scores: dict[str, float]
    welfare: float
    rank: int = 0
    stats: dict[str, Any] = field(default_factory=dict)


def extract_candidates(
    model: EmpiricalGame,
    agents: list[AgentID],
    layers: list[Layer],
    options: list[Options],
    targets: Sequence[tuple[int, float] | None],
    config: PlannerConfig,
    stats: dict[str, Any],
) -> list[PlannedCandidate]:
    """Distinct root options as PlannedPolicy objects, best objective (the planner's pessimistic
    discounted welfare) first, then best welfare on M̃."""
    root = options[0]
    assert root.values is not None and root.canon is not None and root.objective is not None
    objective, values = root.objective[0], root.values[0]
    order = sorted(
        (o for o in range(len(targets)) if root.valid[0, o]),
        key=lambda o: (-round(float(objective[o]), 12), -round(float(values[o].sum()), 12), o),
    )
    out: list[PlannedCandidate] = []
    seen: set[tuple[float, ...]] = set()
    for o in order:
        key = tuple(np.round(root.values[0, o], 9).tolist())
        if key in seen:
            continue
        seen.add(key)
        tgt = targets[o]
        desc = "best welfare" if tgt is None else f"best welfare with J[{agents[tgt[0]]}] ≥ {tgt[1]:g}"
        tables = _plan_tables(model, layers, options, int(root.canon[0, o]))
        policy = PlannedPolicy(agents, model.joint_actions, tables, default=0, description=desc)
        scores = {str(a): float(v) for a, v in zip(agents, root.values[0, o])}
        out.append(
            PlannedCandidate(
                policy=policy, target=desc, scores=scores, welfare=float(np.mean(root.values[0, o])),
                rank=len(out), stats=dict(stats),
            )
        )
        if len(out) >= config.max_candidates:
            break
    return out


def _plan_tables(model: EmpiricalGame, layers: list[Layer], options: list[Options], root_option: int) -> PlanTables:
    """The plan of one (canonical) root option as the policy's tables.

    Plan nodes: the root, option 0 of every node of layers 1 … H − 1 that has one (should the real
    game produce a successor the plan's joint action never produced in M̃, the plan goes on at that
    node's option 0 if M̃ knows the node), and every other option an exception leads to.
    """
    horizon = model.horizon
    num_o = options[0].valid.shape[1]
    empty = np.zeros(0, dtype=np.int64)
    # pass 1: per layer, the nodes of the node table and the extra (node, option ≠ 0) plan nodes
    nodes_t: list[npt.NDArray[np.int64]] = []
    extras_t: list[npt.NDArray[np.int64]] = []  # sorted codes node · O + option
    act0_t: list[npt.NDArray[np.int64]] = []
    exc_t: list[npt.NDArray[np.bool_]] = []  # which exceptions of the layer belong to plan nodes
    extras = np.array([root_option], dtype=np.int64) if root_option != 0 else empty
    for t in range(horizon):
        opt = options[t]
        assert opt.action is not None and opt.exc_owner is not None and opt.exc_child is not None
        assert opt.exc_option is not None
        nodes = np.array([0], dtype=np.int64) if t == 0 else np.nonzero(opt.valid[:, 0])[0]
        nodes = np.union1d(nodes, extras // num_o) if len(extras) else nodes
        act0 = np.where(opt.valid[nodes, 0], opt.action[nodes, 0], -1)
        owners = np.concatenate([nodes[act0 >= 0] * num_o, extras])
        sel = np.isin(opt.exc_owner, owners) if t + 1 < horizon else np.zeros(len(opt.exc_owner), dtype=bool)
        nodes_t.append(nodes)
        extras_t.append(extras)
        act0_t.append(act0)
        exc_t.append(sel)
        extras = np.unique(opt.exc_child[sel] * num_o + opt.exc_option[sel])
    # pass 2: plan ids (the node table's rows, then the extras) and the exceptions by plan id
    offsets = np.concatenate([[0], np.cumsum([len(x) for x in nodes_t])]).astype(np.int64)
    ext_start = int(offsets[-1]) + np.concatenate([[0], np.cumsum([len(x) for x in extras_t])]).astype(np.int64)
    extra_node, extra_option, extra_action, e_plan, e_state, e_opt = [], [], [], [], [], []
    for t in range(horizon):
        opt = options[t]
        nodes, extras = nodes_t[t], extras_t[t]
        ext_i, ext_o = extras // num_o, extras % num_o
        extra_node.append(offsets[t] + np.searchsorted(nodes, ext_i))
        extra_option.append(ext_o)
        extra_action.append(opt.action[ext_i, ext_o])  # type: ignore[index]
        sel = exc_t[t]
        owner = opt.exc_owner[sel]  # type: ignore[index]
        i, o = owner // num_o, owner % num_o
        e_plan.append(
            np.where(o == 0, offsets[t] + np.searchsorted(nodes, i), ext_start[t] + np.searchsorted(extras, owner))
        )
        e_state.append(layers[t + 1].s[opt.exc_child[sel]])  # type: ignore[index]
        e_opt.append(opt.exc_option[sel])  # type: ignore[index]
    cat = np.concatenate
    node_state = cat([layers[t].s[nodes_t[t]] for t in range(horizon)])
    exc_plan, exc_state, exc_opt = cat(e_plan).astype(np.int64), cat(e_state).astype(np.int64), cat(e_opt)
    order = np.lexsort((exc_state, exc_plan))
    used = np.unique(np.concatenate([node_state, exc_state]))
    remap = np.full(model.num_states, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    root = 0 if root_option == 0 else int(ext_start[0])
    return PlanTables(
        states=[model.states[s] for s in used.tolist()],
        root=root,
        node_offsets=offsets.tolist(),
        node_state=remap[node_state].tolist(),
        node_q=cat([layers[t].code[nodes_t[t]] for t in range(horizon)]).tolist(),
        node_next_q=cat([layers[t].next_code[nodes_t[t]] for t in range(horizon)]).tolist(),  # type: ignore[index]
        node_action=cat(act0_t).tolist(),
        extra_node=cat(extra_node).tolist(), extra_option=cat(extra_option).tolist(),
        extra_action=cat(extra_action).tolist(),
        exception_plan=exc_plan[order].tolist(), exception_state=remap[exc_state[order]].tolist(),
        exception_option=exc_opt[order].tolist(),
    )
