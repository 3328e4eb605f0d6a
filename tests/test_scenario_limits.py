"""Physical ranges, reading errors, every problem at once with its line, count and the speed-limit target."""

import hashlib
import json
import random
import re

import numpy as np
import pytest

import mixed_traffic
from mixed_traffic.cli import main
from mixed_traffic.scenarios import ScenarioError, load_scenario
from mixed_traffic.scenarios.export import scenario_to_file

BASE = """schema = 2
name = "base"

[road]
length = 300.0
lanes = 2

[ego]
lane = 1
x = 20.0
speed = 8.0

[[mvs]]
lane = 0
x = 40.0
speed = 6.0
best_speed = 9.0
"""


def problems_of(text: str, write_scenario) -> dict[str, str]:
    with pytest.raises(ScenarioError) as error:
        load_scenario(write_scenario(text))
    return {p.path: p.message for p in error.value.problems}


@pytest.mark.parametrize(
    "change, path, message",
    [
        (("speed = 6.0", "speed = 1e308"), "mvs[0].speed", "<= 100"),
        (("speed = 6.0", "speed = 100.0"), "mvs[0].speed", r"above the vehicles' top speed \(40 m/s"),
        (("speed = 8.0", "speed = 45.0"), "ego.speed", "above the vehicles' top speed"),
        (("best_speed = 9.0", "best_speed = 1000.0"), "mvs[0].best_speed", "<= 100"),
        (("lanes = 2", "lanes = 2\nlane_width = 1e308"), "road.lane_width", "<= 10"),
        (("lanes = 2", "lanes = 2\nlane_width = 0.5"), "road.lane_width", "not above the vehicles' width"),
        (("[ego]", "[vehicle]\nwidth = 9.0\n[ego]"), "vehicle.width", "<= 5"),
        (("[ego]", "[vehicle]\nwidth = 3.6\n[ego]"), "road.lane_width", "not above the vehicles' width"),
        (("[ego]", "[vehicle]\nwheelbase = 6.0\n[ego]"), "vehicle.wheelbase", "longer than the vehicle"),
        (("[ego]", "[episode]\ntime_limit = 1e308\n[ego]"), "episode.time_limit", "<= 3600"),
        (("[ego]", "[episode]\ndt = 5.0\n[ego]"), "episode.dt", "<= 0.2"),
        (("[ego]", "[episode]\ndt = 1e-300\n[ego]"), "episode.dt", ">= 0.001"),
        (("[ego]", "[episode]\ndecision_steps = 1180591620717411303424\n[ego]"), "episode.decision_steps", "<= 100"),
        (("[ego]", "[episode]\ntime_limit = 0.1\n[ego]"), "episode.time_limit", "shorter than one decision period"),
        (("length = 300.0", "length = 1e308"), "road.length", "<= 100000"),
        (("[ego]", "[sensing]\nego_range = 1e308\n[ego]"), "sensing.ego_range", "<= 1000"),
        (("[ego]", "[reward]\nw_s = 1e308\n[ego]"), "reward.w_s", "<= 1e"),
        (("[ego]", "[actions]\nacceleration = 1e308\n[ego]"), "actions.acceleration", "<= 20"),
        (("[ego]", "[safety]\nt_pred = 1e308\n[ego]"), "safety.t_pred", "<= 10"),
        (("best_speed = 9.0", "best_speed = 9.0\ndriver = { tau_s = 1e308 }"), "mvs[0].driver.tau_s", "<= 60"),
    ],
)
def test_numbers_beyond_their_physical_range_are_problems(write_scenario, change, path, message):
    assert change[0] in BASE
    problems = problems_of(BASE.replace(*change, 1), write_scenario)
    assert path in problems, problems
    assert re.search(message, problems[path]), problems[path]


def test_an_inflow_rate_and_speeds_have_their_limits_too(write_scenario):
    stream = "[[inflow]]\nlane = 0\nrate = 1e308\nspeed = { uniform = [5.0, 41.0] }\nbest_speed = 12.0\n"
    problems = problems_of(BASE + stream, write_scenario)
    assert "<= 10000" in problems["inflow[0].rate"]
    assert "above the vehicles' top speed" in problems["inflow[0].speed"]


def test_overrides_are_held_to_the_same_ranges():
    with pytest.raises(ScenarioError, match=r"dt must be >= 0.001 and <= 0.2 \(s\), got 5.0"):
        mixed_traffic.parallel_env("paper-two-lane", dt=5.0)
    with pytest.raises(ScenarioError, match="decision_steps"):
        mixed_traffic.parallel_env("paper-two-lane", decision_steps=2**70)
    with pytest.raises(ScenarioError, match="vehicles' top speed"):
        mixed_traffic.parallel_env("paper-two-lane", vehicle={"max_speed": 5.0})


@pytest.mark.parametrize(
    "content, message",
    [
        (b"\x80\x81 not text \xff", r"is not UTF-8 text \(byte 0x80 at line 1\)"),
        (b"\xef\xbb\xbf" + BASE.encode(), "starts with a UTF-8 byte-order mark"),
        (None, "is a folder, not a file"),
    ],
)
def test_files_that_cannot_be_read_are_scenario_errors_with_a_plain_message(tmp_path, capsys, content, message):
    path = tmp_path / "broken.toml"
    if content is None:
        path.mkdir()
    else:
        path.write_bytes(content)
    with pytest.raises(ScenarioError, match=message):
        load_scenario(path)
    assert main(["scenarios", "validate", str(path)]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 2
    assert main(["scenarios", "show", str(path)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_a_missing_profile_file_is_reported_as_a_missing_file(write_scenario):
    text = BASE.replace("best_speed = 9.0", 'best_speed = 9.0\ndriver = "profiles/mine.toml"')
    problems = problems_of(text, write_scenario)
    assert "driver profile file" in problems["mvs[0].driver"] and "does not exist" in problems["mvs[0].driver"]
    assert "no such driver profile" not in problems["mvs[0].driver"]


def test_a_bad_length_a_wrong_lane_and_an_overlap_are_reported_in_one_run(write_scenario):
    text = BASE.replace("length = 300.0", "length = -5.0").replace("lane = 1", "lane = 7")
    text += "[[mvs]]\nlane = 0\nx = 42.0\nspeed = 6.0\nbest_speed = 9.0\n"
    problems = problems_of(text, write_scenario)
    assert "got -5.0" in problems["road.length"]
    assert "lane 7 does not exist" in problems["ego.lane"]
    assert "mv 'mv_0' and mv 'mv_1' overlap at the start" in problems["mvs[1]"]


def test_each_problem_carries_the_line_of_its_key_or_of_its_table(write_scenario):
    text = BASE.replace("speed = 6.0", "speed = -6.0").replace("best_speed = 9.0\n", "")
    with pytest.raises(ScenarioError) as error:
        load_scenario(write_scenario(text))
    lines = {p.path: p.line for p in error.value.problems}
    numbered = text.splitlines()
    assert numbered[lines["mvs[0].speed"] - 1] == "speed = -6.0"
    assert numbered[lines["mvs[0].best_speed"] - 1] == "[[mvs]]"  # missing: the line of its table
    assert all(
        line.endswith(f"(line {p.line})") for line, p in zip(error.value.lines(), error.value.problems, strict=True)
    )


def test_many_overlaps_are_cut_to_ten_and_a_count_of_the_rest(write_scenario, capsys):
    text = BASE + "".join(f"[[mvs]]\nlane = 0\nx = {40.0 + k}\nspeed = 6.0\nbest_speed = 9.0\n" for k in range(30))
    with pytest.raises(ScenarioError) as error:
        load_scenario(write_scenario(text))
    overlaps = [p for p in error.value.problems if "overlap at the start" in p.message]
    assert len(overlaps) == 10
    assert error.value.problems[-1].message == "... and 20 more overlaps"


def brute_force_overlaps(starts, length):
    pairs = set()
    for i, a in enumerate(starts):
        for j in range(i + 1, len(starts)):
            b = starts[j]
            shared = set(np.atleast_1d(a.lane)) & set(np.atleast_1d(b.lane))
            same_group = a.group >= 0 and a.group == b.group
            if shared and not same_group and max(0.0, a.low - b.high, b.low - a.high) < length:
                pairs.add((i, j))
    return pairs


@pytest.mark.parametrize("seed", range(30))
def test_the_sorted_overlap_check_finds_every_vehicle_the_pairwise_check_finds(seed):
    from mixed_traffic.scenarios.check import Start, overlap_problems

    rng = random.Random(seed)
    starts = []
    for i in range(rng.randint(2, 40)):
        low = rng.uniform(0.0, 120.0)
        high = low + (rng.uniform(0.0, 8.0) if rng.random() < 0.3 else 0.0)
        starts.append(Start(f"v{i}", f"mvs[{i}]", rng.randint(0, 2), low, high, rng.choice([-1, -1, 0, 1])))
    found = overlap_problems(starts, 3, 4.6)
    expected = brute_force_overlaps(starts, 4.6)
    labels = {s.label: i for i, s in enumerate(starts)}
    reported = set()
    for p in found:
        a, b = re.match(r"(\S+) and (\S+) overlap at the start", p.message).groups()
        pair = tuple(sorted((labels[a], labels[b])))
        assert pair in expected, p.message  # every reported overlap is one
        assert p.path == starts[pair[1]].path  # reported at the later of the two in the file
        reported |= set(pair)
    for i, j in expected:  # of every overlapping pair, one is in a reported overlap
        assert i in reported or j in reported, (starts[i], starts[j])
    assert len(found) <= len(starts)  # at most one problem per vehicle and lane: no quadratic output


COUNTED = BASE.replace(
    "[[mvs]]\nlane = 0\nx = 40.0\n",
    '[[mvs]]\nname = "car"\ncount = { uniform = [0, 4] }\nspacing = 20.0\nlane = 0\nx = 40.0\n',
)


def test_a_drawn_count_gives_every_possible_agent_and_a_number_of_mvs_per_episode(write_scenario):
    env = mixed_traffic.parallel_env(write_scenario(COUNTED), roster="on_road")  # the MVs on the road
    assert env.possible_agents == ["ego", "car_0", "car_1", "car_2", "car_3"]
    seen = set()
    for seed in range(30):
        env.reset(seed=seed)
        seen.add(len(env.agents) - 1)
        assert [mv.x for mv in env.scenario.mvs] == [40.0 + 20.0 * k for k in range(len(env.agents) - 1)]
        assert env.agents == ["ego"] + [f"car_{k}" for k in range(len(env.agents) - 1)]
    assert seen == {0, 1, 2, 3, 4}


def test_a_count_is_checked_at_its_largest_and_needs_a_spacing(write_scenario):
    problems = problems_of(COUNTED.replace("[0, 4]", "[0, 20]"), write_scenario)
    assert "off the road (0..300 m)" in problems["mvs[0].x"]
    assert (
        "spacing = 3 m is below"
        in problems_of(COUNTED.replace("spacing = 20.0", "spacing = 3.0"), write_scenario)["mvs[0].spacing"]
    )
    assert "missing" in problems_of(COUNTED.replace("spacing = 20.0\n", ""), write_scenario)["mvs[0].spacing"]
    clash = COUNTED + "[[mvs]]\nlane = 0\nx = 101.0\nspeed = 6.0\nbest_speed = 9.0\n"
    assert "mv 'car_3' and mv 'mv_1' overlap" in problems_of(clash, write_scenario)["mvs[1]"]


def test_the_reward_target_can_follow_a_drawn_speed_limit(write_scenario):
    text = BASE.replace("lanes = 2", "lanes = 2\nspeed_limit = { uniform = [20.0, 30.0] }")
    text += "[reward]\nv_target_of_limit = 0.8\n"
    env = mixed_traffic.parallel_env(write_scenario(text))
    for seed in range(5):
        env.reset(seed=seed)
        s = env.scenario
        assert s.reward.v_target == 0.8 * s.speed_limit and s.reward.v_max == s.speed_limit
    both = text.replace("speed = 8.0", "speed = 8.0\ntarget_speed = 15.0")
    assert "also given as ego.target_speed" in problems_of(both, write_scenario)["reward.v_target_of_limit"]


# sha256 (first 16 hex digits) of the draws with seeds 0, 1, 2 and the possible agents of each
# suite v1 scenario, as the loader gave them before the ranges, count and v_target_of_limit
# existed: stored v1 results depend on these episodes staying the same. Suite v1 plays its
# own copies (scenarios/v1/); the keys added since (the drivers' guard, their decision rule,
# the supervisor's prediction) are left out at the values the v1 files give them.
V1_DRAWS = {
    "dense-highway": "7e1cbdbc7a48822a",
    "heterogeneous-drivers": "6e265e5ba484db7d",
    "lane-drop": "b10385ae55ef5c27",
    "paper-random": "9ab9c3cd93938e37",
    "paper-two-lane": "ca00e57a6553a636",
    "paper-two-lane-mirrored": "387f47751e33f312",
    "stop-and-go": "fea022b82b8d88d2",
}
ADDED_SINCE = {"decisions": "deterministic", "k": 1.0, "prediction": "regret", "driver_model": "table-i"}


def _without_added_keys(value):
    if isinstance(value, dict):
        kept = {k: _without_added_keys(v) for k, v in value.items() if ADDED_SINCE.get(k, object()) != v}
        return {k: v for k, v in kept.items() if not (k == "driver" and v == {"guard": False})}
    if isinstance(value, list):
        return [_without_added_keys(v) for v in value]
    return value


@pytest.mark.parametrize("name", sorted(V1_DRAWS))
def test_suite_v1s_scenarios_draw_exactly_the_episodes_they_drew_before(name):
    from mixed_traffic.benchmark.suite import get_suite

    source = get_suite("v1").scenario(name).source
    s = load_scenario(source)
    draws = [_without_added_keys(scenario_to_file(s.draw(np.random.default_rng(seed)))) for seed in (0, 1, 2)]
    text = json.dumps(draws + [mixed_traffic.parallel_env(source).possible_agents], sort_keys=True)
    assert hashlib.sha256(text.encode()).hexdigest()[:16] == V1_DRAWS[name]


def test_the_render_legend_is_drawn_at_the_top_right_only_when_asked():
    from mixed_traffic.env.render import Renderer

    env = mixed_traffic.parallel_env("paper-two-lane", render_mode="rgb_array")
    _, infos = env.reset(seed=0)
    renderer = Renderer(env.scenario, "rgb_array", 5)
    with_legend = renderer.draw(env.world, infos, legend=True)
    without = renderer.draw(env.world, infos, legend=False)
    changed = np.argwhere(np.any(with_legend != without, axis=2))
    assert len(changed) > 100
    assert changed[:, 0].max() < 20 and changed[:, 1].min() > with_legend.shape[1] // 3
    orange = np.all(with_legend[:20] == (255, 160, 0), axis=2)
    assert orange.sum() >= 81  # the swatch of a blocked MV's decision
    env.close()


def test_a_file_may_stand_for_at_most_20000_vehicles(write_scenario):
    tables = "".join(
        f"[[mvs]]\nlane = {k % 2}\nx = {10.0 + (k // 2) * 5000.0}\ncount = 1000\nspacing = 5.0\n"
        "speed = 1.0\nbest_speed = 1.0\n"
        for k in range(21)
    )
    text = BASE.replace("length = 300.0", "length = 60000.0").replace("lane = 1", "lane = 1\nx = 59000.0", 1)
    text = text.replace("x = 20.0\n", "", 1).split("[[mvs]]")[0] + tables
    problems = problems_of(text, write_scenario)
    assert problems == {
        "mvs": "the file has up to 21,000 MVs and inflow vehicles (counts and slots at their largest); at most 20,000"
    }
