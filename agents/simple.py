"""Policies that need no training: the random ego and the keep-lane cruise."""

from __future__ import annotations

import numpy as np

from mixed_traffic.actions import KEEP_LANE, N_ACTIONS


class RandomPolicy:
    """Uniformly random actions from its own seeded generator."""

    def __init__(self, seed: int | None = None):
        self.rng = np.random.default_rng(seed)

    def act(self, observation) -> int:
        return int(self.rng.integers(N_ACTIONS))


class CruisePolicy:
    """Keeps its lane at constant speed."""

    def act(self, observation) -> int:
        return KEEP_LANE
