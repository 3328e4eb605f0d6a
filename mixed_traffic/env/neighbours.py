"""Who is ahead of and behind whom, lane by lane.

A vehicle occupies every lane its footprint overlaps, so a car halfway through a lane
change is in both lanes: it becomes the leader of the car behind it in the new lane as
soon as it starts to cross. Gaps are bumper to bumper along x (negative: alongside).
The end of a lane (a lane drop) is a standing obstacle in that lane, so a driver who
approaches it is blocked and has a lane change to decide.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mixed_traffic.world.road import Road

END_LENGTH = 0.2  # [m] the end of a lane, as an obstacle: a thin standing block across the lane


@dataclass(frozen=True)
class Neighbours:
    """Lists, row i for vehicle i: ``front[i][k]`` is vehicle i's leader in lane k."""

    front: list[list[int]]  # (n, n_lanes) index of the nearest vehicle ahead in each lane, -1 if none
    front_gap: list[list[float]]  # (n, n_lanes) [m] its gap, inf if none
    rear: list[list[int]]  # (n, n_lanes) nearest vehicle behind, -1 if none
    rear_gap: list[list[float]]  # (n, n_lanes) [m]
    lane: list[int]  # (n,) the lane each vehicle's centre is in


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


def find_neighbours(x, y, length, width, road: Road, obstacles=()) -> Neighbours:
    """Nearest vehicle ahead and behind each vehicle in every lane, in O(n log n).

    ``x, y, length, width``: one float per vehicle (lists or arrays). Ties in x are broken
    by index, so every pair is ordered one way; of several at the same x behind a
    vehicle, the nearest is the one of lowest index. ``obstacles``: rows of x, y, length,
    width (such as :func:`lane_end_obstacles`); they are found as neighbours, with
    indices n..n+m-1 (their speed is 0), but have no row of their own.

    How: one sort by x; a sweep from the back keeps, for every lane, the last occupant
    passed (each vehicle's follower there), a sweep from the front the next one (its
    leader): O(n x lanes) after the sort. :func:`find_neighbours_all_pairs` is the
    brute-force reference it is tested against.
    """
    n_vehicles, n_lanes, lane_width = len(x), road.n_lanes, road.lane_width
    x, y, length, width = list(x), list(y), list(length), list(width)
    for row in obstacles:
        for column, value in zip((x, y, length, width), row, strict=True):
            column.append(float(value))
    lanes = range(n_lanes)
    edges = [k * lane_width for k in range(n_lanes + 1)]
    occupied = []  # the lanes each footprint overlaps
    for y_i, w_i in zip(y, width, strict=True):
        top, bottom = y_i + w_i / 2, y_i - w_i / 2
        occupied.append([k for k in lanes if top > edges[k] and bottom < edges[k + 1]])
    order = sorted(range(len(x)), key=x.__getitem__)  # stable: ties by index
    no_one = [-1] * n_lanes
    rear, nearest = [no_one] * n_vehicles, list(no_one)
    for i in order:  # from the back
        if i < n_vehicles:
            rear[i] = list(nearest)
        for k in occupied[i]:
            j = nearest[k]
            if j < 0 or x[j] != x[i]:  # of a run at one x the first, lowest index, stays nearest
                nearest[k] = i
    front, nearest = [no_one] * n_vehicles, list(no_one)
    for i in reversed(order):  # from the front
        if i < n_vehicles:
            front[i] = list(nearest)
        for k in occupied[i]:
            nearest[k] = i

    inf, top_lane = math.inf, n_lanes - 1
    front_gap, rear_gap, lane = [], [], []
    for i in range(n_vehicles):  # gaps bumper to bumper along x
        x_i, length_i = x[i], length[i]
        front_gap.append([abs(x[j] - x_i) - (length_i + length[j]) / 2 if j >= 0 else inf for j in front[i]])
        rear_gap.append([abs(x[j] - x_i) - (length_i + length[j]) / 2 if j >= 0 else inf for j in rear[i]])
        k = math.floor(y[i] / lane_width)  # road.lane_of
        lane.append(0 if 0 > k else top_lane if top_lane < k else k)
    return Neighbours(front, front_gap, rear, rear_gap, lane)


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
