"""The baselines' settings dataclasses (baselines/config.py): one place for each default, the
keyword arguments still work, and bad values are refused with the validation module's words,
also through ``bench --set``."""

from __future__ import annotations

import dataclasses
import inspect

import pytest

import games
from marl_spec.baselines import maqrm, nash_value_iteration
from marl_spec.baselines.config import DEFAULT_MAQRM_STEPS, DEFAULT_NVI_SAMPLES, MAQRMConfig, NVIConfig
from marl_spec.bench.overrides import check_overrides, settings_of


@pytest.mark.parametrize(("function", "config"), [(nash_value_iteration, NVIConfig), (maqrm, MAQRMConfig)])
def test_the_keyword_defaults_are_the_dataclass_defaults(function, config) -> None:
    params = inspect.signature(function).parameters
    for f in dataclasses.fields(config):
        assert f.name in params and params[f.name].default == f.default, f.name
    name = "nvi" if config is NVIConfig else "maqrm"
    assert settings_of(name) == {f.name: f.default for f in dataclasses.fields(config)}


def test_budgets_resolve_from_the_game_or_the_default() -> None:
    class WithDefaults:
        default_nvi_samples = 77
        default_maqrm_steps = 1234

    assert NVIConfig().checked(WithDefaults()).samples_per_pair == 77
    assert NVIConfig().checked(object()).samples_per_pair == DEFAULT_NVI_SAMPLES
    assert MAQRMConfig().checked(WithDefaults()).steps == 1234
    assert MAQRMConfig(steps=10).checked(WithDefaults()).steps == 10
    assert MAQRMConfig().checked(object()).steps == DEFAULT_MAQRM_STEPS
    assert isinstance(MAQRMConfig(discount=1).checked(None).discount, float)


@pytest.mark.parametrize(
    ("config", "message"),
    [
        (NVIConfig(step_timeout=0), "step_timeout must be a finite number > 0, got 0"),
        (NVIConfig(regret_tol=float("nan")), "regret_tol must be a finite number > 0"),
        (NVIConfig(solver_budget=-1.0), r"solver_budget must be in \[0.0, inf\], got -1.0"),
        (NVIConfig(samples_per_pair=True), "samples_per_pair must be a positive integer, got True"),
        (NVIConfig(worker_start_method="thread"), "worker_start_method must be one of"),
        (MAQRMConfig(steps=0), r"steps must be a positive integer \(the simulator-step budget N\), got 0"),
        (MAQRMConfig(learning_rate=0.0), r"learning_rate must be in \(0.0, 1.0\], got 0.0"),
        (MAQRMConfig(envs=2.5), "envs must be a positive integer, got 2.5"),
    ],
)
def test_bad_settings_are_refused_by_name(config, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        config.checked(None)


def test_the_functions_refuse_bad_keywords_before_any_sample() -> None:
    sc = games.scenario("single-lane", 1)
    with pytest.raises(ValueError, match="step_timeout must be a finite number > 0"):
        nash_value_iteration(sc.game, sc.specs, step_timeout=-1)
    with pytest.raises(ValueError, match="exploration must be in"):
        maqrm(sc.game, sc.specs, exploration=2.0)


def test_a_maqrm_result_records_every_setting() -> None:
    sc = games.scenario("single-lane", 1)
    result = maqrm(sc.game, sc.specs, steps=600, rollouts=5, envs=4)
    settings = dataclasses.asdict(MAQRMConfig(steps=600, rollouts=5, envs=4).checked(sc.game))
    assert result.config == {**settings, "episodes": 600 // sc.game.horizon}


def test_bench_set_uses_the_same_checks() -> None:
    with pytest.raises(ValueError, match="worker_start_method must be one of"):
        check_overrides({"nvi": {"worker_start_method": "thread"}})
    with pytest.raises(ValueError, match=r"--set maqrm.discount must be in"):
        check_overrides({"maqrm": {"discount": 2}})
    with pytest.raises(ValueError, match="no setting 'stepz'.*did you mean 'steps'"):
        check_overrides({"maqrm": {"stepz": 5}})
    check_overrides({"nvi": {"samples_per_pair": 100, "solver_budget": 3.0}, "maqrm": {"steps": 1000}})
