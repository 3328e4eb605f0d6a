"""Who is ahead of and behind whom, lane by lane.

A vehicle occupies every lane its footprint overlaps, so a car halfway through a lane
change is in both lanes: it becomes the leader of the car behind it in the new lane as
soon as it starts to cross. Gaps are bumper to bumper along x (negative: alongside).
The end of a lane (a lane drop) is a standing obstacle in that lane, so a driver who
approaches it is blocked and has a lane change to decide.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mixed_traffic.world.road import Road

END_LENGTH = 0.2  # [m] the end of a lane, as an obstacle: a thin standing block across the lane


@dataclass(frozen=True)
class Neighbours:
    front: np.ndarray  # (n, n_lanes) index of the nearest vehicle ahead in each lane, -1 if none
    front_gap: np.ndarray  # (n, n_lanes) [m] its gap, inf if none
    rear: np.ndarray  # (n, n_lanes) nearest vehicle behind, -1 if none
    rear_gap: np.ndarray  # (n, n_lanes) [m]
    lane: np.ndarray  # (n,) the lane each vehicle's centre is in


def occupancy(y: np.ndarray, width: np.ndarray, road: Road) -> np.ndarray:
    """(n, n_lanes) True where a vehicle's footprint overlaps a lane's band."""
    lo = (y - width / 2)[:, None]
    hi = (y + width / 2)[:, None]
    edges = np.arange(road.n_lanes + 1) * road.lane_width
    return (hi > edges[None, :-1]) & (lo < edges[None, 1:])


def lane_end_obstacles(road: Road) -> np.ndarray:
    """(m, 4) the ends of lanes as standing obstacles: x, y, length, width [m] of each."""
    return np.array(
        [
            (end.x + END_LENGTH / 2, float(road.lane_center(end.lane)), END_LENGTH, road.lane_width / 2)
            for end in road.lane_ends
        ]
    ).reshape(-1, 4)


def find_neighbours(x, y, length, width, road: Road, obstacles: np.ndarray | None = None) -> Neighbours:
    """Nearest vehicle ahead and behind each vehicle in every lane, in O(n log n).

    ``x, y, length, width``: (n,) arrays. Ties in x are broken by index, so every pair
    is ordered one way; of several at the same x behind a vehicle, the nearest is the one
    of lowest index. ``obstacles``: (m, 4) rows of x, y, length, width (such as
    :func:`lane_end_obstacles`); they are found as neighbours, with indices n..n+m-1
    (their speed is 0), but have no row of their own.

    How: one sort by x gives every vehicle its rank; each lane's occupants, listed by
    (lane, rank), form one sorted array of keys ``lane * N + rank``. A vehicle's leader in
    a lane is the occupant just after its own key there, its follower the one just before
    (:func:`find_neighbours_all_pairs` is the brute-force reference it is tested against).
    """
    n_vehicles = len(x)
    if obstacles is not None and len(obstacles):
        x, y, length, width = (np.concatenate([v, obstacles[:, k]]) for k, v in enumerate((x, y, length, width)))
    n = len(x)
    order = x.argsort(kind="stable")  # (n,) by x, ties by index
    rank = order.argsort()  # (n,) each vehicle's place in that order
    sorted_x = x[order]
    occupied = occupancy(y, width, road)  # (n, lanes)
    # Occupants by (lane, rank), then a sentinel beyond every key so that lookups stay in bounds.
    member_lane, member_rank = np.nonzero(occupied[order].T)
    keys = np.concatenate((member_lane * n + member_rank, [road.n_lanes * n]))  # (members + 1,) ascending
    member_lane = np.concatenate((member_lane, [-1]))
    member = np.concatenate((order[member_rank], [-1]))  # vehicle index of each occupant
    member_rank = np.concatenate((member_rank, [0]))

    lanes = np.arange(road.n_lanes)
    lane_keys = lanes * n  # the first key of each lane
    before = keys.searchsorted(lane_keys + rank[:n_vehicles, None])  # (n_vehicles, lanes): occupants ranked below
    front_pos = before + occupied[:n_vehicles]  # a vehicle in the lane skips itself
    rear_pos = before - 1  # -1: the sentinel, in no lane
    # Behind, at one x, the lowest index is nearest: the first occupant of that x in the lane.
    rear_x_first = sorted_x.searchsorted(sorted_x[member_rank[rear_pos]])  # its rank
    rear_pos = np.where(member_lane[rear_pos] == lanes, keys.searchsorted(lane_keys + rear_x_first), -1)

    # Both neighbours in every lane at once: (n_vehicles, 2 * lanes), ahead then behind.
    pos = np.concatenate((front_pos, rear_pos), axis=1)
    found = member_lane[pos] == np.concatenate((lanes, lanes))
    j = np.where(found, member[pos], -1)
    gap = np.where(found, np.abs(x[j] - x[:n_vehicles, None]) - (length[:n_vehicles, None] + length[j]) / 2, np.inf)
    k = road.n_lanes
    return Neighbours(j[:, :k], gap[:, :k], j[:, k:], gap[:, k:], road.lane_of(y[:n_vehicles]))


def find_neighbours_all_pairs(x, y, length, width, road: Road, obstacles: np.ndarray | None = None) -> Neighbours:
    """The same as :func:`find_neighbours` by comparing every pair, in O(n^2): the reference for tests.

    It takes the nearest by the rounded ``|dx|``, so two vehicles whose x differ by less than
    that rounding tie here (the lower index wins) where the sorted query orders them by x.
    """
    n_vehicles = len(x)
    if obstacles is not None and len(obstacles):
        x, y, length, width = (np.concatenate([v, obstacles[:, k]]) for k, v in enumerate((x, y, length, width)))
    n = len(x)
    dx = x[None, :] - x[:, None]  # (n, n) x_j - x_i
    order = np.arange(n)
    ahead = (dx > 0) | ((dx == 0) & (order[None, :] > order[:, None]))  # j ahead of i
    behind = ~ahead & ~np.eye(n, dtype=bool)
    occupied = occupancy(y, width, road)[None, :, :]  # (1, n, lanes): j in lane k
    gap = np.abs(dx) - (length[:, None] + length[None, :]) / 2  # (n, n)

    rows, lanes = np.arange(n)[:, None], np.arange(road.n_lanes)[None, :]
    distance = np.abs(dx)[:, :, None]

    def nearest(mask):
        key = np.where(mask[:, :, None] & occupied, distance, np.inf)  # (n, n, lanes)
        index = np.argmin(key, axis=1)  # (n, lanes)
        found = np.isfinite(key[rows, index, lanes])
        return np.where(found, index, -1), np.where(found, gap[rows, index], np.inf)

    front, front_gap = nearest(ahead)
    rear, rear_gap = nearest(behind)
    rows = slice(0, n_vehicles)
    return Neighbours(front[rows], front_gap[rows], rear[rows], rear_gap[rows], road.lane_of(y[rows]))
