"""HIGHNASHSEARCH with ``model="exact"``: planned candidates verified on the true model M, no
simulator step, ε̄ = the exact ε_min of π ⋈ τ; games without ``transition_distribution`` and bad
``model`` values are refused before any work; ``marl-search run --model exact`` records 0 samples
and ``marl-search bench --algorithms high-nash-exact`` runs the exact row."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

import games
from marl_spec import GameCapabilityError
from marl_spec.certificate.certify import exact_verdict
from marl_spec.cli import main
from marl_spec.evaluation import exact_scores
from marl_spec.search import high_nash_search

NO_SAMPLES = {"enumeration": 0, "estimation": 0, "evaluation": 0, "total": 0}


@pytest.mark.parametrize(("game", "k", "welfare"), [("single-lane", 1, 1.0), ("intersection", 2, 0.72)])
def test_exact_mode_is_an_exact_equilibrium_without_samples(game: str, k: int, welfare: float) -> None:
    sc = games.scenario(game, k)
    result = high_nash_search(sc.game, sc.specs, model="exact")
    assert result.found and result.algorithm == "high-nash-exact"
    assert result.samples == NO_SAMPLES and result.samples_per_pair == 0
    ev = exact_scores(sc.game, sc.specs, result.policy)
    assert result.epsilon_bound == pytest.approx(ev.epsilon_min, abs=1e-12) and ev.epsilon_min <= 0.05
    assert result.welfare == pytest.approx(ev.welfare, abs=1e-9) and result.welfare >= welfare - 1e-9
    assert result.verdict == f"exact ε-Nash equilibrium (ε_min = {result.epsilon_bound:.4f})"
    assert result.certificate is not None and result.certificate["method"] == "exact"
    assert "exact: ε_min" in result.summary()


class _SimulatorOnly:
    """Single Lane without ``transition_distribution``: a simulator and nothing more."""

    def __init__(self) -> None:
        self._env = games.make("single-lane")
        self.possible_agents = self._env.possible_agents
        self.horizon = self._env.horizon
        self.predicates = self._env.predicates

    def reset(self, seed: int | None = None, options: Any = None) -> Any:
        return self._env.reset(seed=seed, options=options)

    def step(self, actions: Any) -> Any:
        return self._env.step(actions)

    def action_space(self, agent: str) -> Any:
        return self._env.action_space(agent)

    def snapshot(self) -> Any:
        return self._env.snapshot()

    def restore(self, state: Any) -> None:
        self._env.restore(state)


def test_a_game_without_a_model_is_refused_by_name() -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises(GameCapabilityError, match=r'model="exact" needs transition_distribution'):
        high_nash_search(_SimulatorOnly(), sc.specs, model="exact")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"model": "true"}, r"model must be one of 'sampled', 'exact', got 'true'"),
        ({"model": "exact", "samples_per_pair": 100}, r'samples_per_pair applies to model="sampled" only'),
        ({"model": "exact", "sample_budget": "verify"}, r'sample_budget applies to model="sampled" only'),
    ],
)
def test_bad_model_settings_are_refused(kwargs: dict[str, Any], message: str) -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises(ValueError, match=message):
        high_nash_search(sc.game, sc.specs, **kwargs)


def test_cli_run_with_model_exact_records_no_samples(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run.json"
    code = main(
        ["run", "intersection", "--spec", "1", "--model", "exact", "--quiet", "--no-evaluate", "--out", str(out)]
    )
    assert code == 0, capsys.readouterr().err
    record = json.loads(out.read_text())
    assert record["samples"] == 0 and record["samples_by_phase"] == NO_SAMPLES
    assert record["algorithm"] == "high-nash-exact" and record["verdict"].startswith("exact ε-Nash equilibrium")


def test_exact_verdict_words_what_is_known() -> None:
    assert exact_verdict(0.01, 0.05, accepted=True) == "exact ε-Nash equilibrium (ε_min = 0.0100)"
    assert exact_verdict(0.08, 0.05, accepted=True) == "not an ε-Nash equilibrium: exact ε_min = 0.0800 > ε = 0.05"
    assert exact_verdict(None, 0.05, accepted=False) == "no equilibrium found"


def test_bench_runs_the_exact_row(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["bench", "--games", "single-lane", "--specs", "1", "--algorithms", "high-nash-exact", "--runs", "1",
            "--workers", "1", "--out", str(tmp_path)]
    assert main(args) == 0, capsys.readouterr().err
    record = json.loads((tmp_path / "runs/single-lane/phi1/high-nash-exact/seed0.json").read_text())
    assert record["status"] == "ok" and record["samples"] == 0 and record["welfare"] == pytest.approx(1.0)
    assert record["epsilon_min"] <= 0.05 and record["epsilon_bound"] == pytest.approx(record["epsilon_min"], abs=1e-9)


def test_cli_run_with_model_exact_evaluates_with_the_searchs_own_exact_values(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """In exact mode J_j and dev_j are computed on M itself (Thm. 6.8): the command's evaluation is
    those values, and they agree with an independent exact evaluation of the saved policy."""
    from marl_spec.evaluation import exact_scores
    from marl_spec.search import SearchResult

    out = tmp_path / "run.json"
    assert main(["run", "single-lane", "--spec", "4", "--model", "exact", "--quiet", "--out", str(out)]) == 0
    record = json.loads(out.read_text())
    sc = games.scenario("single-lane", 4)
    ev = exact_scores(sc.game, sc.specs, SearchResult.from_json(record, sc.game).policy)
    assert record["epsilon_min_method"] == "exact"
    for agent, j in ev.scores.items():
        assert record["scores"][agent] == pytest.approx(j, abs=1e-9)
        assert record["best_response"][agent] == pytest.approx(ev.best_response[agent], abs=1e-9)
    assert record["epsilon_min"] == pytest.approx(ev.epsilon_min, abs=1e-9)
