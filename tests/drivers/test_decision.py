"""The decision rule: sigmoid(k e_ck) drawn once per blocked spell, replayable from a stream."""

import math

import numpy as np
import pytest

from mixed_traffic.drivers.decision import DETERMINISTIC, PILOT_K, Decider, DecisionRule
from mixed_traffic.scenarios.profile import ProfileError, load_profile, parse_profile, profile_toml

LOGIT = DecisionRule("logit", 1.0)
SPELLS = 4000  # spells of fixed seeds: the frequencies below are within 5 standard deviations


def sigmoid(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


def spell(decider: Decider, advantages: dict, steps: int) -> int | None:
    """The step of a spell of ``steps`` decisions at which the driver changes, or None."""
    decider.end_spell()
    for step in range(steps):
        if decider.choose(advantages) is not None:
            return step
    return None


def test_deterministic_rule_changes_to_the_side_with_the_largest_positive_advantage():
    decider = Decider(DETERMINISTIC)
    assert decider.choose({"left": 0.5, "right": 1.5}) == "right"
    assert decider.choose({"left": 0.5, "right": -math.inf}) == "left"
    assert decider.choose({"left": -0.1, "right": 0.0}) is None
    assert decider.choose({}) is None


@pytest.mark.parametrize("e_ck", [-1.6616, -0.5, 0.0, 0.8, 2.0291])
def test_at_the_first_decision_of_a_spell_a_driver_changes_with_probability_sigmoid_k_e(e_ck):
    changes = sum(
        Decider(LOGIT, np.random.SeedSequence([7, i])).choose({"left": e_ck}) is not None for i in range(SPELLS)
    )
    p = sigmoid(PILOT_K * e_ck)
    assert abs(changes / SPELLS - p) < 5 * math.sqrt(p * (1 - p) / SPELLS)


def test_a_ten_percent_wish_stays_ten_percent_over_a_long_spell():
    e_ck = math.log(0.1 / 0.9)  # sigmoid(e_ck) = 0.1 at k = 1
    changed = [spell(Decider(LOGIT, np.random.SeedSequence([3, i])), {"right": e_ck}, 50) for i in range(SPELLS)]
    share = sum(step is not None for step in changed) / SPELLS
    assert abs(share - 0.1) < 5 * math.sqrt(0.1 * 0.9 / SPELLS)  # a draw per step would give 1 - 0.9^50 = 99%
    assert {step for step in changed if step is not None} == {0}  # the wish is had at once or not at all


def test_a_gap_that_opens_during_a_spell_can_still_tempt_the_driver():
    rising = [-1.0, 0.0, 1.0, 3.0]  # e_ck over the spell's steps
    changed = 0
    for i in range(SPELLS):
        decider = Decider(LOGIT, np.random.SeedSequence([5, i]))
        changed += any(decider.choose({"left": e}) is not None for e in rising)
    p = sigmoid(max(rising))  # changed by the end: the spell's largest sigmoid(k e_ck)
    assert abs(changed / SPELLS - p) < 5 * math.sqrt(p * (1 - p) / SPELLS)


def test_a_new_spell_draws_again():
    decider = Decider(LOGIT, np.random.SeedSequence(11))
    outcomes = [spell(decider, {"left": 0.0}, 3) is not None for _ in range(200)]
    assert 60 < sum(outcomes) < 140  # about half of the spells at e_ck = 0, not all or none


def test_the_side_with_the_larger_advantage_wins_when_both_tempt():
    for i in range(200):
        decider = Decider(DecisionRule("logit", 50.0), np.random.SeedSequence([1, i]))
        assert decider.choose({"left": 1.0, "right": 2.0}) == "right"  # both near-certain at k = 50


def test_nobody_changes_into_a_lane_with_somebody_alongside():
    for i in range(200):
        assert Decider(LOGIT, np.random.SeedSequence([2, i])).choose({"left": -math.inf}) is None


def test_decisions_replay_from_the_stream_and_differ_between_streams():
    def decisions(seed):
        decider = Decider(LOGIT, np.random.SeedSequence(seed))
        return [spell(decider, {"left": 0.0, "right": -0.5}, 2) for _ in range(100)]

    assert decisions(1) == decisions(1)
    assert decisions(1) != decisions(2)


def test_a_large_k_decides_as_the_deterministic_rule():
    situations = [{"left": e, "right": f} for e in (-2.0, -0.2, 0.3, 1.5) for f in (-math.inf, -1.0, 0.5)]
    for i, advantages in enumerate(situations):
        sharp = Decider(DecisionRule("logit", 1000.0), np.random.SeedSequence(i))
        assert sharp.choose(advantages) == Decider(DETERMINISTIC).choose(advantages)


def test_the_logit_rule_needs_a_stream_and_a_valid_k():
    with pytest.raises(ValueError, match="needs a random stream"):
        Decider(LOGIT)
    with pytest.raises(ValueError, match="one of 'logit', 'deterministic'"):
        DecisionRule("random")
    for k in (0.0, -1.0, math.inf, 1e4, True):
        with pytest.raises(ValueError, match="k must be a number > 0"):
            DecisionRule("logit", k)


PROFILE = """schema = 1
kind = "driver-profile"
name = "noisy"

[regret]
tau_s = 2.0
"""


def test_a_profile_s_decision_table_is_read_and_written():
    profile = parse_profile(PROFILE + '\n[decision]\nrule = "logit"\nk = 2\n', "noisy.toml")
    assert profile.decision == DecisionRule("logit", 2.0)
    assert parse_profile(profile_toml(profile), "again.toml") == profile
    assert parse_profile(PROFILE + '\n[decision]\nrule = "logit"\n', "noisy.toml").decision.k == PILOT_K


@pytest.mark.parametrize(
    "table, message",
    [
        ('rule = "noisy"', "decision.rule: must be one of 'logit', 'deterministic', got 'noisy' (line 9)"),
        ("k = 0", "decision.k: must be a number > 0 and <= 1000, got 0 (line 9)"),
        ('k = "2"', "decision.k: must be a number > 0 and <= 1000, got '2' (line 9)"),
        ("kappa = 2.0", "decision.kappa: unknown key; allowed: rule, k (line 9)"),
    ],
)
def test_a_bad_decision_table_is_one_line_naming_what_is_allowed(table, message):
    with pytest.raises(ProfileError) as error:
        parse_profile(PROFILE + f"\n[decision]\n{table}\n", "noisy.toml")
    assert error.value.problems == [message]
    assert "\n" not in str(error.value)


def test_the_built_in_profiles_decide_by_the_default_rule_with_the_pilot_k():
    for name in ("pilot-subject", "average", "cautious", "aggressive"):
        assert load_profile(name).decision == DecisionRule()
        assert load_profile(name).decision.k == PILOT_K
