"""``marl-search profile``: every sample lands in a phase, the sampler is left as it was, the floor is measured."""

from __future__ import annotations

import pytest

from marl_spec.bench.profile import FLOOR_SAMPLES, timed_phases, profile_run, sampling_floor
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
    with pytest.raises(RuntimeError), timed_phases({}):
        assert Sampler.phase is not original
        raise RuntimeError("the algorithm failed")
    assert Sampler.phase is original


def test_floor_is_measured_on_at_most_its_budget() -> None:
    from games import scenario

    rates, drawn = sampling_floor(scenario("single-lane", 1).game, 10 * FLOOR_SAMPLES, seed=1)
    assert drawn == FLOOR_SAMPLES and set(rates) == {"trajectories", "per pair"}
    assert all(r > 0 for r in rates.values())


def test_profile_json_round_trips_to_the_same_table() -> None:
    from marl_spec.bench.profile import Profile

    prof = profile_run("single-lane", 1, "nvi", seed=0, startup=False, evaluate=False)
    back = Profile.from_json(prof.to_json())
    assert back.table() == prof.table()
    assert back.ratio() == pytest.approx(prof.search_cpu / prof.floor(prof.total_samples))


def test_profile_all_resumes_and_records_a_run_that_overran(tmp_path) -> None:  # noqa: ANN001
    import json

    from marl_spec.bench.profile import Profile, profile_all
    from marl_spec.scenarios import all_scenarios

    done = profile_run("single-lane", 1, "nvi", seed=0, startup=False, evaluate=False).to_json()
    specs = [k for game, k in all_scenarios() if game == "single-lane"]
    for k in specs[1:]:  # every cell but the first is already there: only that one runs
        path = tmp_path / "single-lane" / f"phi{k}" / "nvi.json"
        path.parent.mkdir(parents=True)
        path.write_text(json.dumps(done))
    (tmp_path / "startup.json").write_text(
        json.dumps({"nvi": {"marl-search -h": [0.5, 0.1], "imports of a run": [1.0, 0.6]}})
    )
    table = profile_all(tmp_path, ["nvi"], games=["single-lane"], timeout=0.01)
    first = json.loads((tmp_path / "single-lane" / f"phi{specs[0]}" / "nvi.json").read_text())
    assert first["failure"].startswith("stopped after")
    assert table.count("| single-lane φ") == len(specs) and "| imports of a run: nvi | 1.00 | 0.60 |" in table
    row = f"| single-lane φ{specs[-1]} | nvi | {Profile.from_json(done).search_cpu:.2f} |"
    assert row in table
