"""Suite v1 is frozen: its stored results reproduce, whatever the built-in scenarios become.

Suite v1 plays its own copies of the scenario files (``scenarios/v1/``). Re-running the
cheap baselines on the first seeds of every v1 scenario must give the stored episode
records exactly; a changed v1 file, or a changed default driver behaviour that a v1 file
does not switch off, changes an episode and fails here.
"""

import json
from pathlib import Path

import pytest

from mixed_traffic.benchmark import evaluate, get_suite, load_submission
from mixed_traffic.benchmark.results import dumps
from mixed_traffic.scenarios import builtin_folder, builtin_names

LEADERBOARD = Path(__file__).resolve().parents[2] / "leaderboard"
SEEDS = 3  # per scenario; a deterministic scenario stores its one distinct episode


def stored(name: str, track: str = "deployment") -> dict:
    suffix = "" if track == "deployment" else ".training"
    return json.loads((LEADERBOARD / "results" / f"{name}{suffix}.json").read_text(encoding="utf-8"))


def rows(records: dict) -> list[dict]:
    """Column-wise episode records as one dict per episode."""
    return [dict(zip(records, values, strict=True)) for values in zip(*records.values(), strict=True)]


def test_v1_plays_its_own_copies_of_the_scenario_files():
    suite = get_suite("v1")
    folder = Path(str(builtin_folder()))
    for name in [*suite.names, suite.training.scenario]:
        assert Path(suite.source(name)) == folder / "v1" / f"{name}.toml"
    assert set(suite.names) <= set(builtin_names())  # results keep the built-in names
    assert "v1" not in builtin_names()


@pytest.mark.parametrize("name", ["cruise", "rule-based", "safe-ddqn", "ddqn"])
def test_stored_v1_results_of_the_cheap_baselines_reproduce(name):
    old = stored(name)
    assert old["suite"] == "v1" and old["complete"]
    results, _ = evaluate(
        load_submission(LEADERBOARD / "submissions" / name), get_suite("v1"), episodes=SEEDS, format=old["format"]
    )
    new = json.loads(dumps(results))
    assert set(new["scenarios"]) == set(old["scenarios"])
    for scenario, before in old["scenarios"].items():
        after = rows(new["scenarios"][scenario]["episode_records"])
        expected = rows(before["episode_records"])[: len(after)]
        assert len(expected) == (1 if before["deterministic"] else SEEDS)
        assert after[: len(expected)] == expected, scenario


def test_stored_v1_training_track_reproduces_its_first_epochs():
    old = stored("ddqn", "training")
    epochs = 2
    results, _ = evaluate(
        load_submission(LEADERBOARD / "submissions" / "ddqn"), get_suite("v1"), track="training", episodes=epochs
    )
    new = json.loads(dumps(results))
    assert new["training"]["scenario"] == old["training"]["scenario"] == "paper-two-lane"
    for seed, before in old["training"]["per_seed"].items():
        after = new["training"]["per_seed"][seed]
        assert after["outcome"] == before["outcome"][:epochs]
        assert after["return"] == before["return"][:epochs]
