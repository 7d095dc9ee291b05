"""Rendered rollouts: frame count, scenes that change exactly when the state does, cars that
move toward the crossing, deviations that trigger punishments, and the matplotlib games."""

from __future__ import annotations

import json
from collections.abc import Hashable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

import games
from marl_spec import DependencyNotInstalled
from marl_spec.evaluation import exact_best_response, exact_scores
from marl_spec.policy import policy_from_json
from marl_spec.viz import render_frames, render_rollout, rollout, write_frames
from marl_spec.viz.colors import agent_color
from marl_spec.viz.render import NOT_SATISFIED, SATISFIED


@pytest.fixture(scope="module")
def rendered(intersection_result: dict[str, Any], tmp_path_factory: pytest.TempPathFactory) -> Any:
    out = tmp_path_factory.mktemp("render") / "rollout.gif"
    return render_rollout(intersection_result, out=out)


def _centroid(scene: np.ndarray, color: tuple[int, int, int]) -> np.ndarray:
    mask = np.all(scene == np.array(color, dtype=np.uint8), axis=-1)
    assert mask.sum() > 20, f"no pixels of colour {color}"
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean(), ys.mean()])


def test_intersection_animation_has_one_frame_per_state(rendered: Any) -> None:
    horizon = rendered.rollout.horizon
    assert horizon == 20
    assert len(rendered.frames) == horizon + 1 == len(rendered.rollout.states)
    assert len({f.shape for f in rendered.frames}) == 1
    with Image.open(rendered.path) as gif:
        assert gif.n_frames == horizon + 1


def test_scenes_differ_exactly_where_cars_moved(rendered: Any) -> None:
    states = rendered.rollout.states
    moved = still = 0
    for t in range(len(states) - 1):
        same = np.array_equal(rendered.scene(t), rendered.scene(t + 1))
        if states[t] == states[t + 1]:
            assert same, f"nobody moved between steps {t} and {t + 1} but the scene changed"
            still += 1
        else:
            assert not same, f"{states[t]} -> {states[t + 1]} but the scene did not change"
            moved += 1
    assert moved and still  # the replay exercises both cases
    # the legend panel below the scene carries the step number, so whole frames always differ
    assert not np.array_equal(rendered.frames[-2], rendered.frames[-1])


def test_a_car_moves_toward_the_crossing_when_its_position_decreases(rendered: Any) -> None:
    states = rendered.rollout.states
    crossing = np.array(rendered.landmarks["crossing"], dtype=float)
    checked = 0
    for t in range(len(states) - 1):
        for i, (before, after) in enumerate(zip(states[t], states[t + 1])):
            if after < before and after >= 1:
                c0 = _centroid(rendered.scene(t), agent_color(i))
                c1 = _centroid(rendered.scene(t + 1), agent_color(i))
                assert np.linalg.norm(c1 - crossing) < np.linalg.norm(c0 - crossing) - 20
                checked += 1
    assert checked > 0


def test_legend_status_matches_the_exact_outcome(rendered: Any) -> None:
    final = rendered.rollout.status[-1]
    assert set(final.values()) <= {SATISFIED, NOT_SATISFIED}
    assert rendered.rollout.punished == (None,) * len(rendered.rollout.states)  # on-policy: nobody punished


def test_best_response_actions_agree_with_exact_scores(intersection_result: dict[str, Any]) -> None:
    sc = games.scenario("intersection", 1)
    policy = policy_from_json(intersection_result["policy"], sc.game)
    ev = exact_scores(sc.game, sc.specs, policy)
    for agent in sc.specs:
        br = exact_best_response(sc.game, sc.specs[agent], policy, agent)
        assert br.value == pytest.approx(ev.best_response[agent], abs=1e-12)


def test_a_deviation_triggers_the_punishment(intersection_result: dict[str, Any]) -> None:
    sc = games.scenario("intersection", 1)
    policy = policy_from_json(intersection_result["policy"], sc.game)
    replay = rollout(sc.game, sc.specs, policy, deviate="agent_0", deviation_step=1)
    assert replay.deviator == "agent_0" and replay.deviation_step == 1
    assert replay.actions[1][0] != replay.planned[1][0]
    assert replay.punished[:2] == (None, None)
    assert all(p == "agent_0" for p in replay.punished[2:])
    fixed = rollout(sc.game, sc.specs, policy, deviate=2, deviation_step=0, deviation_action=0)
    assert all(a[2] == 0 for a in fixed.actions) and fixed.mode == "action 0"
    with pytest.raises(ValueError, match="deviation_action"):
        rollout(sc.game, sc.specs, policy, deviate=2, deviation_action=5)
    with pytest.raises(ValueError, match="unknown agent"):
        rollout(sc.game, sc.specs, policy, deviate="agent_9")


class _Forward:
    """Every agent plays action ``action`` (a minimal JointPolicy)."""

    def __init__(self, agents: list[str], action: int) -> None:
        self.agents = agents
        self.action = action

    def initial_memory(self) -> Hashable:
        return 0

    def action_distribution(self, memory: Hashable, state: Any, t: int) -> Mapping[tuple[int, ...], float]:
        return {tuple(self.action for _ in self.agents): 1.0}

    def next_memory(self, memory: Hashable, state: Any, joint_action: Any, next_state: Any, t: int) -> Hashable:
        return 0

    def sample(self, memory: Hashable, state: Any, t: int, rng: np.random.Generator) -> dict[str, int]:
        return {a: self.action for a in self.agents}


@pytest.mark.parametrize(("name", "k", "action"), [("single-lane", 1, 1), ("gridworld", 1, 2)])
def test_matplotlib_games_render_one_frame_per_state(name: str, k: int, action: int, tmp_path: Path) -> None:
    sc = games.scenario(name, k)
    replay = rollout(sc.game, sc.specs, _Forward(list(sc.game.possible_agents), action), seed=1, horizon=6)
    rendered = render_frames(sc.game, sc.specs, replay, title=f"{name} φ{k}")
    assert len(rendered.frames) == 7
    assert rendered.frames[0].dtype == np.uint8 and rendered.frames[0].shape[2] == 3
    moved = [t for t in range(6) if replay.states[t] != replay.states[t + 1]]
    assert moved and not np.array_equal(rendered.scene(moved[0]), rendered.scene(moved[0] + 1))
    strip = write_frames(rendered.frames, tmp_path / "strip.png", select=[0, 3, 6], columns=3)
    with Image.open(strip) as image:
        assert image.size[0] > 3 * rendered.frames[0].shape[1]


def test_output_formats(rendered: Any, tmp_path: Path) -> None:
    frames = rendered.frames[:3]
    assert write_frames(frames, tmp_path / "a.gif").stat().st_size > 0
    assert write_frames(frames, tmp_path / "a.png").stat().st_size > 0
    try:
        path = write_frames(frames, tmp_path / "a.mp4")
    except DependencyNotInstalled as exc:  # no imageio-ffmpeg and no ffmpeg: a clear message, not a crash
        assert "pip install" in str(exc)
    else:
        assert path.stat().st_size > 0
    with pytest.raises(ValueError, match="unknown output format"):
        write_frames(frames, tmp_path / "a.bmp")


def test_results_without_a_policy_are_refused_clearly(intersection_result: dict[str, Any], tmp_path: Path) -> None:
    data = {k: v for k, v in intersection_result.items() if k != "policy"}
    path = tmp_path / "nopolicy.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="no policy"):
        render_rollout(path)


def test_a_missing_extra_fails_before_the_replay(intersection_result: dict[str, Any], tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util
    import shutil

    from marl_spec.viz import render as render_module

    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "imageio_ffmpeg" else real_find_spec(name, *a)
    )
    monkeypatch.setattr(shutil, "which", lambda name: None)

    def no_replay(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("the replay ran before the dependency check")

    monkeypatch.setattr(render_module, "rollout", no_replay)
    with pytest.raises(DependencyNotInstalled, match=r'pip install "marl-spec\[video\]"'):
        render_rollout(intersection_result, out=tmp_path / "a.mp4")
    assert not (tmp_path / "a.mp4").exists()
