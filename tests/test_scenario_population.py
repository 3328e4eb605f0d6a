"""Driver populations, spreads and decision noise in scenario files: drawn per episode from the seed."""

import collections
import math

import numpy as np
import pytest

import mixed_traffic
from mixed_traffic.cli import main
from mixed_traffic.drivers.decision import DecisionRule
from mixed_traffic.scenarios import ScenarioError, builtin_folder, load_scenario
from mixed_traffic.scenarios.profile import load_profile

BASE = """schema = 2
name = "crowd"

[road]
length = 2000.0
lanes = 2

[ego]
lane = 1
x = 20.0
speed = 8.0

[[mvs]]
name = "car"
lane = 0
x = {{ uniform = [40.0, 60.0] }}
speed = {{ uniform = [5.0, 7.0] }}
best_speed = 9.0
count = 50
spacing = 30.0
{mv_driver}
{driver}
"""
WEIGHTS = {"cautious": 0.3, "average": 0.5, "aggressive": 0.2}
POPULATION = "[driver]\npopulation = { cautious = 0.3, average = 0.5, aggressive = 0.2 }"

# The paper's start (the ego 23 m behind the blocked green MV), the green driver noisy and
# hesitant (k = 0.3: its wish to change is about 50-60% where the deterministic rule changes
# at once), so that seeds give different decisions.
PAPER = """schema = 2
name = "noisy-green"

[road]
length = 400.0
lanes = 2

[ego]
lane = 1
x = 20.0
speed = 12.5

[[mvs]]
name = "green"
lane = 0
x = 48.0
speed = 5.56
best_speed = 12.5

[[mvs]]
name = "red"
lane = 0
x = 70.0
speed = 5.56
best_speed = 5.56

[driver]
decisions = "logit"
k = 0.3
"""


def test_a_population_draws_each_profile_about_as_often_as_its_weight(write_scenario):
    scenario = load_scenario(write_scenario(BASE.format(mv_driver="", driver=POPULATION)))
    counts = collections.Counter()
    for seed in range(100):  # 100 episodes x 50 MVs: 5,000 draws of fixed seeds
        counts.update(mv.profile for mv in scenario.draw(np.random.default_rng(seed)).mvs)
    n = sum(counts.values())
    assert set(counts) == set(WEIGHTS)
    for name, weight in WEIGHTS.items():
        assert abs(counts[name] / n - weight) < 5 * math.sqrt(weight * (1 - weight) / n), (name, counts)
        assert all(
            mv.driver == load_profile(name).params
            for mv in scenario.draw(np.random.default_rng(0)).mvs
            if mv.profile == name
        )


def test_a_population_leaves_the_start_state_of_a_seed_as_it_was(write_scenario):
    plain = mixed_traffic.parallel_env(write_scenario(BASE.format(mv_driver="", driver=""), "plain.toml"))
    crowd = mixed_traffic.parallel_env(write_scenario(BASE.format(mv_driver="", driver=POPULATION), "crowd.toml"))
    for seed in range(3):
        a, _ = plain.reset(seed=seed)
        b, _ = crowd.reset(seed=seed)
        assert [(m.lane, m.x, m.speed) for m in plain.scenario.mvs] == [
            (m.lane, m.x, m.speed) for m in crowd.scenario.mvs
        ]
        assert all(np.array_equal(a[name], b[name]) for name in a)
        assert len({d.name for d in crowd.drivers.values()}) > 1 and {d.name for d in plain.drivers.values()} == {
            "pilot-subject"
        }


def test_each_episode_draws_its_population_again_and_a_seed_replays_it(write_scenario):
    env = mixed_traffic.parallel_env(write_scenario(BASE.format(mv_driver="", driver=POPULATION)))

    def drawn(seed):
        env.reset(seed=seed)
        return [env.drivers[f"car_{k}"].name for k in range(50)]

    assert drawn(4) == drawn(4)
    assert drawn(4) != drawn(5)
    env.reset(seed=4)
    env.reset()  # no seed: the next episode of the same sequence
    assert [env.drivers[f"car_{k}"].name for k in range(50)] != drawn(4)


def test_which_driver_each_mv_got_is_in_the_full_infos_and_the_env(write_scenario):
    env = mixed_traffic.parallel_env(write_scenario(BASE.format(mv_driver="", driver=POPULATION)), infos="full")
    observations, infos = env.reset(seed=0)
    for name, driver in env.drivers.items():
        assert infos[name]["driver"] == driver.name == env.scenario.mvs[int(name.split("_")[1])].profile
        assert driver.params == load_profile(driver.name).params
    _, _, _, _, infos = env.step(env.with_mv_actions(observations, ego=4))
    assert infos["ego"]["mvs"]["car_0"]["driver"] == env.drivers["car_0"].name


def test_a_spread_draws_each_parameter_lognormally_around_the_profile(write_scenario):
    driver = '[profiles.wide]\nprofile = "average"\nspread = { tau_s = 0.3, beta1 = 0.1 }\n[driver]\nprofile = "wide"'
    scenario = load_scenario(write_scenario(BASE.format(mv_driver="", driver=driver)))
    mvs = [mv for seed in range(40) for mv in scenario.draw(np.random.default_rng(seed)).mvs]  # 2,000 vehicles
    average = load_profile("average").params
    for key, sd in (("tau_s", 0.3), ("beta1", 0.1)):
        logs = np.log([getattr(mv.driver, key) / getattr(average, key) for mv in mvs])
        assert abs(np.median(logs)) < 0.03 and abs(np.std(logs) - sd) < 0.1 * sd
    assert {mv.driver.eta1 for mv in mvs} == {average.eta1}  # a parameter without a spread stays
    assert {mv.profile for mv in mvs} == {"wide"}


def test_a_noisy_mv_s_decisions_replay_from_a_seed_and_differ_between_seeds(write_scenario):
    env = mixed_traffic.parallel_env(write_scenario(PAPER), infos="full")

    def changes(seed):
        observations, _ = env.reset(seed=seed)
        first = None
        for step in range(60):
            observations, _, _, _, infos = env.step(env.with_mv_actions(observations, ego=4))
            if first is None and infos["green"]["changing_to"] is not None:
                first = step
            if not env.agents:
                break
        return first

    played = [changes(seed) for seed in range(12)]
    assert played == [changes(seed) for seed in range(12)]
    assert len(set(played)) > 1  # some seeds change at once, some later or never
    assert env.mv_policies["green"].decider.rule == DecisionRule("logit", 0.3)


def test_deterministic_decisions_are_the_same_for_every_seed(write_scenario):
    env = mixed_traffic.parallel_env(
        write_scenario(PAPER.replace('decisions = "logit"', 'decisions = "deterministic"'))
    )
    targets = set()
    for seed in range(5):
        observations, _ = env.reset(seed=seed)
        env.step(env.with_mv_actions(observations, ego=4))
        targets.add(env.mv_policies["green"].target_lane)
    assert targets == {1}  # the Table I driver changes at once at 23 m, whatever the seed


def test_driver_decisions_hold_for_every_vehicle_of_the_file(write_scenario):
    text = BASE.format(mv_driver='driver = { profile = "cautious", decisions = "logit", k = 3.0 }', driver="")
    assert {mv.decision for mv in load_scenario(write_scenario(text, "own.toml")).mvs} == {DecisionRule("logit", 3.0)}
    text += '[driver]\ndecisions = "deterministic"\n'
    mvs = load_scenario(write_scenario(text, "all.toml")).mvs
    assert {mv.decision for mv in mvs} == {DecisionRule("deterministic", 3.0)} and {mv.profile for mv in mvs} == {
        "cautious"
    }


def test_an_inflow_stream_draws_its_drivers_from_a_population(write_scenario):
    text = BASE.format(mv_driver="", driver="") + (
        "[[inflow]]\nlane = 1\nrate = 3600.0\nspeed = 8.0\nbest_speed = 9.0\nslots = 30\n"
        'driver = { population = { cautious = 0.5, aggressive = 0.5 }, decisions = "logit" }\n'
    )
    env = mixed_traffic.parallel_env(write_scenario(text))
    env.reset(seed=0)
    entrants = {name: d for name, d in env.drivers.items() if name.startswith("in0_")}
    assert len(entrants) > 10
    assert {d.name for d in entrants.values()} == {"cautious", "aggressive"}
    assert {d.decision.rule for d in entrants.values()} == {"logit"}


@pytest.mark.parametrize(
    "driver, path, message",
    [
        (
            "[driver]\npopulation = { cautious = 0.3, average = 0.5, aggressive = 0.3 }",
            "driver.population",
            "the weights sum to 1.1; they must sum to 1",
        ),
        ("[driver]\npopulation = { cautious = 0.0, average = 1.0 }", "driver.population.cautious", "a weight > 0"),
        ("[driver]\npopulation = { cautios = 0.5, average = 0.5 }", "driver.population.cautios", "did you mean"),
        ('[driver]\npopulation = { average = "1" }', "driver.population.average", "a weight > 0 and <= 1"),
        ("[driver]\npopulation = {}", "driver.population", "expected a table of weights by profile"),
        ("[driver]\npopulation = { average = 1.0 }\ntau_s = 2.0", "driver.tau_s", "a population draws whole profiles"),
        ('[driver]\nprofile = "average"\nspread = 3.0', "driver.spread", "<= 2"),
        ('[driver]\nprofile = "average"\nspread = { tau = 0.2 }', "driver.spread.tau", "did you mean 'tau_s'"),
        ('[driver]\ndecisions = "random"', "driver.decisions", "expected one of logit, deterministic"),
        ("[driver]\nk = 0.0", "driver.k", "expected a number > 0 and <= 1000"),
        (
            '[profiles.mix]\npopulation = { average = 1.0 }\n[driver]\nprofile = "mix"\ntau_s = 2.0',
            "driver",
            "refines a population of drivers",
        ),
    ],
)
def test_a_bad_population_or_decision_spec_is_a_one_line_error(write_scenario, driver, path, message):
    with pytest.raises(ScenarioError) as error:
        load_scenario(write_scenario(BASE.format(mv_driver="", driver=driver)))
    problems = {p.path: p.message for p in error.value.problems}
    assert message in problems[path], problems
    assert "\n" not in str(error.value)


def test_scenarios_validate_names_a_bad_population(write_scenario, capsys):
    path = write_scenario(BASE.format(mv_driver="", driver="[driver]\npopulation = { average = 0.5 }"))
    assert main(["scenarios", "validate", path]) == 1  # as for any file with problems
    out = capsys.readouterr()
    assert "driver.population: the weights sum to 0.5; they must sum to 1" in out.out + out.err
    assert "Traceback" not in out.out + out.err


def test_a_population_needs_schema_2(write_scenario):
    text = BASE.format(mv_driver="", driver=POPULATION).replace("schema = 2", "schema = 1")
    with pytest.raises(ScenarioError, match="needs schema = 2"):
        load_scenario(write_scenario(text))


def test_by_default_a_blocked_mv_changes_at_its_first_decision_with_probability_sigmoid_e_ck():
    env = mixed_traffic.parallel_env("heterogeneous-drivers", infos="full")
    env.reset(seed=0)
    assert {d.decision for d in env.drivers.values()} == {DecisionRule("logit", 1.0)}
    changes, chance = collections.Counter(), {}
    episodes = 300
    for seed in range(episodes):
        observations, infos = env.reset(seed=seed)
        chance = {
            name: 1.0 / (1.0 + math.exp(-info["e_ck"]["left"])) for name, info in infos.items() if info.get("blocked")
        }
        _, _, _, _, infos = env.step(env.with_mv_actions(observations, ego=4))
        changes.update(name for name in chance if infos[name]["decision"] != "keep")
    assert len(chance) == 6  # the six blocked MVs of the file, the same situation every episode
    for name, p in chance.items():
        assert abs(changes[name] / episodes - p) < 5 * math.sqrt(p * (1 - p) / episodes), (name, changes[name], p)


def test_the_env_can_make_every_driver_deterministic_or_noisy():
    env = mixed_traffic.parallel_env("heterogeneous-drivers", decisions="deterministic")
    env.reset(seed=0)
    assert {d.decision.rule for d in env.drivers.values()} == {"deterministic"}
    assert {env.mv_policies[name].decider.rule.rule for name in env.drivers} == {"deterministic"}
    clockwork = mixed_traffic.parallel_env(
        str(builtin_folder() / "v1" / "heterogeneous-drivers.toml"), decisions="logit"
    )
    clockwork.reset(seed=0)
    assert {d.decision.rule for d in clockwork.drivers.values()} == {"logit"}
    with pytest.raises(
        ScenarioError, match="override 'decisions': decision rule must be one of 'logit', 'deterministic'"
    ):
        mixed_traffic.parallel_env("heterogeneous-drivers", decisions="random")
