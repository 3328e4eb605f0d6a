"""A snapshot of the traffic after a step: what a supervisor or planner may look at.

It carries the ground truth an AV's sensing system is assumed to measure (positions,
speeds, sizes) and each MV's driver view, so that a supervisor can predict the MVs'
decisions with the regret model. Arrays are over vehicles, the ego first.

The ego env's snapshot also carries what each MV's own policy is about to do
(``mv_lateral_actions``): the lateral part of the action the policy chose from the MV's
observation in this snapshot, the action the env then carries out. It is the ground truth
a supervisor's prediction can be compared with (the supervisor's ``"oracle"``); it is not
sent to a benchmark submission.

``snapshot.lanes[0]`` is the ego's lane; the ego env's ``info["lane"]`` is the same number.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mixed_traffic.world.road import Road


@dataclass(frozen=True)
class TrafficSnapshot:
    """The traffic after a step, arrays over the ``n`` vehicles with the ego first.

    | field | shape | unit | what |
    |---|---|---|---|
    | ``names`` | (n,) | | agent names, ``"ego"`` first |
    | ``road`` | | | the episode's :class:`~mixed_traffic.world.road.Road` |
    | ``x``, ``y`` | (n,) | m | centres; x along the road, y across it from its right edge |
    | ``speed`` | (n,) | m/s | longitudinal |
    | ``lateral_speed`` | (n,) | m/s | along +y (to the left) |
    | ``length``, ``width`` | (n,) | m | bodies |
    | ``lanes`` | (n,) | | each centre's lane, 0 the rightmost (``lanes[0]``: the ego's) |
    | ``mv_observations`` | (n - 1, 20) | | each MV's driver view (layout ``MVObs``) |
    | ``time`` | | s | since the episode began (0 at its first decision) |
    | ``mv_lateral_actions`` | (n - 1,) | | what each MV's policy is about to do; ``None`` for a submission |
    """

    names: tuple[str, ...]  # agent names, "ego" first
    road: Road
    x: np.ndarray  # (n,) [m]
    y: np.ndarray  # (n,) [m]
    speed: np.ndarray  # (n,) [m/s] longitudinal
    lateral_speed: np.ndarray  # (n,) [m/s] along +y
    length: np.ndarray  # (n,) [m]
    width: np.ndarray  # (n,) [m]
    mv_observations: np.ndarray  # (n - 1, MV_OBS_SIZE) each MV's driver view (layout: MVObs)
    time: float  # [s] since the episode began
    mv_lateral_actions: np.ndarray | None = None  # (n - 1,) int: 0 right, 1 keep, 2 left; None if unknown

    @property
    def lanes(self) -> np.ndarray:
        """(n,) int: the lane each vehicle's centre is in (``road.lane_of(y)``, lane 0 the rightmost);
        ``lanes[0]`` is the ego's, on a road of any number of lanes."""
        return self.road.lane_of(self.y)
