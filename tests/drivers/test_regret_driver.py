import numpy as np
import pytest

from mixed_traffic.common.actions import KEEP, LEFT, RIGHT, split
from mixed_traffic.drivers.following import idm_acceleration
from mixed_traffic.drivers.observation import MV_OBS_SIZE, MVObs
from mixed_traffic.drivers.regret_driver import RegretDriver

RANGE = 60.0


def observation(
    speed=5.56,
    best=12.5,
    lane=0,
    offset=0.0,
    leader_gap=10.0,
    leader_speed=5.56,
    left=(RANGE, 12.5, RANGE, 12.5),
    right=None,
):
    """An MV observation; ``left``/``right``: (rear gap, rear speed, front gap, front speed) or None."""
    obs = np.zeros(MV_OBS_SIZE, dtype=np.float32)
    obs[MVObs.SPEED], obs[MVObs.BEST_SPEED], obs[MVObs.LANE], obs[MVObs.LANE_OFFSET] = speed, best, lane, offset
    obs[MVObs.LEADER_GAP], obs[MVObs.LEADER_SPEED] = leader_gap, leader_speed
    for values, first in ((left, MVObs.LEFT_EXISTS), (right, MVObs.RIGHT_EXISTS)):
        if values is not None:
            obs[first] = 1.0
            obs[first + 1 : first + 5] = values
    return obs


def lateral(driver, obs):
    return split(driver.act(obs))[0]


def test_blocked_driver_changes_when_nobody_approaches():
    assert lateral(RegretDriver(sensing_range=RANGE), observation()) == LEFT


def test_blocked_driver_keeps_when_a_fast_vehicle_is_close():
    obs = observation(left=(10.0, 12.5, RANGE, 12.5))  # the worked example: d = 10 m, keep
    assert lateral(RegretDriver(sensing_range=RANGE), obs) == KEEP


def test_blocked_driver_changes_when_the_gap_is_large():
    obs = observation(left=(30.0, 12.5, RANGE, 12.5))  # the worked example: d = 30 m, change
    assert lateral(RegretDriver(sensing_range=RANGE), obs) == LEFT


def test_driver_never_changes_into_a_vehicle_alongside():
    obs = observation(left=(-2.0, 5.56, -2.0, 5.56))
    assert lateral(RegretDriver(sensing_range=RANGE), obs) == KEEP


def test_unblocked_driver_keeps_its_lane():
    free_road = observation(leader_gap=RANGE, leader_speed=12.5)
    content = observation(best=5.56)  # leader as fast as the driver wants
    for obs in (free_road, content):
        assert lateral(RegretDriver(sensing_range=RANGE), obs) == KEEP


def test_driver_picks_the_right_lane_when_only_that_side_is_open():
    obs = observation(lane=1, left=None, right=(RANGE, 12.5, RANGE, 12.5))
    assert lateral(RegretDriver(sensing_range=RANGE), obs) == RIGHT


def test_lane_change_is_held_until_it_ends():
    driver = RegretDriver(sensing_range=RANGE)
    assert lateral(driver, observation()) == LEFT
    # Mid-change a fast car appears behind: the decision is held all the same.
    assert lateral(driver, observation(offset=1.0, left=(5.0, 16.0, RANGE, 12.5))) == LEFT
    # Across the lane line: lane keeping centres it, the change is still under way.
    assert lateral(driver, observation(lane=1, offset=-1.5, left=None, right=(RANGE, 5.56, 5.0, 5.56))) == KEEP
    assert driver.target_lane == 1
    assert lateral(driver, observation(lane=1, offset=-0.1, left=None, right=(RANGE, 5.56, 5.0, 5.56))) == KEEP
    assert driver.target_lane is None
    driver.reset()
    assert driver.target_lane is None


def test_quantised_acceleration_delivers_idm_on_average():
    driver = RegretDriver(sensing_range=RANGE)
    obs = observation(speed=8.0, leader_gap=RANGE, leader_speed=12.5)
    wanted = idm_acceleration(8.0, 12.5, None, 12.5)
    levels = [(split(driver.act(obs))[1] - 1) * driver.acceleration for _ in range(200)]
    assert np.mean(levels) == pytest.approx(wanted, abs=0.02)
    assert set(levels) <= {-2.0, 0.0, 2.0}


def test_idm_brakes_for_a_close_slow_leader_and_stops_for_best_speed_zero():
    assert idm_acceleration(12.0, 12.5, 8.0, 5.0) < -2.0
    assert idm_acceleration(5.0, 0.0, None, 0.0) < 0.0
    assert idm_acceleration(0.0, 0.0, None, 0.0) == 0.0
