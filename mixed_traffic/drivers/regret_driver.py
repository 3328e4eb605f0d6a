"""RegretDriver: the default MV policy, from an MV observation to a Discrete(9) action.

Lane changes follow the regret model (the paper, Sec. III); speed follows IDM towards the
driver's best speed ``v_b``; the guard (:mod:`mixed_traffic.drivers.guard`) adds the
low-level safety the paper leaves to the simulator. One driver object drives one MV and
keeps its state: the lane change it has started (held until the change ends, or the guard
gives it up), the time since its last change ended (the guard's dwell time), the remainder
of the acceleration quantiser, and the deceleration its brake action asks for at this
decision (:attr:`RegretDriver.brake_deceleration`).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from mixed_traffic.common.actions import ACCELERATE, BRAKE, HOLD, KEEP, LEFT, RIGHT, action_index
from mixed_traffic.drivers.decision import DETERMINISTIC, Decider, DecisionRule
from mixed_traffic.drivers.following import IDMParams, idm_acceleration
from mixed_traffic.drivers.guard import (
    EMERGENCY_MIN_GAP,
    GUARD_OFF,
    GuardParams,
    can_be_avoided,
    can_follow,
    emergency_deceleration,
)
from mixed_traffic.drivers.observation import CROSSING, SIDES, MVObs
from mixed_traffic.drivers.regret import RegretParams, net_advantage_of_floats

LANE_CHANGE_DONE_OFFSET = 0.3  # [m] a change ends once this close to the new lane's centre
STANDING = 0.5  # [m/s] a leader slower than this stands (the guard's pull-out room is kept behind it)
CRAWL = 2.0  # [m/s] changing away from a standing leader, a driver keeps at least this pace until it must stop
# The fields read at every decision, as plain ints: looking up an enum member costs about
# 75 ns, and every MV's decision and info read some twenty.
_SPEED, _BEST_SPEED, _LANE, _LANE_OFFSET, _LEADER_GAP, _LEADER_SPEED = map(
    int, (MVObs.SPEED, MVObs.BEST_SPEED, MVObs.LANE, MVObs.LANE_OFFSET, MVObs.LEADER_GAP, MVObs.LEADER_SPEED)
)
_SIDES = {side: tuple(map(int, fields)) for side, fields in SIDES.items()}  # SIDES with plain ints
_CROSSING = {side: tuple(map(int, fields)) for side, fields in CROSSING.items()}


def _stopping(speed: float, gap: float, threshold: float, free: float) -> float:
    """[m/s^2] ``free`` while stopping ``EMERGENCY_MIN_GAP`` short of a standing obstacle ``gap`` m ahead
    needs a deceleration of at most ``threshold``; beyond that, the deceleration it needs (negative)."""
    room = gap - EMERGENCY_MIN_GAP
    needed = speed * speed / (2.0 * room) if room > 0.0 else math.inf
    return free if needed <= threshold else -needed


def lane_change_step(obs: np.ndarray, lane: int, target_lane: int | None) -> tuple[int, int | None]:
    """The lateral part of the action for a lane change under way, and the target lane after it.

    Steer towards ``target_lane`` until the vehicle's centre is in it; lane keeping then
    centres it, and the change ends (target ``None``) within ``LANE_CHANGE_DONE_OFFSET``.
    """
    if target_lane is None:
        return KEEP, None
    if lane != target_lane:
        return (LEFT if target_lane > lane else RIGHT), target_lane
    if abs(float(obs[_LANE_OFFSET])) < LANE_CHANGE_DONE_OFFSET:
        return KEEP, None
    return KEEP, target_lane


@functools.lru_cache(maxsize=64)
def observed_range(sensing_range: float) -> float:
    """[m] the sensing range as a float32 observation holds it ("nobody there" reads as this gap).

    Observations are float32; comparing a gap read from one with this value gives the
    same answer for a numpy row and for the row as a list of floats.
    """
    return float(np.float32(sensing_range))


def is_blocked(obs, sensing_range: float) -> bool:
    """A slower leader within sensing range: the driver has a lane-change decision to make.

    ``obs``: an MV observation, its numpy row or the row as a list of floats.
    """
    return bool(obs[_LEADER_GAP] < observed_range(sensing_range) and obs[_LEADER_SPEED] < obs[_BEST_SPEED])


def side_advantages(
    obs, params: RegretParams, sensing_range: float, guard: GuardParams = GUARD_OFF
) -> dict[str, float]:
    """e_ck of changing to each side lane that exists, from an MV observation (a numpy row or a list).

    Nobody approaching within ``sensing_range`` means ``t_c = inf`` and ``v_f = v_b``;
    somebody alongside in that lane (a negative gap) gives ``-inf``: keep. With the
    guard's ``target_speed``, the speed a change wins (``v_b`` in ``du_nc``) is the target
    lane's leader's where it is seen and slower; a side that does not win the guard's
    ``speed_gain`` over the present leader gives ``-inf`` too. The default, no guard, is
    the paper's model.
    """
    v_c, v_b = float(obs[_SPEED]), float(obs[_BEST_SPEED])
    v_s = float(obs[_LEADER_SPEED])
    by_target = guard.enabled and guard.target_speed
    seen = observed_range(sensing_range)
    advantages = {}
    for side, (_, exists, rear_gap, rear_speed, front_gap, front_speed) in _SIDES.items():
        if obs[exists] < 0.5:
            continue
        d = float(obs[rear_gap])
        if d < 0.0 or obs[front_gap] < 0.0:
            advantages[side] = -math.inf
            continue
        won = v_b  # [m/s] the speed the change wins
        if by_target and obs[front_gap] < seen and obs[front_speed] < v_b:
            won = float(obs[front_speed])
        if not guard.wins(won, v_s):
            advantages[side] = -math.inf
            continue
        v_f = float(obs[rear_speed])
        if d >= sensing_range:
            d, v_f = math.inf, v_b
        advantages[side] = net_advantage_of_floats(v_s, v_c, v_f, won, d, params)
    return advantages


class RegretDriver:
    """A modelled human driver.

    Each decision asks, in order:

    1. Is a lane change under way? Then steer on towards the target lane until the
       vehicle's centre is in it; lane keeping then centres it and the change ends.
    2. Is the driver blocked, a slower leader within sensing range (``v_s < v_b``)?
       If not, keep the lane: there is nothing to decide.
    3. For each side lane that exists and has nobody alongside: the net advantage
       ``e_ck`` of changing there (an approaching vehicle beyond sensing range counts as
       absent: ``t_c = inf``, ``v_f = v_b``). The decision rule picks the side or keeps
       (:mod:`mixed_traffic.drivers.decision`): deterministic, the side with the largest
       positive ``e_ck``; logit, ``sigmoid(k e_ck)`` drawn once per blocked spell from
       ``stream``.

    Speed: IDM on the leader (and, during a change, on the target lane's leader too),
    quantised to the action's three accelerations by error feedback, so that the mean
    acceleration over a few decisions is IDM's.

    The guard (``guard``, a :class:`~mixed_traffic.drivers.guard.GuardParams`) adds, where
    its parts are on: a change in step 3 starts only into a safe gap ahead (the target
    lane's leader, and a vehicle moving into that lane from the other side); a change in
    step 1 that has not crossed the line is given up when that stops being so or somebody
    is alongside; and in an emergency the brake action asks for a harder deceleration,
    :attr:`brake_deceleration` (the env commands it). Its lane-change discipline
    (docs/drivers.md#lane-change-discipline): in step 3 a side's ``e_ck`` takes the speed the
    target lane's leader allows for ``v_b`` (``target_speed``) and the side must win
    ``speed_gain`` over the leader; step 3 waits ``dwell_time`` after a change has ended
    (the clock: ``decision_period`` a call); and behind a standing leader, while a side
    lane is there, IDM keeps ``pull_out_room`` more than its standstill gap.
    """

    def __init__(
        self,
        params: RegretParams = RegretParams(),
        idm: IDMParams = IDMParams(),
        acceleration: float = 2.0,
        sensing_range: float = 60.0,
        decision: DecisionRule = DETERMINISTIC,
        stream=None,
        guard: GuardParams = GUARD_OFF,
        decision_period: float = 0.2,
    ):
        self.params = params
        self.decider = Decider(decision, stream)
        self.idm = idm
        self.acceleration = acceleration  # [m/s^2] the a_x of the accelerate / brake actions
        self.sensing_range = sensing_range  # [m]
        self.guard = guard
        self.decision_period = decision_period  # [s] between two calls of act: the clock of the dwell time
        self.reset()

    def reset(self) -> None:
        self.target_lane: int | None = None  # the lane a change under way goes to
        self._accel_remainder = 0.0  # [m/s^2] what quantising has not yet delivered
        self._since_change = math.inf  # [s] since the last lane change ended
        self.brake_deceleration = self.acceleration  # [m/s^2] what the brake action asks for now
        self.decider.end_spell()

    def lane_change_advantage(self, obs: np.ndarray) -> dict[str, float]:
        """e_ck for each side lane the driver could change to now (blocked or not), as its guard judges it."""
        return side_advantages(obs, self.params, self.sensing_range, self.guard)

    def act(self, obs: np.ndarray) -> int:
        # Plain floats from here on: cheaper to index, and round() of a float is an int.
        obs = obs.tolist() if isinstance(obs, np.ndarray) else [float(v) for v in obs]
        lane = round(obs[_LANE])
        blocked = is_blocked(obs, self.sensing_range)
        self._since_change += self.decision_period
        if self.target_lane is None and blocked and self._settled():
            side = self.decider.choose(self.lane_change_advantage(obs))
            if side is not None and self._safe_to_change(obs, side, start=True):
                self.target_lane = lane + _SIDES[side][0]
        elif self.target_lane is not None and self.target_lane != lane and self.guard.enabled and self.guard.abort:
            if not self._safe_to_change(obs, "left" if self.target_lane > lane else "right", start=False):
                self.target_lane = None  # given up: lane keeping steers back to the lane's centre
        if self.target_lane is not None or not blocked:  # the spell is over (see drivers.decision)
            self.decider.end_spell()
        lateral = self._lateral(obs, lane)
        return action_index(lateral, self._longitudinal(obs, lane))

    def _safe_to_change(self, obs: list[float], side: str, start: bool) -> bool:
        """The guard's checks of a change to ``side``: to start it (``start``) or to hold on to it."""
        g = self.guard
        if not g.enabled:
            return True
        _, exists, rear_gap, rear_speed, front_gap, front_speed = _SIDES[side]
        if obs[exists] < 0.5:
            return False
        if not start and (obs[rear_gap] < 0.0 or obs[front_gap] < 0.0):
            return False  # somebody alongside in the target lane
        v, v_b, seen = obs[_SPEED], obs[_BEST_SPEED], observed_range(self.sensing_range)
        if start and g.follower_check and obs[rear_gap] < seen:
            if not can_be_avoided(obs[rear_gap], obs[rear_speed] - v, g.safe_deceleration):
                return False
        if g.leader_check and obs[front_gap] < seen:
            if not can_follow(v, v_b, obs[front_gap], obs[front_speed], self.idm, g.safe_deceleration):
                return False
        crossing_gap, crossing_speed = _CROSSING[side]
        if g.crossing_check and obs[crossing_gap] < seen:
            if not can_follow(v, v_b, obs[crossing_gap], obs[crossing_speed], self.idm, g.safe_deceleration):
                return False
        return True

    def _settled(self) -> bool:
        """Whether the guard's dwell time since the last change has passed (always, without it)."""
        g = self.guard
        return not g.enabled or self._since_change >= g.dwell_time - 1e-9

    def _lateral(self, obs: list[float], lane: int) -> int:
        under_way = self.target_lane is not None
        lateral, self.target_lane = lane_change_step(obs, lane, self.target_lane)
        if under_way and self.target_lane is None:  # the change has ended, centred in the new lane
            self._since_change = 0.0
        return lateral

    def _longitudinal(self, obs: list[float], lane: int) -> int:
        v, v_b = obs[_SPEED], obs[_BEST_SPEED]
        target_lane = self.target_lane
        wanted = idm_acceleration(v, v_b, self._gap(self._leader_gap(obs)), obs[_LEADER_SPEED], self.idm)
        if self._pulling_out(obs, lane):  # keep the pace the change needs; stop only just short of the leader
            keep = 0.0 if v >= CRAWL else idm_acceleration(v, v_b, None, v_b, self.idm)
            floor = _stopping(v, obs[_LEADER_GAP], self.acceleration / 2, keep)
            wanted = floor if floor > wanted else wanted
        if target_lane is not None and target_lane != lane:
            _, exists, _, _, front_gap, front_speed = _SIDES["left" if target_lane > lane else "right"]
            if obs[exists] > 0.5:
                wanted = min(wanted, idm_acceleration(v, v_b, self._gap(obs[front_gap]), obs[front_speed], self.idm))
        a = self.acceleration
        if wanted < -a and self.guard.enabled and self.guard.emergency_braking:
            hardest = self._emergency(obs, lane, wanted)
            if hardest > a:  # the brake action's a_x cannot avoid a crash: brake harder, as IDM asks
                self.brake_deceleration, self._accel_remainder = hardest, 0.0
                return BRAKE
        self.brake_deceleration = a
        # Error feedback: deliver IDM's acceleration on average with three levels.
        target = wanted + self._accel_remainder
        level = ACCELERATE if target > a / 2 else BRAKE if target < -a / 2 else HOLD
        remainder = target - (level - 1) * a
        remainder = -a if -a > remainder else remainder  # (comparisons: what max/min give, cheaper)
        self._accel_remainder = a if a < remainder else remainder
        return level

    def _pulling_out(self, obs: list[float], lane: int) -> bool:
        """Whether the driver is changing away from a standing leader in its lane, with the guard's pull-out room.

        IDM would brake such a driver to a stop ``min_gap`` behind the leader before the
        change is through, and a vehicle cannot move sideways at a standstill: it would
        stand across the line for good. The driver keeps its pace instead and brakes only
        as hard as stopping just short of the leader needs (:func:`_stopping`).
        """
        g, target_lane = self.guard, self.target_lane
        if not g.enabled or not g.pull_out_room or target_lane is None or target_lane == lane:
            return False
        return obs[_LEADER_SPEED] < STANDING and obs[_LEADER_GAP] < observed_range(self.sensing_range)

    def _leader_gap(self, obs: list[float]) -> float:
        """[m] the gap to the own lane's leader as IDM follows it: less the guard's pull-out room behind a
        standing leader while a side lane is there and no change is under way, so that the driver stops
        where it can still steer out from a standstill (once it changes, it may use that room)."""
        gap, g = obs[_LEADER_GAP], self.guard
        if not g.enabled or not g.pull_out_room or self.target_lane is not None or obs[_LEADER_SPEED] >= STANDING:
            return gap
        if gap >= observed_range(self.sensing_range) or not any(obs[side[1]] > 0.5 for side in _SIDES.values()):
            return gap
        return gap - g.pull_out_room

    def _emergency(self, obs: list[float], lane: int, wanted: float) -> float:
        """[m/s^2] the guard's emergency deceleration behind the leaders IDM follows now (0: none needed)."""
        leaders = [(self._leader_gap(obs), obs[_LEADER_SPEED])]  # keeping the pull-out room, where it is kept
        target_lane = self.target_lane
        if target_lane is not None and target_lane != lane:
            _, exists, _, _, front_gap, front_speed = _SIDES["left" if target_lane > lane else "right"]
            if obs[exists] > 0.5:
                leaders.append((obs[front_gap], obs[front_speed]))
        seen, v, a = observed_range(self.sensing_range), obs[_SPEED], self.acceleration
        needs = [emergency_deceleration(v, gap, speed, wanted, a, self.guard) for gap, speed in leaders if gap < seen]
        return max(needs, default=0.0)

    def _gap(self, gap: float) -> float | None:
        if gap >= observed_range(self.sensing_range):
            return None
        return 0.0 if 0.0 > gap else gap
