"""Observations: the ego's 12 affordance indicators and every MV's driver view.

Ego (``Box(-1, 1, (12,), float32)``), in the paper's order:

| i  | name    | meaning                                            | scale                       |
|----|---------|----------------------------------------------------|-----------------------------|
| 0  | d_fr    | gap to the nearest vehicle ahead, right lane       | gap / R, nobody: +1         |
| 1  | v_fr    | its speed minus the ego's                          | dv / 20 m/s, nobody: 0      |
| 2  | d_fl    | the same, left lane                                |                             |
| 3  | v_fl    |                                                    |                             |
| 4  | d_rr    | gap to the nearest vehicle behind, right lane      | -gap / R, nobody: -1        |
| 5  | v_rr    |                                                    |                             |
| 6  | d_rl    | the same, left lane                                |                             |
| 7  | v_rl    |                                                    |                             |
| 8  | y       | lateral position across the road                   | 2 y / road width - 1        |
| 9  | v_x     | longitudinal speed                                 | 2 v / 30 m/s - 1            |
| 10 | steer   | steering angle                                     | angle / max angle           |
| 11 | throttle| throttle (negative: brake)                         | as is                       |

R is the scenario's ``ego_sensing_range`` (100 m by default); everything is clipped to
[-1, 1]. "Right" and "left" are the paper's two lanes: on a road of more lanes they are
the ego's lane and the one to its left, or, in the leftmost lane, the one to its right
and the ego's. Gaps are bumper to bumper; a vehicle alongside has a negative gap.

MVs (``mv_observations``, layout :class:`~mixed_traffic.drivers.observation.MVObs`): a
side lane that ends within the MV's sensing range ahead reads as absent
(``*_EXISTS = 0``): a driver does not change into a lane it sees ending.
"""

from __future__ import annotations

import numpy as np

from mixed_traffic.drivers.observation import MV_OBS_SIZE, SIDES, MVObs
from mixed_traffic.env.neighbours import Neighbours
from mixed_traffic.numeric import clip
from mixed_traffic.world.road import Road

EGO_OBS_SIZE = 12
EGO_OBS_NAMES = ("d_fr", "v_fr", "d_fl", "v_fl", "d_rr", "v_rr", "d_rl", "v_rl", "y", "v_x", "steer", "throttle")
REL_SPEED_SCALE = 20.0  # [m/s] relative speeds are divided by this
SPEED_SCALE = 30.0  # [m/s] v_x in [0, SPEED_SCALE] maps to [-1, 1]
MAX_OBS_SPEED = 60.0  # [m/s] upper bound of speeds in an MV observation
EGO = 0  # the ego is vehicle 0 of the world


def observed_lanes(ego_lane: int, n_lanes: int) -> tuple[int, int | None]:
    """(right, left) lanes of the ego's affordance indicators."""
    if n_lanes == 1:
        return 0, None
    right = min(ego_lane, n_lanes - 2)
    return right, right + 1


def ego_observation(state, nb: Neighbours, road: Road, sensing_range: float, steer: float, throttle: float):
    # Plain floats: twelve numbers cost less one by one in Python than as numpy calls.
    speed = state.speed
    ego_speed = float(speed[EGO])
    right, left = observed_lanes(int(nb.lane[EGO]), road.n_lanes)
    obs = [0.0] * EGO_OBS_SIZE
    ahead_behind = ((0, nb.front[EGO], nb.front_gap[EGO], 1.0), (4, nb.rear[EGO], nb.rear_gap[EGO], -1.0))
    for offset, who, gaps, sign in ahead_behind:
        for slot, lane in ((0, right), (1, left)):
            j = -1 if lane is None else int(who[lane])
            if j < 0 or gaps[lane] > sensing_range:
                obs[offset + 2 * slot] = sign
            else:
                obs[offset + 2 * slot] = sign * float(gaps[lane]) / sensing_range
                obs[offset + 2 * slot + 1] = (float(speed[j]) - ego_speed) / REL_SPEED_SCALE
    obs[8] = 2.0 * float(state.y[EGO]) / road.width - 1.0
    obs[9] = 2.0 * ego_speed / SPEED_SCALE - 1.0
    obs[10] = steer
    obs[11] = throttle
    return np.array([min(max(v, -1.0), 1.0) for v in obs], dtype=np.float32)


def mv_observation_bounds(road: Road, sensing_range: float) -> tuple[np.ndarray, np.ndarray]:
    low = np.zeros(MV_OBS_SIZE, dtype=np.float32)
    high = np.full(MV_OBS_SIZE, MAX_OBS_SPEED, dtype=np.float32)
    low[MVObs.LANE_OFFSET], high[MVObs.LANE_OFFSET] = -road.lane_width, road.lane_width
    high[MVObs.LANE] = road.n_lanes - 1
    for _, exists, rear_gap, _, front_gap, _ in SIDES.values():
        high[exists] = 1.0
        low[[rear_gap, front_gap]], high[[rear_gap, front_gap]] = -sensing_range, sensing_range
    low[MVObs.LEADER_GAP], high[MVObs.LEADER_GAP] = -sensing_range, sensing_range
    return low, high


# The five neighbours an MV sees, in MVObs order: (lane step, behind?, gap column, speed column).
_SLOTS = ((0, False, MVObs.LEADER_GAP, MVObs.LEADER_SPEED),) + tuple(
    slot
    for step, _, rear_gap, rear_speed, front_gap, front_speed in SIDES.values()
    for slot in ((step, True, rear_gap, rear_speed), (step, False, front_gap, front_speed))
)
_SLOT_STEP = np.array([s[0] for s in _SLOTS])
_SLOT_BEHIND = np.array([s[1] for s in _SLOTS])
_SLOT_GAP = [int(s[2]) for s in _SLOTS]
_SLOT_SPEED = [int(s[3]) for s in _SLOTS]
_SLOT_EXISTS = [int(exists) for _, exists, *_ in SIDES.values()]  # each side's rear slot: 1, 3


def mv_observations(state, nb: Neighbours, road: Road, sensing_range: float, best_speed: np.ndarray, bounds):
    """(n_mv, MV_OBS_SIZE) float32: row i is vehicle i + 1's view (layout: MVObs).

    The five neighbours of every MV are gathered at once, as (n_mv, 5) arrays in the
    order of ``_SLOTS``: a few numpy calls whatever the traffic.
    """
    n = len(state.x)
    speed = state.speed
    lane = nb.lane[1:]
    n_lanes = road.n_lanes
    obs = np.empty((n - 1, MV_OBS_SIZE), dtype=np.float64)
    obs[:, MVObs.SPEED] = speed[1:n]
    obs[:, MVObs.BEST_SPEED] = best_speed
    obs[:, MVObs.LANE] = lane
    obs[:, MVObs.LANE_OFFSET] = state.y[1:n] - road.lane_center(lane)

    side = lane[:, None] + _SLOT_STEP  # (n_mv, 5)
    valid = (side >= 0) & (side < n_lanes)
    side = clip(side, 0, n_lanes - 1)
    if road.lane_ends:  # a lane seen to end within sensing range is no lane to change to
        lane_end = np.array([road.lane_end(k) for k in range(n_lanes)])
        valid &= lane_end[side] - state.x[1:n, None] > sensing_range
        valid[:, 0] = True  # the own lane's leader is seen whatever lies ahead
    # Neighbours and gaps of all lanes side by side: ahead in columns 0..L-1, behind in L..2L-1.
    column = side + n_lanes * _SLOT_BEHIND
    who = np.concatenate((nb.front[1:], nb.rear[1:]), axis=1)
    gaps = np.concatenate((nb.front_gap[1:], nb.rear_gap[1:]), axis=1)
    rows = np.arange(n - 1)[:, None]
    j = who[rows, column]
    g = gaps[rows, column]
    present = (j >= 0) & (g < sensing_range)  # nobody: (sensing range, best speed)
    seen_gap = np.where(present, g, sensing_range)
    seen_speed = np.where(present, speed[np.maximum(j, 0)], best_speed[:, None])
    obs[:, _SLOT_GAP] = np.where(valid, seen_gap, 0.0)  # a side lane that is not there reads as zeros
    obs[:, _SLOT_SPEED] = np.where(valid, seen_speed, 0.0)
    obs[:, _SLOT_EXISTS] = valid[:, 1::2]
    low, high = bounds  # from mv_observation_bounds(road, sensing_range)
    return clip(obs, low, high).astype(np.float32)
