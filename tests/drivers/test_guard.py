"""The guard: MVs that do not crash by themselves, each part switchable, crashes traced to a cause."""

import dataclasses

import numpy as np
import pytest

import mixed_traffic
from mixed_traffic.common.actions import BRAKE, KEEP, split
from mixed_traffic.drivers.guard import GUARD_OFF, GuardParams
from mixed_traffic.drivers.observation import MV_OBS_SIZE, MVObs
from mixed_traffic.drivers.regret_driver import RegretDriver
from mixed_traffic.learner import make_learner
from mixed_traffic.scenarios import load_scenario
from mixed_traffic.scenarios.profile import ProfileError, parse_profile

DENSE_SEEDS = (8, 11, 25)  # dense-highway seeds whose MVs crashed without the guard


def mv_crashes(scenario: str, seeds, guard: GuardParams) -> list[dict]:
    """Every MV-MV crash of the episodes, with the rule-based ego (as benchmarks/mv_crashes.py)."""
    env = mixed_traffic.parallel_env(scenario, infos="full", guard=guard, decisions="deterministic")
    learner = make_learner("rule-based", env.template)
    crashes = []
    for seed in seeds:
        observations, _ = env.reset(seed=seed)
        while env.agents:
            ego = learner.act(observations["ego"], env.snapshot())
            observations, _, _, _, infos = env.step(env.with_mv_actions(observations, ego=ego))
            crashes += infos["ego"]["mv_crashes"]
    env.close()
    return crashes


def test_without_the_guard_mvs_crash_and_the_info_says_why():
    crashes = mv_crashes("heterogeneous-drivers", [0], GUARD_OFF)
    assert crashes and {c["cause"] for c in crashes} == {"lane change into occupied gap"}
    assert all(c["at_fault"] in c["vehicles"] for c in crashes)
    dense = mv_crashes("dense-highway", DENSE_SEEDS, GUARD_OFF)
    assert {c["cause"] for c in dense} & {"entrant", "both changing lanes"}


@pytest.mark.parametrize("scenario, seeds", [("heterogeneous-drivers", [0]), ("dense-highway", DENSE_SEEDS)])
def test_with_the_guard_mvs_do_not_crash_by_themselves(scenario, seeds):
    assert mv_crashes(scenario, seeds, GuardParams()) == []


def test_the_guard_is_on_by_default_and_the_v1_files_switch_it_off():
    assert load_scenario("dense-highway").guard == GuardParams()
    assert load_scenario("scenarios/v1/dense-highway.toml").guard.enabled is False


def view(**fields) -> np.ndarray:
    """An MV observation: nobody around within 60 m, both side lanes there, then ``fields``."""
    obs = np.zeros(MV_OBS_SIZE, dtype=np.float32)
    for name in ("LEADER_GAP", "LEFT_REAR_GAP", "LEFT_FRONT_GAP", "RIGHT_REAR_GAP", "RIGHT_FRONT_GAP"):
        obs[MVObs[name]] = 60.0
    for name in ("LEFT_CROSSING_GAP", "RIGHT_CROSSING_GAP"):
        obs[MVObs[name]] = 60.0
    obs[MVObs.LEFT_EXISTS] = obs[MVObs.RIGHT_EXISTS] = 0.0
    for name, value in fields.items():
        obs[MVObs[name]] = value
    return obs


# The paper's situation: blocked at 5.56 m/s behind a slow leader, wanting 12.5, nobody behind in the left lane.
BLOCKED = dict(SPEED=5.56, BEST_SPEED=12.5, LEADER_GAP=15.0, LEADER_SPEED=5.56, LEFT_EXISTS=1.0)
for side in ("LEFT", "RIGHT"):
    BLOCKED |= {f"{side}_REAR_SPEED": 12.5, f"{side}_FRONT_SPEED": 12.5, f"{side}_CROSSING_SPEED": 12.5}


def lateral(driver: RegretDriver, obs) -> int:
    return split(driver.act(obs))[0]


def test_the_leader_check_keeps_a_driver_from_changing_in_front_of_a_car_it_would_hit():
    obs = view(**BLOCKED | {"LEFT_FRONT_GAP": 3.0, "LEFT_FRONT_SPEED": 0.0})  # a standing car 3 m ahead there
    assert lateral(RegretDriver(guard=GUARD_OFF), obs) != KEEP  # the regret model alone changes
    assert lateral(RegretDriver(guard=GuardParams()), obs) == KEEP
    # (target_speed alone would keep it too: the standing car leaves nothing to win there)
    assert lateral(RegretDriver(guard=GuardParams(leader_check=False, target_speed=False)), obs) != KEEP
    assert lateral(RegretDriver(guard=GuardParams()), view(**BLOCKED)) != KEEP  # a free lane: it changes


def test_a_vehicle_ahead_moving_into_the_same_lane_from_the_other_side_stops_a_change():
    obs = view(**BLOCKED | {"LEFT_CROSSING_GAP": 2.0, "LEFT_CROSSING_SPEED": 5.0})
    assert lateral(RegretDriver(guard=GuardParams()), obs) == KEEP
    assert lateral(RegretDriver(guard=GuardParams(crossing_check=False)), obs) != KEEP


def test_a_change_that_becomes_unsafe_is_given_up():
    driver = RegretDriver(guard=GuardParams())
    assert lateral(driver, view(**BLOCKED)) != KEEP and driver.target_lane == 1
    alongside = view(**BLOCKED | {"LEFT_REAR_GAP": -1.0})  # somebody has come alongside in the target lane
    assert lateral(driver, alongside) == KEEP and driver.target_lane is None
    held = RegretDriver(guard=GuardParams(abort=False))
    held.act(view(**BLOCKED))
    assert lateral(held, alongside) != KEEP and held.target_lane == 1


def test_emergency_braking_asks_for_more_than_the_brake_action_only_when_that_cannot_avoid_a_crash():
    closing = view(SPEED=20.0, BEST_SPEED=20.0, LEADER_GAP=12.0, LEADER_SPEED=10.0)  # 10 m/s faster, 12 m to go
    driver = RegretDriver(guard=GuardParams())
    assert split(driver.act(closing))[1] == BRAKE
    assert 2.0 < driver.brake_deceleration <= GuardParams().emergency_deceleration
    plain = RegretDriver(guard=GUARD_OFF)
    plain.act(closing)
    assert plain.brake_deceleration == 2.0
    driver.act(view(SPEED=20.0, BEST_SPEED=20.0, LEADER_GAP=40.0, LEADER_SPEED=19.0))  # 2 m/s^2 is enough here
    assert driver.brake_deceleration == 2.0


def test_an_mv_in_an_emergency_brakes_harder_in_the_world():
    def speed_after(guard: GuardParams) -> float:
        env = mixed_traffic.parallel_env("heterogeneous-drivers", infos="full", guard=guard)
        observations, _ = env.reset(seed=0)
        for _ in range(15):
            observations, *_, infos = env.step(env.with_mv_actions(observations, ego=4))
        speed = infos["aggressive_near_car"]["speed"]
        env.close()
        return speed

    # The aggressive driver cuts in 12 m ahead of the car behind it, 7 m/s slower.
    assert speed_after(GuardParams()) < speed_after(GuardParams(leader_check=False, emergency_braking=False)) - 1.0


def test_profile_guard_tables_are_read_and_checked():
    text = 'schema = 1\nkind = "driver-profile"\nname = "g"\n\n[guard]\nabort = false\nsafe_deceleration = 3.0\n'
    profile = parse_profile(text, "g.toml")
    assert profile.guard == dataclasses.replace(GuardParams(), abort=False, safe_deceleration=3.0)
    with pytest.raises(ProfileError) as error:
        parse_profile(text + "abortt = true\nemergency_deceleration = -1\nleader_check = 1\n", "g.toml")
    assert len(error.value.problems) == 3 and "did you mean 'abort'" in str(error.value)


def test_a_scenario_takes_its_driver_profiles_guard_and_its_switch(tmp_path):
    (tmp_path / "careful.toml").write_text(
        'schema = 1\nkind = "driver-profile"\nname = "careful"\n\n[guard]\nsafe_deceleration = 2.5\n'
    )
    body = "schema = 2\nname = 't'\n[road]\nlength = 300.0\nlanes = 2\n[ego]\nlane = 1\nx = 20.0\nspeed = 8.0\n"
    (tmp_path / "a.toml").write_text(body + '[driver]\nprofile = "careful.toml"\n')
    (tmp_path / "b.toml").write_text(body + '[driver]\nprofile = "careful.toml"\nguard = false\n')
    (tmp_path / "c.toml").write_text(body + '[driver]\nguard = "no"\n')
    (tmp_path / "d.toml").write_text(body + '[driver]\nprofile = "careful.toml"\nguard = { dwell_time = 0.0 }\n')
    (tmp_path / "e.toml").write_text(body + "[driver]\nguard = { dwell_time = -1.0, target_sped = false }\n")
    assert load_scenario(tmp_path / "a.toml").guard == GuardParams(safe_deceleration=2.5)
    assert load_scenario(tmp_path / "b.toml").guard == GuardParams(enabled=False, safe_deceleration=2.5)
    assert load_scenario(tmp_path / "d.toml").guard == GuardParams(safe_deceleration=2.5, dwell_time=0.0)
    with pytest.raises(ValueError, match='driver.guard: got "no", expected true, false or a table'):
        load_scenario(tmp_path / "c.toml")
    with pytest.raises(ValueError) as error:
        load_scenario(tmp_path / "e.toml")
    assert "driver.guard.dwell_time: must be a number >= 0" in str(error.value)
    assert "did you mean 'target_speed'" in str(error.value)


def test_the_env_takes_the_guard_as_an_override():
    assert mixed_traffic.parallel_env("dense-highway", guard={"enabled": False}).scenario.guard == GUARD_OFF
    env = mixed_traffic.parallel_env("dense-highway", guard={"safe_deceleration": 3})
    assert env.scenario.guard.safe_deceleration == 3.0 and env.mv_policies["mv_0"].guard is env.scenario.guard
    for bad, message in (({"enabled": 1}, "True or False"), ({"enabld": False}, "did you mean 'enabled'")):
        with pytest.raises(ValueError, match=message):
            mixed_traffic.parallel_env("dense-highway", guard=bad)
