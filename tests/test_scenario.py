import pytest

from mixed_traffic.regret import RegretParams
from mixed_traffic.scenario import ScenarioError, builtin_names, load_scenario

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


def test_a_file_loads_with_defaults_and_an_inline_driver(write_scenario):
    s = load_scenario(write_scenario(MINIMAL))
    assert s.road.n_lanes == 3 and s.mvs[0].name == "mv_0"
    assert s.mvs[0].driver == RegretParams(tau_s=2.0)
    assert s.time_limit == 90.0


@pytest.mark.parametrize(
    "change, message",
    [
        (("lanes = 3", "lanse = 3"), "unknown key 'lanse'.*did you mean 'lanes'"),
        (("lane = 2", "lane = 5"), "lane 5 does not exist"),
        (("x = 40.0", "x = 500.0"), "off the road"),
        (("x = 40.0", "x = 12.0\nlane = 1"), None),  # duplicate key: invalid TOML
        (("best_speed = 9.0", "best_speed = -1.0"), "best_speed must be >= 0"),
        (("speed = 8.0", "speed = 'fast'"), "ego.speed must be a number"),
        (("tau_s = 2.0", "tau_s = -2.0"), "tau_s"),
        (("schema = 1", "schema = 99"), "schema must be 1"),
    ],
)
def test_bad_files_give_a_scenario_error_that_names_the_problem(write_scenario, change, message):
    path = write_scenario(MINIMAL.replace(*change, 1))
    with pytest.raises(ScenarioError, match=message or "not valid TOML") as error:
        load_scenario(path)
    assert path in str(error.value)


def test_overlapping_vehicles_are_rejected(write_scenario):
    text = MINIMAL.replace("lane = 2", "lane = 1").replace("x = 40.0", "x = 12.0")
    with pytest.raises(ScenarioError, match="ego and mv_0 overlap"):
        load_scenario(write_scenario(text))


def test_missing_file_and_missing_keys(write_scenario):
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario("nowhere/none.toml")
    with pytest.raises(ScenarioError, match="missing required key 'ego'"):
        load_scenario(write_scenario('schema = 1\nname = "x"\n[road]\nlength = 100.0\n'))
