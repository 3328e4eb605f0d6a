"""What the supervisor knows of the MVs (its driver model), the worst-case prediction and the
harder fallback brake."""

import dataclasses
import json
import subprocess
import sys

import pytest

import mixed_traffic
from mixed_traffic.common.actions import ACCELERATE, HOLD, KEEP, LEFT, action_index
from mixed_traffic.learner import make_learner
from mixed_traffic.learning.training import play_episode, train
from mixed_traffic.regret import RegretParams
from mixed_traffic.safety import SafetySupervisor, shared_driver
from mixed_traffic.scenarios import ScenarioError
from mixed_traffic.scenarios.files import builtin_folder
from mixed_traffic.scenarios.profile import DriverProfile, save_profile

FITTED = RegretParams(beta1=7.5, tau_s=2.4)  # neither Table I's nor the aggressive profile's


def write_profile(folder, params=FITTED, name="fitted"):
    path = folder / f"{name}.toml"
    save_profile(DriverProfile(name, params), path)
    return path


def paper_two_lane_text() -> str:
    return (builtin_folder() / "paper-two-lane.toml").read_text(encoding="utf-8")


def test_by_default_the_supervisor_assumes_table_i_even_where_the_mvs_are_aggressive():
    aggressive = mixed_traffic.load_scenario("paper-two-lane-aggressive")
    supervisor = SafetySupervisor.from_scenario(aggressive)
    assert aggressive.safety.driver_model == "table-i"
    assert supervisor.params == RegretParams() != aggressive.mvs[0].driver
    assert supervisor.settings()["driver_model"] == "table-i"
    assert supervisor.settings()["params"] == dataclasses.asdict(RegretParams())


def test_the_scenario_driver_model_judges_as_a_supervisor_told_the_shared_parameters():
    env = mixed_traffic.ego_env("paper-two-lane-aggressive")
    told = SafetySupervisor.from_scenario(env.scenario, driver_model="scenario")
    given = SafetySupervisor.from_scenario(env.scenario, params=shared_driver(env.scenario))
    assert told.params == env.scenario.mvs[0].driver
    assert told.settings()["driver_model"] == "scenario"
    for seed in range(5):
        env.reset(seed=seed)
        snapshot = env.snapshot()
        assert (told.judge(snapshot).unsafe == given.judge(snapshot).unsafe).all()


def test_a_fitted_profile_file_gives_the_supervisor_its_parameters(tmp_path):
    path = write_profile(tmp_path)
    scenario = mixed_traffic.load_scenario("paper-two-lane-aggressive")
    supervisor = SafetySupervisor.from_scenario(scenario, driver_model=str(path))
    assert supervisor.params == FITTED
    assert supervisor.settings()["driver_model"] == str(path)
    assert supervisor.settings()["params"]["tau_s"] == FITTED.tau_s


def test_a_scenario_names_its_supervisors_profile_relative_to_its_own_folder(tmp_path):
    write_profile(tmp_path)
    text = paper_two_lane_text()
    (tmp_path / "with-profile.toml").write_text(text + '\n[safety]\ndriver_model = "fitted.toml"\n')
    scenario = mixed_traffic.load_scenario(str(tmp_path / "with-profile.toml"))
    assert SafetySupervisor.from_scenario(scenario).params == FITTED


@pytest.mark.parametrize("value", ["Table I", "missing.toml", 3])
def test_a_bad_driver_model_in_a_scenario_is_one_line_naming_what_is_allowed(tmp_path, value):
    text = paper_two_lane_text()
    shown = json.dumps(value)
    (tmp_path / "bad.toml").write_text(text + f"\n[safety]\ndriver_model = {shown}\n")
    with pytest.raises(ScenarioError) as error:
        mixed_traffic.load_scenario(str(tmp_path / "bad.toml"))
    message = str(error.value)
    assert "\n" not in message and "safety.driver_model" in message
    assert "table-i" in message or "does not exist" in message


def test_a_bad_driver_model_is_refused_by_the_supervisor():
    scenario = mixed_traffic.load_scenario("paper-two-lane")
    with pytest.raises(ValueError, match="table-i, scenario or the path"):
        SafetySupervisor.from_scenario(scenario, driver_model="oracle")


@pytest.mark.parametrize(
    "flags, words",
    [
        (["--driver-model", "tablei"], "table-i, scenario or the path"),
        (["--driver-model", "nowhere/fitted.toml"], "does not exist"),
        (["--fallback-deceleration", "1.5"], "at least the action's"),
    ],
)
def test_bad_supervisor_flags_exit_2_with_one_line(tmp_path, flags, words):
    command = [sys.executable, "-m", "mixed_traffic.cli", "train", "--agent", "safe-ddqn", "--epochs", "1"]
    done = subprocess.run(
        [*command, "--out", str(tmp_path / "run"), "--no-progress", *flags], capture_output=True, text=True
    )
    assert done.returncode == 2
    assert words in done.stderr and len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr


THREE_LANES = """
schema = 1
name = "three-lanes"
[road]
length = 400.0
lanes = 3
lane_width = 3.5
[ego]
lane = 0
x = 50.0
speed = 10.0
[[mvs]]
name = "beside"
lane = 2
x = 52.0
speed = 10.0
best_speed = 10.0
"""


def test_worst_case_flags_a_lane_change_beside_an_mv_that_may_come_the_other_way(write_scenario):
    # The MV two lanes over, content at its speed: the regret model says it keeps its lane, so
    # the ego's change into the lane between is safe; the worst case has it move there too.
    env = mixed_traffic.parallel_env(write_scenario(THREE_LANES))
    env.reset(seed=0)
    snapshot, left = env.snapshot(), action_index(LEFT, HOLD)
    regret = SafetySupervisor.from_scenario(env.scenario)
    worst = SafetySupervisor.from_scenario(env.scenario, prediction="worst-case")
    assert not regret.check(left, snapshot).unsafe
    verdict = worst.check(left, snapshot)
    assert verdict.unsafe and verdict.mv == "beside" and verdict.replacement == action_index(KEEP, HOLD)
    assert not worst.check(action_index(KEEP, HOLD), snapshot).unsafe  # its lane is two away from the ego's


STOPPED_AHEAD = """
schema = 1
name = "stopped-ahead"
[road]
length = 400.0
lanes = 2
lane_width = 3.5
[ego]
lane = 0
x = 20.0
speed = 14.0
[[mvs]]
name = "stopped"
lane = 0
x = 52.0
speed = 0.0
best_speed = 0.0
"""


def pressing_on(scenario, supervisor: dict):
    """A SafeRL learner that always proposes to keep its lane and accelerate."""
    learner = make_learner("safe-ddqn", scenario, seed=0, supervisor=supervisor)
    learner.greedy = lambda observation: action_index(KEEP, ACCELERATE)
    return learner


def test_the_max_brake_fallback_stops_the_ego_short_of_what_the_default_hits(write_scenario):
    # 14 m/s, 27 m from a stopped car: at 2 m/s^2 the ego needs 49 m, at 7 m/s^2 14 m
    env = mixed_traffic.ego_env(write_scenario(STOPPED_AHEAD))
    default = play_episode(env, pressing_on(env.scenario, {}), seed=0, explore=False)
    hard_learner = pressing_on(env.scenario, {"fallback_deceleration": 7.0})
    hard = play_episode(env, hard_learner, seed=0, explore=False)
    assert default["outcome"] == "collision"
    assert hard["outcome"] != "collision" and not hard["collision"]
    assert hard_learner.supervisor.settings()["fallback_deceleration"] == 7.0


def test_the_env_brakes_the_ego_at_the_deceleration_it_is_given(write_scenario):
    env = mixed_traffic.ego_env(write_scenario(STOPPED_AHEAD))
    speeds = {}
    for deceleration in (None, 7.0):
        env.reset(seed=0)
        env.ego_brake_deceleration = deceleration
        for _ in range(3):
            env.step(action_index(KEEP, 0))
        speeds[deceleration] = float(env.snapshot().speed[0])
    assert 14.0 - speeds[7.0] > 2.5 * (14.0 - speeds[None])
    with pytest.raises(ValueError, match="ego_brake_deceleration"):
        env.ego_brake_deceleration = -1.0


def test_the_fallback_is_projected_at_its_own_deceleration(write_scenario):
    env = mixed_traffic.ego_env(write_scenario(STOPPED_AHEAD))
    env.reset(seed=0)
    snapshot, press = env.snapshot(), action_index(KEEP, ACCELERATE)
    soft = SafetySupervisor.from_scenario(env.scenario).check(press, snapshot)
    # far enough that braking at 7 m/s^2 keeps d_s, too close for 2 m/s^2
    env.reset(seed=0)
    hard = SafetySupervisor.from_scenario(env.scenario, fallback_deceleration=7.0)
    far = dataclasses.replace(snapshot, x=snapshot.x + [0.0, 20.0])
    assert soft.still_unsafe and not soft.hard_brake
    verdict = hard.check(press, far)
    assert verdict.hard_brake and not verdict.still_unsafe
    assert SafetySupervisor.from_scenario(env.scenario).check(press, far).still_unsafe


def test_a_run_records_the_supervisors_driver_model(tmp_path):
    path = write_profile(tmp_path)
    supervisor = {"driver_model": str(path), "fallback_deceleration": 7.0}
    train(tmp_path / "run", "safe-ddqn", epochs=1, eval_every=1, eval_episodes=1, options={"supervisor": supervisor})
    recorded = json.loads((tmp_path / "run" / "run.json").read_text())["learner_settings"]["supervisor"]
    assert recorded["driver_model"] == str(path) and recorded["params"] == dataclasses.asdict(FITTED)
    assert recorded["fallback_deceleration"] == 7.0


def test_a_run_from_before_the_driver_model_resumes_with_the_scenarios_parameters(tmp_path):
    folder = tmp_path / "run"
    train(folder, "safe-ddqn", scenario="paper-two-lane-aggressive", epochs=1, eval_every=1, eval_episodes=1)
    run = json.loads((folder / "run.json").read_text())
    assert run["learner_settings"]["supervisor"]["driver_model"] == "table-i"
    del run["learner_settings"]["supervisor"]["driver_model"]  # as a run.json written before the setting
    (folder / "run.json").write_text(json.dumps(run))
    train(
        folder, "safe-ddqn", scenario="paper-two-lane-aggressive", epochs=2, eval_every=1, eval_episodes=1, resume=True
    )
    resumed = json.loads((folder / "run.json").read_text())["learner_settings"]["supervisor"]
    aggressive = mixed_traffic.load_scenario("paper-two-lane-aggressive").mvs[0].driver
    assert resumed["driver_model"] == "scenario" and resumed["params"] == dataclasses.asdict(aggressive)
