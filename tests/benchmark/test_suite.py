import dataclasses

import pytest

from mixed_traffic.benchmark.suite import SEED_BASE, Suite, SuiteError, SuiteScenario, get_suite
from mixed_traffic.learning.training import eval_seed, train_seed
from mixed_traffic.scenarios import builtin_names


def test_v1_lists_installed_scenarios_with_disjoint_seeds():
    suite = get_suite("v1")
    assert set(suite.names) <= set(builtin_names()) and "paper-two-lane" in suite.names
    seeds = [set(s.seeds()) for s in suite.scenarios]
    assert all(len(s) == spec.episodes for s, spec in zip(seeds, suite.scenarios, strict=True))
    assert len(set().union(*seeds)) == sum(len(s) for s in seeds)


def test_evaluation_seeds_are_above_every_training_and_in_training_evaluation_seed():
    lowest = min(min(s.seeds()) for s in get_suite("v1").scenarios)
    assert lowest >= SEED_BASE > train_seed(9_999, 99_999) and lowest > eval_seed(999_999, 999)


def test_a_suite_naming_a_missing_scenario_is_refused():
    suite = dataclasses.replace(get_suite("v1"), scenarios=(SuiteScenario("no-such-road", SEED_BASE, 5),))
    with pytest.raises(SuiteError, match="no-such-road"):
        suite.check()
    with pytest.raises(SuiteError, match="unknown suite"):
        get_suite("v0")


def test_narrowing_takes_the_first_seeds():
    spec = Suite("t", (SuiteScenario("paper-two-lane", 100, 10),)).scenario("paper-two-lane")
    assert spec.seeds(3) == [100, 101, 102] and spec.seeds(50) == spec.seeds()
