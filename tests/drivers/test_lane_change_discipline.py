"""The guard's lane-change discipline: MVs that change lanes for a gain, once, and do not swing back."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import mixed_traffic
from mixed_traffic.common.actions import ACCELERATE, BRAKE, KEEP, LEFT, RIGHT, split
from mixed_traffic.drivers.guard import GuardParams, can_be_avoided
from mixed_traffic.drivers.observation import MV_OBS_SIZE, MVObs
from mixed_traffic.drivers.regret_driver import RegretDriver
from mixed_traffic.env.neighbours import find_neighbours
from mixed_traffic.env.observe import mv_observation_bounds, mv_observations
from mixed_traffic.learner import make_learner
from mixed_traffic.scenarios import builtin_folder, load_scenario
from mixed_traffic.world.road import Road

V3 = Path(str(builtin_folder())) / "v3"
DISCIPLINE_OFF = {"target_speed": False, "speed_gain": 0.0, "dwell_time": 0.0, "pull_out_room": 0.0}
DISCIPLINE_OFF_ALL = DISCIPLINE_OFF | {"ending_lanes": False, "cut_ins": False, "follower_check": False}


def played(realism, scenario: str, episodes: int) -> list[dict]:
    """realism.py's count of each episode (seeds 0, 1, ...) with the rule-based ego."""
    env = mixed_traffic.parallel_env(scenario, infos="full", roster="on_road")
    learner = make_learner("rule-based", env.template)
    episodes = [realism.play(env, learner, seed) for seed in range(episodes)]
    env.close()
    return episodes


# Every scenario with more than one lane whose MVs change lanes, with enough episodes to see reversals.
MULTI_LANE = [
    ("dense-highway", 20),
    ("heterogeneous-drivers", 10),
    ("lane-drop", 10),
    (str(V3 / "dense-highway.toml"), 20),
    (str(V3 / "heterogeneous-drivers.toml"), 10),
    (str(V3 / "lane-drop.toml"), 10),
]


@pytest.mark.parametrize("scenario, episodes", MULTI_LANE, ids=lambda v: Path(str(v)).stem)
def test_mvs_seldom_change_back_within_5_s(realism, scenario, episodes):
    counts = played(realism, scenario, episodes)
    changes = sum(c["lane_changes"] for c in counts)
    back = sum(s <= realism.REVERSAL_WINDOW for c in counts for s in c["reversal_seconds"])
    assert changes >= episodes  # the MVs do change lanes here
    assert back <= realism.REVERSAL_TARGET * changes, f"{back} of {changes} changes reversed within 5 s"


def test_each_blocked_driver_of_heterogeneous_drivers_changes_at_most_once(realism):
    blocked = [mv.name for mv in load_scenario("heterogeneous-drivers").mvs if mv.best_speed > mv.speed]
    assert len(blocked) == 6
    for count in played(realism, "heterogeneous-drivers", 5):
        assert 0 < count["lane_changes"] <= len(blocked)


@pytest.mark.parametrize("scenario", ["lane-drop", str(V3 / "lane-drop.toml")], ids=["built-in", "v3"])
def test_every_mv_in_the_ending_lane_merges_before_its_end_and_stays_merged(realism, scenario):
    counts = played(realism, scenario, 20)
    assert all(c["must_merge"] == 7 for c in counts)  # the seven MVs that start in the ending lane, no one else
    assert sum(c["merges_failed"] for c in counts) == 0
    assert sum(c["lane_changes"] for c in counts) == 7 * len(counts)  # one change each, nothing more


def test_a_merge_that_fails_is_counted(realism):
    """Without the pull-out room a driver stopped at the lane's end cannot steer out: it is counted."""
    env = mixed_traffic.parallel_env("lane-drop", infos="full", roster="on_road", guard={"pull_out_room": 0.0})
    learner = make_learner("rule-based", env.template)
    failed = sum(realism.play(env, learner, seed)["merges_failed"] for seed in range(8))
    env.close()
    assert failed > 0


def view(**fields) -> np.ndarray:
    """An MV observation: nobody around within 60 m, no side lanes, then ``fields``."""
    obs = np.zeros(MV_OBS_SIZE, dtype=np.float32)
    for name in ("LEADER_GAP", "LEFT_REAR_GAP", "LEFT_FRONT_GAP", "RIGHT_REAR_GAP", "RIGHT_FRONT_GAP"):
        obs[MVObs[name]] = 60.0
    for name in ("LEFT_CROSSING_GAP", "RIGHT_CROSSING_GAP"):
        obs[MVObs[name]] = 60.0
    for name, value in fields.items():
        obs[MVObs[name]] = value
    return obs


# Blocked at 5.56 m/s behind a slow leader 15 m ahead, wanting 12.5; a left lane with nobody behind.
BLOCKED = dict(SPEED=5.56, BEST_SPEED=12.5, LEADER_GAP=15.0, LEADER_SPEED=5.56, LEFT_EXISTS=1.0)
BLOCKED |= {"LEFT_REAR_SPEED": 12.5, "LEFT_FRONT_SPEED": 12.5, "LEFT_CROSSING_SPEED": 12.5}


def driver(**parts) -> RegretDriver:
    return RegretDriver(guard=dataclasses.replace(GuardParams(), **parts))


def lateral(d: RegretDriver, obs) -> int:
    return split(d.act(obs))[0]


def test_a_target_lane_no_faster_than_the_own_wins_nothing():
    slow_there = view(**BLOCKED | {"LEFT_FRONT_GAP": 40.0, "LEFT_FRONT_SPEED": 5.6})  # as slow a leader there
    assert lateral(driver(), slow_there) == KEEP
    assert lateral(driver(target_speed=False, speed_gain=0.0), slow_there) == LEFT  # the paper's du_nc: v_b
    faster_there = view(**BLOCKED | {"LEFT_FRONT_GAP": 40.0, "LEFT_FRONT_SPEED": 9.0})
    assert lateral(driver(), faster_there) == LEFT


def test_a_change_must_win_the_speed_gain():
    nearly = view(**BLOCKED | {"LEADER_SPEED": 12.0, "SPEED": 12.0})  # the leader only 0.5 m/s below v_b
    assert lateral(driver(), nearly) == KEEP
    assert lateral(driver(speed_gain=0.0), nearly) == LEFT
    assert lateral(driver(speed_gain=0.4), nearly) == LEFT


def test_after_a_change_the_driver_waits_the_dwell_time_before_the_next():
    d = driver()
    assert lateral(d, view(**BLOCKED)) == LEFT
    arrived = view(**BLOCKED | {"LANE": 1.0, "LANE_OFFSET": 0.1})
    assert lateral(d, arrived) == KEEP and d.target_lane is None  # centred: the change has ended
    # Blocked again at once, and the lane it left (now on the right) looks free.
    again = view(**BLOCKED | {"LANE": 1.0, "LEFT_EXISTS": 0.0, "RIGHT_EXISTS": 1.0, "RIGHT_REAR_SPEED": 12.5})
    again[MVObs.RIGHT_FRONT_SPEED] = 12.5
    waits = [lateral(d, again) for _ in range(round(3.0 / d.decision_period) - 1)]
    assert waits == [KEEP] * len(waits)
    assert lateral(d, again) == RIGHT  # 3 s after the change ended
    eager = driver(dwell_time=0.0)
    eager.act(view(**BLOCKED))
    eager.act(arrived)
    assert lateral(eager, again) == RIGHT


def test_behind_a_standing_leader_the_driver_keeps_room_to_pull_out():
    standing = view(SPEED=0.0, BEST_SPEED=10.0, LEADER_GAP=8.0, LEADER_SPEED=0.0, LEFT_EXISTS=1.0)
    standing[MVObs.LEFT_REAR_GAP] = standing[MVObs.LEFT_FRONT_GAP] = -1.0  # somebody alongside: no change now
    assert split(driver(pull_out_room=0.0).act(standing))[1] == ACCELERATE  # IDM closes in to 2 m
    assert split(driver().act(standing))[1] != ACCELERATE  # 8 m is inside the 12 m room: it stays
    no_side = view(SPEED=0.0, BEST_SPEED=10.0, LEADER_GAP=8.0, LEADER_SPEED=0.0)  # nowhere to pull out to
    assert split(driver().act(no_side))[1] == ACCELERATE


def test_a_lane_that_ends_anywhere_ahead_reads_as_absent_to_the_mvs():
    def right_lane_seen(**guard) -> bool:
        env = mixed_traffic.parallel_env("lane-drop", guard=guard)
        observations, _ = env.reset(seed=0)
        env.close()
        return bool(observations["mv_7"][MVObs.RIGHT_EXISTS] > 0.5)  # in the left lane at 45 m; the end at 250

    assert not right_lane_seen()
    assert right_lane_seen(ending_lanes=False)


def test_the_paper_scenarios_and_suite_v2_keep_the_discipline_off_and_v3_has_it_on():
    folder = Path(str(builtin_folder()))
    off = dataclasses.replace(GuardParams(), **DISCIPLINE_OFF_ALL)
    for path in sorted(folder.glob("paper*.toml")) + sorted((folder / "v2").glob("*.toml")):
        assert load_scenario(path).guard == off, path.name
    for path in sorted((folder / "v3").glob("*.toml")):
        assert load_scenario(path).guard == GuardParams(), path.name
    assert load_scenario("heterogeneous-drivers").guard == GuardParams()


def test_a_change_needs_a_gap_the_follower_could_brake_for():
    assert can_be_avoided(8.0, 7.0, 4.0)  # the aggressive driver's gap ahead of a car closing at 7 m/s
    assert not can_be_avoided(0.8, 1.34, 4.0)  # 0.8 m ahead of a car closing at 1.3 m/s: nobody could stop
    assert can_be_avoided(0.8, -2.0, 4.0) and not can_be_avoided(-0.5, -2.0, 4.0)
    # Near a lane's end (a standing leader) at 2 m/s, a car 5 m behind in the lane to the left at 8 m/s.
    at_the_end = view(SPEED=2.0, BEST_SPEED=12.0, LEADER_GAP=20.0, LEADER_SPEED=0.0, LEFT_EXISTS=1.0)
    at_the_end[MVObs.LEFT_REAR_GAP], at_the_end[MVObs.LEFT_REAR_SPEED] = 5.0, 8.0  # 4.5 m/s^2 to stop short
    at_the_end[MVObs.LEFT_FRONT_SPEED] = at_the_end[MVObs.LEFT_CROSSING_SPEED] = 12.0
    assert lateral(driver(), at_the_end) == KEEP
    assert lateral(driver(follower_check=False), at_the_end) == LEFT  # v_s = 0: the regret model takes any gap


def test_with_cut_ins_a_car_coming_over_from_a_side_lane_is_the_leader():
    road = Road(length=300.0, n_lanes=2, lane_width=3.5)
    x, y, length, width = [10.0, 100.0, 108.0], [1.75, 5.25, 2.6], [4.5] * 3, [1.8] * 3
    nb = find_neighbours(x, y, length, width, road)
    bounds = mv_observation_bounds(road, 60.0)

    def leader_gap(vy_coming_over: float, cut_ins: bool) -> float:
        speed, vy = [10.0, 10.0, 4.0], [0.0, 0.0, vy_coming_over]
        views = mv_observations(speed, y, x, nb, road, 60.0, [12.0, 12.0], bounds, vy, None, cut_ins)
        return float(views[0][MVObs.LEADER_GAP])  # the MV at 100 m in the left lane

    assert leader_gap(1.0, cut_ins=True) == pytest.approx(108.0 - 100.0 - 4.5)
    assert leader_gap(1.0, cut_ins=False) == pytest.approx(60.0)  # nobody until it is over the line
    assert leader_gap(0.2, cut_ins=True) == pytest.approx(60.0)  # not moving over: not a leader
    assert leader_gap(-1.0, cut_ins=True) == pytest.approx(60.0)  # moving away


def test_changing_away_from_a_standing_leader_the_driver_keeps_its_pace():
    def longitudinal(**parts) -> int:
        d = driver(**parts)
        d.target_lane = 1  # a change to the left under way, its centre still in lane 0
        crawling = view(SPEED=1.5, BEST_SPEED=10.0, LEADER_GAP=3.0, LEADER_SPEED=0.0, LEFT_EXISTS=1.0)
        crawling[MVObs.LANE_OFFSET] = 1.0
        crawling[MVObs.LEFT_REAR_SPEED] = crawling[MVObs.LEFT_FRONT_SPEED] = 10.0
        return split(d.act(crawling))[1]

    assert longitudinal(pull_out_room=0.0) == BRAKE  # IDM stops it 2 m behind, across the line for good
    assert longitudinal() == ACCELERATE  # below the crawl pace, and it can still stop short: on it goes


# Episodes of suite v3's lane drop in which, before the follower check, cut-ins and the pull-out pace,
# two MVs collided (a merge from walking pace ahead of a car at 8 m/s, a merge 1 m ahead of a car
# alongside) or a merging MV stood across the line at the end of its lane for the rest of the episode.
HARD_MERGES = [75, 86, 96, 120, 128, 180]


def test_mvs_merge_at_the_lane_drop_without_colliding_or_standing_across_the_line(realism):
    env = mixed_traffic.parallel_env(str(V3 / "lane-drop.toml"), infos="full", roster="on_road")
    learner = make_learner("rule-based", env.template)
    counts = [realism.play(env, learner, seed) for seed in HARD_MERGES]
    env.close()
    assert [c["mv_crashes"] for c in counts] == [0] * len(HARD_MERGES)
    assert [c["merges_failed"] for c in counts] == [0] * len(HARD_MERGES)
