import math

import numpy as np
import pytest

import mixed_traffic
from mixed_traffic.drivers.regret_driver import is_blocked, side_advantages
from mixed_traffic.regret import RegretParams, net_advantage
from mixed_traffic.scenarios.profile import load_profile
from mixed_traffic.tools.decisions import (
    first_blocked_mv,
    sample_decisions,
    simulate_decisions,
    situations_of,
    varied_start,
)

CAUTIOUS = load_profile("cautious").params


def test_situations_are_what_the_driver_weighs():
    env = mixed_traffic.parallel_env("paper-two-lane", ego={"lane": 1, "x": 0.0, "speed": 12.0})
    observations, _ = env.reset(seed=0)
    seen = 0
    while env.agents:
        for name in env.agents[1:]:
            obs = observations[name]
            situations = situations_of(obs, env.scenario.mv_sensing_range)
            assert bool(situations) <= is_blocked(obs, env.scenario.mv_sensing_range)
            expected = side_advantages(obs, RegretParams(), env.scenario.mv_sensing_range)
            for s in situations:
                assert net_advantage(s.v_s, s.v_c, s.v_f, s.v_b, s.d) == expected[s.side]
                seen += 1
        observations, *_ = env.step(env.with_mv_actions(observations, ego=4))
    assert seen > 0


def test_noise_free_simulated_decisions_follow_the_model():
    log = simulate_decisions(CAUTIOUS, "paper-two-lane", episodes=30, seed=0, time_limit=20.0)
    data = log.data()
    e = np.asarray(net_advantage(*data.situations, CAUTIOUS))
    assert len(data) >= 30
    assert np.array_equal(e > 0, data.changed)
    assert 0 < data.changed.sum() < len(data)  # both decisions occur
    assert np.isfinite(data.d).any() and (data.v_f > data.v_c + 1).any()  # somebody approaches
    extra = log.extra_columns()
    assert set(extra) == {"episode", "mv", "time", "side"} and len(extra["side"]) == len(data)
    assert len(set(extra["episode"])) > 10


def test_noisy_decisions_change_as_often_as_sigmoid_says():
    k = 1.0
    data = simulate_decisions(RegretParams(), episodes=60, noise=k, seed=1, time_limit=20.0).data()
    p = 1 / (1 + np.exp(-k * np.asarray(net_advantage(*data.situations))))
    assert abs(data.changed.sum() - p.sum()) < 4 * math.sqrt(np.sum(p * (1 - p)))
    assert (data.changed != (p > 0.5)).any()  # some decisions go against the sign


def test_varied_start_draws_the_ego_speed_and_gap():
    base = mixed_traffic.load_scenario("paper-two-lane")
    assert first_blocked_mv(base) == "green"
    starts = set()
    for seed in range(20):
        scenario = varied_start(base, "green", np.random.default_rng(seed))
        green = next(mv for mv in scenario.mvs if mv.name == "green")
        gap = green.x - scenario.ego.x - scenario.vehicle.length
        assert 0.0 <= gap <= scenario.mv_sensing_range + 1e-9
        assert 5.56 <= scenario.ego.speed <= scenario.reward.v_max
        assert scenario.ego.x >= base.ego.x and scenario.ego.lane == base.ego.lane
        starts.add((round(gap, 3), round(scenario.ego.speed, 3)))
    assert len(starts) == 20


def test_sampled_decisions_cover_the_scenario_ranges():
    data = sample_decisions(RegretParams(), n=1000, seed=0)
    finite = np.isfinite(data.d)
    assert 0.05 < 1 - finite.mean() < 0.15
    assert data.d[finite].max() <= 60.0 and data.v_f.max() <= 16.67
    assert np.array_equal(np.asarray(net_advantage(*data.situations)) > 0, data.changed)


def test_a_scenario_without_a_blocked_mv_cannot_be_sampled(write_scenario):
    path = write_scenario(
        'schema = 1\nname = "free"\n[road]\nlength = 200.0\nlanes = 2\n[ego]\nlane = 0\nx = 10.0\nspeed = 5.0\n'
        '[[mvs]]\nname = "a"\nlane = 1\nx = 40.0\nspeed = 8.0\nbest_speed = 8.0\n'
    )
    with pytest.raises(ValueError, match="no MV is blocked"):
        sample_decisions(RegretParams(), path, n=10)


def test_a_varied_start_never_puts_the_ego_on_another_vehicle(write_scenario):
    # A third MV in the ego's lane, 30 m behind green: some drawn gaps would land the ego on it.
    path = write_scenario(
        'schema = 1\nname = "crowded"\n[road]\nlength = 400.0\nlanes = 2\n[ego]\nlane = 1\nx = 20.0\nspeed = 5.56\n'
        '[[mvs]]\nname = "green"\nlane = 0\nx = 80.0\nspeed = 5.56\nbest_speed = 12.5\n'
        '[[mvs]]\nname = "red"\nlane = 0\nx = 100.0\nspeed = 5.56\nbest_speed = 5.56\n'
        '[[mvs]]\nname = "blue"\nlane = 1\nx = 50.0\nspeed = 5.56\nbest_speed = 5.56\n'
    )
    base = mixed_traffic.load_scenario(path)
    for seed in range(30):
        scenario = varied_start(base, "green", np.random.default_rng(seed))
        blue = next(mv for mv in scenario.mvs if mv.name == "blue")
        assert abs(scenario.ego.x - blue.x) >= scenario.vehicle.length
