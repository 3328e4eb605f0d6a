import mixed_traffic
from mixed_traffic.benchmark.episode import evaluate_episode
from mixed_traffic.learner import make_learner


def drive(scenario: str, seed: int = 0) -> dict:
    env = mixed_traffic.ego_env(scenario)
    return evaluate_episode(env, make_learner("rule-based", env.scenario, seed), seed)


def test_rule_based_lets_the_green_mv_in_and_reaches_the_end():
    record = drive("paper-two-lane")
    assert record["outcome"] == "reached-end" and record["mean_speed"] > 8.0


def test_rule_based_never_steers_into_the_end_of_a_dropped_lane():
    assert drive("lane-drop")["outcome"] in ("reached-end", "time-limit")
