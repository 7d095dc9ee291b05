"""Rendered rollouts of a result's policy: load a result file, replay it, draw it, write it.

``render_rollout`` reads a result JSON, finds its scenario through ``marl_spec.scenarios``,
replays the policy (``replay.rollout``), draws one frame per state s₀ … s_H with the game's
renderer (``frames.render_frames``) and writes a GIF, an MP4 or a PNG strip (``video``).
The built-in games' renderers live beside the games (``games/<name>/render.py``); other games
plug in through their scenario catalogue's ``renderer(name)`` or ``register_renderer``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..policy import JointPolicy
from ..types import AgentID
from .common import load_policy_record, load_result
from .frames import FrameRenderer, RenderedRollout, make_renderer, register_renderer, render_frames
from .replay import NOT_SATISFIED, PENDING, SATISFIED, VIOLATED, Rollout, check_deviation, rollout
from .video import check_writer, write_frames

__all__ = [
    "Rollout",
    "RenderedRollout",
    "FrameRenderer",
    "rollout",
    "render_rollout",
    "render_frames",
    "write_frames",
    "register_renderer",
    "SATISFIED",
    "VIOLATED",
    "PENDING",
    "NOT_SATISFIED",
]


@dataclass
class _Loaded:
    scenario: Any
    policy: JointPolicy
    data: dict[str, Any] = field(default_factory=dict)


def _load(result: str | os.PathLike[str] | Mapping[str, Any]) -> _Loaded:
    data, scenario, policy = load_policy_record(result, use="render")
    return _Loaded(scenario, policy, data)


def render_rollout(
    result: str | os.PathLike[str] | Mapping[str, Any],
    *,
    out: str | os.PathLike[str] | None = None,
    seed: int = 0,
    deviate: AgentID | int | None = None,
    deviation_step: int = 0,
    deviation_action: int | None = None,
    fps: float = 2.0,
    select: Sequence[int] | None = None,
    columns: int = 7,
) -> RenderedRollout:
    """Replay a result's policy in its game and draw it.

    Args:
        result: a result JSON (path or loaded dict) with ``game``, ``spec``, ``variant`` and ``policy``.
        out: write the animation here (``.gif``, ``.mp4`` — the ``video`` extra — or a ``.png`` strip); None only returns frames.
        seed: the replay's seed.
        deviate: an agent (id or index) that deviates (see ``rollout``).
        deviation_step: the step from which it deviates.
        deviation_action: a fixed action it plays from then on (default: its exact best response).
        fps: frames per second of an animation.
        select: the frame indices to write (default all; frames are always all returned).
        columns: frames per row of a PNG strip.

    Returns:
        The H + 1 frames, the replay and the file written.

    Raises:
        DependencyNotInstalled: a drawing library the game or ``out`` needs is missing (checked
            before the replay).

    Example (after ``marl-search run intersection --spec 4 --out res.json``)::

        render_rollout("res.json", out="rollout.gif", deviate="agent_1", deviation_step=1)
    """
    from ..run_result import record_scenario
    from ..scenarios import find_scenario
    from ..validation import check_seed

    check_seed(seed)
    data = load_result(result)
    game = find_scenario(*record_scenario(data)).game
    # every argument before the policy loads (seconds for a large one), any drawing library and the replay
    check_deviation(game, [str(a) for a in game.possible_agents], deviate=deviate, deviation_step=deviation_step,
                    deviation_action=deviation_action)
    last = int(game.horizon)
    if select is not None and any(isinstance(k, bool) or not 0 <= k <= last for k in select):
        raise ValueError(f"frames {', '.join(str(k) for k in select if not 0 <= k <= last)} out of range: the replay "
                         f"has frames 0..{last} (H = {last})")
    loaded = _load(data)
    sc = loaded.scenario
    renderer = make_renderer(sc.game, sc.specs, _short_title(loaded.data))  # a missing extra fails here ...
    if out is not None:
        check_writer(out)  # ... or here, before the replay
    replay = rollout(sc.game, sc.specs, loaded.policy, seed=seed, deviate=deviate,
                     deviation_step=deviation_step, deviation_action=deviation_action)
    rendered = render_frames(sc.game, sc.specs, replay, renderer=renderer)
    if out is not None:
        rendered.path = write_frames(rendered.frames, out, fps=fps, select=select, columns=columns)
    return rendered


def _short_title(data: Mapping[str, Any]) -> str:
    name = str(data.get("game")).replace("-", " ").replace("_", " ").title()
    head = f"{name} phi{data.get('spec')}"
    welfare = data.get("exact", {}).get("welfare", data.get("welfare")) if isinstance(data.get("exact"), dict) else data.get("welfare")
    if isinstance(welfare, (int, float)):
        head += f"  (welfare {welfare:.2f})"
    return head
