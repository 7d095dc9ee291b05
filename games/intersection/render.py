"""Frames of the Intersection: highway-env's intersection scene (its road network and renderer,
offscreen with ``SDL_VIDEODRIVER=dummy``).

Each car sits on its road at a distance from the crossing given by its discrete position, in
its agent colour. A legend panel under the scene gives the step, each agent's spec and whether
it is satisfied yet. The scene part of a frame is a function of the state alone (the step
counter and the legend live in the panel below ``scene_height``), so frames whose states are
equal have identical scenes.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt

from marl_spec.errors import DependencyNotInstalled
from marl_spec.types import AgentID, EnvState
from marl_spec.viz.colors import agent_color
from marl_spec.viz.frames import STATUS_COLORS, DefinesCollisions, Frame, legend_lines, state_components
from marl_spec.viz.replay import Rollout

__all__ = ["IntersectionRenderer"]


class IntersectionRenderer:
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
        except ImportError as exc:  # the scene extra is not installed
            raise DependencyNotInstalled(
                f'rendering the Intersection needs highway-env ({exc}); pip install "marl-spec[scene]"'
            ) from exc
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
        for i, pos in enumerate(state_components(state)):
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
        if isinstance(self.game, DefinesCollisions) and self.game.collision(state):
            warn = self.label_font.render("COLLISION", True, (255, 255, 255), (200, 30, 30))
            surface.blit(warn, (8, 30))
        image = np.ascontiguousarray(self.viewer.get_image(), dtype=np.uint8)
        self._scenes[state] = image
        return image

    def panel(self, replay: Rollout, t: int) -> Frame:
        pygame = self.pygame
        panel = pygame.Surface((self.size, self.panel_height))
        panel.fill((250, 250, 250))
        header, rows = legend_lines(replay, self.specs, t)
        panel.blit(self.font.render(header, True, (20, 20, 20)), (8, 8))
        for k, (i, text, status) in enumerate(rows):
            y = 8 + self.row_height * (k + 1)
            pygame.draw.rect(panel, agent_color(i), (8, y + 1, 14, 14))
            road = f" ({self.roads[i]})" if self.roads else ""
            status_img = self.small.render(status, True, STATUS_COLORS[status])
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
