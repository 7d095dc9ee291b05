"""The ``marl-search`` command line.

Games are found through the entry-point group ``marl_spec.scenarios``: each entry point
loads a catalogue object with ``scenarios() -> [(name, k)]`` and
``scenario(name, k) -> Scenario`` (``games:catalog`` is the built-in one), so a user's
own package can add games the same way.

Subcommands:
    marl-search list [--graphs] [--game NAME]   list scenarios (and their graph sizes)
"""

from __future__ import annotations

import argparse
import itertools
import sys
from collections.abc import Mapping, Sequence
from importlib.metadata import entry_points
from typing import Any

from .graph.abstract import abstract_graph
from .graph.product import product_graph
from .nash.reward_machine import reward_machine
from .spec.ast import Spec
from .types import AgentID

__all__ = ["main", "load_catalogs", "graph_summary"]


def load_catalogs() -> list[Any]:
    """Every scenario catalogue registered under the ``marl_spec.scenarios`` entry-point group."""
    catalogs = []
    for ep in entry_points(group="marl_spec.scenarios"):
        catalogs.append(ep.load())
    return catalogs


def find_scenario(name: str, k: int) -> Any:
    """Scenario ``(name, k)`` from the first catalogue that has game ``name``."""
    known: list[str] = []
    for catalog in load_catalogs():
        names = {n for n, _ in catalog.scenarios()}
        if name in names:
            return catalog.scenario(name, k)
        known.extend(sorted(names))
    raise SystemExit(f"marl-search: unknown game {name!r}; available: {', '.join(sorted(set(known))) or '(none)'}")


def graph_summary(specs: Mapping[AgentID, Spec]) -> dict[str, Any]:
    """Sizes the foundation issue asks for: |U_i|, Σ_B |Ū_B| and |Ē_B|, |Q_i| per agent."""
    graphs = {a: abstract_graph(s) for a, s in specs.items()}
    agents = list(specs)
    vertices = edges = paths = 0
    for r in range(len(agents) + 1):
        for active in itertools.combinations(agents, r):
            pg = product_graph(graphs, active=active)
            vertices += pg.graph.number_of_nodes()
            edges += pg.graph.number_of_edges()
            paths += pg.count_paths()
    rms = {a: reward_machine(s) for a, s in specs.items()}
    return {
        "agents": len(agents),
        "abstract_vertices": {str(a): g.num_vertices for a, g in graphs.items()},
        "product_vertices": vertices,
        "product_edges": edges,
        "product_paths": paths,
        "reward_machine_states": {str(a): rm.size for a, rm in rms.items()},
    }


def _cmd_list(args: argparse.Namespace) -> int:
    rows = []
    for catalog in load_catalogs():
        for name, k in catalog.scenarios():
            if args.game and name != args.game:
                continue
            sc = catalog.scenario(name, k)
            print(f"{name} φ{k}: {sc.title}")
            if args.specs or args.graphs:
                for agent, spec in sc.specs.items():
                    print(f"    {agent}: {spec}")
            if args.graphs:
                s = graph_summary(sc.specs)
                rows.append((name, k, s))
                print(
                    f"    agents={s['agents']} |U_i|={list(s['abstract_vertices'].values())} "
                    f"Σ_B|V(G_B)|={s['product_vertices']} Σ_B|E(G_B)|={s['product_edges']} "
                    f"Σ_B paths={s['product_paths']} |Q_i|={list(s['reward_machine_states'].values())}"
                )
    if not rows and args.graphs and args.game:
        print(f"marl-search: no scenarios for game {args.game!r}", file=sys.stderr)
        return 2
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="marl-search", description="High-welfare ε-Nash equilibria from SPECTRL specifications (HIGHNASHSEARCH)."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p_list = sub.add_parser("list", help="list the built-in games and their specifications")
    p_list.add_argument("--game", help="only this game (e.g. intersection)")
    p_list.add_argument("--specs", action="store_true", help="print every agent's specification")
    p_list.add_argument(
        "--graphs", action="store_true", help="also print abstract/product graph sizes and reward-machine sizes"
    )
    p_list.set_defaults(func=_cmd_list)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``marl-search``."""
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
