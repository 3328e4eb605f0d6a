import time

import numpy as np
import pytest

from mixed_traffic.regret import RegretParams
from mixed_traffic.scenarios import ScenarioError, builtin_names, load_scenario
from mixed_traffic.scenarios.distributions import Uniform
from mixed_traffic.scenarios.profile import load_profile

MINIMAL = """
schema = 1
name = "minimal"
[road]
length = 200.0
lanes = 3
lane_width = 3.0
[ego]
lane = 1
x = 10.0
speed = 8.0
[[mvs]]
lane = 2
x = 40.0
speed = 6.0
best_speed = 9.0
[mvs.driver]
tau_s = 2.0
"""

V2 = """
schema = 2
name = "v2"
[road]
length = 300.0
lanes = 2
[ego]
lane = 0
x = 10.0
speed = 8.0
[[mvs]]
name = "a"
lane = 1
x = 40.0
speed = 6.0
best_speed = 9.0
driver = "cautious"
"""


def test_paper_scenario_is_exactly_spec_section_5():
    s = load_scenario("paper-two-lane")
    assert "paper-two-lane" in builtin_names()
    assert (s.road.length, s.road.n_lanes, s.dt, s.decision_steps) == (400.0, 2, 0.1, 2)
    green, red = s.mvs
    assert (green.speed, green.best_speed, red.speed, red.best_speed) == (5.56, 12.5, 5.56, 5.56)
    assert green.lane == red.lane != s.ego.lane and green.driver == RegretParams()
    gap = green.x - s.ego.x - s.vehicle.length  # ego front bumper to green rear bumper
    assert gap == pytest.approx(10.0)
    r = s.reward
    assert (r.w_s, r.w_v, r.w_c, r.w_h, r.d_c, r.d_s, r.t_min) == (2000, 10, 3, 15, 0.5, 18, 2)
    assert (r.v_target, r.v_min, r.v_max) == (12.5, 5.56, 16.67)
    assert (s.safety.t_pred, s.lateral_speed, s.acceleration) == (0.7, 1.8, 2.0)
    assert not s.is_random and s.inflow == ()


def test_a_schema_1_file_loads_with_defaults_and_an_inline_driver(write_scenario):
    s = load_scenario(write_scenario(MINIMAL))
    assert s.road.n_lanes == 3 and s.mvs[0].name == "mv_0"
    assert s.mvs[0].driver == RegretParams(tau_s=2.0)
    assert s.time_limit == 90.0


def test_a_driver_can_be_a_profile_name_a_local_profile_or_a_profile_with_changes(write_scenario):
    text = V2 + '\n[profiles.bold]\nprofile = "aggressive"\ntau_s = 1.0\n'
    text += '[[mvs]]\nname = "b"\nlane = 1\nx = 80.0\nspeed = 6.0\nbest_speed = 9.0\ndriver = "bold"\n'
    text += '[[mvs]]\nname = "c"\nlane = 0\nx = 80.0\nspeed = 6.0\nbest_speed = 9.0\n'
    text += '[mvs.driver]\nprofile = "cautious"\nbeta1 = 1.0\n'
    a, b, c = load_scenario(write_scenario(text)).mvs
    cautious, aggressive = load_profile("cautious").params, load_profile("aggressive").params
    assert a.driver == cautious
    assert b.driver.tau_s == 1.0 and b.driver.beta1 == aggressive.beta1
    assert c.driver.beta1 == 1.0 and c.driver.tau_s == cautious.tau_s


def test_the_file_driver_is_every_mv_default_and_a_profile_path_works(write_scenario, tmp_path):
    profile = tmp_path / "mine.toml"
    profile.write_text('schema = 1\nkind = "driver-profile"\nname = "mine"\n[regret]\ntau_s = 9.0\n')
    text = V2.replace('driver = "cautious"\n', "") + '[driver]\nprofile = "mine.toml"\n'
    (mv,) = load_scenario(write_scenario(text)).mvs
    assert mv.driver == RegretParams(tau_s=9.0)


def test_distributions_are_drawn_per_episode_from_the_generator(write_scenario):
    text = V2.replace("x = 40.0", "x = { uniform = [30.0, 60.0] }").replace("lane = 1", "lane = { choice = [0, 1] }")
    text = text.replace('driver = "cautious"', 'driver = { choice = ["cautious", "aggressive"] }')
    s = load_scenario(write_scenario(text))
    assert s.is_random
    draws = [s.draw(np.random.default_rng(seed)).mvs[0] for seed in range(40)]
    assert all(30.0 <= m.x <= 60.0 for m in draws)
    assert {m.lane for m in draws} == {0, 1}
    assert len({m.driver for m in draws}) == 2
    assert s.draw(np.random.default_rng(3)) == s.draw(np.random.default_rng(3))


def test_an_integer_uniform_draws_every_integer_in_its_range(write_scenario):
    text = V2.replace("lanes = 2", "lanes = 3").replace("lane = 1", "lane = { uniform = [1, 2] }")
    s = load_scenario(write_scenario(text))
    assert {s.draw(np.random.default_rng(k)).mvs[0].lane for k in range(30)} == {1, 2}


def test_inflow_streams_and_lane_ends_are_read(write_scenario):
    text = V2.replace("lanes = 2", "lanes = 2\nlane_ends = [{ lane = 0, x = 150.0 }]")
    text += "[[inflow]]\nlane = 1\nrate = 600.0\nspeed = { uniform = [5.0, 7.0] }\nbest_speed = 8.0\nslots = 3\n"
    s = load_scenario(write_scenario(text))
    assert s.road.lane_end(0) == 150.0 and s.road.lane_end(1) == float("inf")
    (stream,) = s.inflow
    assert stream.speed == Uniform(5.0, 7.0) and stream.best_speed == 8.0
    assert s.inflow_agents == ["in0_0", "in0_1", "in0_2"]


def test_target_speed_and_speed_limit_set_the_reward(write_scenario):
    text = V2.replace("lanes = 2", "lanes = 2\nspeed_limit = 30.0")
    text = text.replace("speed = 8.0", "speed = 8.0\ntarget_speed = 20.0")
    r = load_scenario(write_scenario(text)).reward
    assert (r.v_target, r.v_max) == (20.0, 30.0)


@pytest.mark.parametrize(
    "change, path, message",
    [
        (("lanes = 3", "lanse = 3"), "road.lanse", r"unknown key \(did you mean 'lanes'\?\)"),
        (("lane = 2", "lane = 5"), "mvs[0].lane", "lane 5 does not exist"),
        (("x = 40.0", "x = 500.0"), "mvs[0].x", r"off the road \(0..200 m\)"),
        (
            ("best_speed = 9.0", "best_speed = -1.0"),
            "mvs[0].best_speed",
            r"got -1.0, expected a number >= 0 and <= 100 \(m/s\)",
        ),
        (("speed = 8.0", "speed = 'fast'"), "ego.speed", r"got \"fast\", expected a number >= 0 and <= 100 \(m/s\)"),
        (("tau_s = 2.0", "tau_s = -2.0"), "mvs[0].driver.tau_s", "got -2.0"),
        (("schema = 1", "schema = 99"), "schema", "expected one of 1, 2"),
        (("lane_width = 3.0", "lane_width = 3.0\nspeed_limit = 20.0"), "road.speed_limit", "needs schema = 2"),
        (("x = 40.0", "x = {uniform = [1.0, 2.0]}"), "mvs[0].x", "a distribution needs schema = 2"),
    ],
)
def test_a_bad_file_names_the_file_the_key_the_value_and_what_was_expected(write_scenario, change, path, message):
    file = write_scenario(MINIMAL.replace(*change, 1))
    with pytest.raises(ScenarioError, match=message) as error:
        load_scenario(file)
    lines = error.value.lines()
    assert any(line.startswith(f"{file}: {path}: ") for line in lines), lines


def test_every_problem_of_a_file_is_reported_at_once(write_scenario):
    text = (
        MINIMAL.replace("lanes = 3", "lanse = 3")
        .replace("best_speed = 9.0", "best_speed = -1.0")
        .replace("speed = 8.0", "speed = 'fast'")
        .replace("[[mvs]]", "[[mvs]]\ncolour = 'red'")
    )
    with pytest.raises(ScenarioError) as error:
        load_scenario(write_scenario(text))
    paths = [p.path for p in error.value.problems]
    assert {"road.lanse", "road.lanes", "ego.speed", "mvs[0].best_speed", "mvs[0].colour"} <= set(paths)
    assert "5 problems" in str(error.value) and "\n" not in str(error.value)


def test_physical_nonsense_is_caught_before_the_env_starts(write_scenario):
    text = V2.replace("x = 40.0", "x = 12.0").replace("lane = 1", "lane = 0")
    text += "[[mvs]]\nname = 'a'\nlane = 1\nx = 290.0\nspeed = 1.0\nbest_speed = 2.0\n"
    text = text.replace("lanes = 2", "lanes = 2\nlane_ends = [{ lane = 1, x = 200.0 }]")
    with pytest.raises(ScenarioError) as error:
        load_scenario(write_scenario(text))
    messages = {p.path: p.message for p in error.value.problems}
    assert "the ego and mv 'a' overlap at the start" in messages["mvs[0]"]
    assert "beyond the end of lane 1" in messages["mvs[1].x"]
    assert "name 'a' is taken" in messages["mvs[1].name"]


def test_a_randomised_file_must_be_valid_for_every_draw(write_scenario):
    text = V2.replace("x = 40.0", "x = { uniform = [30.0, 60.0] }").replace("lane = 1", "lane = { choice = [0, 1] }")
    text += "[[mvs]]\nlane = 1\nx = 63.0\nspeed = 6.0\nbest_speed = 9.0\n"
    with pytest.raises(ScenarioError, match=r"overlap at the start \(x = 30..60 and 63"):
        load_scenario(write_scenario(text))
    with pytest.raises(ScenarioError, match=r"low \(60\) is above its high \(30\)"):
        load_scenario(write_scenario(V2.replace("x = 40.0", "x = { uniform = [60.0, 30.0] }")))


def test_unknown_profiles_and_bad_distributions_are_explained(write_scenario):
    with pytest.raises(ScenarioError, match=r"no such driver profile \(did you mean 'cautious'\?\)"):
        load_scenario(write_scenario(V2.replace('"cautious"', '"cautios"')))
    with pytest.raises(ScenarioError, match=r"expected a number >= 0 and <= 100 \(m/s\), or a distribution"):
        load_scenario(write_scenario(V2.replace("speed = 6.0", "speed = { normal = [6.0, 1.0] }")))


def test_missing_file_and_missing_keys(write_scenario):
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario("nowhere/none.toml")
    with pytest.raises(ScenarioError, match="ego: missing; expected a table"):
        load_scenario(write_scenario('schema = 2\nname = "x"\n[road]\nlength = 100.0\nlanes = 1\n'))


def test_every_builtin_scenario_loads_and_validates_in_under_50_ms():
    for name in builtin_names():
        start = time.perf_counter()
        load_scenario(name)
        assert time.perf_counter() - start < 0.05, name


def test_road_episode_and_reward_numbers_may_be_drawn_too(write_scenario):
    text = V2.replace("length = 300.0", "length = { uniform = [250.0, 350.0] }")
    text += "[episode]\ntime_limit = { choice = [20.0, 40.0] }\n[reward]\nw_s = { uniform = [1000.0, 3000.0] }\n"
    s = load_scenario(write_scenario(text))
    draws = [s.draw(np.random.default_rng(k)) for k in range(20)]
    assert all(250.0 <= d.road.length <= 350.0 for d in draws)
    assert {d.time_limit for d in draws} == {20.0, 40.0}
    assert len({d.reward.w_s for d in draws}) == 20
    with pytest.raises(ScenarioError, match=r"mvs\[0\].x: x = 270 is off the road \(0..250 m\)"):
        load_scenario(write_scenario(text.replace("x = 40.0", "x = 270.0")))
