import math

import pytest

from mixed_traffic.benchmark.stats import stratified_wilson, wilson


def test_wilson_matches_the_closed_form():
    low, high = wilson(5, 10)
    assert low == pytest.approx(0.236593, abs=1e-6) and high == pytest.approx(0.763407, abs=1e-6)
    assert wilson(0, 10)[0] == 0.0 and wilson(0, 10)[1] == pytest.approx(0.277533, abs=1e-6)


def test_a_thousand_episodes_give_about_three_points_at_worst():
    low, high = wilson(500, 1000)
    assert (high - low) / 2 == pytest.approx(0.031, abs=5e-4)


def test_exact_strata_add_no_uncertainty():
    assert stratified_wilson([(1, 1, True), (0, 1, True)]) == (0.5, 0.5)


def test_stratified_interval_of_one_sampled_stratum_is_close_to_wilson():
    low, high = stratified_wilson([(300, 1000, False)])
    w_low, w_high = wilson(300, 1000)
    assert math.isclose(low, w_low, abs_tol=0.002) and math.isclose(high, w_high, abs_tol=0.002)


def test_stratified_interval_covers_the_mean_and_narrows_with_exact_strata():
    counts = [(20, 200, False), (0, 1, True), (1, 1, True)]
    low, high = stratified_wilson(counts)
    mean = (0.1 + 0 + 1) / 3
    assert low < mean < high
    wide = stratified_wilson([(20, 200, False), (0, 200, False), (200, 200, False)])
    assert high - low < wide[1] - wide[0]
