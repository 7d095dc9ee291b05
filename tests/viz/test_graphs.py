"""Graph drawings: one SVG node per vertex of the Figure 5.1 graph, highlighted policy paths,
and the layout fallback when Graphviz is missing or broken."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

import games
from marl_spec import abstract_graph, achieve, or_, product_graph, seq
from marl_spec.spectrl.predicates import Atom
from marl_spec.viz import draw_graph, graph_for
from marl_spec.viz import graphs as graphs_module

s1 = Atom("in_S1", lambda s: 1.0 if s == 1 else -1.0)
s2 = Atom("in_S2", lambda s: 1.0 if s == 2 else -1.0)
s3 = Atom("in_S3", lambda s: 1.0 if s == 3 else -1.0)
avoid = Atom("avoid_O", lambda s: -1.0 if s == 4 else 1.0)
PHI_EX = seq(or_(achieve(s1), achieve(s2)), achieve(s3)).ensuring(avoid)  # Figure 5.1


def _count(svg: str, kind: str) -> int:
    return len(re.findall(rf'id="{kind}-\d+"', svg))


def test_figure_5_1_graph_has_one_svg_node_per_vertex(tmp_path: Path) -> None:
    graph = abstract_graph(PHI_EX)
    out = tmp_path / "phi_ex.svg"
    draw_graph(graph, out=out, title="φ_ex", layout="layered")
    svg = out.read_text()
    assert _count(svg, "node") == graph.num_vertices == 4
    assert _count(svg, "edge") == graph.graph.number_of_edges() == 4
    assert _count(svg, "final") == 1  # the double border of u3
    for text in ("in_S1", "in_S3", "avoid_O"):  # subgoal and safety predicates are written out
        assert text in svg


def test_product_graph_path_is_highlighted_with_edge_successes(
    intersection_result: dict[str, Any], tmp_path: Path
) -> None:
    sc = games.scenario("intersection", 1)
    picture = graph_for(sc.specs, result=intersection_result)
    accepted = next(c for c in intersection_result["candidates"] if c["accepted"])
    assert sorted(picture.graph.agents) == sorted(accepted["active"])
    assert picture.path is not None and len(picture.path) == len(accepted["path"])
    assert picture.edge_success == pytest.approx(accepted["edge_success"])
    out = tmp_path / "product.svg"
    draw_graph(picture, out=out)
    svg = out.read_text()
    assert _count(svg, "node") == picture.graph.graph.number_of_nodes()
    assert "p̂ = " in svg
    # the agent view: the accepted path projected on one agent's abstract graph
    agent = accepted["active"][0]
    single = graph_for(sc.specs, agent=agent, result=intersection_result)
    assert single.path is not None and single.path[0] == 0
    draw_graph(single, out=tmp_path / "agent.png")
    assert (tmp_path / "agent.png").stat().st_size > 0


def test_a_path_that_is_not_in_the_graph_is_refused() -> None:
    graph = abstract_graph(PHI_EX)
    with pytest.raises(ValueError, match="not an edge"):
        draw_graph(graph, path=[0, 3])


def test_missing_graphviz_falls_back_to_the_networkx_layout(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    graphs = {a: abstract_graph(s) for a, s in games.scenario("intersection", 1).specs.items()}
    pg = product_graph(graphs)
    monkeypatch.setattr(graphs_module.shutil, "which", lambda name: None)
    pos, used = graphs_module.graph_layout(pg, layout="dot")
    assert used == "layered" and set(pos) == set(pg.graph.nodes)
    draw_graph(pg, out=tmp_path / "no_dot.png", layout="dot")
    assert (tmp_path / "no_dot.png").stat().st_size > 0


def test_broken_graphviz_falls_back_too(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    broken = tmp_path / "dot"
    broken.write_text("#!/bin/sh\necho 'dot: broken' >&2\nexit 3\n")
    broken.chmod(0o755)
    monkeypatch.setattr(graphs_module.shutil, "which", lambda name: str(broken))
    pos, used = graphs_module.graph_layout(abstract_graph(PHI_EX))
    assert used == "layered" and len(pos) == 4


def test_graph_for_rejects_bad_selections() -> None:
    specs = games.scenario("intersection", 1).specs
    with pytest.raises(ValueError, match="either"):
        graph_for(specs, agent="agent_0", active=["agent_1"])
    with pytest.raises(ValueError, match="unknown agent"):
        graph_for(specs, active=["agent_7"])


@pytest.mark.parametrize("name, k", [("intersection", 4), ("intersection", 3), ("single-lane", 4)])
def test_product_graph_labels_do_not_overlap_and_the_key_explains_the_marks(name: str, k: int) -> None:
    sc = games.scenario(name, k)
    fig = draw_graph(graph_for(sc.specs, active=list(sc.specs)))
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    boxes = [t.get_window_extent(renderer) for t in ax.texts
             if t.get_text() and not str(t.get_gid() or "").startswith("final-") and t.get_gid() != "start"]
    assert len(boxes) > 5
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            assert not a.overlaps(b), (a, b)
    legend = " ".join(t.get_text() for leg in fig.legends for t in leg.get_texts())
    assert "several agents progress" in legend and "initial vertex" in legend and "final vertex" in legend
    assert any("safe sets" in t.get_text() for t in fig.texts)
