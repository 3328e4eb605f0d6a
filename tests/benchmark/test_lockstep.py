"""Lockstep evaluation: a worker's tasks side by side give the very bytes of one task at a time."""

import dataclasses
import textwrap
import time

import numpy as np
import pytest

import mixed_traffic
from mixed_traffic.benchmark import Limits, SubmissionError, evaluate, load_submission, protocol
from mixed_traffic.benchmark.results import dumps
from mixed_traffic.env.observe import EGO_OBS_SIZE, MV_OBS_SIZE

SCENARIOS = ["paper-random", "dense-highway"]

AGENTS = """
import time

from mixed_traffic.common.actions import BRAKE, KEEP, action_index
from mixed_traffic.learner import Learner


class FailsOnDense(Learner):
    def act(self, observation, snapshot=None, explore=False):
        if self.scenario.name == "dense-highway" and snapshot.time > 1.0:
            raise RuntimeError("broke on the dense highway")
        return 4


class HangsOnDense(Learner):
    def act(self, observation, snapshot=None, explore=False):
        if self.scenario.name == "dense-highway" and snapshot.time > 1.0:
            time.sleep(600)
        return 4


CALLS = [0]  # a module's global: every slot's learner counts on it


class Counts(Learner):
    def act(self, observation, snapshot=None, explore=False):
        CALLS[0] += 1
        return 4 if CALLS[0] % 7 else 1


class Batched(Learner):
    # act keeps the lane and the speed (as Steady does); act_batch brakes: the records tell which ran

    def act(self, observation, snapshot=None, explore=False):
        return 4

    @classmethod
    def act_batch(cls, learners, observations, snapshots, explore=False):
        return [action_index(KEEP, BRAKE) for _ in learners]
"""


@pytest.fixture
def suite(tiny_suite):
    """Rounds of several tasks per scenario, so that a worker has several to play side by side."""
    return dataclasses.replace(tiny_suite, min_episodes=7)


@pytest.fixture
def batched(tmp_path):
    root = tmp_path / "lockstep"
    for name, cls, more in (
        ("fails-on-dense", "FailsOnDense", ""),
        ("hangs-on-dense", "HangsOnDense", ""),
        ("batched", "Batched", ""),
        ("counts", "Counts", ""),
        ("counts-alone", "Counts", "lockstep = false\n"),
    ):
        folder = root / name
        folder.mkdir(parents=True)
        agent = f'entry_point = "agents_here:{cls}"\n{more}'
        (folder / "submission.toml").write_text(f'name = "{name}"\n[agent]\n{agent}')
        (folder / "agents_here.py").write_text(textwrap.dedent(AGENTS))
    return root


def run(folder, suite, **kwargs):
    kwargs.setdefault("scenarios", SCENARIOS)
    return evaluate(load_submission(folder), suite, **kwargs)[0]


@pytest.mark.parametrize(
    "name", ["random", "rule-based"]
)  # a learner with state across episodes; one reading the snapshot
@pytest.mark.parametrize("format", [1, 2])
def test_lockstep_results_are_the_bytes_of_one_task_at_a_time(submissions, suite, name, format):
    alone = run(submissions / name, suite, workers=1, episodes=9, lockstep=1, format=format)
    side_by_side = run(submissions / name, suite, workers=1, episodes=9, lockstep=5, format=format)
    assert dumps(side_by_side) == dumps(alone)
    assert dumps(run(submissions / name, suite, workers=2, episodes=9, lockstep=3, format=format)) == dumps(alone)


def test_the_training_track_in_lockstep_gives_the_same_bytes(submissions, suite):
    alone = run(submissions / "random", suite, track="training", episodes=2, lockstep=1, scenarios=None)
    assert dumps(run(submissions / "random", suite, track="training", episodes=2, lockstep=3, scenarios=None)) == dumps(
        alone
    )


def test_a_failure_in_one_slot_names_the_task_of_that_slot(batched, suite):
    with pytest.raises(SubmissionError, match="on dense-highway .*broke on the dense highway"):
        run(batched / "fails-on-dense", suite, workers=1, episodes=9, lockstep=4)


def test_a_policy_that_hangs_in_one_slot_is_stopped_at_the_episode_limit(batched, suite):
    started = time.monotonic()
    with pytest.raises(SubmissionError, match="stopped responding"):
        run(batched / "hangs-on-dense", suite, workers=1, episodes=9, lockstep=4, limits=Limits(episode_seconds=3))
    assert time.monotonic() - started < 60  # one wait of at most the 3 s limit, not the 600 s sleep


def test_act_batch_is_used_where_the_submission_defines_it(submissions, batched, suite):
    two = run(batched / "batched", suite, workers=1, episodes=3, lockstep=2, scenarios=["paper-random"])
    one = run(batched / "batched", suite, workers=1, episodes=3, lockstep=1, scenarios=["paper-random"])
    assert dumps(two) == dumps(one)  # one slot or two: act_batch either way
    steady = run(submissions / "steady", suite, workers=1, episodes=3, lockstep=2, scenarios=["paper-random"])
    fingerprints = [r["scenarios"]["paper-random"]["episode_records"]["fingerprint"] for r in (two, steady)]
    assert fingerprints[0] != fingerprints[1]  # act_batch's actions, not act's


def test_a_batch_carries_each_slots_request_aligned_and_whole():
    env = mixed_traffic.ego_env("dense-highway")
    requests = []
    for slot, seed in ((3, 1), (0, 2)):
        observation, _ = env.reset(seed=seed)
        requests.append((slot, protocol.encode_act(observation, env.snapshot(), False, None), observation))
    body = bytearray(protocol.encode_batch([(slot, request) for slot, request, _ in requests])[4:])
    entries = protocol.decode_batch(body)
    assert [slot for slot, _ in entries] == [3, 0]
    for (_, request, observation), (_, entry) in zip(requests, entries, strict=True):
        assert bytes(entry) == request[4:]
        got, (_, arrays, *_), _, _ = protocol.decode_act(entry, EGO_OBS_SIZE, MV_OBS_SIZE)
        assert np.array_equal(got, observation) and all(a.ctypes.data % 8 == 0 for a in arrays)
    assert protocol.parse_reply(b'{"actions": [4, 0]}', "actions", 2) == [4, 0]
    failure = protocol.parse_reply(b'{"failed": [3, "RuntimeError: x"]}', "actions", 2)
    assert failure == "RuntimeError: x" and failure.slot == 3
    with pytest.raises(protocol.ProtocolError, match="not a list of 2"):
        protocol.parse_reply(b'{"actions": [4]}', "actions", 2)


def test_a_submission_with_state_outside_its_learner_can_declare_one_task_at_a_time(batched, suite):
    def records(name, lockstep):
        results = run(batched / name, suite, workers=1, episodes=9, lockstep=lockstep)
        return [results["scenarios"][n]["episode_records"]["fingerprint"] for n in SCENARIOS]

    assert records("counts", 5) != records("counts", 1)  # the slots' calls interleave on its global
    assert records("counts-alone", 5) == records("counts-alone", 1) == records("counts", 1)
    described = load_submission(batched / "counts-alone").describe()["agent"]
    assert described["lockstep"] is False and "lockstep" not in load_submission(batched / "counts").describe()["agent"]
