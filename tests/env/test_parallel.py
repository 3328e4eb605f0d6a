import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import mixed_traffic
from mixed_traffic.scenarios import ScenarioError

REAR_END = """
schema = 1
name = "rear-end"
[road]
length = 300.0
lanes = 2
lane_width = 3.5
[ego]
lane = 0
x = 20.0
speed = 12.0
[[mvs]]
name = "slow"
lane = 0
x = 45.0
speed = 2.0
best_speed = 2.0
"""


def test_pettingzoo_parallel_api():
    parallel_api_test(mixed_traffic.parallel_env(), num_cycles=300)


@pytest.mark.parametrize("name", mixed_traffic.builtin_names())
def test_pettingzoo_parallel_seed_on_every_scenario(name):
    parallel_seed_test(lambda: mixed_traffic.parallel_env(name), num_cycles=120)


def test_entering_vehicles_sample_the_same_actions_after_one_seed():
    """PettingZoo's seed test seeds only the agents present at reset; entrants are seeded as they enter."""
    envs = [mixed_traffic.parallel_env("dense-highway", roster="on_road") for _ in range(2)]
    for env in envs:
        env.reset(seed=3)
    at_reset, entrants = set(envs[0].agents), set()
    samples = [[], []]
    while envs[0].agents:
        entrants |= set(envs[0].agents) - at_reset
        for env, drawn in zip(envs, samples, strict=True):
            drawn.append({a: int(env.action_space(a).sample()) for a in env.agents if a not in at_reset})
        for env in envs:
            env.step({a: 4 for a in env.agents})
    assert entrants, "nobody entered: the case is not exercised"
    assert samples[0] == samples[1]


def random_rollout(env, seed, steps):
    """``steps`` decisions with every agent's actions drawn from one seeded generator."""
    rng = np.random.default_rng(seed)
    observations, infos = env.reset(seed=seed)
    trajectory = [observations]
    for _ in range(steps):
        if not env.agents:
            observations, infos = env.reset()
        actions = {agent: int(rng.integers(9)) for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)
        trajectory.append((observations, rewards, terminations, truncations))
    return trajectory


def flatten(trajectory):
    out = []
    for item in trajectory:
        parts = item if isinstance(item, tuple) else (item,)
        for part in parts:
            for agent in sorted(part):
                value = part[agent]
                out.append(np.asarray(value, dtype=np.float64).ravel())
    return np.concatenate(out)


def test_300_steps_replay_bit_for_bit_and_stay_in_their_spaces():
    env = mixed_traffic.parallel_env()
    first = random_rollout(env, seed=7, steps=300)
    second = random_rollout(mixed_traffic.parallel_env(), seed=7, steps=300)
    assert np.array_equal(flatten(first), flatten(second))
    for item in first:
        observations = item[0] if isinstance(item, tuple) else item
        for agent, obs in observations.items():
            assert env.observation_space(agent).contains(obs), (agent, obs)
    assert not np.array_equal(flatten(first), flatten(random_rollout(env, seed=8, steps=300)))


def test_drive_only_the_ego_with_the_mv_policies():
    env = mixed_traffic.parallel_env()
    observations, _ = env.reset(seed=0)
    actions = env.with_mv_actions(observations, ego=4)
    assert set(actions) == set(env.agents)
    steps = 0
    while env.agents:
        observations, rewards, terminations, truncations, infos = env.step(env.with_mv_actions(observations, ego=4))
        steps += 1
    assert terminations["ego"] and infos["ego"]["reached_end"]
    assert terminations["green"] and terminations["red"]  # mv_end="with_ego": as the ego's
    assert not any(truncations.values())
    assert steps < env.scenario.max_decisions


def test_blocked_green_mv_changes_lanes_in_the_paper_scenario():
    env = mixed_traffic.parallel_env("paper-two-lane-matched", infos="full")  # green changes at once
    observations, infos = env.reset(seed=0)
    assert infos["green"]["blocked"] and not infos["red"]["blocked"]
    decisions = []
    while env.agents:
        observations, _, _, _, infos = env.step(env.with_mv_actions(observations, ego=4))
        decisions.append(infos["ego"]["mvs"]["green"]["decision"])
        assert infos["red"]["decision"] == "keep"
    assert "left" in decisions
    assert infos["green"]["lane"] == 1
    assert infos["green"]["speed"] == pytest.approx(12.5, abs=0.5)


def test_rear_end_collision_terminates_and_names_the_other_vehicle(write_scenario):
    env = mixed_traffic.parallel_env(write_scenario(REAR_END), infos="full")
    observations, _ = env.reset(seed=0)
    while env.agents:
        observations, rewards, terminations, truncations, infos = env.step(env.with_mv_actions(observations, ego=5))
    assert terminations["ego"]
    assert infos["ego"]["collision"] and infos["ego"]["collided_with"] == ["slow"]
    assert infos["slow"]["collided_with"] == ["ego"] and terminations["slow"]
    assert infos["ego"]["reward_parts"]["collision"] == -1.0
    assert rewards["ego"] <= -env.scenario.reward.w_s + 1e-9 + env.scenario.reward.w_v


def test_off_road_terminates():
    env = mixed_traffic.parallel_env()
    observations, _ = env.reset(seed=0)
    while env.agents:
        observations, _, terminations, _, infos = env.step(env.with_mv_actions(observations, ego=7))  # left, hold
    assert terminations["ego"] and infos["ego"]["off_road"] and not infos["ego"]["collision"]


def test_time_limit_truncates():
    env = mixed_traffic.parallel_env(time_limit=2.0)
    observations, _ = env.reset(seed=0)
    steps = 0
    while env.agents:
        observations, _, terminations, truncations, _ = env.step(env.with_mv_actions(observations, ego=4))
        steps += 1
    assert steps == 10 and truncations["ego"] and not terminations["ego"]


def test_bad_input_gets_clear_errors():
    with pytest.raises(ScenarioError, match="unknown scenario 'paper-two-lanes'.*did you mean 'paper-two-lane'"):
        mixed_traffic.parallel_env("paper-two-lanes")
    with pytest.raises(ScenarioError, match="unknown keyword argument 'time_limt'.*did you mean 'time_limit'"):
        mixed_traffic.parallel_env(time_limt=3)
    with pytest.raises(ScenarioError, match="time_limit must be > 0"):
        mixed_traffic.parallel_env(time_limit=-1.0)
    env = mixed_traffic.parallel_env()
    observations, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action for 'ego' must be an int in 0..8, got 9"):
        env.step(env.with_mv_actions(observations, ego=9))
    with pytest.raises(ValueError, match=r"no action for \['green', 'red'\]"):
        env.step({"ego": 4})
    with pytest.raises(ValueError, match="unknown agents"):
        env.step({**env.with_mv_actions(observations, ego=4), "blue": 1})
    with pytest.raises(ValueError, match="render_mode"):
        mixed_traffic.parallel_env(render_mode="video")
    env = mixed_traffic.parallel_env(time_limit=0.2)
    observations, _ = env.reset(seed=0)
    env.step(env.with_mv_actions(observations, ego=4))
    with pytest.raises(RuntimeError, match="episode has ended"):
        env.step(env.with_mv_actions(observations, ego=4))


def test_overrides_change_the_scenario():
    env = mixed_traffic.parallel_env(time_limit=10.0, reward={"w_s": 100.0})
    assert env.scenario.time_limit == 10.0 and env.scenario.reward.w_s == 100.0
    assert env.scenario.reward.w_v == 10.0
