"""Frames of a replayed rollout: the renderer registry and what game renderers share.

A game's renderer is a factory ``(game, specs, title) -> FrameRenderer``, found by the game's
``metadata["name"]``: first among those registered here (``register_renderer``), then from the
scenario catalogues of the ``marl_spec.scenarios`` entry-point group, which may offer
``renderer(name)`` (the built-in games keep theirs in ``games/<name>/render.py``).
``MatplotlibRenderer`` is the common part of matplotlib frames (an Agg canvas and the legend).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from ..errors import DependencyNotInstalled
from ..markov.protocols import RestorableGame
from ..scenarios import load_catalogs
from ..types import AgentID, EnvState
from .colors import agent_color_hex
from .replay import NOT_SATISFIED, PENDING, SATISFIED, VIOLATED, Rollout

__all__ = [
    "Frame", "RenderedRollout", "FrameRenderer", "RendererFactory", "RendererCatalog", "MarksLandmarks",
    "DefinesCollisions", "register_renderer", "find_renderer", "make_renderer",
    "render_frames", "legend_lines", "STATUS_COLORS", "state_components", "MatplotlibRenderer",
]

Frame = npt.NDArray[np.uint8]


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


@runtime_checkable
class MarksLandmarks(Protocol):
    """A renderer that names pixels of its scene (``RenderedRollout.landmarks``)."""

    landmarks: dict[str, tuple[int, int]]


@runtime_checkable
class DefinesCollisions(Protocol):
    """A game that says which of its states are collisions (marked on the frames)."""

    def collision(self, state: Any) -> bool:
        """Whether ``state`` is a collision."""
        ...


RendererFactory = Callable[[Any, Mapping[AgentID, Any], str], FrameRenderer]
"""``factory(game, specs, title) -> FrameRenderer``."""


@runtime_checkable
class RendererCatalog(Protocol):
    """A scenario catalogue (``marl_spec.scenarios``) that also supplies renderers by game name."""

    def renderer(self, name: str) -> RendererFactory | None:
        """The renderer factory for games whose ``metadata["name"]`` is ``name``, None if it has none."""
        ...

    def renderer_names(self) -> list[str]:
        """The game names it has renderers for."""
        ...

_RENDERERS: dict[str, RendererFactory] = {}


def register_renderer(name: str, factory: RendererFactory) -> None:
    """Register ``factory(game, specs, title) -> FrameRenderer`` for games whose
    ``metadata["name"]`` is ``name``."""
    _RENDERERS[name] = factory


def find_renderer(name: str) -> RendererFactory:
    """The renderer factory for games whose ``metadata["name"]`` is ``name``.

    Raises:
        ValueError: neither a registration nor a scenario catalogue has one.
    """
    factory = _RENDERERS.get(name)
    if factory is not None:
        return factory
    known = set(_RENDERERS)
    for catalog in load_catalogs():
        if not isinstance(catalog, RendererCatalog):
            continue
        factory = catalog.renderer(name)
        if factory is not None:
            return factory
        known |= set(catalog.renderer_names())
    raise ValueError(f"no renderer for game {name!r}; known: {', '.join(sorted(known)) or '(none)'}")


def state_components(state: Any) -> tuple[Any, ...]:
    """A tabular game's snapshot as the tuple of its agents' components."""
    return tuple(state)


def make_renderer(game: RestorableGame, specs: Mapping[AgentID, Any], title: str = "") -> FrameRenderer:
    """The game's frame renderer (``find_renderer`` by ``metadata["name"]``), created.

    Raises:
        ValueError: no renderer for this game.
        DependencyNotInstalled: the renderer's drawing library is missing.
    """
    name = str(getattr(game, "metadata", {}).get("name", type(game).__name__))
    return find_renderer(name)(game, specs, title)


def render_frames(
    game: RestorableGame, specs: Mapping[AgentID, Any], replay: Rollout, *, title: str = "",
    renderer: FrameRenderer | None = None,
) -> RenderedRollout:
    """Draw every frame of ``replay`` (one per state) with ``renderer`` (default: ``make_renderer``).

    Raises:
        ValueError: no renderer for this game.
    """
    if renderer is None:
        renderer = make_renderer(game, specs, title)
    frames = [renderer.frame(replay, t) for t in range(len(replay.states))]
    landmarks = dict(renderer.landmarks) if isinstance(renderer, MarksLandmarks) else {}
    return RenderedRollout(frames, replay, renderer.scene_height, None, landmarks)


def legend_lines(replay: Rollout, specs: Mapping[AgentID, Any], t: int) -> tuple[str, list[tuple[int, str, str]]]:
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


STATUS_COLORS = {
    SATISFIED: (30, 140, 30),
    VIOLATED: (200, 30, 30),
    NOT_SATISFIED: (200, 30, 30),
    PENDING: (110, 110, 110),
}


class MatplotlibRenderer:
    """Common part of the matplotlib frames: an Agg canvas (never a display) and the legend."""

    width_in = 8.0
    scene_in = 3.0
    dpi = 80

    def __init__(self, game: RestorableGame, specs: Mapping[AgentID, Any], title: str) -> None:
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
        if isinstance(self.game, DefinesCollisions) and self.game.collision(replay.states[t]):
            ax.text(0.01, 0.99, "COLLISION", transform=ax.transAxes, ha="left", va="top", fontsize=10,
                    fontweight="bold", color="white", zorder=10,
                    bbox=dict(boxstyle="square,pad=0.3", facecolor="#c81e1e", edgecolor="none"))
        header, rows = legend_lines(replay, self.specs, t)
        line = 0.3 / height
        top = (self.legend_in - 0.1) / height
        fig.text(0.02, top - line * 0.5, header, fontsize=9, va="center")
        hex_status = {k: "#{:02x}{:02x}{:02x}".format(*v) for k, v in STATUS_COLORS.items()}
        for k, (i, text, status) in enumerate(rows):
            y = top - line * (k + 1.5)
            fig.text(0.02, y, "■", color=agent_color_hex(i), fontsize=11, va="center")
            fig.text(0.05, y, text if len(text) < 105 else text[:102] + "…", fontsize=8, va="center")
            fig.text(0.98, y, status, color=hex_status[status], fontsize=8, va="center", ha="right")
        canvas.draw()  # type: ignore[no-untyped-call]
        image = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()  # type: ignore[no-untyped-call]
        self.scene_height = round(image.shape[0] * (self.scene_in / height))
        return image
