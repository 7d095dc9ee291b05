"""Simple RGB frames of the built-in games in numpy alone (what ``env.render()`` returns).

A frame is a grid of square cells: road or floor cells light grey, others dark, each agent a
square in its colour (agents sharing a cell split it into side-by-side bars), goal cells
outlined, and a red border around the whole frame when the state is a collision. The
pictures of ``marl-search render`` (legend, specs, highway-env's scene) are ``games/<name>/render.py``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np
import numpy.typing as npt

from marl_spec.viz.colors import agent_color

__all__ = ["cell_frame", "CELL", "COLLISION_RGB"]

CELL = 32
"""Pixels per cell."""

COLLISION_RGB = (200, 30, 30)
"""The border colour of a collision frame."""

_FLOOR = (225, 225, 225)
_WALL = (60, 60, 60)
_GOAL = (120, 120, 120)
_BORDER = 4


def cell_frame(
    shape: tuple[int, int],
    occupants: Mapping[tuple[int, int], Sequence[int]],
    *,
    floor: Iterable[tuple[int, int]] | None = None,
    goals: Iterable[tuple[int, int]] = (),
    collision: bool = False,
) -> npt.NDArray[np.uint8]:
    """An RGB frame (uint8, rows × cols cells of ``CELL`` pixels, plus a border).

    Args:
        shape: (rows, cols) of the grid; row 0 is drawn at the top.
        occupants: (row, col) → the indices of the agents in that cell.
        floor: the cells agents can be on (default: all); the others are drawn dark.
        goals: cells outlined as goals.
        collision: draw the border in ``COLLISION_RGB`` (else white).
    """
    rows, cols = shape
    image = np.empty((rows * CELL + 2 * _BORDER, cols * CELL + 2 * _BORDER, 3), dtype=np.uint8)
    image[:] = COLLISION_RGB if collision else (255, 255, 255)
    inner = image[_BORDER:-_BORDER, _BORDER:-_BORDER]
    if floor is None:
        inner[:] = _FLOOR
    else:
        inner[:] = _WALL
        for r, c in floor:
            inner[r * CELL : (r + 1) * CELL, c * CELL : (c + 1) * CELL] = _FLOOR
    inner[::CELL, :] = _WALL  # grid lines
    inner[:, ::CELL] = _WALL
    for r, c in goals:
        box = inner[r * CELL : (r + 1) * CELL, c * CELL : (c + 1) * CELL]
        box[:3, :], box[-3:, :], box[:, :3], box[:, -3:] = _GOAL, _GOAL, _GOAL, _GOAL
    pad = 6
    for (r, c), agents in occupants.items():
        if not agents:
            continue
        width = (CELL - 2 * pad) / len(agents)
        for k, i in enumerate(agents):
            x0 = c * CELL + pad + round(k * width)
            x1 = c * CELL + pad + round((k + 1) * width)
            inner[r * CELL + pad : (r + 1) * CELL - pad, x0 : max(x1 - 1, x0 + 1)] = agent_color(i)
    return image
