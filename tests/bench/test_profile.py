"""``marl-search profile``: every sample lands in a phase, the sampler is left as it was, the floor is measured."""

from __future__ import annotations

import pytest

from marl_spec.bench.profile import FLOOR_SAMPLES, _timed_phases, profile_run, sampling_floor
from marl_spec.markov.sampler import Sampler


def test_profile_accounts_for_every_sample_and_restores_the_sampler() -> None:
    original = Sampler.phase
    prof = profile_run("intersection", 1, "high-nash-planned", seed=0, startup=False)
    assert Sampler.phase is original
    assert sum(p.samples for p in prof.phases.values()) == prof.total_samples > 0
    assert prof.phases["estimation"].samples > 0 and prof.phases["no sampling"].samples == 0
    assert prof.evaluation is not None and prof.floor_per_sample > 0
    table = prof.table()
    for name in prof.phases:
        assert f"| {name} |" in table


def test_sampler_is_restored_when_the_run_fails() -> None:
    original = Sampler.phase
    with pytest.raises(RuntimeError), _timed_phases({}):
        assert Sampler.phase is not original
        raise RuntimeError("the algorithm failed")
    assert Sampler.phase is original


def test_floor_is_measured_on_at_most_its_budget() -> None:
    from games import scenario

    rates, drawn = sampling_floor(scenario("single-lane", 1).game, 10 * FLOOR_SAMPLES, seed=1)
    assert drawn == FLOOR_SAMPLES and set(rates) == {"trajectories", "per pair"}
    assert all(r > 0 for r in rates.values())
