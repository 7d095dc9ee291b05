"""Frames of Single Lane: matplotlib, the lane's cells with the agents as coloured markers."""

from __future__ import annotations

from typing import Any

from marl_spec.types import EnvState
from marl_spec.viz.colors import agent_color_hex
from marl_spec.viz.frames import MatplotlibRenderer, state_components

__all__ = ["SingleLaneRenderer"]


class SingleLaneRenderer(MatplotlibRenderer):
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
        for i, pos in enumerate(state_components(state)):
            y = n - 1 - i - 0.1
            ax.plot([pos], [y], marker="o", markersize=16, color=agent_color_hex(i), markeredgecolor="black")
            ax.text(pos, y, str(i), ha="center", va="center", fontsize=8, color="white", fontweight="bold")
        ax.set_xlim(-0.6, length - 0.4)
        ax.set_ylim(-1.0, n - 0.1)
        ax.set_aspect("auto")
        ax.axis("off")
