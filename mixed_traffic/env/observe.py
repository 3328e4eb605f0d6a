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
side lane that ends within ``lane_end_horizon`` ahead (the MV's sensing range, or, with
the guard's ``ending_lanes``, the whole road) reads as absent (``*_EXISTS = 0``): a
driver does not change into a lane it knows is ending. A vehicle two
lanes over counts as moving into the lane between when its lateral speed towards it is
above ``CROSSING_SPEED``; with the guard's ``cut_ins``, a vehicle ahead in a side lane
moving so into the MV's own lane is the MV's leader where it is nearer than the one in
its lane.
"""

from __future__ import annotations

import numpy as np

from mixed_traffic.drivers.observation import CROSSING, MV_OBS_SIZE, SIDES, MVObs
from mixed_traffic.env.neighbours import Neighbours
from mixed_traffic.world.road import Road

EGO_OBS_SIZE = 12
EGO_OBS_NAMES = ("d_fr", "v_fr", "d_fl", "v_fl", "d_rr", "v_rr", "d_rl", "v_rl", "y", "v_x", "steer", "throttle")
REL_SPEED_SCALE = 20.0  # [m/s] relative speeds are divided by this
SPEED_SCALE = 30.0  # [m/s] v_x in [0, SPEED_SCALE] maps to [-1, 1]
MAX_OBS_SPEED = 60.0  # [m/s] upper bound of speeds in an MV observation
EGO = 0  # the ego is vehicle 0 of the world
CROSSING_SPEED = 0.5  # [m/s] a lateral speed above this, towards a lane, is a move into it


def observed_lanes(ego_lane: int, n_lanes: int) -> tuple[int, int | None]:
    """(right, left) lanes of the ego's affordance indicators."""
    if n_lanes == 1:
        return 0, None
    right = min(ego_lane, n_lanes - 2)
    return right, right + 1


def ego_observation(speed, y: float, nb: Neighbours, road: Road, sensing_range: float, steer: float, throttle: float):
    """The 12 indicators; ``speed``: every vehicle's speed, then the obstacles' (0), as floats."""
    return np.array(_indicators(speed, y, nb, road, sensing_range, steer, throttle, EGO), dtype=np.float32)


def shared_observation(speed, y: float, nb: Neighbours, road: Road, sensing_range: float, steer, throttle, vehicle):
    """Vehicle ``vehicle``'s 12 indicators as the ego's are made (``sensing_range``: the ego's), then its kind.

    ``Box(-1, 1, (13,), float32)``: indicators 0..11 as in the table above, 12 the agent's
    kind (0 the ego, 1 an MV), so that one policy can serve both kinds.
    """
    values = _indicators(speed, y, nb, road, sensing_range, steer, throttle, vehicle)
    values.append(0.0 if vehicle == EGO else 1.0)
    return np.array(values, dtype=np.float32)


def _indicators(speed, y, nb, road, sensing_range, steer, throttle, vehicle: int) -> list[float]:
    """Vehicle ``vehicle``'s indicators as floats, clipped to [-1, 1]."""
    ego_speed = speed[vehicle]
    right, left = observed_lanes(nb.lane[vehicle], road.n_lanes)
    obs = [0.0] * EGO_OBS_SIZE
    for offset, who, gaps, sign in (
        (0, nb.front[vehicle], nb.front_gap[vehicle], 1.0),
        (4, nb.rear[vehicle], nb.rear_gap[vehicle], -1.0),
    ):
        for slot, lane in ((offset, right), (offset + 2, left)):
            j = -1 if lane is None else who[lane]
            if j < 0 or gaps[lane] > sensing_range:
                obs[slot] = sign
            else:
                obs[slot] = sign * gaps[lane] / sensing_range
                obs[slot + 1] = (speed[j] - ego_speed) / REL_SPEED_SCALE
    obs[8] = 2.0 * y / road.width - 1.0
    obs[9] = 2.0 * ego_speed / SPEED_SCALE - 1.0
    obs[10] = steer
    obs[11] = throttle
    return [-1.0 if v < -1.0 else 1.0 if v > 1.0 else v for v in obs]


def mv_observation_bounds(road: Road, sensing_range: float) -> tuple[np.ndarray, np.ndarray]:
    low = np.zeros(MV_OBS_SIZE, dtype=np.float32)
    high = np.full(MV_OBS_SIZE, MAX_OBS_SPEED, dtype=np.float32)
    low[MVObs.LANE_OFFSET], high[MVObs.LANE_OFFSET] = -road.lane_width, road.lane_width
    high[MVObs.LANE] = max(road.n_lanes - 1, 1)  # a one-lane road's too: low < high on every axis
    for _, exists, rear_gap, _, front_gap, _ in SIDES.values():
        high[exists] = 1.0
        low[[rear_gap, front_gap]], high[[rear_gap, front_gap]] = -sensing_range, sensing_range
    for gap, _ in CROSSING.values():
        low[gap], high[gap] = -sensing_range, sensing_range
    low[MVObs.LEADER_GAP], high[MVObs.LEADER_GAP] = -sensing_range, sensing_range
    return low, high


_SIDE_STEPS = tuple(step for step, *_ in SIDES.values())  # lane steps of the sides, in MVObs order


def mv_observations(
    speed,
    y,
    x,
    nb: Neighbours,
    road: Road,
    sensing_range: float,
    best_speed,
    bounds,
    vy=None,
    lane_end_horizon=None,
    cut_ins: bool = False,
):
    """(n_mv, MV_OBS_SIZE) float32: row i is vehicle i + 1's view (layout: MVObs).

    ``speed``: every vehicle's speed, then the obstacles' (0); ``y``, ``x``: the
    vehicles'; ``best_speed``: the MVs'; ``vy``: the vehicles' lateral speeds [m/s]
    (without them nobody reads as crossing); ``lane_end_horizon`` [m]: a side lane that
    ends within this ahead reads as absent (default: ``sensing_range``; ``inf``: any lane
    that ends ahead); ``cut_ins`` (the guard's part of that name; needs ``vy``): a side
    lane's leader moving into the MV's lane, nearer than the leader in it, is the MV's
    leader. Rows are built as floats, one MV at a time, then clipped to
    ``bounds`` (from :func:`mv_observation_bounds`) in place, in numpy.
    """
    n_lanes, lane_width, n_vehicles = road.n_lanes, road.lane_width, len(y)
    lane_ends = road.lane_end_xs  # inf where a lane runs on
    endless = [end == np.inf for end in lane_ends]  # a lane that runs on is there whatever the horizon
    horizon = sensing_range if lane_end_horizon is None else lane_end_horizon

    def seen(j: int, gap: float, v_b: float) -> tuple[float, float]:  # nobody: (sensing range, best speed)
        return (gap, speed[j]) if j >= 0 and gap < sensing_range else (sensing_range, v_b)

    values = []  # the rows one after another (numpy reads one flat list faster than a list of rows)
    for i, v_b in enumerate(best_speed, start=1):
        lane = nb.lane[i]
        front, front_gap, rear, rear_gap = nb.front[i], nb.front_gap[i], nb.rear[i], nb.rear_gap[i]
        values += (speed[i], v_b, lane, y[i] - (lane + 0.5) * lane_width)  # road.lane_center
        leader, leader_gap = front[lane], front_gap[lane]
        if cut_ins and vy is not None:  # a side lane's leader coming over counts from when it starts across
            for step in _SIDE_STEPS:
                side = lane + step
                if 0 <= side < n_lanes:
                    j = front[side]
                    if (
                        0 <= j < n_vehicles
                        and vy[j] * step < -CROSSING_SPEED
                        and (leader < 0 or front_gap[side] < leader_gap)
                    ):
                        leader, leader_gap = j, front_gap[side]
        values += seen(leader, leader_gap, v_b)
        for step in _SIDE_STEPS:  # a side lane that is not there, or seen to end, reads as zeros
            side = lane + step
            if 0 <= side < n_lanes and (endless[side] or lane_ends[side] - x[i] > horizon):
                values.append(1.0)
                values += seen(rear[side], rear_gap[side], v_b)
                values += seen(front[side], front_gap[side], v_b)
            else:
                values += (0.0, 0.0, 0.0, 0.0, 0.0)
        for step in _SIDE_STEPS:  # the lane beyond each side lane: its leader, if it moves in
            beyond, j = lane + 2 * step, -1
            if vy is not None and 0 <= beyond < n_lanes:
                j = front[beyond]
                j = j if 0 <= j < n_vehicles and vy[j] * step < -CROSSING_SPEED else -1
            values += seen(j, front_gap[beyond] if j >= 0 else 0.0, v_b)
    # Rounding to float32 first, then clipping to the float32 bounds, gives the same values
    # as clipping first: rounding keeps order, and the bounds are float32 numbers.
    views = np.array(values, dtype=np.float32).reshape(-1, MV_OBS_SIZE)
    low, high = bounds
    np.maximum(views, low, out=views)
    return np.minimum(views, high, out=views)
