import dataclasses
import textwrap

import pytest

from mixed_traffic.benchmark.suite import get_suite

AGENTS = """
import os
import time

from mixed_traffic.learner import Learner


class Steady(Learner):
    def act(self, observation, snapshot=None, explore=False):
        return 4


class Raises(Learner):
    def act(self, observation, snapshot=None, explore=False):
        raise RuntimeError("the policy broke")


class Invalid(Learner):
    def act(self, observation, snapshot=None, explore=False):
        return 42


class Hangs(Learner):
    def act(self, observation, snapshot=None, explore=False):
        time.sleep(600)


class Crashes(Learner):
    def act(self, observation, snapshot=None, explore=False):
        os._exit(3)


class FromFile(Learner):
    # plays the action its checkpoint file holds (a number): a policy per checkpoint

    def load(self, path):
        with open(path) as handle:
            self.action = int(handle.read())

    def act(self, observation, snapshot=None, explore=False):
        return self.action


class Greedy(Learner):
    def act(self, observation, snapshot=None, explore=False):
        self.hoard = bytearray(8 * 2**30)  # beyond the worker's memory limit
        return 4
"""


@pytest.fixture
def submissions(tmp_path):
    """A folder of submissions: built-in learners and entry points that misbehave."""
    root = tmp_path / "submissions"

    def add(name, agent):
        folder = root / name
        folder.mkdir(parents=True)
        (folder / "submission.toml").write_text(f'name = "{name}"\n[agent]\n{agent}\n')
        (folder / "agents_here.py").write_text(textwrap.dedent(AGENTS))
        return folder

    for name in ("cruise", "random", "rule-based"):
        add(name, f'learner = "{name}"')
    for cls in ("Steady", "Raises", "Invalid", "Hangs", "Crashes", "Greedy"):
        add(cls.lower(), f'entry_point = "agents_here:{cls}"')
    # two checkpoints played in turn: keep the lane at constant speed, or steer left off the road
    pair = add("pair", 'entry_point = "agents_here:FromFile"\ncheckpoint = ["keep.txt", "left.txt"]')
    (pair / "keep.txt").write_text("4")
    (pair / "left.txt").write_text("7")
    return root


@pytest.fixture
def tiny_suite():
    """Suite v1's seeds, with rounds small enough for tests (several tasks per scenario)."""
    return dataclasses.replace(get_suite("v1"), probe_episodes=3, min_episodes=5, step_episodes=2, chunk_episodes=2)
