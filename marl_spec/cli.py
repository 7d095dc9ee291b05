"""The ``marl-search`` command line.

Games are found through the entry-point group ``marl_spec.scenarios`` (``marl_spec.scenarios``
reads it; ``games:catalog`` is the built-in catalogue), so a user's own package can add games
the same way.

Subcommands:
    marl-search list [--graphs] [--game NAME]   list scenarios (and their graph sizes)
    marl-search run GAME --spec K [...]         run HIGHNASHSEARCH, print a summary, write the result JSON
    marl-search render RESULT.json --out F      replay a result's policy as a GIF / MP4 / PNG strip
    marl-search graph GAME --spec K --out F     draw an abstract graph or a product graph G_B
    marl-search plot RESULTS_DIR [--out DIR]    welfare / ε_min / samples plots beside the thesis' figures
    marl-search check RESULT.json [--samples N] re-certify a result's policy from fresh samples (ε̄; exit 0 certified, 1 not)
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import logging
import os
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .cli_support import (
    EXIT_USAGE,
    CliError,
    Parser,
    add_output_flags,
    ascii_int,
    check_output_dir,
    check_output_file,
    comma_list,
    did_you_mean,
    output,
    parse_count,
    run_command,
    save_json,
)
from .scenarios import find_scenario as _find_scenario
from .scenarios import load_catalogs

if TYPE_CHECKING:  # the commands import what they use, so that `-h` starts at once
    from .spectrl.ast import Spec
    from .types import AgentID

__all__ = ["main", "load_catalogs", "graph_summary"]


def find_scenario(name: str, k: int, variant: str | None = None) -> Any:
    """Scenario ``(name, k)`` (``variant`` if given) of the catalogue that has game ``name``; an unknown
    game is a usage error with a suggestion."""
    try:
        return _find_scenario(name, k, variant)
    except ValueError as exc:
        if not str(exc).startswith("unknown game"):
            raise
        known = sorted({n for catalog in load_catalogs() for n, _ in catalog.scenarios()})
        raise CliError(f"unknown game {name!r}{did_you_mean(name, known)}; available: {', '.join(known) or '(none)'}") from None


def graph_summary(specs: Mapping[AgentID, Spec]) -> dict[str, Any]:
    """Graph sizes of a scenario: |U_i|, Σ_B |Ū_B| and |Ē_B| (Def. 6.2), Σ_B paths, |Q_i| per agent."""
    from .graph.abstract import abstract_graph
    from .graph.product import product_graph
    from .spectrl.reward_machine import reward_machine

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
    if args.game:
        known = sorted({n for catalog in load_catalogs() for n, _ in catalog.scenarios()})
        if args.game not in known:
            raise CliError(f"unknown game {args.game!r}{did_you_mean(args.game, known)}; available: {', '.join(known)}")
    for catalog in load_catalogs():
        for name, k in catalog.scenarios():
            if args.game and name != args.game:
                continue
            sc = catalog.scenario(name, k)
            title = sc.title.split(": ", 1)[1] if sc.title.startswith(f"{sc.title.split(' φ')[0]} φ{k}: ") else sc.title
            print(f"{name} φ{k}: {title}")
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


def default_run_path(root: str | os.PathLike[str], game: str, k: int, algorithm: str, seed: int) -> Path:
    """``<root>/policies/<game>/phi<k>/<algorithm>/seed<seed>.json``: single runs with their policy
    (``<root>/runs/`` belongs to the benchmark harness, whose records a single run must not replace)."""
    return Path(root) / "policies" / game / f"phi{k}" / algorithm / f"seed{seed}.json"


def _parse_k(text: str) -> int | str:
    from .validation import MAX_COUNT

    if text in ("pac", "adaptive"):
        return text
    value = parse_count(text)
    if value is None or not 1 <= value <= MAX_COUNT:
        raise argparse.ArgumentTypeError(f'expected an integer from 1 to {MAX_COUNT:,}, "pac" or "adaptive", got {text[:40]!r}')
    return value


def _parse_budget(text: str) -> int | str:
    from .validation import MAX_COUNT

    if text in ("verify", "certify"):
        return text
    value = parse_count(text)
    if value is None or not 1 <= value <= MAX_COUNT:
        raise argparse.ArgumentTypeError(
            f'expected "verify", "certify" or a number of samples from 1 to {MAX_COUNT:,} (e.g. 2e6), got {text[:40]!r}'
        )
    return value


def _add_search_flags(parser: argparse.ArgumentParser) -> None:
    """One flag per ``SearchConfig`` field (``--edge-steps`` for ``edge_steps``)."""
    from .search.config import SearchConfig

    for f in dataclasses.fields(SearchConfig):
        if f.name in _NESTED:
            _add_nested_flags(parser, f.name)
            continue
        flag = "--" + f.name.replace("_", "-")
        kind: Any = {"float": float, "int": int}.get(str(f.type), None)
        if f.name == "samples_per_pair":
            kind = _parse_k
        elif f.name == "sample_budget":
            kind = _parse_budget
        elif f.name in ("max_candidates", "edge_steps"):
            kind = int
        text = f.metadata.get("help", "")
        if "(default" not in text:
            text += f" (default: {f.default})"
        extra: dict[str, Any] = {}
        if str(f.type) == "bool":  # --certify / --no-certify
            parser.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction, default=None,
                                help=text.replace("%", "%%"))
            continue
        if f.name == "candidates":
            from .search.config import CANDIDATE_SOURCES

            extra["choices"] = CANDIDATE_SOURCES
        elif f.name == "model":
            from .search.config import MODELS

            extra["choices"] = MODELS
        parser.add_argument(flag, dest=f.name, type=kind, default=None, help=text.replace("%", "%%"), **extra)


_NESTED = {"estimation": "adaptive estimation", "planner": "planned candidates"}
"""The ``SearchConfig`` fields that nest settings of their own (``AdaptiveRule``, ``PlannerConfig``),
with what their flags' help calls them."""


def _nested_kind(name: str) -> type[Any]:
    """The settings class of ``SearchConfig.<name>`` (``AdaptiveRule``, ``PlannerConfig``)."""
    from .search.config import SearchConfig

    (f,) = [f for f in dataclasses.fields(SearchConfig) if f.name == name]
    assert f.default_factory is not dataclasses.MISSING
    return type(f.default_factory())


def _add_nested_flags(parser: argparse.ArgumentParser, name: str) -> None:
    """One flag per field of ``SearchConfig.<name>``'s settings, ``--<name>-<field>``
    (``--estimation-rollouts``, ``--planner-levels 0.1 0.5``, ``--no-planner-smoothing``)."""
    kind = _nested_kind(name)
    defaults = kind()
    for f in dataclasses.fields(kind):
        flag, dest = f"--{name}-" + f.name.replace("_", "-"), f"{name}.{f.name}"
        text = f"{_NESTED[name]}: {f.name} ({kind.__name__}; default: {getattr(defaults, f.name)})".replace("%", "%%")
        typed = str(f.type)
        if typed == "bool":
            parser.add_argument(flag, dest=dest, action=argparse.BooleanOptionalAction, default=None, help=text)
        elif typed.startswith("tuple"):  # a list of numbers, possibly none
            parser.add_argument(flag, dest=dest, type=float, nargs="*", default=None, help=text)
        else:
            parser.add_argument(flag, dest=dest, type=float if typed.startswith("float") else int, default=None,
                                help=text)


def search_options(args: argparse.Namespace) -> dict[str, Any]:
    """The ``SearchConfig`` fields the command line set (``estimation`` and ``planner`` from their
    ``--estimation-*`` and ``--planner-*`` flags)."""
    from .search import SearchConfig

    options = {f.name: getattr(args, f.name) for f in dataclasses.fields(SearchConfig)
               if f.name not in _NESTED and getattr(args, f.name) is not None}
    for name in _NESTED:
        kind = _nested_kind(name)
        given = {f.name: getattr(args, f"{name}.{f.name}") for f in dataclasses.fields(kind)
                 if getattr(args, f"{name}.{f.name}", None) is not None}
        if given:
            options[name] = kind(**{k: tuple(v) if isinstance(v, list) else v for k, v in given.items()})
    return options


def _cmd_run(args: argparse.Namespace) -> int:
    from .evaluation import exact_scores
    from .evaluation.result import Evaluation
    from .markov.protocols import has_transition_model
    from .run_result import run_record
    from .search import SearchConfig, high_nash_search
    from .search.high_nash_search import algorithm_name

    sc = find_scenario(args.game, args.spec, args.variant)
    options = search_options(args)
    algorithm = algorithm_name(options.get("candidates", SearchConfig.candidates), options.get("model", SearchConfig.model))
    given = args.out if args.out is not None else default_run_path(args.results, sc.name, sc.k, algorithm, args.seed)
    out = check_output_file(given)  # before the search: a long run must not end in a result it cannot write
    wall0, cpu0 = time.perf_counter(), time.process_time()
    with output(args) as progress:
        result = high_nash_search(sc.game, sc.specs, seed=args.seed, on_progress=progress, **options)
    print(f"{sc.title}  [seed {args.seed}]")
    print(result.summary(), flush=True)
    ev = seconds = None
    if result.found and not args.no_evaluate and has_transition_model(sc.game):
        t_eval = time.perf_counter()
        if result.config.get("model") == "exact":  # the search's J_j and dev_j are already M's (Thm. 6.8)
            ev = Evaluation.of(dict(result.scores), dict(result.deviations), "exact")
        else:
            with output(args) as progress:
                ev = exact_scores(sc.game, sc.specs, result.policy, on_progress=progress)
        seconds = time.perf_counter() - t_eval
        print(f"exact evaluation on the true model: welfare {ev.welfare:.3f}, ε_min {ev.epsilon_min:.4f}")
    data = run_record(
        result, game=sc.name, spec=sc.k, variant=args.variant, seed=args.seed,
        settings={k: dataclasses.asdict(v) if dataclasses.is_dataclass(v) else v for k, v in options.items()}, evaluation=ev,
        evaluation_time=seconds, wall_time=time.perf_counter() - wall0, cpu_time=time.process_time() - cpu0,
        include_policy=not args.no_policy,
    )
    save_json(out, data)
    print(f"result written to {out}")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    from .viz.render import render_rollout, write_frames

    select = _frame_list(args.frames)
    if not (args.fps > 0 and args.fps < float("inf")):
        raise CliError(f"--fps must be a number > 0, got {args.fps:g}")
    if args.columns < 1:
        raise CliError(f"--columns must be a positive integer, got {args.columns}")
    if args.seed < 0 or args.deviation_step < 0:
        raise CliError("--seed and --deviation-step must be >= 0")
    if args.deviation_action is not None and args.deviate is None:
        raise CliError("--deviation-action needs --deviate (the agent that plays it)")
    check_output_file(args.out, suffixes=(".gif", ".mp4", ".png"), inputs=[args.result])
    rendered = render_rollout(  # checks --deviate, --deviation-action and --frames before the replay
        args.result, out=None, seed=args.seed, deviate=args.deviate, deviation_step=args.deviation_step,
        deviation_action=args.deviation_action, select=select,
    )
    rendered.path = write_frames(rendered.frames, args.out, fps=args.fps, select=select, columns=args.columns)
    replay = rendered.rollout
    count = len(select) if select is not None else len(rendered.frames)
    print(f"{count} of {len(rendered.frames)} frames (H = {replay.horizon}) written to {rendered.path}")
    if replay.deviator is not None:
        when = f"from step {replay.deviation_step}" if replay.deviation_step is not None else "never (it matched the policy)"
        punished = next((p for p in replay.punished if p is not None), None)
        print(f"{replay.deviator} deviates ({replay.mode}) {when}; punishment {'started' if punished else 'not triggered'}")
    return 0


def _frame_list(text: str | None) -> list[int] | None:
    """``--frames 0,1,2`` as a list of frame indices ≥ 0."""
    if text is None:
        return None
    try:
        select = [ascii_int(k) for k in comma_list(text, "--frames", "0,1,2")]
    except ValueError:
        raise CliError(f"--frames expects frame numbers such as 0,1,2, got {text!r}") from None
    if not select or min(select) < 0:
        raise CliError(f"--frames expects frame numbers >= 0 such as 0,1,2, got {text!r}")
    return select


def _cmd_graph(args: argparse.Namespace) -> int:
    from .viz.graphs import draw_graph, graph_for

    check_output_file(args.out, suffixes=(".svg", ".png", ".pdf"), inputs=[args.result] if args.result else [])
    sc = find_scenario(args.game, args.spec, args.variant)
    agents = list(sc.specs)
    active = None
    if args.active is not None:
        active = [_agent_name(a, agents) for a in comma_list(args.active, "--active", "agent_0,agent_2")]
    agent = _agent_name(args.agent, agents) if args.agent is not None else None
    if args.result is not None:
        _check_result_scenario(args.result, sc)
    picture = graph_for(sc.specs, agent=agent, active=active, result=args.result)
    draw_graph(picture, out=args.out, layout=args.layout, edge_labels=not args.no_edge_labels)
    print(f"{picture.title} written to {args.out}")
    return 0


def _check_result_scenario(path: str, sc: Any) -> None:
    """The result file at ``path`` is of scenario ``sc``: its game and spec fields, the specs it
    records and those its policy was computed for (``CliError`` naming both when not)."""
    from .errors import PolicyFormatError
    from .run_result import record_scenario
    from .viz.common import check_result_specs, load_result

    data = load_result(path)
    theirs = find_scenario(*record_scenario(data))
    if (theirs.name, theirs.k, theirs.variant) != (sc.name, sc.k, sc.variant):
        raise CliError(f"--result {path!r} is a result of {theirs.title}, not of {sc.title}")
    try:
        check_result_specs(data, sc.specs, sc.game)
    except PolicyFormatError as exc:
        raise CliError(f"--result {path!r} names {sc.title}, but {exc}") from None


def _agent_name(text: str, agents: list[str]) -> str:
    from .viz.common import resolve_agent

    return resolve_agent(text, agents)


def _cmd_plot(args: argparse.Namespace) -> int:
    from .viz.plots import plot_results

    out = args.out if args.out is not None else os.path.join(args.results_dir, "plots")
    if not os.path.isdir(args.results_dir):
        raise CliError(f"results folder {args.results_dir!r} does not exist")
    check_output_dir(out)
    formats = [f.lstrip(".") for f in comma_list(args.formats, "--formats", "png,svg")]
    written = plot_results(args.results_dir, out, formats=formats)
    if not written:
        print(f"marl-search: error: no run files under {args.results_dir} (expected runs/<game>/phi<k>/<algorithm>/seed<s>.json)", file=sys.stderr)
        return EXIT_USAGE
    for game, paths in written.items():
        print(f"{game}: {', '.join(str(p) for p in paths)}")
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    from .certificate.check import check_result
    from .markov.budget import DEFAULT_MAX_STATES
    from .markov.protocols import has_transition_model
    from .run_result import record_scenario
    from .validation import MAX_COUNT, in_range
    from .viz.common import load_policy_record, load_result

    if not 2 <= args.samples <= MAX_COUNT:
        raise CliError(f"--samples must be an integer from 2 to {MAX_COUNT:,}, got {args.samples}")
    if args.seed < 0:
        raise CliError(f"--seed must be >= 0, got {args.seed}")
    for flag in ("epsilon", "p"):  # the flags before the file is read, the record's values after
        if getattr(args, flag) is not None:
            in_range(f"--{flag}", getattr(args, flag), 0.0, 1.0, low_open=True)
    if args.out is not None:
        check_output_file(args.out, suffixes=(".json",), inputs=[args.result])
    data = load_result(args.result)
    sc = find_scenario(*record_scenario(data))
    config = data.get("config") if isinstance(data.get("config"), dict) else {}
    epsilon = args.epsilon if args.epsilon is not None else config.get("epsilon")
    if epsilon is None:
        raise CliError(f"{args.result} records no ε (config.epsilon); give --epsilon")
    p = args.p if args.p is not None else config.get("p", 0.05)
    for flag, value in (("epsilon", epsilon), ("p", p)):  # before the policy loads
        in_range(f"{args.result}'s config.{flag}", value, 0.0, 1.0, low_open=True)
    if args.exact and not has_transition_model(sc.game):
        raise CliError(f"--exact needs a game with transition_distribution; {sc.name} has none")
    data, sc, policy = load_policy_record(data, use="check")  # after every check that needs no policy
    report = check_result(
        sc.game, sc.specs, policy, samples_per_pair=args.samples, p=p, seed=args.seed, epsilon=epsilon,
        max_states=int(config.get("max_states") or DEFAULT_MAX_STATES), reachable=args.reachable,
    )
    if args.exact:
        from .evaluation import exact_scores

        ev = exact_scores(sc.game, sc.specs, policy)
        report.exact_epsilon_min, report.exact = float(ev.epsilon_min), ev.to_json()
    print(f"{sc.title}  [{data.get('algorithm', '?')} seed {data.get('seed', '?')}; check seed {args.seed}]")
    print(report.summary())
    if args.out is not None:
        save_json(args.out, {"result": str(args.result), "game": sc.name, "spec": sc.k, "variant": sc.variant, **report.to_json()})
        print(f"report written to {args.out}")
    return 0 if report.certified else EXIT_NOT_CERTIFIED


EXIT_NOT_CERTIFIED = 1
"""``marl-search check``: the policy ran through the check but ε̄ > ε."""


def _add_check_parser(sub: Any) -> None:
    p_check = sub.add_parser(
        "check", help="re-certify a result's policy from fresh samples: ε̄, J_j lower and dev_j upper bounds",
        description="Draw a fresh BFS-ESTIMATE of the result's game (K samples per pair, a tenth of them fixing the "
        "cells of the confidence sets), bound ε_min of the saved policy from it, and compare ε̄ with ε. "
        "Exit codes: 0 certified (ε̄ ≤ ε), 1 not certified, 2 bad input.",
    )
    p_check.add_argument("result", help="a result JSON written by `marl-search run` (with its policy)")
    p_check.add_argument("--samples", type=int, default=2000, help="K, fresh samples per (state, joint action) (default: 2000)")
    p_check.add_argument("--p", type=float, default=None, help="failure probability of the bound (default: the record's p)")
    p_check.add_argument("--epsilon", type=float, default=None, help="certify at this ε (default: the record's ε)")
    p_check.add_argument("--seed", type=int, default=0, help="seed of the check's own sample stream (default: 0)")
    p_check.add_argument("--reachable", action="store_true",
                         help="sample only the pairs the policy and its one-agent deviations play (fewer samples)")
    p_check.add_argument("--exact", action="store_true", help="also print the exact ε_min on the game's true model")
    p_check.add_argument("--out", default=None, help="also write the report as JSON here")
    p_check.set_defaults(func=_cmd_check)


def _add_viz_parsers(sub: Any) -> None:
    """The ``render``, ``graph`` and ``plot`` subcommands (``marl_spec.viz``)."""
    p_render = sub.add_parser("render", help="replay a result's policy in its game and write an animation")
    p_render.add_argument("result", help="a result JSON written by `marl-search run`")
    p_render.add_argument("--out", required=True, help="output file: .gif, .mp4 or .png (a strip of frames)")
    p_render.add_argument("--seed", type=int, default=0, help="seed of the replay (default: 0)")
    p_render.add_argument("--deviate", default=None, help="an agent (agent_2 or 2) that deviates")
    p_render.add_argument("--deviation-step", type=int, default=0, help="the step from which it deviates (default: 0)")
    p_render.add_argument(
        "--deviation-action", type=int, default=None,
        help="the action it plays from then on (default: its exact best response, first step forced off the policy)",
    )
    p_render.add_argument("--fps", type=float, default=2.0, help="frames per second (default: 2)")
    p_render.add_argument("--frames", default=None, help="only these frames, e.g. 0,1,2,3 (default: all H+1)")
    p_render.add_argument("--columns", type=int, default=7, help="frames per row of a .png strip (default: 7)")
    p_render.set_defaults(func=_cmd_render)

    p_graph = sub.add_parser("graph", help="draw an agent's abstract graph or a product graph G_B")
    p_graph.add_argument("game", help="game name (see `marl-search list`)")
    p_graph.add_argument("--spec", type=int, required=True, help="the thesis' spec number k (φk)")
    p_graph.add_argument("--variant", default=None, help="spec variant (e.g. prose for single-lane)")
    which = p_graph.add_mutually_exclusive_group()
    which.add_argument("--agent", default=None, help="draw this agent's abstract graph")
    which.add_argument("--active", default=None, help="draw G_B for these agents, e.g. agent_0,agent_2 or 0,2")
    p_graph.add_argument("--result", default=None, help="highlight the path of this result's policy (and its edge successes)")
    p_graph.add_argument("--layout", choices=("auto", "dot", "layered"), default="auto",
                         help="auto: Graphviz dot if installed, else a layered networkx layout")
    p_graph.add_argument("--no-edge-labels", action="store_true", help="leave the safe sets off the edges")
    p_graph.add_argument("--out", required=True, help="output file: .svg, .png or .pdf")
    p_graph.set_defaults(func=_cmd_graph)

    p_plot = sub.add_parser("plot", help="plot welfare, ε_min and samples per game beside the thesis' figures")
    p_plot.add_argument("results_dir", help="results folder holding runs/<game>/phi<k>/<algorithm>/seed<s>.json")
    p_plot.add_argument("--out", default=None, help="output folder (default: RESULTS_DIR/plots)")
    p_plot.add_argument("--formats", default="png,svg", help="file formats (default: png,svg)")
    p_plot.set_defaults(func=_cmd_plot)


def build_parser() -> argparse.ArgumentParser:
    from .version import __version__

    parser = Parser(
        prog="marl-search", description="High-welfare ε-Nash equilibria from SPECTRL specifications (HIGHNASHSEARCH).",
        epilog="Exit codes: 0 success, 1 some bench runs failed, 2 usage or bad input, 3 internal error, "
        "130 interrupted, 141 output closed by its reader (e.g. | head), 143 terminated.",
    )
    parser.add_argument("--version", action="version", version=f"marl-search {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subcommands(dest="command", required=True, metavar="COMMAND")
    p_list = sub.add_parser("list", help="list the built-in games and their specifications")
    p_list.add_argument("--game", help="only this game (e.g. intersection)")
    p_list.add_argument("--specs", action="store_true", help="print every agent's specification")
    p_list.add_argument(
        "--graphs", action="store_true", help="also print abstract/product graph sizes and reward-machine sizes"
    )
    p_list.set_defaults(func=_cmd_list)

    p_run = sub.add_parser("run", help="run HIGHNASHSEARCH on a built-in scenario")
    p_run.add_argument("game", help="game name (see `marl-search list`)")
    p_run.add_argument("--spec", type=int, required=True, help="the thesis' spec number k (φk)")
    p_run.add_argument("--variant", default=None, help="spec variant (e.g. prose for single-lane)")
    p_run.add_argument("--seed", type=int, default=0, help="the one seed of the run (default: 0)")
    _add_search_flags(p_run)
    p_run.add_argument("--out", default=None,
                       help="result JSON path (default: results/policies/<game>/phi<k>/<algorithm>/seed<s>.json)")
    p_run.add_argument("--results", default="results", help="results folder for the default path")
    p_run.add_argument("--no-policy", action="store_true", help="leave the policy out of the JSON")
    p_run.add_argument("--no-evaluate", action="store_true", help="skip exact evaluation on the true model")
    p_run.set_defaults(func=_cmd_run)
    _add_viz_parsers(sub)
    _add_check_parser(sub)
    from .bench.command import add_bench_parser
    from .bench.profile import add_profile_parser

    add_bench_parser(sub)
    add_profile_parser(sub)
    for command in parser.subcommands.values():
        add_output_flags(command)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``marl-search`` (exit codes: ``marl_spec.cli_support``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]

    def command() -> int:  # parsing too runs inside run_command: a Ctrl-C while it loads is one line
        args = build_parser().parse_args(argv)
        timed = "%(asctime)s " if getattr(args, "verbose", 0) else ""
        logging.basicConfig(
            level=logging.WARNING, format=timed + "%(levelname)s %(name)s: %(message)s", datefmt="%H:%M:%S"
        )
        return int(args.func(args))

    return run_command(command, debug=debug)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
