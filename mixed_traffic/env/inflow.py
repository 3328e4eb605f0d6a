"""Traffic that enters during the episode: Poisson streams, drawn at reset.

Each stream of the scenario (``[[inflow]]``) sends vehicles into one lane at a mean
``rate`` (vehicles per hour): the arrival times, and each vehicle's speed, best speed
and driver, are drawn at reset from the episode's generator, so a seed fixes them. A
vehicle whose time has come enters at the next decision where the lane is clear around
the entry point: ``min_gap`` metres to the vehicle behind and ahead, plus two seconds
of any speed it has over the one ahead. Until then it waits, and so does the stream
behind it. A stream sends at most ``slots`` vehicles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mixed_traffic.drivers.regret import RegretParams
from mixed_traffic.env.neighbours import occupancy
from mixed_traffic.scenarios.distributions import draw
from mixed_traffic.scenarios.model import Scenario

CLOSING_HEADWAY = 2.0  # [s] extra gap ahead per m/s the entering vehicle is faster than its leader


@dataclass(frozen=True)
class Arrival:
    time: float  # [s] when it wants to enter
    name: str  # its agent name
    lane: int
    x: float  # [m] centre at entry
    speed: float  # [m/s]
    best_speed: float  # [m/s]
    driver: RegretParams
    min_gap: float  # [m]


def schedule(scenario: Scenario, rng: np.random.Generator) -> list[Arrival]:
    """Every stream's arrivals within the time limit, stream by stream."""
    arrivals = []
    for stream in scenario.inflow:
        mean_gap = 3600.0 / stream.rate  # [s]
        time = 0.0
        for name in stream.agent_names:
            time += float(rng.exponential(mean_gap))
            if time > scenario.time_limit:
                break
            speed, best_speed = float(draw(stream.speed, rng)), float(draw(stream.best_speed, rng))
            driver = draw(stream.driver, rng)
            arrivals.append(Arrival(time, name, stream.lane, stream.x, speed, best_speed, driver, stream.min_gap))
    return arrivals


class InflowQueue:
    """The arrivals still to enter; :meth:`admit` lets in those whose time has come and whose lane is clear."""

    def __init__(self, arrivals: list[Arrival]):
        self.pending = sorted(arrivals, key=lambda a: a.time)

    def due(self, time: float) -> bool:
        """Whether an arrival's time has come (it may still wait for its lane to clear)."""
        return bool(self.pending) and self.pending[0].time <= time

    def admit(self, time: float, state, road, length: float) -> list[Arrival]:
        """The arrivals that enter now (at most one per lane); ``length`` [m] is theirs."""
        if not self.due(time):
            return []
        in_lane = occupancy(state.y, state.width, road)  # (n, lanes)
        admitted, waiting_lanes = [], set()
        for arrival in self.pending:
            if arrival.time > time:
                break
            if arrival.lane in waiting_lanes:
                continue
            waiting_lanes.add(arrival.lane)  # one per lane; the rest of the stream waits behind it
            if self._clear(arrival, state, in_lane[:, arrival.lane], length):
                admitted.append(arrival)
        for arrival in admitted:
            self.pending.remove(arrival)
        return admitted

    @staticmethod
    def _clear(arrival: Arrival, state, in_lane: np.ndarray, length: float) -> bool:
        dx = state.x[in_lane] - arrival.x
        gap = np.abs(dx) - (state.length[in_lane] + length) / 2  # [m] bumper to bumper
        ahead = dx >= 0
        needed = arrival.min_gap + np.where(
            ahead, np.maximum(arrival.speed - state.speed[in_lane], 0.0) * CLOSING_HEADWAY, 0.0
        )
        return bool(np.all(gap >= needed))
