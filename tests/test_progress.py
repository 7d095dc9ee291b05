"""Progress reports (marl_spec.progress): every long phase reports totals that mean something (the
coalitions, edges, paths, states, candidates and steps the run really has), phases nest and end
as documented, and the command line's ``--quiet`` and ``-v`` do what they say."""

from __future__ import annotations

import io
import itertools
import logging
import re
import sys
from pathlib import Path

import networkx as nx
import pytest

import games
from marl_spec.cli import main
from marl_spec.evaluation import exact_scores
from marl_spec.graph.abstract import abstract_graph
from marl_spec.graph.product import product_graph
from marl_spec.progress import PhaseTracker, Steps
from marl_spec.search import high_nash_search

FAST = ["--edge-steps", "3000", "--rollouts", "50", "--samples-per-pair", "200"]


class Recorder:
    """A fake reporter: every (phase, done, total) in order."""

    def __init__(self) -> None:
        self.events: list[tuple[str, int, int]] = []

    def __call__(self, phase: str, done: int, total: int) -> None:
        self.events.append((phase, done, total))

    def of(self, phase: str) -> list[tuple[int, int]]:
        return [(d, t) for p, d, t in self.events if p == phase]


class Book(PhaseTracker):
    """A tracker that writes down what opens and closes."""

    def __init__(self) -> None:
        super().__init__()
        self.log: list[str] = []

    def opened(self, phase: str, total: int) -> None:
        self.log.append(f"+{phase}")

    def closed(self, phase: str, done: int, total: int, seconds: float) -> None:
        self.log.append(f"-{phase} {done}/{total}")


@pytest.fixture(scope="module")
def path_run():
    sc = games.scenario("intersection", 1)
    rec = Recorder()
    result = high_nash_search(sc.game, sc.specs, seed=0, edge_steps=3000, rollouts=50, samples_per_pair=200,
                              candidates="paths", on_progress=rec)
    return sc, result, rec


def test_enumeration_reports_waves_their_edges_and_every_path(path_run) -> None:
    """Alg. 4 runs in waves: the vertices of every G_B at one depth, their out-edges learned together.
    enumeration counts waves (the deepest vertex over all G_B, plus one); under each wave, edges
    count that wave's learned edges; paths count every path of every G_B."""
    sc, _, rec = path_run
    agents = list(sc.specs)
    coalitions = [c for r in range(len(agents), -1, -1) for c in itertools.combinations(agents, r)]
    graphs = {a: abstract_graph(s) for a, s in sc.specs.items()}
    pgs = [product_graph(graphs, active=c) for c in coalitions]
    depth = max(nx.dag_longest_path_length(pg.graph) for pg in pgs) + 1
    assert {t for _, t in rec.of("enumeration")} == {depth}
    assert rec.of("enumeration")[0] == (0, depth) and rec.of("enumeration")[-1] == (depth, depth)
    edges = rec.of("edges")
    learned = 0
    for i, (done, total) in enumerate(edges):
        if i + 1 == len(edges) or edges[i + 1][0] <= done:  # the last report of a wave
            assert done == total
            learned += total
    assert 0 < learned <= sum(pg.graph.number_of_edges() for pg in pgs)
    total_paths = sum(pg.count_paths() for pg in pgs)
    assert rec.of("paths") == [(k, total_paths) for k in range(1, total_paths + 1)]
    assert all(d <= t for p, d, t in rec.events)


def test_estimation_reports_each_state_and_verification_each_candidate(path_run) -> None:
    _, result, rec = path_run
    states = result.stats["model_states"]
    est = rec.of("estimation")
    assert [d for d, _ in est] == list(range(1, states + 1)) and est[-1] == (states, states)
    ver = rec.of("verification")
    assert ver[0] == (0, result.stats["candidates_enumerated"])
    assert {t for _, t in ver} == {result.stats["candidates_enumerated"]}
    assert ver[-1][0] == len(result.candidates)  # stops at the accepted candidate


def test_planned_search_reports_rounds_and_planning_steps() -> None:
    sc = games.scenario("intersection", 1)
    rec = Recorder()
    result = high_nash_search(sc.game, sc.specs, seed=0, on_progress=rec)
    rounds = result.stats["adaptive_estimation"]
    assert rec.of("adaptive estimation")[-1] == (len(rounds), len(rounds))
    n_h = len(sc.specs) * sc.game.horizon  # min-max value iteration: H steps per agent, once per model
    solves = 1 + sum(r["pairs_refined"] > 0 for r in rounds)
    assert rec.of("punishment games") == [(k, n_h) for k in range(n_h + 1)] * solves
    planning = rec.of("planning")
    assert planning and {t for _, t in planning} == {sc.game.horizon}
    assert planning[-1] == (sc.game.horizon, sc.game.horizon)
    # the exact evaluation: a forward and a backward pass over H steps per agent
    ev_rec = Recorder()
    exact_scores(sc.game, sc.specs, result.policy, on_progress=ev_rec)
    total = 2 * len(sc.specs) * sc.game.horizon
    assert ev_rec.of("exact evaluation") == [(k, total) for k in range(total + 1)]


def test_phases_nest_restart_and_end() -> None:
    book = Book()
    book("enumeration", 0, 2)
    book("edges", 1, 3)
    book("paths", 1, 4)  # a sibling of edges: edges is over
    book("enumeration", 1, 2)  # the parent again: its children are over
    book("edges", 2, 5)
    book("edges", 1, 2)  # began anew
    book("enumeration", 2, 2)  # done: it and its children end
    book("verification", 0, 9)
    book("verification", 3, 9)
    book.close()
    assert book.log == [
        "+enumeration", "+edges", "-edges 1/3", "+paths", "-paths 1/4", "+edges", "-edges 2/5", "+edges",
        "-edges 1/2", "-enumeration 2/2", "+verification", "-verification 3/9",
    ]
    # a top-level phase ends whatever an earlier one left open
    book = Book()
    book("adaptive estimation", 1, 3)
    book("planning", 4, 20)
    book("verification", 0, 2)
    assert book.log == [
        "+adaptive estimation", "+planning", "-planning 4/20", "-adaptive estimation 1/3", "+verification",
    ]
    steps = Recorder()
    tick = Steps(steps, "exact evaluation", 2)
    tick()
    tick()
    assert steps.events == [("exact evaluation", k, 2) for k in range(3)]


class FakeTerminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _run(args: list[str], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    capsys.readouterr()
    err = FakeTerminal()
    monkeypatch.setattr(sys, "stderr", err)
    code = main(args)
    monkeypatch.undo()
    return code, capsys.readouterr().out, err.getvalue()


def test_bars_on_a_terminal_and_quiet_prints_only_the_result(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    args = ["run", "single-lane", "--spec", "1", "--candidates", "paths", *FAST, "--out", str(tmp_path / "r.json")]
    code, out, err = _run(args, monkeypatch, capsys)
    assert code == 0
    assert "enumeration:" in err and "waves" in err and "verification:" in err and "exact evaluation:" in err
    code, quiet_out, quiet_err = _run([*args, "--quiet"], monkeypatch, capsys)
    assert code == 0 and quiet_err == ""
    assert quiet_out.splitlines()[0] == out.splitlines()[0] and "welfare" in quiet_out  # the result is printed


def test_verbose_logs_a_line_when_each_phase_starts_and_ends(tmp_path: Path, caplog: pytest.LogCaptureFixture,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    caplog.set_level(logging.DEBUG)
    args = ["run", "single-lane", "--spec", "1", "--candidates", "paths", *FAST, "--out", str(tmp_path / "r.json")]
    assert main([*args, "-v"]) == 0
    lines = [r.getMessage() for r in caplog.records if r.name == "marl_spec.progress" and r.levelno == logging.INFO]
    for phase in ("enumeration", "estimation", "verification", "exact evaluation"):
        assert f"{phase}: started" in lines
        assert any(line.startswith((f"{phase}: done", f"{phase}: stopped at")) for line in lines)
    assert any(re.match(r"enumeration: done, \d+ waves in ", line) for line in lines)
    assert not any("edges" in line for line in lines)  # nested phases only with -vv
    caplog.clear()
    assert main([*args, "-vv"]) == 0
    debug = [r.getMessage().strip() for r in caplog.records if r.levelno == logging.DEBUG]
    assert "edges: started" in debug
    caplog.clear()
    assert main([*args, "--quiet"]) == 0
    assert not [r for r in caplog.records if r.name == "marl_spec.progress"]


def test_bench_shows_one_bar_over_the_runs_to_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    args = ["bench", "--games", "single-lane", "--specs", "1", "--algorithms", "maqrm", "--runs", "2",
            "--set", "maqrm.steps=2000", "--set", "maqrm.rollouts=10", "--workers", "1", "--out", str(tmp_path)]
    code, out, err = _run(args, monkeypatch, capsys)
    assert code == 0 and "bench:   0%" in err and "0/2 runs" in err
    assert "[1/2] ok" in out and "tables written to" in out
    code, out, err = _run([*args, "--quiet"], monkeypatch, capsys)  # nothing left to run; the result table only
    assert code == 0 and err == "" and "[1/2]" not in out and "tables written to" in out
