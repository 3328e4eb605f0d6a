import dataclasses

import numpy as np
import pytest

import mixed_traffic
from mixed_traffic.common.actions import ACCELERATE, BRAKE, HOLD, KEEP, LEFT, N_ACTIONS, RIGHT, action_index, split
from mixed_traffic.regret import RegretParams, decision_boundary
from mixed_traffic.safety import PREDICTIONS, SafetySupervisor

TWO_LANES = """
schema = 1
name = "hand-made"
[road]
length = 400.0
lanes = 2
lane_width = 3.5
[ego]
lane = {ego_lane}
x = 50.0
speed = {ego_speed}
{mvs}
"""
MV = """
[[mvs]]
name = "{name}"
lane = {lane}
x = {x}
speed = {speed}
best_speed = {best}
"""


def situation(write_scenario, ego_lane=0, ego_speed=10.0, mvs=()):
    text = TWO_LANES.format(ego_lane=ego_lane, ego_speed=ego_speed, mvs="".join(MV.format(**m) for m in mvs))
    env = mixed_traffic.parallel_env(write_scenario(text))
    env.reset(seed=0)
    return SafetySupervisor.from_scenario(env.scenario), env.snapshot()


def test_lane_change_into_an_approaching_mv_is_replaced_by_lane_keeping(write_scenario):
    fast_behind = {"name": "fast", "lane": 1, "x": 40.0, "speed": 16.0, "best": 16.0}
    supervisor, snapshot = situation(write_scenario, mvs=[fast_behind])
    verdict = supervisor.check(action_index(LEFT, HOLD), snapshot)
    assert verdict.unsafe and verdict.reason == "ego-lane-change" and verdict.mv == "fast"
    assert verdict.replacement == action_index(KEEP, HOLD) and not verdict.still_unsafe


def test_a_safe_lane_change_passes(write_scenario):
    far_behind = {"name": "far", "lane": 1, "x": 5.0, "speed": 10.0, "best": 10.0}
    supervisor, snapshot = situation(write_scenario, mvs=[far_behind])
    verdict = supervisor.check(action_index(LEFT, HOLD), snapshot)
    assert not verdict.unsafe and verdict.replacement == action_index(LEFT, HOLD)


def test_mv_predicted_to_cut_in_makes_acceleration_unsafe():
    env = mixed_traffic.parallel_env("paper-two-lane-matched")  # the green MV decides to change in front of the ego
    env.reset(seed=0)
    supervisor = SafetySupervisor.from_scenario(env.scenario)
    judgement = supervisor.judge(env.snapshot())
    assert judgement.mv_lateral_speed[0] == pytest.approx(1.8)  # green, predicted to move left
    verdict = supervisor.check(action_index(KEEP, ACCELERATE), env.snapshot())
    assert verdict.unsafe and verdict.reason == "mv-lane-change" and verdict.mv == "green"
    assert verdict.replacement == action_index(KEEP, BRAKE)


def test_without_the_predicted_cut_in_acceleration_is_safe(write_scenario):
    # The same start, but the green MV is content at its speed: nobody changes lanes.
    content = {"name": "green", "lane": 0, "x": 64.6, "speed": 5.56, "best": 5.56}
    supervisor, snapshot = situation(write_scenario, ego_lane=1, ego_speed=5.56, mvs=[content])
    assert not supervisor.check(action_index(KEEP, ACCELERATE), snapshot).unsafe


def test_off_road_is_caught(write_scenario):
    supervisor, snapshot = situation(write_scenario, ego_lane=1)
    verdict = supervisor.check(action_index(LEFT, ACCELERATE), snapshot)
    assert verdict.unsafe and verdict.reason == "off-road"
    assert verdict.replacement == action_index(KEEP, ACCELERATE)
    assert not supervisor.check(action_index(RIGHT, ACCELERATE), snapshot).unsafe


def test_reachable_actions_are_the_proposals_after_replacement(write_scenario):
    supervisor, snapshot = situation(write_scenario, ego_lane=1)  # alone, in the left lane
    reachable = supervisor.reachable(snapshot)
    # leaving the road to the left becomes keeping the lane: the left actions never reach the env
    assert reachable.tolist() == [True] * 6 + [False] * 3
    env = mixed_traffic.parallel_env("paper-two-lane-matched")  # at the start every action is unsafe
    env.reset(seed=0)
    assert np.flatnonzero(supervisor.reachable(env.snapshot())).tolist() == [action_index(KEEP, BRAKE)]


def test_braking_margin_catches_a_fast_approach_the_horizon_alone_misses(write_scenario):
    slow_ahead = {"name": "slow", "lane": 0, "x": 90.0, "speed": 5.0, "best": 5.0}  # 35.4 m gap, closing 15 m/s
    supervisor, snapshot = situation(write_scenario, ego_speed=20.0, mvs=[slow_ahead])
    hold = action_index(KEEP, HOLD)
    assert supervisor.check(hold, snapshot).unsafe
    paper_rule = SafetySupervisor(braking_margin=False)  # the paper's numbers, its rule alone
    assert not paper_rule.check(hold, snapshot).unsafe


def test_supervised_random_ego_never_crashes_in_the_paper_scenario():
    import numpy as np

    env = mixed_traffic.ego_env("paper-two-lane", decisions="deterministic")  # as the regret prediction assumes
    supervisor = SafetySupervisor.from_scenario(env.scenario)
    rng = np.random.default_rng(0)
    for episode in range(15):
        env.reset(seed=episode)
        done = False
        while not done:
            verdict = supervisor.check(int(rng.integers(9)), env.snapshot())
            _, _, terminated, truncated, info = env.step(verdict.replacement)
            done = terminated or truncated
        assert not info["collision"] and not info["off_road"]


def test_bad_action_is_rejected():
    env = mixed_traffic.parallel_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="0..8"):
        SafetySupervisor().check(9, env.snapshot())


@pytest.mark.parametrize("gap, accelerating_is_safe", [(19.2, True), (18.9, False)])
def test_the_ego_is_projected_with_euler_steps_of_its_acceleration(write_scenario, gap, accelerating_is_safe):
    # An MV ahead in the ego's lane at the ego's speed. Accelerating (2 m/s^2, dt 0.1 s) for
    # the 7 steps of t_pred = 0.7 s by v += a dt, x += v dt closes the gap by
    # a dt^2 (1 + ... + 7) = 0.56 m at a closing speed of 1.4 m/s, which needs
    # d_s + 1.4^2 / (2 a) = 18.49 m: unsafe below a gap of 19.05 m. Holding needs d_s = 18 m.
    probe = {"name": "ahead", "lane": 0, "x": 60.0, "speed": 10.0, "best": 10.0}
    supervisor, snapshot = situation(write_scenario, mvs=[probe])
    centres = (snapshot.length[0] + snapshot.length[1]) / 2
    ahead = {**probe, "x": float(snapshot.x[0]) + centres + gap}
    supervisor, snapshot = situation(write_scenario, mvs=[ahead])
    assert (supervisor.acceleration, supervisor.dt, supervisor.t_pred, supervisor.d_s) == (2.0, 0.1, 0.7, 18.0)
    assert snapshot.x[1] - snapshot.x[0] - centres == pytest.approx(gap)
    assert not supervisor.check(action_index(KEEP, HOLD), snapshot).unsafe
    assert supervisor.check(action_index(KEEP, ACCELERATE), snapshot).unsafe is not accelerating_is_safe


def test_actions_are_numbered_lateral_part_first():
    # judge() builds its (9, m, K) conflicts as (3 lateral, 3 longitudinal, m, K)
    lateral, longitudinal = zip(*(split(a) for a in range(N_ACTIONS)), strict=True)
    assert [3 * lat + lon for lat, lon in zip(lateral, longitudinal, strict=True)] == list(range(N_ACTIONS))


LANE_DROP = """
schema = 2
name = "hand-made-drop"
[road]
length = 400.0
lanes = 2
lane_width = 3.5
lane_ends = [{{ lane = 0, x = 200.0 }}]
[ego]
lane = {lane}
x = {x}
speed = 10.0
"""


def lane_drop(write_scenario, lane, x):
    env = mixed_traffic.parallel_env(write_scenario(LANE_DROP.format(lane=lane, x=x), "drop.toml"))
    env.reset(seed=0)
    return SafetySupervisor.from_scenario(env.scenario), env.snapshot()


@pytest.mark.parametrize("x, off_road", [(120.0, False), (195.0, True), (260.0, True)])
def test_past_a_lane_drop_the_edge_is_the_next_lane_line(write_scenario, x, off_road):
    # In the left lane; the right lane ends at 200 m. Moving right for 0.7 s (1.26 m) is
    # on the road far before the end, and off it once the ego's front can pass the end.
    supervisor, snapshot = lane_drop(write_scenario, lane=1, x=x)
    verdict = supervisor.check(action_index(RIGHT, HOLD), snapshot)
    assert verdict.unsafe is off_road
    assert verdict.reason == ("off-road" if off_road else None)
    assert not supervisor.check(action_index(KEEP, HOLD), snapshot).unsafe


def test_the_wall_across_an_ending_lane_is_a_standing_obstacle(write_scenario):
    # In the ending lane at 10 m/s: 25 m before the wall holding is unsafe (the gap must
    # stay d_s + 10^2 / (2 a) = 43 m), 100 m before it is not.
    supervisor, snapshot = lane_drop(write_scenario, lane=0, x=200.0 - 25.0)
    verdict = supervisor.check(action_index(KEEP, HOLD), snapshot)
    assert verdict.unsafe and verdict.reason == "following" and verdict.mv == "end of lane 0"
    supervisor, snapshot = lane_drop(write_scenario, lane=0, x=200.0 - 100.0)
    assert not supervisor.check(action_index(KEEP, HOLD), snapshot).unsafe


# --- prediction modes ----------------------------------------------------------------------

THREE_MVS = [
    {"name": "blocked", "lane": 0, "x": 80.0, "speed": 5.0, "best": 12.0},  # behind "slow", nobody in lane 1
    {"name": "slow", "lane": 0, "x": 95.0, "speed": 5.0, "best": 5.0},
    {"name": "drifting", "lane": 1, "x": 130.0, "speed": 10.0, "best": 10.0},  # content, moving sideways below
]


def three_mvs(write_scenario, lateral_speeds, lateral_actions):
    """The three MVs above, ahead of the ego in lane 0, with the given lateral speeds and
    the MVs' own next lateral actions put into the snapshot by hand."""
    _, snapshot = situation(write_scenario, ego_lane=0, ego_speed=5.0, mvs=THREE_MVS)
    return dataclasses.replace(
        snapshot,
        lateral_speed=np.array([0.0, *lateral_speeds]),
        mv_lateral_actions=np.array(lateral_actions),
    )


@pytest.mark.parametrize(
    "prediction, expected",
    [
        ("regret", [1.8, 0.0, 1.8]),  # blocked: e_ck > 0 on the left; drifting: already moving sideways
        ("none", [0.0, 0.0, 1.8]),  # only the one already moving sideways
        ("constant", [0.1, 0.0, 0.5]),  # every MV's own lateral speed, as measured
        ("oracle", [0.0, -1.8, 1.8]),  # what their policies are about to do (set by hand: keep, right, left)
    ],
)
def test_each_prediction_mode_predicts_its_lateral_speeds(write_scenario, prediction, expected):
    snapshot = three_mvs(write_scenario, lateral_speeds=[0.1, 0.0, 0.5], lateral_actions=[KEEP, RIGHT, LEFT])
    supervisor = SafetySupervisor(prediction=prediction)
    assert supervisor.predict_mv_lateral_speeds(snapshot).tolist() == pytest.approx(expected)
    assert supervisor.predict_mv_lateral_speeds(snapshot, [2, 0]).tolist() == pytest.approx(expected[::-2])


def test_the_prediction_decides_whether_a_cut_in_makes_accelerating_unsafe():
    env = mixed_traffic.ego_env("paper-two-lane-matched")  # green about to change in front of the ego
    env.reset(seed=0)
    unsafe = {
        mode: SafetySupervisor.from_scenario(env.scenario, prediction=mode).check(
            action_index(KEEP, ACCELERATE), env.snapshot()
        )
        for mode in PREDICTIONS
    }
    assert unsafe["regret"].reason == unsafe["oracle"].reason == "mv-lane-change"
    assert not unsafe["none"].unsafe and not unsafe["constant"].unsafe  # green is not moving sideways yet


def test_the_oracle_needs_the_mvs_next_actions(write_scenario):
    _, snapshot = situation(write_scenario, mvs=THREE_MVS)  # a parallel env's snapshot: no MV actions in it
    assert snapshot.mv_lateral_actions is None
    with pytest.raises(ValueError, match="mv_lateral_actions"):
        SafetySupervisor(prediction="oracle").judge(snapshot)
    with pytest.raises(ValueError, match="regret, none, constant, oracle"):
        SafetySupervisor(prediction="psychic")


def test_the_scenario_chooses_the_prediction_and_an_override_wins(write_scenario):
    text = TWO_LANES.format(ego_lane=0, ego_speed=10.0, mvs="").replace("schema = 1", "schema = 2")
    scenario = mixed_traffic.load_scenario(write_scenario(text + '[safety]\nprediction = "none"\n'))
    assert SafetySupervisor.from_scenario(scenario).prediction == "none"
    assert SafetySupervisor.from_scenario(scenario, prediction="oracle").prediction == "oracle"
    assert SafetySupervisor.from_scenario(mixed_traffic.load_scenario("paper-two-lane")).prediction == "regret"


def test_the_ego_envs_snapshot_carries_the_actions_the_mvs_then_take():
    env = mixed_traffic.ego_env("paper-two-lane-matched", mv_infos=True)
    env.reset(seed=0)
    predicted = env.snapshot().mv_lateral_actions.tolist()
    _, _, _, _, info = env.step(action_index(KEEP, HOLD))
    taken = [{"right": RIGHT, "keep": KEEP, "left": LEFT}[info["mvs"][name]["decision"]] for name in ("green", "red")]
    assert predicted == taken == [LEFT, KEEP]


def test_taking_snapshots_does_not_change_an_episode():
    def play(snapshots: bool) -> list:
        env = mixed_traffic.ego_env("paper-two-lane-random")
        observation, _ = env.reset(seed=7)
        rng, seen, done = np.random.default_rng(1), [observation], False
        while not done:
            if snapshots:
                env.snapshot()
            observation, _, terminated, truncated, _ = env.step(int(rng.integers(N_ACTIONS)))
            seen.append(observation)
            done = terminated or truncated
        return seen

    assert np.array_equal(play(True), play(False))


def test_followers_in_the_ego_lane_count_only_without_the_exemption(write_scenario):
    close_behind = {"name": "behind", "lane": 0, "x": 40.0, "speed": 10.0, "best": 10.0}  # 5.4 m behind, content
    _, snapshot = situation(write_scenario, ego_speed=10.0, mvs=[close_behind])
    hold = action_index(KEEP, HOLD)
    assert not SafetySupervisor().check(hold, snapshot).unsafe
    verdict = SafetySupervisor(exempt_followers=False).check(hold, snapshot)
    assert verdict.unsafe and verdict.reason == "following" and verdict.mv == "behind"


# --- the paper scenario --------------------------------------------------------------------


def green_decisions(scenario: str, action: int) -> list[str]:
    env = mixed_traffic.ego_env(scenario, mv_infos=True, decisions="deterministic")  # by the sign of e_ck
    env.reset(seed=0)
    decisions, done = [], False
    while not done:
        _, _, terminated, truncated, info = env.step(action)
        decisions.append(info["mvs"]["green"]["decision"])
        done = terminated or truncated
    return decisions


def test_in_the_paper_scenario_green_keeps_its_lane_at_the_start_and_changes_later():
    scenario = mixed_traffic.load_scenario("paper-two-lane")
    green, red = scenario.mvs
    gap = green.x - scenario.ego.x - scenario.vehicle.length  # bumper to bumper
    boundary = decision_boundary(RegretParams(), red.speed, green.speed, scenario.ego.speed, green.best_speed)
    assert gap < boundary  # the approaching ego holds green in its lane
    decisions = green_decisions("paper-two-lane", action_index(KEEP, HOLD))
    assert decisions[:5] == ["keep"] * 5 and "left" in decisions
    # the old start: green changes at the first decision
    assert green_decisions("paper-two-lane-matched", action_index(KEEP, HOLD))[0] == "left"


def test_the_paper_family_falls_on_both_sides_of_the_decision_boundary():
    env = mixed_traffic.ego_env("paper-two-lane-random", decisions="deterministic")  # the model's own boundary
    sides = []
    for seed in range(40):
        env.reset(seed=seed)
        scenario, snapshot = env.scenario, env.snapshot()
        green, red = scenario.mvs
        gap = float(snapshot.x[1] - snapshot.x[0]) - scenario.vehicle.length
        boundary = decision_boundary(RegretParams(), red.speed, green.speed, scenario.ego.speed, green.best_speed)
        changes = snapshot.mv_lateral_actions[0] == LEFT
        assert changes == (gap > boundary)  # the regret model's own boundary decides
        sides.append(changes)
    assert 10 <= sum(sides) <= 30


def test_the_scenario_driver_model_assumes_the_drivers_the_scenarios_mvs_share():
    aggressive = mixed_traffic.load_scenario("paper-two-lane-aggressive")
    told = SafetySupervisor.from_scenario(aggressive, driver_model="scenario")
    assert told.params == aggressive.mvs[0].driver != RegretParams()
    mixed = mixed_traffic.load_scenario("heterogeneous-drivers")  # three profiles: the paper's Table I driver
    assert SafetySupervisor.from_scenario(mixed, driver_model="scenario").params == RegretParams()


def supervised_random_collisions(
    scenario: str, prediction: str, episodes: int, driver_model: str = "table-i"
) -> tuple[int, int]:
    """(collisions, episodes in which green changed lanes at the first decision) of a random
    ego behind the supervisor with ``prediction`` (and ``driver_model``)."""
    import numpy as np

    env = mixed_traffic.ego_env(scenario)
    supervisor = SafetySupervisor.from_scenario(env.scenario, prediction=prediction, driver_model=driver_model)
    rng = np.random.default_rng(0)
    collisions = changes_at_once = 0
    for episode in range(episodes):
        env.reset(seed=episode)
        changes_at_once += int(env.snapshot().mv_lateral_actions[0] == LEFT)
        done = False
        while not done:
            verdict = supervisor.check(int(rng.integers(9)), env.snapshot())
            _, _, terminated, truncated, info = env.step(verdict.replacement)
            done = terminated or truncated
        collisions += int(info["collision"])
    return collisions, changes_at_once


def test_on_the_aggressive_family_only_a_supervisor_that_predicts_the_decision_keeps_a_random_ego_safe():
    # green cuts in with room for an ego that brakes at its decision, not for one that waits to see it move;
    # the regret prediction does so when it is told the aggressive drivers' parameters
    told, changes = supervised_random_collisions("paper-two-lane-aggressive", "regret", 40, driver_model="scenario")
    assert told == 0 and 10 <= changes <= 35  # both sides of the boundary
    # the paper's Table I driver (the default) waits for more room than these drivers do
    assert supervised_random_collisions("paper-two-lane-aggressive", "regret", 40)[0] > 0
    assert supervised_random_collisions("paper-two-lane-aggressive", "oracle", 40)[0] == 0
    assert supervised_random_collisions("paper-two-lane-aggressive", "none", 40)[0] > 0
    assert supervised_random_collisions("paper-two-lane-aggressive", "constant", 40)[0] > 0
