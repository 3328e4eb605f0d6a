"""Property-based: valid random scenarios load and run; mutated files fail with a ScenarioError only."""

import copy
import tomllib

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mixed_traffic
from mixed_traffic.scenarios import ScenarioError, builtin_folder, builtin_names
from mixed_traffic.scenarios.build import build
from mixed_traffic.scenarios.export import to_toml
from mixed_traffic.scenarios.parse import parse

LENGTH = 4.6  # [m] the default vehicle
FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def number_or_range(draw, low, high):
    """A number in [low, high], or sometimes a uniform range inside it."""
    a = draw(st.floats(low, high, allow_nan=False))
    if draw(st.booleans()):
        return round(a, 3)
    b = draw(st.floats(a, high, allow_nan=False))
    return {"uniform": [round(a, 3), round(max(a, b), 3)]}


@st.composite
def scenarios(draw):
    """A valid scenario file as a dict: vehicles placed in per-lane slots 6 m apart or more."""
    lanes = draw(st.integers(1, 4))
    length = draw(st.floats(150.0, 600.0))
    slot = 8.0  # [m] each vehicle gets a slot of this length; positions stay 1.4 m inside
    n = draw(st.integers(0, 8))
    cells = draw(st.lists(st.integers(0, lanes * 12 - 1), min_size=n + 1, max_size=n + 1, unique=True))
    vehicles = []
    for cell in cells:
        lane, k = divmod(cell, 12)
        centre = 10.0 + k * slot
        x = number_or_range(draw, centre - 0.7, centre + 0.7)
        vehicles.append({"lane": lane, "x": x, "speed": number_or_range(draw, 0.0, 20.0)})
    ego, mvs = vehicles[0], vehicles[1:]
    for mv in mvs:
        mv["best_speed"] = number_or_range(draw, 0.0, 25.0)
        mv["driver"] = draw(st.sampled_from(["pilot-subject", "cautious", "aggressive", {"tau_s": 2.0}]))
    data = {"schema": 2, "name": "random", "road": {"length": length, "lanes": lanes}, "ego": ego, "mvs": mvs}
    if draw(st.booleans()):
        data["inflow"] = [
            {
                "lane": draw(st.integers(0, lanes - 1)),
                "rate": draw(st.floats(100.0, 3000.0)),
                "speed": number_or_range(draw, 5.0, 20.0),
                "best_speed": number_or_range(draw, 5.0, 25.0),
                "slots": draw(st.integers(1, 5)),
            }
        ]
    if lanes > 1 and draw(st.booleans()):
        data["road"]["lane_ends"] = [{"lane": lanes - 1, "x": length - 1.0}]
    return data


@FAST
@given(scenarios(), st.integers(0, 2**16))
def test_valid_random_scenarios_load_and_run(tmp_path_factory, data, seed):
    path = tmp_path_factory.mktemp("s") / "random.toml"
    path.write_text(to_toml(data))
    env = mixed_traffic.parallel_env(str(path))
    rng = np.random.default_rng(seed)
    observations, _ = env.reset(seed=seed)
    for _ in range(15):
        if not env.agents:
            break
        actions = {agent: int(rng.integers(9)) for agent in env.agents}
        observations, rewards, *_ = env.step(actions)
        assert all(np.all(np.isfinite(o)) for o in observations.values())
        assert all(np.isfinite(r) for r in rewards.values())


BAD_VALUES = [
    "fast",
    True,
    -3.0,
    -1,
    0,
    10**9,
    float("inf"),
    float("nan"),
    [],
    [1, 2],
    {},
    {"uniform": [5.0, 1.0]},
    {"uniform": ["a", "b"]},
    {"choice": []},
    {"choice": [1, "x"]},
    {"normal": [0, 1]},
    {"profile": 3},
    "no-such-profile",
]


def paths(value, prefix=()):
    """Every key path of a nested dict/list."""
    if isinstance(value, dict):
        for key, child in value.items():
            yield (*prefix, key)
            yield from paths(child, (*prefix, key))
    elif isinstance(value, list):
        for i, child in enumerate(value):
            yield (*prefix, i)
            yield from paths(child, (*prefix, i))


def library_files():
    return {name: (builtin_folder() / f"{name}.toml").read_text() for name in builtin_names()}


@st.composite
def mutated_files(draw):
    name, text = draw(st.sampled_from(sorted(library_files().items())))
    kind = draw(st.sampled_from(["replace", "delete", "add", "text"]))
    if kind == "text":
        cut = draw(st.integers(0, len(text)))
        junk = draw(st.sampled_from(["", "=", "[[", "]", '"', "x = = 1", "\n[road]\n", "{", "\x00"]))
        return text[:cut] + junk + text[cut + draw(st.integers(0, 20)) :]
    data = tomllib.loads(text)
    path = draw(st.sampled_from(sorted(paths(data), key=str)))
    parent = data
    for key in path[:-1]:
        parent = parent[key]
    if kind == "replace":
        parent[path[-1]] = copy.deepcopy(draw(st.sampled_from(BAD_VALUES)))
    elif kind == "delete":
        del parent[path[-1]]
    elif isinstance(parent, dict):
        parent[draw(st.sampled_from(["colour", "lanse", "spead", "x", "profile"])) + "_"] = 1.0
    return to_toml(data)


@settings(max_examples=300, deadline=None)
@given(mutated_files())
def test_mutated_files_give_a_scenario_error_and_never_another_exception(text):
    try:
        scenario = build(parse(text, "mutated.toml"))
    except ScenarioError as error:
        assert error.problems and all(str(p) for p in error.problems)
        assert str(error).startswith("mutated.toml: ")
    else:
        assert scenario.draw(np.random.default_rng(0)).road.n_lanes >= 1
