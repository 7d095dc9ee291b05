"""Pictures of marl_spec results: rendered rollouts, graph drawings, result plots.

- ``render_rollout(result, out=...)``: replay a result's policy in its game (Intersection in
  highway-env's intersection scene, Single Lane and Gridworld as matplotlib frames) and
  write a GIF, an MP4 or a PNG strip; ``rollout`` is the replay alone.
- ``draw_graph(graph, out=...)``: an abstract graph or a product graph G_B, optionally with
  the path of a returned policy and its learned edge success probabilities.
- ``plot_results(results_dir, out_dir)``: welfare, ε_min and samples per game, spec and
  algorithm beside the thesis' figures.

The submodules import matplotlib, Pillow, pygame and highway-env only inside the functions
that draw, and this package imports its submodules lazily, so ``import marl_spec.viz`` is
cheap and needs none of them.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = [
    "render_rollout",
    "rollout",
    "render_frames",
    "write_frames",
    "register_renderer",
    "Rollout",
    "RenderedRollout",
    "draw_graph",
    "graph_for",
    "plot_results",
    "load_runs",
    "THESIS_FIGURES",
]

_WHERE = {
    "render_rollout": "render",
    "rollout": "replay",
    "render_frames": "frames",
    "write_frames": "video",
    "register_renderer": "frames",
    "Rollout": "replay",
    "RenderedRollout": "frames",
    "draw_graph": "graphs",
    "graph_for": "graphs",
    "plot_results": "plots",
    "load_runs": "plots",
    "THESIS_FIGURES": "plots",
}
"""Public name → the submodule that defines it (imported on first use)."""


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'marl_spec.viz' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
