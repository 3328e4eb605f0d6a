"""Car following: the Intelligent Driver Model (Treiber et al., 2000)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class IDMParams:
    accel: float = 2.0  # [m/s^2] maximum acceleration
    comfortable_brake: float = 2.0  # [m/s^2]
    min_gap: float = 2.0  # [m] standstill gap
    time_headway: float = 1.5  # [s]
    delta: float = 4.0  # free-road exponent


def idm_acceleration(
    speed: float, best_speed: float, gap: float | None, leader_speed: float, p: IDMParams = IDMParams()
) -> float:
    """[m/s^2] IDM acceleration towards ``best_speed``; ``gap=None`` means a free road.

    A driver whose best speed is 0 wants to stand still: it brakes comfortably to a stop.
    """
    if best_speed <= 0.0:
        return -p.comfortable_brake if speed > 0.0 else 0.0
    # (Clamps are comparisons: every MV calls this once or twice a decision, and a min/max
    # call costs more than the arithmetic.)
    free = 1.0 - ((0.0 if 0.0 > speed else speed) / best_speed) ** p.delta
    if gap is None:
        return p.accel * free
    closing = speed - leader_speed
    dynamic_gap = speed * p.time_headway + speed * closing / (2.0 * math.sqrt(p.accel * p.comfortable_brake))
    desired_gap = p.min_gap + (dynamic_gap if dynamic_gap > 0.0 else 0.0)
    return p.accel * (free - (desired_gap / (0.1 if 0.1 > gap else gap)) ** 2)
