"""Rendered rollouts of a result's policy (issue 5, item 1).

``rollout`` replays a ``JointPolicy`` in its game for H steps (optionally with one agent
deviating: its exact best response from ``marl_spec.evaluation.exact_best_response`` or a
fixed action), recording states, joint actions, each agent's satisfaction status and when
the policy's punishment started (``NashPolicy.deviator``). ``render_rollout`` draws it,
one frame per state s₀ … s_H, and writes a GIF, an MP4 or a PNG strip:

- Intersection: highway-env's intersection scene (its road network and renderer,
  offscreen with ``SDL_VIDEODRIVER=dummy``); each car sits on its road at a distance from
  the crossing given by its discrete position, in its agent colour. A legend panel under
  the scene gives the step, each agent's spec and whether it is satisfied yet.
- Single Lane and Gridworld: matplotlib frames (lane cells / the grid, agents as coloured
  markers, destinations and goal cells marked).

The scene part of an intersection frame is a function of the state alone (the step counter
and the legend live in the panel below ``RenderedRollout.scene_height``), so frames whose
states are equal have identical scenes.

Other games plug in with ``register_renderer(metadata_name, factory)``.
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Protocol

import numpy as np
import numpy.typing as npt

from ..errors import DependencyNotInstalled
from ..types import AgentID, EnvState
from ..scenarios import find_scenario
from ._common import agent_color, agent_color_hex, load_result, resolve_agent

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

logger = logging.getLogger(__name__)

Frame = npt.NDArray[np.uint8]

SATISFIED = "satisfied"
VIOLATED = "violated"
PENDING = "not yet"
NOT_SATISFIED = "not satisfied"


@dataclass(frozen=True)
class Rollout:
    """One replayed trajectory s₀ … s_H of a joint policy.

    Attributes:
        agents: the agents, in joint-action order.
        states: s₀ … s_H.
        actions: a₀ … a_{H−1} (tuples in ``agents`` order; the deviator's entry is what it played).
        planned: the policy's own joint action at each step (differs from ``actions`` where the
            deviator deviated).
        status: per state s_t, agent → ``SATISFIED`` / ``VIOLATED`` / ``PENDING`` for the prefix s₀ … s_t.
        punished: per state s_t, the deviator the policy has detected so far (None before).
        deviator: the agent that deviated in this replay (None for an on-policy replay).
        deviation_step: the first step at which it departed from the policy.
        mode: ``"policy"``, ``"best-response"`` or ``"action <a>"``.
        seed: the replay's seed.
    """

    agents: tuple[AgentID, ...]
    states: tuple[EnvState, ...]
    actions: tuple[tuple[int, ...], ...]
    planned: tuple[tuple[int, ...], ...]
    status: tuple[dict[str, str], ...]
    punished: tuple[AgentID | None, ...]
    deviator: AgentID | None = None
    deviation_step: int | None = None
    mode: str = "policy"
    seed: int = 0

    @property
    def horizon(self) -> int:
        return len(self.actions)


@dataclass
class RenderedRollout:
    """The frames of a rendered rollout (and where they were written).

    Attributes:
        frames: one RGB ``uint8`` array (height × width × 3) per state s₀ … s_H.
        rollout: the replayed trajectory.
        scene_height: rows ``[0, scene_height)`` of a frame show the scene only (a function of
            the state); the rows below are the legend panel.
        path: the file written, if any.
        landmarks: named pixels of the scene (``"crossing"``: the centre of the Intersection).
    """

    frames: list[Frame]
    rollout: Rollout
    scene_height: int
    path: Path | None = None
    landmarks: dict[str, tuple[int, int]] = field(default_factory=dict)

    def scene(self, t: int) -> Frame:
        """The scene part of frame t."""
        return self.frames[t][: self.scene_height]


class FrameRenderer(Protocol):
    """Draws the frames of one game (created per rollout by a registered factory)."""

    scene_height: int

    def frame(self, rollout: Rollout, t: int) -> Frame: ...


_RENDERERS: dict[str, Callable[[Any, Mapping[AgentID, Any], str], FrameRenderer]] = {}


def register_renderer(name: str, factory: Callable[[Any, Mapping[AgentID, Any], str], FrameRenderer]) -> None:
    """Register ``factory(game, specs, title) -> FrameRenderer`` for games whose
    ``metadata["name"]`` is ``name``."""
    _RENDERERS[name] = factory


def _components(state: Any) -> tuple[Any, ...]:
    """A tabular game's snapshot as the tuple of its agents' components."""
    return tuple(state)


# --- the replay ------------------------------------------------------------------------------


def _status(rm: Any, q_after: int, final: bool) -> str:
    if rm.is_accepting(q_after):
        return SATISFIED
    if rm.dead is not None and q_after == rm.dead:
        return VIOLATED
    return NOT_SATISFIED if final else PENDING


def rollout(
    game: Any,
    specs: Mapping[AgentID, Any],
    policy: Any,
    *,
    seed: int = 0,
    deviate: AgentID | int | None = None,
    deviation_step: int = 0,
    deviation_action: int | None = None,
    horizon: int | None = None,
) -> Rollout:
    """Replay ``policy`` in ``game`` for H steps.

    Args:
        game: a restorable game (``reset``/``step``/``snapshot``).
        specs: agent → specification (for the satisfaction status and best responses).
        policy: a ``JointPolicy``.
        seed: seeds both the game (``reset(seed=...)``) and the policy's draws.
        deviate: an agent that deviates (id or index), or None.
        deviation_step: the step T from which it deviates.
        deviation_action: the action it plays at every step from T on; None plays its exact
            best response (``exact_best_response``) against the policy, with the first step
            forced off the policy (the best action other than the policy's), so that the
            deviation is visible even when the policy is already a best response.
        horizon: H (default ``game.horizon``).

    Raises:
        ValueError: an unknown agent, a negative step or an invalid action.
    """
    from ..spectrl.reward_machine import reward_machine

    agents = [str(a) for a in getattr(policy, "agents", game.possible_agents)]
    horizon = int(game.horizon if horizon is None else horizon)
    machines = {a: reward_machine(specs[a]) for a in agents}
    deviator = None if deviate is None else resolve_agent(str(deviate), agents)
    if deviation_step < 0:
        raise ValueError(f"deviation_step must be >= 0, got {deviation_step}")
    br = None
    if deviator is not None:
        i = agents.index(deviator)
        n_actions = int(game.action_space(deviator).n)
        if deviation_action is not None and not 0 <= int(deviation_action) < n_actions:
            raise ValueError(f"deviation_action must be in 0..{n_actions - 1} for {deviator}, got {deviation_action}")
        if deviation_action is None:
            from ..evaluation import exact_best_response

            br = exact_best_response(game, specs[deviator], policy, deviator, horizon=horizon)
    rng = np.random.default_rng(seed)
    game.reset(seed=seed)
    s = game.snapshot()
    memory = policy.initial_memory()
    qs = {a: machines[a].initial for a in agents}
    states, actions, planned, status, punished = [s], [], [], [], [None]
    first_dev: int | None = None

    def snapshot_status(final: bool) -> dict[str, str]:
        return {a: _status(machines[a], qs[a], final) for a in agents}

    deviator_of = getattr(policy, "deviator", None)
    for t in range(horizon):
        plan = policy.sample(memory, s, t, rng)
        plan_tuple = tuple(int(plan[a]) for a in agents)
        act = list(plan_tuple)
        if deviator is not None and t >= deviation_step:
            i = agents.index(deviator)
            if deviation_action is not None:
                act[i] = int(deviation_action)
            elif br is not None:
                q_dev = qs[deviator]
                if first_dev is None:
                    act[i] = br.action(t, s, memory, q_dev, exclude=plan_tuple[i])
                else:
                    act[i] = br.action(t, s, memory, q_dev, prefer=plan_tuple[i])
            if act[i] != plan_tuple[i] and first_dev is None:
                first_dev = t
        for a in agents:
            qs[a] = machines[a].transition(qs[a], s)
        status.append(snapshot_status(False))
        game.step(dict(zip(agents, act)))
        s2 = game.snapshot()
        memory = policy.next_memory(memory, s, tuple(act), s2, t)
        states.append(s2)
        actions.append(tuple(act))
        planned.append(plan_tuple)
        punished.append(deviator_of(memory) if callable(deviator_of) else None)
        s = s2
    # the status at s_t is the machine after reading s_0 .. s_t
    final_qs = {a: machines[a].transition(qs[a], s) for a in agents}
    status.append({a: _status(machines[a], final_qs[a], True) for a in agents})
    mode = "policy" if deviator is None else ("best-response" if deviation_action is None else f"action {deviation_action}")
    return Rollout(
        agents=tuple(agents),
        states=tuple(states),
        actions=tuple(actions),
        planned=tuple(planned),
        status=tuple(status),
        punished=tuple(punished),
        deviator=deviator,
        deviation_step=first_dev if deviator is not None else None,
        mode=mode,
        seed=seed,
    )


# --- frames ----------------------------------------------------------------------------------


def render_frames(game: Any, specs: Mapping[AgentID, Any], replay: Rollout, *, title: str = "") -> RenderedRollout:
    """Draw every frame of ``replay`` (one per state) with the game's registered renderer.

    Raises:
        ValueError: no renderer for this game.
    """
    name = str(getattr(game, "metadata", {}).get("name", type(game).__name__))
    factory = _RENDERERS.get(name)
    if factory is None:
        raise ValueError(f"no renderer for game {name!r}; known: {', '.join(sorted(_RENDERERS))}")
    renderer = factory(game, specs, title)
    frames = [renderer.frame(replay, t) for t in range(len(replay.states))]
    return RenderedRollout(frames, replay, renderer.scene_height, None, dict(getattr(renderer, "landmarks", {})))


def _legend_lines(replay: Rollout, specs: Mapping[AgentID, Any], t: int) -> tuple[str, list[tuple[int, str, str]]]:
    """(header, [(agent index, agent text, status)]) of the legend at step t."""
    header = f"step {t}/{replay.horizon}"
    if replay.deviator is not None:
        if replay.deviation_step is not None and t > replay.deviation_step:
            header += f"   {replay.deviator} deviated at step {replay.deviation_step} ({replay.mode})"
        elif replay.deviation_step is None:
            header += f"   {replay.deviator} never left the policy"
    punished = replay.punished[t]
    if punished is not None:
        header += f"   punishing {punished}"
    rows = []
    for i, agent in enumerate(replay.agents):
        rows.append((i, f"{agent}: {specs[agent]}", replay.status[t][str(agent)]))
    return header, rows


_STATUS_COLORS = {
    SATISFIED: (30, 140, 30),
    VIOLATED: (200, 30, 30),
    NOT_SATISFIED: (200, 30, 30),
    PENDING: (110, 110, 110),
}


class _IntersectionRenderer:
    """The Intersection drawn in highway-env's ``intersection-v0`` road network.

    Discrete position p of a car maps to a signed distance before the centre of the crossing:
    (p − 1)·``cell`` for p ≥ 1 (p = 1 is the crossing itself) and −``cell`` for p = 0
    (crossed, on the exit lane). Cars of the same road get fixed slots ``slot`` metres apart
    (behind the cell's front; ahead of it once crossed), so cars sharing a cell stay visible.
    NS cars come from the south and drive north, EW cars from the west and drive east.
    """

    cell = 16.0
    slot = 6.0
    routes: ClassVar[dict[str, tuple[tuple[str, str, int], ...]]] = {
        "NS": (("o0", "ir0", 0), ("ir0", "il2", 0), ("il2", "o2", 0)),
        "EW": (("o1", "ir1", 0), ("ir1", "il3", 0), ("il3", "o3", 0)),
    }

    def __init__(self, game: Any, specs: Mapping[AgentID, Any], title: str, size: int = 640) -> None:
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        try:
            import pygame
            from highway_env.envs.common.graphics import EnvViewer  # type: ignore[import-untyped]
            from highway_env.envs.intersection_env import (  # type: ignore[import-untyped]
                IntersectionEnv as HighwayIntersection,
            )
        except ImportError as exc:  # pragma: no cover - highway-env is a core dependency
            raise DependencyNotInstalled(f"rendering the Intersection needs highway-env ({exc}); pip install highway-env") from exc
        self.pygame = pygame
        self.game = game
        self.specs = specs
        self.title = title
        self.size = size
        roads = list(getattr(game, "roads", ()))
        self.roads = roads
        self.slots = [sum(1 for j in range(i) if roads[j] == roads[i]) for i in range(len(roads))]
        self.per_road = {r: roads.count(r) for r in set(roads)}
        starts = list(getattr(game, "starts", [1] * len(roads)))
        # the window: from the farthest start (west / south) to the farthest crossed slot (east / north)
        margin = 8.0
        before = max(self.distance(i, starts[i]) for i in range(len(roads))) + margin
        after = max(-self.distance(i, 0) for i in range(len(roads))) + margin
        before, after = max(before, 2 * self.cell), max(after, self.cell + margin)
        extent = before + after
        config = {
            "initial_vehicle_count": 0,
            "spawn_probability": 0.0,
            "controlled_vehicles": 1,
            "screen_width": size,
            "screen_height": size,
            "scaling": size / extent,
            "centering_position": [before / extent, after / extent],
            "offscreen_rendering": True,
            "show_trajectories": False,
        }
        self.env = HighwayIntersection(config=config, render_mode="rgb_array")
        self.env.reset(seed=0)
        self.env.controlled_vehicles = []
        self.env.road.vehicles = []
        self.viewer = EnvViewer(self.env)
        # highway-env disables drawing when SDL_VIDEODRIVER=dummy; offscreen surfaces draw fine
        self.viewer.enabled = True
        pygame.font.init()
        self.font = pygame.font.Font(None, 20)
        self.small = pygame.font.Font(None, 18)
        self.label_font = pygame.font.Font(None, 22)
        self.row_height = 22
        self.panel_height = 12 + self.row_height * (len(roads) + 1) + 6
        self.scene_height = size
        self._scenes: dict[EnvState, Frame] = {}
        surface = self.viewer.sim_surface
        surface.move_display_window_to(self.viewer.window_position())
        cx, cy = surface.vec2pix((0.0, 0.0))
        self.landmarks = {"crossing": (int(cx), int(cy))}

    def distance(self, i: int, pos: int) -> float:
        """Signed distance (m) of car i before the centre of the crossing."""
        slot = self.slots[i]
        if pos == 0:
            n = self.per_road[self.roads[i]]
            return -self.cell - (n - 1 - slot) * self.slot
        return (pos - 1) * self.cell + slot * self.slot

    def place(self, i: int, pos: int) -> tuple[npt.NDArray[np.float64], float]:
        """World position and heading of car i at discrete position ``pos``."""
        network = self.env.road.network
        incoming, straight, exit_ = (network.get_lane(index) for index in self.routes[self.roads[i]])
        half = straight.length / 2
        d = self.distance(i, pos)
        if d > half:
            lane, longitudinal = incoming, incoming.length - (d - half)
        elif d >= -half:
            lane, longitudinal = straight, half - d
        else:
            lane, longitudinal = exit_, -d - half
        return np.asarray(lane.position(longitudinal, 0.0), dtype=float), float(lane.heading_at(longitudinal))

    def pixel(self, i: int, pos: int) -> tuple[int, int]:
        """Pixel (x, y) of the centre of car i at ``pos`` in the scene."""
        world, _ = self.place(i, pos)
        surface = self.viewer.sim_surface
        surface.move_display_window_to(self.viewer.window_position())
        x, y = surface.vec2pix(world)
        return int(x), int(y)

    def scene(self, state: EnvState) -> Frame:
        cached = self._scenes.get(state)
        if cached is not None:
            return cached
        from highway_env.vehicle.kinematics import Vehicle  # type: ignore[import-untyped]

        road = self.env.road
        road.vehicles = []
        for i, pos in enumerate(_components(state)):
            position, heading = self.place(i, int(pos))
            vehicle = Vehicle(road, position, heading=heading, speed=0.0)
            vehicle.color = agent_color(i)
            road.vehicles.append(vehicle)
        self.viewer.display()
        surface = self.viewer.sim_surface
        for i, vehicle in enumerate(road.vehicles):
            x, y = surface.vec2pix(vehicle.position)
            text = self.label_font.render(str(i), True, (255, 255, 255), agent_color(i))
            offset = (14, -8) if self.roads[i] == "NS" else (-5, -26)
            surface.blit(text, (x + offset[0], y + offset[1]))
        caption = self.font.render(self.title, True, (255, 255, 255))
        surface.blit(caption, (8, 8))
        if hasattr(self.game, "collision") and self.game.collision(state):
            warn = self.label_font.render("COLLISION", True, (255, 255, 255), (200, 30, 30))
            surface.blit(warn, (8, 30))
        image = np.ascontiguousarray(self.viewer.get_image(), dtype=np.uint8)
        self._scenes[state] = image
        return image

    def panel(self, replay: Rollout, t: int) -> Frame:
        pygame = self.pygame
        panel = pygame.Surface((self.size, self.panel_height))
        panel.fill((250, 250, 250))
        header, rows = _legend_lines(replay, self.specs, t)
        panel.blit(self.font.render(header, True, (20, 20, 20)), (8, 8))
        for k, (i, text, status) in enumerate(rows):
            y = 8 + self.row_height * (k + 1)
            pygame.draw.rect(panel, agent_color(i), (8, y + 1, 14, 14))
            road = f" ({self.roads[i]})" if self.roads else ""
            status_img = self.small.render(status, True, _STATUS_COLORS[status])
            panel.blit(status_img, (self.size - status_img.get_width() - 8, y + 2))
            room = self.size - status_img.get_width() - 40
            label = text.replace(": ", f"{road}: ", 1)
            rendered = self.small.render(label, True, (20, 20, 20))
            while rendered.get_width() > room and len(label) > 8:
                label = label.removesuffix("...")[:-2] + "..."
                rendered = self.small.render(label, True, (20, 20, 20))
            panel.blit(rendered, (28, y + 2))
        data = pygame.surfarray.array3d(panel)
        return np.ascontiguousarray(np.moveaxis(data, 0, 1), dtype=np.uint8)

    def frame(self, replay: Rollout, t: int) -> Frame:
        return np.vstack([self.scene(replay.states[t]), self.panel(replay, t)])


class _MatplotlibRenderer:
    """Common part of the matplotlib frames: an Agg canvas (never a display) and the legend."""

    width_in = 8.0
    scene_in = 3.0
    dpi = 80

    def __init__(self, game: Any, specs: Mapping[AgentID, Any], title: str) -> None:
        try:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure
        except ImportError as exc:
            raise DependencyNotInstalled('matplotlib frames need matplotlib; pip install "marl-spec[viz]"') from exc
        self.Figure = Figure
        self.Canvas = FigureCanvasAgg
        self.game = game
        self.specs = specs
        self.title = title
        self.agents = list(game.possible_agents)
        self.legend_in = 0.3 * (len(self.agents) + 1) + 0.2
        self.scene_height = 0

    def draw_scene(self, ax: Any, state: EnvState) -> None:
        raise NotImplementedError

    def frame(self, replay: Rollout, t: int) -> Frame:
        height = self.scene_in + self.legend_in
        fig = self.Figure(figsize=(self.width_in, height), dpi=self.dpi)
        canvas = self.Canvas(fig)
        ax = fig.add_axes((0.04, self.legend_in / height, 0.92, (self.scene_in - 0.35) / height))
        self.draw_scene(ax, replay.states[t])
        ax.set_title(self.title, fontsize=10)
        header, rows = _legend_lines(replay, self.specs, t)
        line = 0.3 / height
        top = (self.legend_in - 0.1) / height
        fig.text(0.02, top - line * 0.5, header, fontsize=9, va="center")
        hex_status = {k: "#{:02x}{:02x}{:02x}".format(*v) for k, v in _STATUS_COLORS.items()}
        for k, (i, text, status) in enumerate(rows):
            y = top - line * (k + 1.5)
            fig.text(0.02, y, "■", color=agent_color_hex(i), fontsize=11, va="center")
            fig.text(0.05, y, text if len(text) < 105 else text[:102] + "…", fontsize=8, va="center")
            fig.text(0.98, y, status, color=hex_status[status], fontsize=8, va="center", ha="right")
        canvas.draw()  # type: ignore[no-untyped-call]
        image = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()  # type: ignore[no-untyped-call]
        self.scene_height = round(image.shape[0] * (self.scene_in / height))
        return image


class _SingleLaneRenderer(_MatplotlibRenderer):
    """Single Lane: cells 0 … L−1 left to right, one row per agent so shared cells stay visible."""

    def draw_scene(self, ax: Any, state: EnvState) -> None:
        from matplotlib.patches import Rectangle

        length = int(self.game.length)
        n = len(self.agents)
        for c in range(length):
            face = "#d9f2d9" if c == self.game.destination else ("#fff5cc" if c == self.game.mid else "#f2f2f2")
            ax.add_patch(Rectangle((c - 0.5, -0.5), 1.0, n, facecolor=face, edgecolor="#777777"))
            ax.text(c, n - 0.35, str(c), ha="center", va="center", fontsize=8, color="#555555")
        ax.text(self.game.destination, -0.75, "destination", ha="center", va="center", fontsize=8, color="#1e7a1e")
        ax.text(self.game.mid, -0.75, "mid", ha="center", va="center", fontsize=8, color="#8a6d00")
        for i, pos in enumerate(_components(state)):
            y = n - 1 - i - 0.1
            ax.plot([pos], [y], marker="o", markersize=16, color=agent_color_hex(i), markeredgecolor="black")
            ax.text(pos, y, str(i), ha="center", va="center", fontsize=8, color="white", fontweight="bold")
        ax.set_xlim(-0.6, length - 0.4)
        ax.set_ylim(-1.0, n - 0.1)
        ax.set_aspect("auto")
        ax.axis("off")


_AT = re.compile(r"\bat\((\d+),\s*\((\d+),\s*(\d+)\)\)")


class _GridworldRenderer(_MatplotlibRenderer):
    """Gridworld: the grid with (0, 0) bottom-left, goal cells of each agent's spec marked."""

    width_in = 6.0
    scene_in = 4.2

    def __init__(self, game: Any, specs: Mapping[AgentID, Any], title: str) -> None:
        super().__init__(game, specs, title)
        self.goals: dict[tuple[int, int], list[tuple[int, int]]] = {}
        for owner, agent in enumerate(self.agents):
            for order, match in enumerate(_AT.finditer(str(specs[agent]))):
                cell = (int(match.group(2)), int(match.group(3)))
                self.goals.setdefault(cell, []).append((owner, order + 1))

    def draw_scene(self, ax: Any, state: EnvState) -> None:
        from matplotlib.patches import Rectangle

        rows, cols = int(self.game.rows), int(self.game.cols)
        for r in range(rows):
            for c in range(cols):
                ax.add_patch(Rectangle((c, r), 1.0, 1.0, facecolor="#f7f7f7", edgecolor="#888888"))
        for (r, c), owners in self.goals.items():
            ax.add_patch(Rectangle((c, r), 1.0, 1.0, facecolor=agent_color_hex(owners[0][0]), alpha=0.12, edgecolor="none"))
            for k, (owner, order) in enumerate(owners[:4]):
                x, y = c + 0.08 + 0.22 * k, r + 0.78
                ax.text(x, y, f"G{order}", color=agent_color_hex(owner), fontsize=7, fontweight="bold", va="center")
        cells = _components(state)
        offsets = np.linspace(-0.15, 0.15, len(cells)) if len(cells) > 1 else [0.0]
        for i, (r, c) in enumerate(cells):
            x, y = c + 0.5 + offsets[i], r + 0.4
            ax.plot([x], [y], marker="o", markersize=18, color=agent_color_hex(i), markeredgecolor="black")
            ax.text(x, y, str(i), ha="center", va="center", fontsize=8, color="white", fontweight="bold")
        ax.set_xlim(0, cols)
        ax.set_ylim(0, rows)
        ax.set_aspect("equal")
        ax.set_xticks([c + 0.5 for c in range(cols)], [str(c) for c in range(cols)], fontsize=7)
        ax.set_yticks([r + 0.5 for r in range(rows)], [str(r) for r in range(rows)], fontsize=7)
        ax.tick_params(length=0)


register_renderer("intersection_v0", _IntersectionRenderer)
register_renderer("single_lane_v0", _SingleLaneRenderer)
register_renderer("gridworld_v0", _GridworldRenderer)


# --- writing ---------------------------------------------------------------------------------


def _strip(frames: Sequence[Frame], columns: int) -> Frame:
    """A contact sheet: frames left to right, ``columns`` per row, white gaps."""
    h, w = frames[0].shape[:2]
    gap = 6
    columns = max(1, min(columns, len(frames)))
    rows = (len(frames) + columns - 1) // columns
    sheet = np.full((rows * h + (rows - 1) * gap, columns * w + (columns - 1) * gap, 3), 255, dtype=np.uint8)
    for k, image in enumerate(frames):
        r, c = divmod(k, columns)
        sheet[r * (h + gap) : r * (h + gap) + h, c * (w + gap) : c * (w + gap) + w] = image[:, :, :3]
    return sheet


def write_frames(frames: Sequence[Frame], out: str | os.PathLike[str], *, fps: float = 2.0,
                 select: Sequence[int] | None = None, columns: int = 7) -> Path:
    """Write frames as ``.gif`` (Pillow), ``.mp4`` (imageio or ffmpeg) or ``.png`` (a strip).

    Args:
        frames: RGB frames of equal shape.
        out: the file; its suffix picks the format.
        fps: frames per second of an animation.
        select: only these frame indices (default: all).
        columns: frames per row of a PNG strip.

    Raises:
        ValueError: an unknown suffix or no frames.
        DependencyNotInstalled: MP4 without imageio-ffmpeg or ffmpeg.
    """
    path = Path(out)
    chosen = [frames[k] for k in select] if select is not None else list(frames)
    if not chosen:
        raise ValueError("no frames to write")
    suffix = path.suffix.lower()
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(np.asarray(f[:, :, :3], dtype=np.uint8)) for f in chosen]
        images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
    elif suffix == ".png":
        from PIL import Image

        Image.fromarray(_strip(chosen, columns)).save(path)
    elif suffix == ".mp4":
        _write_mp4(chosen, path, fps)
    else:
        raise ValueError(f"unknown output format {path.suffix!r}; use .gif, .mp4 or .png")
    return path


def _write_mp4(frames: Sequence[Frame], path: Path, fps: float) -> None:
    try:
        import imageio.v2 as imageio  # type: ignore[import-not-found,import-untyped,unused-ignore]

        with imageio.get_writer(path, fps=fps, macro_block_size=1) as writer:
            for f in frames:
                writer.append_data(f)
        return
    except ImportError:
        pass
    import shutil

    if shutil.which("ffmpeg") is None:
        raise DependencyNotInstalled('MP4 output needs imageio-ffmpeg or ffmpeg: pip install "imageio[ffmpeg]" (or write .gif)')
    import subprocess

    h, w = frames[0].shape[:2]
    cmd = ["ffmpeg", "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}",
           "-r", str(fps), "-i", "-", "-pix_fmt", "yuv420p", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", str(path)]
    data = b"".join(np.ascontiguousarray(f[:, :, :3]).tobytes() for f in frames)
    subprocess.run(cmd, input=data, check=True)


# --- the whole pipeline ----------------------------------------------------------------------


@dataclass
class _Loaded:
    scenario: Any
    policy: Any
    data: dict[str, Any] = field(default_factory=dict)


def _load(result: str | os.PathLike[str] | Mapping[str, Any]) -> _Loaded:
    from ..policy import policy_from_json

    data = load_result(result)
    missing = [k for k in ("game", "spec") if k not in data]
    if missing:
        raise ValueError(f"the result JSON has no {', '.join(missing)} field(s); was it written by marl-search run?")
    if not data.get("policy"):
        raise ValueError(
            f"the result has no policy (status {data.get('status', '?')!r}); rerun without --no-policy to render it"
        )
    scenario = find_scenario(data["game"], int(data["spec"]), data.get("variant"))
    policy = policy_from_json(data["policy"], scenario.game)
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
    """Replay a result's policy in its game and draw it (issue 5, item 1).

    Args:
        result: a result JSON (path or loaded dict) with ``game``, ``spec``, ``variant`` and ``policy``.
        out: write the animation here (``.gif``, ``.mp4`` or a ``.png`` strip); None only returns frames.
        seed: the replay's seed.
        deviate: an agent (id or index) that deviates (see ``rollout``).
        deviation_step: the step from which it deviates.
        deviation_action: a fixed action it plays from then on (default: its exact best response).
        fps: frames per second of an animation.
        select: the frame indices to write (default all; frames are always all returned).
        columns: frames per row of a PNG strip.

    Returns:
        The H + 1 frames, the replay and the file written.

    Example (after ``marl-search run intersection --spec 4 --out res.json``)::

        render_rollout("res.json", out="rollout.gif", deviate="agent_1", deviation_step=1)
    """
    loaded = _load(result)
    sc = loaded.scenario
    replay = rollout(sc.game, sc.specs, loaded.policy, seed=seed, deviate=deviate,
                     deviation_step=deviation_step, deviation_action=deviation_action)
    rendered = render_frames(sc.game, sc.specs, replay, title=_short_title(loaded.data))
    if out is not None:
        rendered.path = write_frames(rendered.frames, out, fps=fps, select=select, columns=columns)
    return rendered


def _short_title(data: Mapping[str, Any]) -> str:
    name = {"intersection": "Intersection", "single-lane": "Single Lane", "gridworld": "Gridworld"}.get(
        str(data.get("game")), str(data.get("game"))
    )
    head = f"{name} phi{data.get('spec')}"
    welfare = data.get("exact", {}).get("welfare", data.get("welfare")) if isinstance(data.get("exact"), dict) else data.get("welfare")
    if isinstance(welfare, (int, float)):
        head += f"  (welfare {welfare:.2f})"
    return head
