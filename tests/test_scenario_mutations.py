"""Mutated built-in files either fail with a ScenarioError or load and run with finite observations.

Each example takes a built-in scenario file and changes it: a key dropped, a value
swapped for another key's, a type changed, or an extreme (1e308, 2**70, 1e-300, ...).
What ``validate`` accepts must then run 20 steps with every observation finite and in
its space, within a time limit per file. The suite runs a small number of examples;
``MIXED_TRAFFIC_MUTATIONS=10000 pytest tests/test_scenario_mutations.py
--hypothesis-show-statistics`` runs the big one and says how many files were rejected
and how many ran.
"""

import copy
import math
import os
import signal
import tomllib

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import mixed_traffic
from mixed_traffic.scenarios import ScenarioError, builtin_folder, builtin_names
from mixed_traffic.scenarios.build import build
from mixed_traffic.scenarios.export import scenario_to_file, to_toml
from mixed_traffic.scenarios.keys import FORMAT
from mixed_traffic.scenarios.parse import parse

EXAMPLES = int(os.environ.get("MIXED_TRAFFIC_MUTATIONS", "500"))
STEPS = 20
TIME_LIMIT = 20  # [s] a file that takes longer to load and run its steps counts as a hang
EXTREMES = [1e308, -1e308, 2**70, -(2**70), 1e-300, -1e-300, 0, 0.0, -0.0, 1, -1, 0.5, 5.0, 9.0, 50.0, 1e6, 2**31]
OTHER_TYPES = ["fast", True, [], [1.0, 2.0], {}, {"uniform": [0.0, 1e308]}, {"choice": [0, 2**70]}]


def library() -> dict[str, dict]:
    """Each built-in file as written, and as ``show`` writes it (every key spelled out)."""
    files = {name: tomllib.loads((builtin_folder() / f"{name}.toml").read_text()) for name in builtin_names()}
    shown = {f"{name} (shown)": scenario_to_file(mixed_traffic.load_scenario(name)) for name in builtin_names()}
    return files | shown


def key_of(path):
    """The format's Key of a path of the file's data, or None (a driver's, a distribution's, a list item's)."""
    key = FORMAT
    for part in path:
        if isinstance(part, int):
            continue
        if not key.keys or part not in {k.name for k in key.keys}:
            return None
        key = key.child(part)
    return key


FILES = library()


def leaves(value, prefix=()):
    """The key path of every value of a nested dict/list, tables included."""
    if isinstance(value, dict):
        for key, child in value.items():
            yield (*prefix, key)
            yield from leaves(child, (*prefix, key))
    elif isinstance(value, list):
        for i, child in enumerate(value):
            yield (*prefix, i)
            yield from leaves(child, (*prefix, i))


def at(data, path):
    for key in path:
        data = data[key]
    return data


@st.composite
def mutated(draw):
    """A built-in file's data with one to three mutations."""
    data = copy.deepcopy(FILES[draw(st.sampled_from(sorted(FILES)))])
    for _ in range(draw(st.integers(1, 3))):
        paths = sorted(leaves(data), key=str)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent, key = at(data, path[:-1]), path[-1]
        kind = draw(st.sampled_from(["drop", "swap", "type", "extreme", "scale", "bound", "bound"]))
        if kind == "drop":
            del parent[key]
        elif kind == "swap":
            parent[key] = copy.deepcopy(at(data, draw(st.sampled_from(paths))))
        elif kind == "type":
            parent[key] = copy.deepcopy(draw(st.sampled_from(OTHER_TYPES)))
        elif kind == "extreme":
            parent[key] = draw(st.sampled_from(EXTREMES))
        elif kind == "bound":  # the smallest or largest value the key allows, or just beyond
            spec = key_of(path)
            if spec is not None and spec.kind in ("number", "integer"):
                limits = [b for b in (spec.minimum, spec.maximum) if b is not None]
                bound = draw(st.sampled_from(limits)) if limits else 0.0
                if spec.kind == "integer":
                    parent[key] = int(bound) + draw(st.sampled_from([-1, 0, 0, 1]))
                else:
                    nudge = draw(st.sampled_from([0.0, 0.0, 1e-9, -1e-9]))
                    parent[key] = float(bound) * (1.0 + nudge) + (1e-6 if bound == 0 and nudge > 0 else 0.0)
        else:
            value = parent[key]
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                factor = draw(st.sampled_from([0.01, 0.5, 1.5, 3.0, 10.0, 1000.0, -1.0]))
                parent[key] = type(value)(value * factor)
    return data


class Hang(Exception):
    pass


def _alarm(signum, frame):
    raise Hang(f"no result in {TIME_LIMIT} s")


def run(text: str, seed: int) -> bool:
    """False if the file is rejected; True after 20 finite steps; raises on anything else."""
    try:
        template = parse(text, "mutated.toml")
    except ScenarioError as error:
        assert error.problems and all(str(p) for p in error.problems)
        return False
    build(template)
    env = mixed_traffic.parallel_env(build(template))
    rng = np.random.default_rng(seed)
    observations, _ = env.reset(seed=seed)
    for _ in range(STEPS):
        for agent, observation in observations.items():
            assert np.all(np.isfinite(observation)), agent
            assert env.observation_space(agent).contains(observation), (agent, observation)
        if not env.agents:
            break
        observations, rewards, *_ = env.step({agent: int(rng.integers(9)) for agent in env.agents})
        assert all(math.isfinite(r) for r in rewards.values())
    env.close()
    return True


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck), derandomize=EXAMPLES < 1000)
@given(mutated(), st.integers(0, 2**16))
def test_a_mutated_file_is_rejected_or_loads_and_runs_with_finite_observations(data, seed):
    text = to_toml(data)
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(TIME_LIMIT)
    try:
        event("loaded and ran" if run(text, seed) else "rejected")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
