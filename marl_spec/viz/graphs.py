"""Drawings of abstract graphs 𝒢_φ (Def. 5.1 / 6.1) and product graphs 𝒢_B (Def. 6.2).

Vertices are labelled with their subgoal predicates β(u) (⊤ for an initial vertex), final
vertices get a double border (with their terminal safe set 𝒵_term), the initial vertex an
incoming "start" arrow; edges carry their safe sets 𝒵_safe (for a product edge, those of
the agents that progress along it, Def. 6.3 item 1). Given the path of a returned policy
(a result JSON's accepted candidate), its edges are highlighted with their learned edge
success probabilities.

Layout: Graphviz ``dot`` when the program is on the PATH (``dot -Tplain``), otherwise (or
if it fails) a layered layout over networkx's topological generations, left to right.
Drawing is matplotlib on an Agg canvas, so no display is ever needed. In an SVG every vertex
is one ``<g id="node-K">`` element and every edge one ``<g id="edge-K">``.
"""

from __future__ import annotations

import itertools
import logging
import os
import shutil
import subprocess
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np

from ..errors import DependencyNotInstalled
from ..graph.abstract import AbstractGraph, SafeSet
from ..graph.product import ProductGraph, product_graph
from ..types import AgentID
from .colors import agent_color_hex
from .common import check_result_specs, load_result, save_figure

__all__ = ["GraphPicture", "graph_for", "draw_graph", "graph_layout"]

logger = logging.getLogger(__name__)

Vertex = Any
_HIGHLIGHT = "#111111"
"""Colour of the highlighted path (agents' colours mark single-agent edges)."""


@dataclass
class GraphPicture:
    """What ``graph_for`` selects: the graph, the policy's path on it and a title."""

    graph: AbstractGraph | ProductGraph
    path: list[Vertex] | None = None
    edge_success: list[float] | None = None
    title: str = ""
    agents: list[str] | None = None


def _safe_text(z: SafeSet) -> str:
    if z.second is None:
        return str(z.first)
    return f"{z.first} ∘ {z.second}"


def _wrap(text: str, width: int = 34) -> str:
    """Break a predicate at ' & ' so labels stay narrow."""
    parts = text.split(" & ")
    lines, current = [], ""
    for part in parts:
        candidate = part if not current else f"{current} & {part}"
        if current and len(candidate) > width:
            lines.append(current + " &")
            current = part
        else:
            current = candidate
    lines.append(current)
    return "\n".join(lines)


def _labels(graph: AbstractGraph | ProductGraph) -> tuple[dict[Vertex, str], dict[tuple[Vertex, Vertex], str]]:
    nodes: dict[Vertex, str] = {}
    edges: dict[tuple[Vertex, Vertex], str] = {}
    if isinstance(graph, AbstractGraph):
        for u in graph.vertices:
            label = f"u{u}\n{_wrap(str(graph.beta(u)))}"
            if u in graph.final:
                label += f"\nthen: {_wrap(_safe_text(graph.terminal(u)))}"
            nodes[u] = label
        for u, v in graph.edges:
            edges[(u, v)] = _wrap(_safe_text(graph.safe(u, v)))
        return nodes, edges
    for vertex in graph.graph.nodes:
        lines = [f"({', '.join(f'u{u}' for u in vertex)})" if vertex else "()"]
        for agent, u in zip(graph.agents, vertex):
            g = graph.graphs[agent]
            if u != g.initial:
                lines.append(f"{agent}: {_wrap(str(g.beta(u)))}")
        nodes[vertex] = "\n".join(lines)
    for u, v in graph.graph.edges:
        by_safe: dict[str, list[str]] = {}  # agents progressing under the same safe set share a line
        for agent, ui, vi in zip(graph.agents, u, v):
            if ui != vi:
                by_safe.setdefault(_wrap(_safe_text(graph.graphs[agent].safe(ui, vi))), []).append(str(agent))
        edges[(u, v)] = "\n".join(f"{', '.join(names)}: {text}" for text, names in by_safe.items())
    return nodes, edges


def _blocked(pos: Mapping[Vertex, tuple[float, float]], u: Vertex, v: Vertex) -> bool:
    """Whether the straight segment u → v passes close to another vertex (then the edge bends)."""
    (x0, y0), (x1, y1) = pos[u], pos[v]
    if abs(x1 - x0) < 1e-9:
        return True
    for w, (x, y) in pos.items():
        if w in (u, v) or not min(x0, x1) < x < max(x0, x1):
            continue
        if abs(y0 + (y1 - y0) * (x - x0) / (x1 - x0) - y) < 0.4:
            return True
    return False


def _networkx_of(graph: AbstractGraph | ProductGraph) -> nx.DiGraph:
    return graph.graph


def _layered_layout(g: nx.DiGraph) -> dict[Vertex, tuple[float, float]]:
    """Left-to-right layers (topological generations), ordered by a barycentre pass."""
    layers = [sorted(layer, key=str) for layer in nx.topological_generations(g)]
    pos: dict[Vertex, tuple[float, float]] = {}
    for x, layer in enumerate(layers):
        if x > 0:
            def bary(v: Vertex) -> float:
                preds = [pos[p][1] for p in g.predecessors(v) if p in pos]
                return sum(preds) / len(preds) if preds else 0.0

            layer = sorted(layer, key=lambda v: (bary(v), str(v)))
        n = len(layer)
        for k, v in enumerate(layer):
            pos[v] = (float(x), (n - 1) / 2.0 - k)
    return pos


def _dot_layout(g: nx.DiGraph, dot: str) -> dict[Vertex, tuple[float, float]] | None:
    """Positions from ``dot -Tplain`` (None if it fails)."""
    names = {v: f"n{k}" for k, v in enumerate(g.nodes)}
    lines = ["digraph G {", "rankdir=LR;", "node [shape=box, width=2.2, height=0.9];"]
    lines += [f"{names[v]};" for v in g.nodes]
    lines += [f"{names[u]} -> {names[v]};" for u, v in g.edges]
    lines.append("}")
    try:
        proc = subprocess.run(
            [dot, "-Tplain"], input="\n".join(lines), capture_output=True, text=True, timeout=20, check=False
        )
    except (OSError, subprocess.SubprocessError) as exc:
        logger.info("Graphviz dot failed (%s); using the networkx layout", exc)
        return None
    if proc.returncode != 0:
        logger.info("Graphviz dot exited with %s; using the networkx layout", proc.returncode)
        return None
    back = {name: v for v, name in names.items()}
    pos: dict[Vertex, tuple[float, float]] = {}
    for line in proc.stdout.splitlines():
        fields = line.split()
        if len(fields) >= 4 and fields[0] == "node" and fields[1] in back:
            try:
                pos[back[fields[1]]] = (float(fields[2]) / 3.0, float(fields[3]) / 1.4)
            except ValueError:
                return None
    return pos if len(pos) == g.number_of_nodes() else None


def graph_layout(graph: AbstractGraph | ProductGraph | nx.DiGraph, *, layout: str = "auto") -> tuple[dict[Vertex, tuple[float, float]], str]:
    """Vertex positions and the layout used (``"dot"`` or ``"layered"``).

    Args:
        layout: ``"auto"`` (dot if present, else layered), ``"dot"`` (falls back to layered
            with a log message if Graphviz is missing or fails) or ``"layered"``.
    """
    g = graph if isinstance(graph, nx.DiGraph) else _networkx_of(graph)
    if layout not in {"auto", "dot", "layered"}:
        raise ValueError(f"layout must be 'auto', 'dot' or 'layered', got {layout!r}")
    if layout in {"auto", "dot"}:
        dot = shutil.which("dot")
        if dot is None:
            if layout == "dot":
                logger.info("Graphviz dot is not on the PATH; using the networkx layout")
        else:
            pos = _dot_layout(g, dot)
            if pos is not None:
                return pos, "dot"
    return _layered_layout(g), "layered"


def graph_for(
    specs: Mapping[AgentID, Any],
    *,
    agent: AgentID | None = None,
    active: Sequence[AgentID] | None = None,
    result: str | os.PathLike[str] | Mapping[str, Any] | None = None,
) -> GraphPicture:
    """Pick the graph to draw for a scenario's specs, and the result's path on it.

    Args:
        specs: agent → specification (in agent order).
        agent: draw this agent's abstract graph 𝒢_φ (the path: the result's path projected on it).
        active: draw the product graph 𝒢_B over these agents.
        result: a result JSON whose accepted candidate gives the path and edge successes;
            without ``agent``/``active`` its active set B is drawn.

    Raises:
        ValueError: both ``agent`` and ``active``, or unknown agents; PolicyFormatError (a
            ValueError): a result of other specs than ``specs``.
    """
    from ..graph.abstract import abstract_graph

    if agent is not None and active is not None:
        raise ValueError("give either agent (an abstract graph) or active (a product graph), not both")
    agents = [str(a) for a in specs]
    for a in ([agent] if agent is not None else []) + list(active or []):
        if str(a) not in agents:
            raise ValueError(f"unknown agent {a!r}; agents are {', '.join(agents)}")
    candidate = None
    if result is not None:
        data = load_result(result)
        check_result_specs(data, specs, None)  # a result of other specs has another graph
        accepted = [c for c in data.get("candidates", []) if c.get("accepted")]
        candidate = accepted[0] if accepted else None
        if candidate is None:
            logger.info("the result has no accepted candidate; drawing without a path")
        elif "path" not in candidate or "active" not in candidate:
            logger.info(
                "the result's policy is a %s candidate, not a product-graph path; drawing without a path "
                "(a result of --candidates paths has one)", candidate.get("source", "non-path")
            )
            candidate = None
    graphs = {a: abstract_graph(s) for a, s in specs.items()}
    if agent is not None:
        g = graphs[str(agent)]
        path: list[Any] | None = None
        if candidate is not None and str(agent) in candidate["active"]:
            k = candidate["active"].index(str(agent))
            path = []
            for vertex in candidate["path"]:
                if not path or path[-1] != vertex[k]:
                    path.append(vertex[k])
        return GraphPicture(g, path, None, f"abstract graph of {agent}: {specs[agent]}", agents)
    if active is None:
        active = list(candidate["active"]) if candidate is not None else agents
    pg = product_graph(graphs, active=[str(a) for a in active])
    path = None
    edge_success: list[float] | None = None
    if candidate is not None and sorted(map(str, candidate["active"])) == sorted(map(str, pg.agents)):
        order = [candidate["active"].index(a) for a in pg.agents]
        path = [tuple(vertex[k] for k in order) for vertex in candidate["path"]]
        edge_success = [float(p) for p in candidate.get("edge_success", [])]
    title = f"product graph G_B, B = {{{', '.join(map(str, pg.agents))}}}"
    return GraphPicture(pg, path, edge_success, title, agents)


def draw_graph(
    graph: AbstractGraph | ProductGraph | GraphPicture,
    *,
    out: str | os.PathLike[str] | None = None,
    path: Sequence[Vertex] | None = None,
    edge_success: Sequence[float] | None = None,
    title: str | None = None,
    layout: str = "auto",
    edge_labels: bool = True,
    agents: Sequence[str] | None = None,
) -> Any:
    """Draw an abstract or product graph; write it to ``out`` (``.svg``/``.png``/``.pdf``) if given.

    Args:
        graph: the graph, or a ``GraphPicture`` from ``graph_for`` (its path and title are used).
        out: the file to write (the suffix picks the format).
        path: vertices of a path to highlight (a returned policy's path).
        edge_success: one learned success probability per edge of ``path``.
        title: a title above the drawing.
        layout: ``"auto"``, ``"dot"`` or ``"layered"`` (see ``graph_layout``); never fails for a
            missing Graphviz.
        edge_labels: write the safe sets on the edges.
        agents: all agents of the game, in order (picks each agent's colour; default: the
            product graph's active agents, or the index in an ``agent_N`` name).

    Returns:
        The matplotlib ``Figure``.

    Raises:
        ValueError: a path that is not a path of the graph.
    """
    if isinstance(graph, GraphPicture):
        path = graph.path if path is None else path
        edge_success = graph.edge_success if edge_success is None else edge_success
        title = graph.title if title is None else title
        agents = graph.agents if agents is None else agents
        graph = graph.graph
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise DependencyNotInstalled('drawing graphs needs matplotlib; pip install "marl-spec[viz]"') from exc
    g = _networkx_of(graph)
    path_list = [tuple(v) if isinstance(v, list) else v for v in path] if path is not None else []
    path_edges = list(itertools.pairwise(path_list))
    for e in path_edges:
        if not g.has_edge(*e):
            raise ValueError(f"{e[0]} -> {e[1]} is not an edge of the graph; the path does not belong to it")
    success = {e: edge_success[k] for k, e in enumerate(path_edges) if edge_success is not None and k < len(edge_success)}
    pos, used = graph_layout(g, layout=layout)
    node_text, edge_text = _labels(graph)
    initial = graph.initial
    final = graph.final

    xs = [p[0] for p in pos.values()] or [0.0]
    ys = [p[1] for p in pos.values()] or [0.0]
    span_x, span_y = max(xs) - min(xs), max(ys) - min(ys)
    width = 3.4 * (span_x + 1) + 0.8
    key_height = 1.1  # the legend under the drawing
    height = 1.9 * (span_y + 1) + (0.6 if title else 0.2) + key_height
    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    bottom = key_height / height
    ax = fig.add_axes((0.0, bottom, 1.0, (1.0 if not title else 1 - 0.5 / height) - bottom))
    ax.set_xlim(min(xs) - 0.65, max(xs) + 0.65)
    ax.set_ylim(min(ys) - 0.6, max(ys) + 0.6)
    ax.axis("off")
    box = ax.get_position()
    ppu_x = width * fig.dpi * box.width / (span_x + 1.3)
    ppu_y = height * fig.dpi * box.height / (span_y + 1.2)
    if title:
        fig.suptitle(title, fontsize=10, y=1 - 0.2 / height)

    agent_index = {str(a): k for k, a in enumerate(agents if agents is not None else getattr(graph, "agents", ()))}

    def color_of(agent: str) -> str:
        if agent in agent_index:
            return agent_color_hex(agent_index[agent])
        tail = agent.rsplit("_", 1)[-1]
        return agent_color_hex(int(tail)) if tail.isdigit() else "#555555"
    texts: dict[Vertex, Any] = {}
    on_path = set(path_list)
    for k, v in enumerate(g.nodes):
        x, y = pos[v]
        edge_color = _HIGHLIGHT if v in on_path else "#666666"
        face = "#eef5ff" if v == initial else ("#eaf7ea" if v in final else "white")
        width_line = 2.6 if v in on_path else 1.0
        if v in final:  # the double border of a final vertex
            ax.text(x, y, node_text[v], ha="center", va="center", fontsize=7.5, color="none", gid=f"final-{k}",
                    bbox=dict(boxstyle="round,pad=0.75", facecolor="white", edgecolor=edge_color, linewidth=width_line))
        texts[v] = ax.text(
            x, y, node_text[v], ha="center", va="center", fontsize=7.5, gid=f"node-{k}", zorder=3,
            bbox=dict(boxstyle="round,pad=0.45", facecolor=face, edgecolor=edge_color, linewidth=width_line),
        )
    if initial in texts:
        ax.annotate("start", xy=(0.0, 0.5), xycoords=texts[initial], xytext=(-40, 0), textcoords="offset points",
                    ha="right", va="center", fontsize=7, gid="start",
                    arrowprops=dict(arrowstyle="-|>", color="#333333", shrinkA=2, shrinkB=8))
    px_per_pt = fig.dpi / 72.0

    def text_box(x: float, y: float, text: str, size: float, pad: float) -> tuple[float, float, float, float]:
        lines = text.split("\n")
        w = (max(len(line) for line in lines) * 0.58 * size + 2 * pad) * px_per_pt / ppu_x
        h = (len(lines) * 1.25 * size + 2 * pad) * px_per_pt / ppu_y
        return x - w / 2, y - h / 2, x + w / 2, y + h / 2

    def overlaps(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> bool:
        return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]

    occupied = [text_box(pos[v][0], pos[v][1], node_text[v], 7.5, 6.0) for v in g.nodes]
    jobs = []
    path_edge_set = set(path_edges)
    for k, (u, v) in enumerate(g.edges):
        (x0, y0), (x1, y1) = pos[u], pos[v]
        rad = 0.2 if _blocked(pos, u, v) else 0.0
        highlighted = (u, v) in path_edge_set
        progress = g.edges[u, v].get("progress")
        color = _HIGHLIGHT if highlighted else "#555555"
        if not highlighted and progress is not None and len(progress) == 1:
            color = color_of(str(next(iter(progress))))
        arrow = ax.annotate(
            "", xy=(0.0, 0.5), xycoords=texts[v], xytext=(1.0, 0.5), textcoords=texts[u],
            arrowprops=dict(arrowstyle="-|>", color=color, linewidth=2.6 if highlighted else 1.0,
                            connectionstyle=f"arc3,rad={rad}", shrinkA=8, shrinkB=8, mutation_scale=12),
        )
        if arrow.arrow_patch is not None:
            arrow.arrow_patch.set_gid(f"edge-{k}")
        label = edge_text.get((u, v), "") if edge_labels else ""
        if highlighted and (u, v) in success:
            label = (label + "\n" if label else "") + f"p̂ = {success[(u, v)]:.3f}"
        if label:
            jobs.append((not highlighted, k, u, v, rad, color, label, highlighted))
    # labels: the path's first, each at the first point along its edge (middle first) where it
    # overlaps no vertex and no label placed before it; failing that, a numbered mark and the
    # text in the key
    notes: list[str] = []
    for _, _, u, v, rad, color, label, highlighted in sorted(jobs, key=lambda job: job[:2]):
        (x0, y0), (x1, y1) = pos[u], pos[v]
        best = None
        for f in (0.5, 0.36, 0.64, 0.25, 0.75, 0.44, 0.56):
            mx, my = x0 + f * (x1 - x0), y0 + f * (y1 - y0)
            if rad:  # arc3 bends in display space: the quadratic Bézier is 2f(1−f)·rad·|d| off the chord
                dx, dy = (x1 - x0) * ppu_x, (y1 - y0) * ppu_y
                bend = 2 * f * (1 - f) * rad
                mx, my = mx + bend * dy / ppu_x, my - bend * dx / ppu_y
            label_box = text_box(mx, my, label, 6.5, 2.0)
            if not any(overlaps(label_box, other) for other in occupied):
                best = (mx, my, label_box)
                break
        if best is None:  # no free place for the text: a numbered mark, the text goes to the key
            notes.append(label.replace("\n", "; "))
            label = f"[{len(notes)}]"
            spots = [(f, shift) for shift in (0, 12, -12, 24, -24, 36, -36, 48, -48, 60, -60)
                     for f in (0.5, 0.36, 0.64, 0.25, 0.75, 0.15, 0.85)]
            dx, dy = (x1 - x0) * ppu_x, (y1 - y0) * ppu_y
            norm = max(float(np.hypot(dx, dy)), 1e-9)
            for f, shift in spots:  # along the edge, then ever farther beside it (shift in pixels)
                mx, my = x0 + f * (x1 - x0), y0 + f * (y1 - y0)
                if rad:
                    bend = 2 * f * (1 - f) * rad
                    mx, my = mx + bend * dy / ppu_x, my - bend * dx / ppu_y
                mx, my = mx + shift * -dy / norm / ppu_x, my + shift * dx / norm / ppu_y
                label_box = text_box(mx, my, label, 6.5, 2.0)
                if best is None:
                    best = (mx, my, label_box)
                if not any(overlaps(label_box, other) for other in occupied):
                    best = (mx, my, label_box)
                    break
        mx, my, label_box = best
        occupied.append(label_box)
        ax.text(mx, my, label, ha="center", va="center", fontsize=6.5, color=color, zorder=4,
                fontweight="bold" if highlighted else "normal",
                bbox=dict(boxstyle="round,pad=0.2", facecolor="white", edgecolor="none", alpha=0.85))
    fig.text(0.995, 0.005, f"layout: {used}", ha="right", va="bottom", fontsize=6, color="#999999")
    _draw_key(fig, key_height / height, color_of, g, bool(path_edges), bool(success), notes)
    if out is not None:
        target = Path(out)
        target.parent.mkdir(parents=True, exist_ok=True)
        save_figure(fig, target, bbox_inches="tight")
    return fig


def _draw_key(fig: Any, top: float, color_of: Any, g: nx.DiGraph, has_path: bool, has_success: bool,
              notes: Sequence[str]) -> None:
    """The legend under the drawing: what the colours, borders, the bold path and p̂ mean, and the
    texts of numbered edge marks."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    progress_agents = sorted({str(a) for _, _, d in g.edges(data=True) for a in (d.get("progress") or ())
                              if len(d.get("progress") or ()) == 1})
    handles: list[Any] = [Line2D([], [], color=color_of(a), linewidth=1.5, label=f"only {a} progresses")
                          for a in progress_agents]
    if any(len(d.get("progress") or ()) > 1 for _, _, d in g.edges(data=True)):
        handles.append(Line2D([], [], color="#555555", linewidth=1.5, label="several agents progress"))
    if has_path:
        handles.append(Line2D([], [], color=_HIGHLIGHT, linewidth=2.6, label="the policy's path (bold)"))
    handles += [
        Patch(facecolor="#eef5ff", edgecolor="#666666", label="initial vertex"),
        Patch(facecolor="#eaf7ea", edgecolor="#666666", label="final vertex (double border)"),
    ]
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, top), ncol=min(len(handles), 4),
               fontsize=7.5, frameon=False)
    lines = ["edge text: the safe sets Z_safe of the progressing agents"
             + ("; p̂: the learned edge policy's estimated success probability" if has_success else "")]
    lines += [f"[{k}] {text}" for k, text in enumerate(notes, 1)]
    fig.text(0.01, 0.005, "\n".join(lines), ha="left", va="bottom", fontsize=7, color="#333333")
