"""Ego policies that need no training: uniformly random actions, and the keep-lane cruise."""

from __future__ import annotations

import numpy as np

from mixed_traffic.common.actions import KEEP_LANE, N_ACTIONS
from mixed_traffic.learner import Learner


class Random(Learner):
    """Uniformly random actions from its own seeded generator."""

    name = "random"

    def __init__(self, scenario=None, seed: int = 0):
        super().__init__(scenario, seed)
        self.rng = np.random.default_rng(seed)

    def act(self, observation, snapshot=None, explore: bool = False) -> int:
        return int(self.rng.integers(N_ACTIONS))


class Cruise(Learner):
    """Keeps its lane at constant speed."""

    name = "cruise"

    def act(self, observation, snapshot=None, explore: bool = False) -> int:
        return KEEP_LANE
