"""A mixed-traffic policy: edit ``act``. README.md beside this file states the contract.

The harness builds ``Policy(scenario, seed=..., **options)`` in a sandboxed process, then
asks ``act(observation, snapshot)`` for every decision (0.2 s of traffic) of every episode.
This one follows its lane, keeps a time gap to the vehicle ahead, and overtakes on the left
when held up and the left lane is clear.
"""

from __future__ import annotations

import numpy as np

from mixed_traffic.common.actions import ACCELERATE, BRAKE, HOLD, KEEP, LEFT, RIGHT, action_index
from mixed_traffic.learner import Learner

TIME_GAP = 2.0  # [s] brake when the vehicle ahead is closer than this at the ego's speed
MIN_GAP = 10.0  # [m] ... or closer than this
CLEAR = 30.0  # [m] a lane is clear for a change with nobody this close ahead or behind


class Policy(Learner):
    name = "my-policy"  # what save() writes into a checkpoint and load() checks

    def __init__(self, scenario, seed: int = 0, target_speed: float | None = None):
        super().__init__(scenario, seed)  # scenario: mixed_traffic.Scenario (road, reward, MVs...)
        # options = { target_speed = 11.0 } in submission.toml arrives here as a keyword
        self.target_speed = scenario.reward.v_target if target_speed is None else target_speed  # [m/s]
        self.rng = np.random.default_rng(seed)  # any randomness: from this generator, for reproducible results
        self.target_lane: int | None = None

    def act(self, observation, snapshot=None, explore: bool = False) -> int:
        """The action, ``3 * lateral + longitudinal`` (mixed_traffic.common.actions)."""
        # observation: 12 floats in [-1, 1]; observation[9] is the speed, 2 v / 30 - 1
        speed = (float(observation[9]) + 1.0) * 15.0  # [m/s]
        lane = int(snapshot.lanes[0])  # the ego's lane, 0 the rightmost, on a road of any width
        if snapshot.time == 0.0:  # a new episode
            self.target_lane = None

        gap = self.gap(snapshot, lane, ahead=True)
        too_close = gap < max(MIN_GAP, TIME_GAP * speed)
        longitudinal = BRAKE if too_close else ACCELERATE if speed < self.target_speed else HOLD

        left = lane + 1
        if self.target_lane is None and too_close and left < snapshot.road.n_lanes and self.clear(snapshot, left):
            self.target_lane = left
        if self.target_lane is not None:
            centre = float(snapshot.road.lane_center(self.target_lane))
            if abs(float(snapshot.y[0]) - centre) < 0.3:  # arrived: keep the new lane
                self.target_lane = None
            else:
                return action_index(LEFT if centre > snapshot.y[0] else RIGHT, longitudinal)
        return action_index(KEEP, longitudinal)

    @staticmethod
    def gap(snapshot, lane: int, ahead: bool) -> float:
        """[m] bumper to bumper to the nearest vehicle in ``lane`` ahead of (or behind) the ego, or
        ahead to where the lane ends; inf if neither. A vehicle is in every lane its body overlaps,
        so one that starts to cut in counts at once."""
        road, x, half = snapshot.road, snapshot.x, snapshot.length / 2
        overlaps = np.abs(snapshot.y - road.lane_center(lane)) < (snapshot.width + road.lane_width) / 2
        others = np.arange(1, len(x))
        side = x[others] > x[0] if ahead else x[others] <= x[0]
        near = others[overlaps[others] & side]
        gaps = np.abs(x[near] - x[0]) - half[near] - half[0]
        wall = snapshot.road.lane_end(lane) - x[0] - half[0] if ahead else np.inf  # inf: the lane runs on
        return float(min(np.min(gaps, initial=np.inf), wall))

    def clear(self, snapshot, lane: int) -> bool:
        """Nobody within CLEAR metres in ``lane``, ahead or behind, and the lane does not end soon."""
        ends_soon = snapshot.road.lane_end(lane) < snapshot.x[0] + 100.0
        return not ends_soon and min(self.gap(snapshot, lane, True), self.gap(snapshot, lane, False)) > CLEAR

    # With checkpoint = "model.pt" in submission.toml, the harness calls load("model.pt") before
    # every episode; save(path) writes what state_dict returns (tensors and plain numbers only).
    def state_dict(self, full: bool = True) -> dict:
        return {"target_speed": self.target_speed}

    def load_state_dict(self, state: dict) -> None:
        self.target_speed = float(state["target_speed"])
