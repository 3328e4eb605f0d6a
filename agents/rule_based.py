"""A rule-based ego: IDM car following and a gap-acceptance lane change, from the snapshot.

Per decision, in the order it asks:

1. Who leads in each lane? The nearest vehicle ahead whose footprint overlaps the lane (so
   an MV that starts to cut in leads at once), or the wall where the lane ends.
2. How hard would IDM accelerate behind that leader? In the ego's lane that, quantised to
   brake / hold / accelerate, is the longitudinal action.
3. Held up (IDM acceleration below ``hold_band``), ``cooldown`` seconds after the last lane
   change, would an adjacent lane that does not end soon be clearly better (IDM
   acceleration higher by ``gain``)? Then
   change if the gaps are acceptable: the front gap leaves IDM's desired distance, the rear
   gap leaves the follower ``rear_time`` seconds of its closing speed plus the minimum gap,
   and the follower would not have to brake harder than ``follower_brake``.
4. A lane change, once started, is held until the ego is centred in the new lane.

It needs no training: ``observe`` / ``update`` do nothing and checkpoints hold no weights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mixed_traffic.common.actions import ACCELERATE, BRAKE, HOLD, KEEP, LEFT, RIGHT, action_index
from mixed_traffic.learner import Learner


@dataclass(frozen=True)
class RuleConfig:
    time_headway: float = 1.5  # [s] IDM T
    min_gap: float = 18.0  # [m] IDM s0: the reward's safe distance d_s, so headway is not penalised
    max_accel: float = 2.0  # [m/s^2] IDM a
    comfort_brake: float = 2.0  # [m/s^2] IDM b
    hold_band: float = 0.7  # [m/s^2] |IDM acceleration| below this holds the speed
    gain: float = 0.5  # [m/s^2] advantage an adjacent lane needs
    rear_time: float = 3.0  # [s] of the follower's closing speed the rear gap must cover
    follower_brake: float = 1.0  # [m/s^2] most braking a lane change may force on the follower
    centred: float = 0.3  # [m] a lane change ends this close to the new lane's centre
    sensing: float = 100.0  # [m] vehicles beyond this are ignored
    lane_end_margin: float = 100.0  # [m] a lane that ends within this is never a target
    cooldown: float = 3.0  # [s] after a lane change ends, before the next may start


class RuleBased(Learner):
    """IDM car following plus gap-acceptance lane changes (see the module docstring)."""

    name = "rule-based"

    def __init__(self, scenario=None, seed: int = 0, **config):
        super().__init__(scenario, seed)
        self.config = RuleConfig(**config)
        self.desired_speed = scenario.reward.v_target if scenario is not None else 12.5  # [m/s]
        self.target_lane: int | None = None
        self.last_change = -math.inf  # [s] when the last lane change ended

    def act(self, observation, snapshot=None, explore: bool = False) -> int:
        if snapshot is None:
            raise ValueError("rule-based needs the env's snapshot()")
        if snapshot.time <= 0.0:
            self.target_lane, self.last_change = None, -math.inf
        road, c = snapshot.road, self.config
        self._ego_speed = float(snapshot.speed[0])
        lane = int(road.lane_of(snapshot.y[0]))
        accel = {q: self._idm(*self._leader(snapshot, q)) for q in range(road.n_lanes)}
        if self.target_lane is not None and abs(snapshot.y[0] - float(road.lane_center(self.target_lane))) < c.centred:
            self.target_lane, self.last_change = None, snapshot.time
        if self.target_lane is None and snapshot.time - self.last_change >= c.cooldown and accel[lane] < c.hold_band:
            self.target_lane = self._lane_change(snapshot, lane, accel)
        target = self.target_lane if self.target_lane is not None else lane
        a = min(accel[lane], accel[target])
        longitudinal = BRAKE if a < -c.hold_band else ACCELERATE if a > c.hold_band else HOLD
        if target == lane and self.target_lane is None:
            lateral = KEEP
        else:
            lateral = LEFT if float(road.lane_center(target)) > snapshot.y[0] else RIGHT
        return action_index(lateral, longitudinal)

    def _lane_change(self, snapshot, lane: int, accel: dict[int, float]) -> int | None:
        c = self.config
        best = None
        for q in (lane - 1, lane + 1):
            if q not in accel or accel[q] < accel[lane] + c.gain:
                continue
            if snapshot.road.lane_end(q) < snapshot.x[0] + c.lane_end_margin:
                continue
            if self._acceptable(snapshot, q) and (best is None or accel[q] > accel[best]):
                best = q
        return best

    def _acceptable(self, snapshot, lane: int) -> bool:
        c = self.config
        v = float(snapshot.speed[0])
        gap, _ = self._leader(snapshot, lane)
        if gap < c.min_gap * 0.5 + v * c.time_headway * 0.5:
            return False
        rear_gap, rear_speed = self._follower(snapshot, lane)
        if rear_gap < c.min_gap * 0.5 + max(0.0, rear_speed - v) * c.rear_time:
            return False
        return self._idm(rear_gap, v, rear_speed) > -c.follower_brake

    def _occupies(self, snapshot, lane: int) -> np.ndarray:
        half = (snapshot.road.lane_width + snapshot.width) / 2
        return np.abs(snapshot.y - float(snapshot.road.lane_center(lane))) < half

    def _leader(self, snapshot, lane: int) -> tuple[float, float]:
        """(gap [m], speed [m/s]) of what leads the ego in ``lane``; (inf, speed) if nothing."""
        x0, half0 = snapshot.x[0], snapshot.length[0] / 2
        gaps = snapshot.x[1:] - x0 - (snapshot.length[1:] / 2 + half0)
        ahead = self._occupies(snapshot, lane)[1:] & (snapshot.x[1:] > x0) & (gaps < self.config.sensing)
        gap, speed = math.inf, self.desired_speed
        if ahead.any():
            i = int(np.argmin(np.where(ahead, gaps, np.inf)))
            gap, speed = float(gaps[i]), float(snapshot.speed[1 + i])
        end = snapshot.road.lane_end(lane) - x0 - half0
        if 0 <= end < gap:
            gap, speed = float(end), 0.0
        return gap, speed

    def _follower(self, snapshot, lane: int) -> tuple[float, float]:
        x0, half0 = snapshot.x[0], snapshot.length[0] / 2
        gaps = x0 - snapshot.x[1:] - (snapshot.length[1:] / 2 + half0)
        behind = self._occupies(snapshot, lane)[1:] & (snapshot.x[1:] <= x0) & (gaps < self.config.sensing)
        if not behind.any():
            return math.inf, 0.0
        i = int(np.argmin(np.where(behind, gaps, np.inf)))
        return float(gaps[i]), float(snapshot.speed[1 + i])

    def _idm(self, gap: float, leader_speed: float, speed: float | None = None) -> float:
        """[m/s^2] IDM acceleration of a vehicle at ``speed`` (the ego's by default) behind a leader."""
        c = self.config
        v = self._ego_speed if speed is None else speed
        free = 1.0 - (max(v, 0.0) / self.desired_speed) ** 4
        if math.isinf(gap):
            return c.max_accel * free
        closing = v * (v - leader_speed) / (2 * math.sqrt(c.max_accel * c.comfort_brake))
        wanted = c.min_gap + v * c.time_headway + closing
        return c.max_accel * (free - (max(wanted, 0.0) / max(gap, 0.1)) ** 2)
