"""Suite v2: every scenario a randomised family, so a deterministic policy plays distinct episodes."""

import json
from pathlib import Path

import pytest

from mixed_traffic.benchmark import evaluate, get_suite, load_submission
from mixed_traffic.benchmark.results import dumps
from mixed_traffic.scenarios import builtin_folder, load_template

LEADERBOARD = Path(__file__).resolve().parents[2] / "leaderboard"
SEEDS = 4


def test_v2_plays_its_own_files_each_a_family_under_v1s_names():
    v1, v2 = get_suite("v1"), get_suite("v2")
    assert v2.names == v1.names and v2.ranking == "failure" and v1.ranking == "collision"
    for name in v2.names:
        assert Path(v2.source(name)) == Path(str(builtin_folder())) / "v2" / f"{name}.toml"
        assert load_template(v2.source(name)).is_random, name
    assert v2.training == v1.training  # the same training experiment: its results serve both


@pytest.mark.parametrize("name", ["cruise", "rule-based"])
def test_a_deterministic_policys_fingerprints_differ_across_seeds_on_every_v2_scenario(name):
    results, _ = evaluate(load_submission(LEADERBOARD / "submissions" / name), get_suite("v2"), episodes=SEEDS)
    for scenario, scored in results["scenarios"].items():
        assert not scored["deterministic"], scenario
        assert len(set(scored["episode_records"]["fingerprint"])) == SEEDS, scenario


def rows(records: dict) -> list[dict]:
    return [dict(zip(records, values, strict=True)) for values in zip(*records.values(), strict=True)]


@pytest.mark.parametrize("name", ["cruise", "rule-based"])
def test_stored_v2_results_reproduce_on_the_first_seeds(name):
    path = LEADERBOARD / "results" / f"{name}.v2.json"
    if not path.exists():
        pytest.skip(f"no stored suite v2 results of {name}")
    old = json.loads(path.read_text(encoding="utf-8"))
    results, _ = evaluate(
        load_submission(LEADERBOARD / "submissions" / name), get_suite("v2"), episodes=2, format=old["format"]
    )
    new = json.loads(dumps(results))
    for scenario, before in old["scenarios"].items():
        after = rows(new["scenarios"][scenario]["episode_records"])
        assert after == rows(before["episode_records"])[: len(after)], scenario
