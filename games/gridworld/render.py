"""Frames of Gridworld: matplotlib, the grid with the agents and each agent's goal cells marked."""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from marl_spec.types import AgentID, EnvState
from marl_spec.viz.colors import agent_color_hex
from marl_spec.viz.frames import MatplotlibRenderer, state_components

__all__ = ["GridworldRenderer"]

_AT = re.compile(r"\bat\((\d+),\s*\((\d+),\s*(\d+)\)\)")


class GridworldRenderer(MatplotlibRenderer):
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
        cells = state_components(state)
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
