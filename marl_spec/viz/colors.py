"""The agent colours of every picture: one per agent index, the same in frames, graph drawings
and plots (the games' renderers use them too)."""

from __future__ import annotations

__all__ = ["AGENT_COLORS", "agent_color", "agent_color_hex"]

AGENT_COLORS: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180),  # blue
    (214, 39, 40),  # red
    (44, 160, 44),  # green
    (255, 127, 14),  # orange
    (148, 103, 189),  # purple
    (140, 86, 75),  # brown
    (227, 119, 194),  # pink
    (23, 190, 207),  # cyan
)
"""One colour per agent index (RGB 0-255), the same in every picture."""


def agent_color(index: int) -> tuple[int, int, int]:
    """The RGB colour of agent ``index`` (cycling through ``AGENT_COLORS``)."""
    return AGENT_COLORS[index % len(AGENT_COLORS)]


def agent_color_hex(index: int) -> str:
    """``agent_color`` as ``#rrggbb`` (for matplotlib)."""
    return "#{:02x}{:02x}{:02x}".format(*agent_color(index))
