"""Road geometry: a straight road of ``n_lanes`` lanes along +x.

Lanes are numbered from the right (lane 0) to the left; ``y`` grows to the left, so the
lanes span ``0 <= y <= n_lanes * lane_width`` and lane ``k``'s centre is at
``(k + 0.5) * lane_width``. Solid edges stand ``shoulder`` metres beyond the outer lanes.

An outer lane may end (a lane drop, where traffic merges): at ``LaneEnd.x`` a wall
closes it and the road's edge moves in to the next lane line.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from mixed_traffic.common.numeric import clip


@dataclass(frozen=True)
class LaneEnd:
    """An outer lane (0 or the leftmost) that ends at ``x``."""

    lane: int
    x: float  # [m] where the wall across the lane stands


@dataclass(frozen=True)
class Road:
    """A straight road of ``n_lanes`` lanes along +x, lane 0 the rightmost; y grows to the left
    from the right edge of lane 0, so lane ``k`` spans ``k * lane_width <= y < (k + 1) * lane_width``.
    ``lane_ends`` lists the outer lanes that end early (a lane drop)."""

    length: float = 400.0  # [m] the ego's episode ends when it gets here
    n_lanes: int = 2
    lane_width: float = 3.5  # [m]
    shoulder: float = 0.0  # [m] paved margin between the outer lanes and the edge walls
    lane_ends: tuple[LaneEnd, ...] = ()  # outer lanes that end before the road does

    def __post_init__(self):
        if not (self.length > 0 and self.lane_width > 0 and self.n_lanes >= 1 and self.shoulder >= 0):
            raise ValueError(f"Road needs length > 0, lane_width > 0, n_lanes >= 1 and shoulder >= 0; got {self}")
        outer = {0, self.n_lanes - 1} if self.n_lanes > 1 else set()
        lanes = [end.lane for end in self.lane_ends]
        if any(lane not in outer for lane in lanes) or len(set(lanes)) != len(lanes) or len(lanes) >= self.n_lanes:
            raise ValueError(f"only an outer lane of a road of 2+ lanes can end, once; got {self.lane_ends}")

    def lane_end(self, lane: int) -> float:
        """[m] where ``lane`` ends: the wall's x, or inf for a lane that runs to the road's end."""
        return self.lane_end_xs[lane]

    @functools.cached_property
    def lane_end_xs(self) -> tuple[float, ...]:
        """[m] :meth:`lane_end` of every lane, from lane 0 (worked out once: observations read it every decision)."""
        ends = {end.lane: end.x for end in self.lane_ends}
        return tuple(ends.get(lane, float("inf")) for lane in range(self.n_lanes))

    @property
    def width(self) -> float:
        """[m] from the right edge (y = 0) to the left edge."""
        return self.n_lanes * self.lane_width

    def lane_center(self, lane):
        """[m] y of the centre of ``lane`` (int or array)."""
        if type(lane) is int:  # a float without numpy's calls, the same value
            return (lane + 0.5) * self.lane_width
        return (np.asarray(lane) + 0.5) * self.lane_width

    def lane_of(self, y):
        """The lane whose band contains ``y``, clipped to the road's lanes."""
        lane = np.floor(np.asarray(y, dtype=float) / self.lane_width).astype(int)
        lane = clip(lane, 0, self.n_lanes - 1)
        return int(lane) if lane.ndim == 0 else lane
