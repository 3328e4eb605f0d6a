"""The driving score: a crash scores 0, reaching the end at the speed limit 1, standing still
near 0, and on the suite neither standing still nor never merging beats the rule-based policy,
although standing still fails in no more episodes than rule-based does (the failure ratio
alone ranked it second)."""

import textwrap

import pytest

import mixed_traffic
from mixed_traffic.benchmark.driving import episode_score
from mixed_traffic.benchmark.episode import evaluate_episode
from mixed_traffic.benchmark.scoring import score_overall, score_scenario
from mixed_traffic.benchmark.suite import CURRENT, get_suite
from mixed_traffic.common.actions import N_ACTIONS
from mixed_traffic.learner import make_learner

BRAKE_KEEP, HOLD_KEEP, ACCELERATE_KEEP = 3, 4, 5


def crafted(**parts) -> dict:
    record = {
        "outcome": "reached-end",
        "distance": 380.0,
        "allowed": 380.0,
        "steps": 100,
        "headway_violations": 0,
        "ego_caused_mv_collisions": 0,
        "harsh_brakes": 0,
    }
    return {**record, **parts}


def test_a_crash_at_the_first_step_scores_0():
    assert episode_score(crafted(outcome="collision", distance=2.5, steps=1)) == 0.0
    assert episode_score(crafted(outcome="off-road", distance=2.5, steps=1)) == 0.0


def test_each_penalty_lowers_the_score_of_an_episode_that_reached_the_end():
    assert episode_score(crafted()) == 1.0
    assert episode_score(crafted(ego_caused_mv_collisions=1)) < 1.0
    assert episode_score(crafted(harsh_brakes=2)) < episode_score(crafted(harsh_brakes=1)) < 1.0
    assert episode_score(crafted(headway_violations=100)) == pytest.approx(0.5)
    assert episode_score(crafted(outcome="time-limit", distance=190.0)) == pytest.approx(0.5)


def empty_road(tmp_path, speed: float) -> str:
    """A 200 m two-lane road with the ego alone on it, at ``speed``."""
    path = tmp_path / "empty.toml"
    path.write_text(
        textwrap.dedent(f"""
        schema = 2
        name = "empty"
        [road]
        length = 200.0
        lanes = 2
        [episode]
        time_limit = 60.0
        [ego]
        lane = 0
        x = 20.0
        speed = {speed}
        """)
    )
    return str(path)


class Fixed:
    def __init__(self, action: int):
        self.action = action

    def act(self, observation, snapshot, explore=False):
        return self.action


def test_reaching_the_end_at_the_speed_limit_scores_1(tmp_path):
    env = mixed_traffic.ego_env(empty_road(tmp_path, 16.67))
    record = evaluate_episode(env, Fixed(HOLD_KEEP), seed=0)
    assert record["outcome"] == "reached-end" and record["score"] == 1.0


def test_standing_still_scores_near_0(tmp_path):
    env = mixed_traffic.ego_env(empty_road(tmp_path, 0.0))
    record = evaluate_episode(env, Fixed(BRAKE_KEEP), seed=0)
    assert record["outcome"] == "time-limit" and record["score"] < 0.01


class LaneKeeper:
    """Never changes lanes: follows its lane's leader at a 2 s headway, up to the speed limit."""

    def __init__(self, scenario):
        self.limit = scenario.speed_limit

    def act(self, observation, snapshot, explore=False):
        road = snapshot.road
        lane = road.lane_of(snapshot.y[0])
        ahead = [
            snapshot.x[i] - snapshot.x[0] - (snapshot.length[i] + snapshot.length[0]) / 2
            for i in range(1, len(snapshot.names))
            if road.lane_of(snapshot.y[i]) == lane and snapshot.x[i] > snapshot.x[0]
        ]
        if lane >= 0 and road.lane_end(lane) < road.length:
            ahead.append(road.lane_end(lane) - snapshot.x[0] - snapshot.length[0] / 2)  # the lane's end stands still
        speed = snapshot.speed[0]
        if ahead and min(ahead) < max(2.0 * speed, speed**2 / 4.0 + 5.0):  # 2 s, or a stop at 2 m/s^2
            return BRAKE_KEEP
        return ACCELERATE_KEEP if speed < 0.95 * self.limit else HOLD_KEEP


EPISODES = 4  # per scenario of the suite


def suite_scores(policy_for) -> tuple[dict, dict]:
    """Overall figures and per-scenario scored figures of ``policy_for(scenario)`` on the first
    seeds of the current suite's scenarios, played here without the sandbox."""
    suite = get_suite(CURRENT)
    scored = {}
    for name in suite.names:
        env = mixed_traffic.ego_env(suite.source(name))
        policy = policy_for(env.scenario)
        seeds = suite.episode_seeds(name, EPISODES)
        records = [{**evaluate_episode(env, policy, seed), "episode": i} for i, seed in enumerate(seeds)]
        scored[name] = score_scenario(records, len(records), False, failures=True)
    return score_overall(scored), scored


def test_standing_still_and_never_merging_score_below_rule_based_on_the_suite():
    rule_based, rule_scenarios = suite_scores(lambda scenario: make_learner("rule-based", scenario, seed=0))
    standing, _ = suite_scores(lambda scenario: Fixed(BRAKE_KEEP))
    keeper, keeper_scenarios = suite_scores(LaneKeeper)
    # the failure ratio cannot tell standing still from driving well: it fails no more often
    assert standing["failure_ratio"] <= rule_based["failure_ratio"] + 0.05
    assert standing["score"] < 0.25 < rule_based["score"]
    assert keeper["score"] < rule_based["score"]
    assert keeper_scenarios["lane-drop"]["score"] < rule_scenarios["lane-drop"]["score"]


def test_every_action_sequence_scores_within_0_and_1():
    env = mixed_traffic.ego_env("lane-drop")
    for action in range(N_ACTIONS):
        record = evaluate_episode(env, Fixed(action), seed=action)
        assert 0.0 <= record["score"] <= 1.0
        assert record["score"] == episode_score(record)
