"""benchmarks/realism.py counts what it says on a start whose outcome is known."""

import pytest

import mixed_traffic
from mixed_traffic.learner import make_learner

# Green (wants 12.5 m/s) 15 m behind red (content at 5.56 m/s); the ego 10 m behind green
# in the other lane, all at 5.56 m/s: green changes lanes once, into the ego's lane.
START = """
schema = 1
name = "one-change"
[road]
length = 400.0
lanes = 2
lane_width = 3.5
[episode]
time_limit = 20.0
[ego]
lane = 1
x = 20.0
speed = 5.56
[[mvs]]
name = "green"
lane = 0
x = 34.6
speed = 5.56
best_speed = 12.5
[[mvs]]
name = "red"
lane = 0
x = 54.2
speed = 5.56
best_speed = 5.56
"""


def test_an_episode_counts_the_lane_change_and_the_gap_to_the_leader(realism, write_scenario):
    env = mixed_traffic.parallel_env(write_scenario(START), infos="full", roster="on_road")
    played = realism.play(env, make_learner("rule-based", env.template), seed=0)
    env.close()
    assert played["lane_changes"] == 1
    assert played["reversal_seconds"] == [] and played["mv_crashes"] == 0
    assert played["must_merge"] == played["merges_failed"] == 0  # no lane ends here
    assert played["time_gaps"][0] == pytest.approx(15.0 / 5.56, abs=0.01)  # green behind red at the start
    assert played["speeds"][:2] == pytest.approx([5.56, 5.56], abs=0.01)
    assert 0.0 < played["km"] <= 2 * 20.0 * 12.5 / 1000  # two MVs for at most 20 s, never above 12.5 m/s


def test_bad_arguments_exit_2_with_one_line(realism, capsys, tmp_path):
    assert realism.main(["--episodes", "0"]) == 2
    assert realism.main(["--scenario", "no-such-scenario", "--figure", str(tmp_path / "x.png")]) == 2
    assert realism.main(["--figure", str(tmp_path / "x.svg")]) == 2
    assert realism.main(["--suite", "v9", "--figure", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and "--episodes" in err[0] and "no-such-scenario" in err[1] and ".png" in err[2]
    assert "unknown suite 'v9'" in err[3]
    assert not (tmp_path / "x.png").exists()
