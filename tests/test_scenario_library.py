"""Every built-in scenario runs, and each one shows the traffic it promises."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import mixed_traffic
from mixed_traffic.common.actions import KEEP_LANE, action_index
from mixed_traffic.scenarios import builtin_descriptions, builtin_folder, builtin_names, load_scenario
from mixed_traffic.scenarios.profile import load_profile

BRAKE_IN_LANE = action_index(1, 0)
LIBRARY = {
    "paper-two-lane",
    "paper-two-lane-mirrored",
    "paper-random",
    "dense-highway",
    "heterogeneous-drivers",
    "stop-and-go",
    "lane-drop",
}


def test_the_library_has_every_promised_scenario_each_with_a_description():
    assert LIBRARY <= set(builtin_names())
    for entry in builtin_descriptions():
        assert entry["description"] and "\n" not in entry["description"], entry


@pytest.mark.parametrize("name", sorted(LIBRARY))
def test_pettingzoo_parallel_api(name):
    parallel_api_test(mixed_traffic.parallel_env(name), num_cycles=150)


@pytest.mark.parametrize("name", sorted(LIBRARY))
def test_500_steps_of_a_random_ego_stay_finite_and_in_their_spaces(name):
    env = mixed_traffic.parallel_env(name)
    rng = np.random.default_rng(0)
    observations, _ = env.reset(seed=0)
    for _ in range(500):
        if not env.agents:
            observations, _ = env.reset(seed=int(rng.integers(1000)))
        observations, rewards, *_ = env.step(env.with_mv_actions(observations, ego=int(rng.integers(9))))
        for agent, obs in observations.items():
            assert np.all(np.isfinite(obs)) and env.observation_space(agent).contains(obs), (agent, obs)
        assert all(np.isfinite(r) for r in rewards.values())


def first_decisions(name, **overrides):
    env = mixed_traffic.parallel_env(name, infos="full", **overrides)  # the decisions as words
    observations, _ = env.reset(seed=0)
    _, _, _, _, infos = env.step(env.with_mv_actions(observations, ego=KEEP_LANE))
    return infos


def first_change(name):
    """Green's first lane-change decision while the ego cruises (it passes green, then green changes)."""
    env = mixed_traffic.parallel_env(name, infos="full")
    observations, _ = env.reset(seed=0)
    while env.agents:
        observations, _, _, _, infos = env.step(env.with_mv_actions(observations, ego=KEEP_LANE))
        if infos["green"]["decision"] != "keep":
            return infos["green"]["decision"]
    return "keep"


def test_the_mirrored_paper_scenario_changes_to_the_right():
    assert first_change("paper-two-lane") == "left"
    assert first_change("paper-two-lane-mirrored") == "right"


def test_driver_profiles_decide_differently_in_the_same_situation(write_scenario):
    # The file's claim is about the regret model's own rule (the sign of e_ck), not the noise.
    text = (builtin_folder() / "heterogeneous-drivers.toml").read_text()
    infos = first_decisions(write_scenario(text + '\n[driver]\ndecisions = "deterministic"\n'))
    changes = {
        profile: sum(infos[f"{profile}_{where}"]["decision"] != "keep" for where in ("near", "far"))
        for profile in ("aggressive", "average", "cautious")
    }
    assert changes == {"aggressive": 2, "average": 1, "cautious": 0}
    for profile in changes:
        assert infos[f"{profile}_near"]["blocked"] and infos[f"{profile}_far"]["blocked"]


def test_the_paper_family_draws_a_new_start_per_seed_and_replays_a_seed():
    env = mixed_traffic.parallel_env("paper-random")
    starts = {}
    for seed in (1, 2, 1):
        env.reset(seed=seed)
        starts.setdefault(seed, []).append(env.scenario)
    assert starts[1][0] == starts[1][1] != starts[2][0]
    template = load_scenario("paper-random")
    assert starts[2][0] == template.draw(np.random.default_rng(2))  # what `scenarios show --seed 2` shows


def test_the_lane_drop_makes_every_mv_merge_before_the_end():
    env = mixed_traffic.parallel_env("lane-drop", terminate_on=[])
    observations, _ = env.reset(seed=0)
    end = env.scenario.road.lane_end(0)
    merged = set()
    while env.agents:
        observations, _, _, _, infos = env.step(env.with_mv_actions(observations, ego=KEEP_LANE))
        state = env.world.state()
        lanes = env.scenario.road.lane_of(state.y)
        for i, name in enumerate(env.agents):
            if name != "ego" and lanes[i] == 1 and abs(state.y[i] - 5.25) < 0.5:
                merged.add(name)
        assert not np.any((lanes == 0) & (state.x > end)), "a vehicle drove through the end of the lane"
    started_right = {m.name for m in env.scenario.mvs if m.lane == 0}
    assert started_right <= merged
    assert not any(infos[m.name]["off_road"] for m in env.scenario.mvs)


def test_stop_and_go_sends_a_jam_wave_back_through_the_queue():
    env = mixed_traffic.parallel_env("stop-and-go")
    observations, _ = env.reset(seed=0)
    speeds = []
    while env.agents:
        observations, *_ = env.step(env.with_mv_actions(observations, ego=BRAKE_IN_LANE))
        speeds.append(env.world.state().speed[1:].copy())
    speeds = np.array(speeds)  # (decisions, MVs), front of the queue first
    assert speeds[0].min() > 10.0
    stopped = speeds.min(axis=0) < 3.0
    assert stopped.sum() >= 3
    for k in np.flatnonzero(stopped):
        slowest = speeds[:, k].argmin()
        assert speeds[slowest:, k].max() > 6.0, "a stopped car never got going again"
    slowest_at = [speeds[:, k].argmin() for k in np.flatnonzero(stopped)]
    assert slowest_at == sorted(slowest_at), "the wave should reach the cars further back later"


def test_the_dense_highway_lets_traffic_in_during_the_episode():
    env = mixed_traffic.parallel_env("dense-highway", terminate_on=[], roster="on_road")  # who is on the road
    assert len(env.possible_agents) == 1 + 24 + 24
    observations, _ = env.reset(seed=0)
    assert len(env.agents) == 25
    entered = []
    for _ in range(100):
        before = set(env.agents)
        observations, rewards, terminations, _, infos = env.step(env.with_mv_actions(observations, ego=KEEP_LANE))
        for name in set(env.agents) - before:
            entered.append(name)
            assert name in observations and name in rewards and not terminations[name]
            assert infos[name]["speed"] > 15.0
    assert len(entered) >= 10 and all(name.startswith("in") for name in entered)
    env.reset(seed=0)
    assert len(env.agents) == 25


def test_vehicles_that_enter_get_every_dict_from_their_first_step(recwarn):
    parallel_api_test(mixed_traffic.parallel_env("dense-highway", terminate_on=[]), num_cycles=150)
    messages = [str(w.message) for w in recwarn]
    assert not [m for m in messages if "Live agent" in m or "dead last turn" in m], messages


def test_nobody_enters_at_the_step_that_ends_the_episode():
    env = mixed_traffic.parallel_env("dense-highway")
    rng = np.random.default_rng(0)
    observations, _ = env.reset(seed=0)
    ends_with_an_arrival_due = 0
    for _ in range(120):  # episodes; random ego actions end most of them early, in a crash
        if ends_with_an_arrival_due >= 10:  # enough of the case seen
            break
        while env.agents:
            before = set(env.agents)
            observations, rewards, terminations, truncations, infos = env.step(
                env.with_mv_actions(observations, ego=int(rng.integers(9)))
            )
        for step_dict in (observations, rewards, terminations, truncations, infos):
            assert set(step_dict) <= before, "a vehicle entered at the last step"
        ends_with_an_arrival_due += env._inflow.due(env.decisions * env.scenario.decision_period)
        observations, _ = env.reset()
    assert ends_with_an_arrival_due >= 10  # the case was there to be tested


def test_the_pettingzoo_api_test_sees_every_agent_live_when_it_has_dicts(recwarn):
    env = mixed_traffic.parallel_env("dense-highway")
    for i, agent in enumerate(env.possible_agents):  # actions that end an episode as a vehicle is due to enter
        env.action_space(agent).seed(6000 + i)
    parallel_api_test(env, num_cycles=150)
    messages = [str(w.message) for w in recwarn]
    assert not [m for m in messages if "Live agent" in m or "dead last turn" in m], messages


@pytest.mark.parametrize("name", ["paper-random", "dense-highway"])
def test_a_randomised_scenario_replays_a_seed_exactly(name):
    parallel_seed_test(lambda: mixed_traffic.parallel_env(name), num_cycles=60)


def test_overrides_apply_to_every_draw_of_a_family():
    env = mixed_traffic.parallel_env("paper-random", time_limit=3.0, terminate_on=["collision"])
    for seed in (0, 1):
        env.reset(seed=seed)
        assert env.scenario.time_limit == 3.0 and env.scenario.terminate_on == ["collision"]
    with pytest.raises(mixed_traffic.ScenarioError, match="terminate_on"):
        mixed_traffic.parallel_env("paper-random", terminate_on=["boredom"])


@pytest.mark.parametrize("name", ["paper-random", "dense-highway", "lane-drop"])
def test_the_ego_env_of_a_family_passes_gymnasiums_checker(name):
    from gymnasium.utils.env_checker import check_env

    check_env(mixed_traffic.ego_env(name), skip_render_check=True)


def test_each_episode_gives_the_mvs_drivers_their_drawn_profile_unless_replaced():
    env = mixed_traffic.parallel_env("dense-highway", terminate_on=[])
    mine = mixed_traffic.RegretDriver(mixed_traffic.RegretParams(tau_s=0.5))
    env.mv_policies["mv_0"] = mine
    observations, _ = env.reset(seed=3)
    for _ in range(60):
        observations, *_ = env.step(env.with_mv_actions(observations, ego=KEEP_LANE))
    entered = [name for name in env.agents if name.startswith("in")]
    assert entered
    profiles = {load_profile(name).params for name in ("cautious", "average", "aggressive")}
    drawn = {env.mv_policies[name].params for name in entered}
    assert drawn <= profiles and drawn != {mixed_traffic.RegretParams()}  # the stream's choice, not the default
    assert mine.params.tau_s == 0.5
