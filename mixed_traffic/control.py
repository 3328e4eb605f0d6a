"""Low-level control: PID loops that turn a high-level command into steering and throttle.

A command is ``(v_y, a_x)``: a lateral speed in m/s (positive to the left) and a
longitudinal acceleration in m/s^2. Every vehicle, ego or MV, has one
:class:`LowLevelController`, called once per physics step.

- **Longitudinal**: a speed reference integrates ``a_x``; the throttle is the
  feed-forward ``a_x`` plus a PI correction towards the reference.
- **Lateral**: with ``v_y != 0`` the vehicle moves sideways at ``v_y``; with ``v_y = 0``
  it keeps its lane, steering back to the centre of the lane it is in. The desired
  lateral speed becomes a desired heading, and a PD loop on the heading error sets the
  steering angle through the inverse of the bicycle model.

So a lane change is: ``v_y = +-1.8`` until the vehicle is in the new lane, then
``v_y = 0``, and lane keeping centres it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mixed_traffic.world.road import Road
from mixed_traffic.world.vehicle import Vehicle

MIN_STEER_SPEED = 0.5  # [m/s] below this the bicycle inversion uses this speed


@dataclass
class PID:
    kp: float
    ki: float = 0.0
    kd: float = 0.0
    integral_limit: float = 1.0
    _integral: float = 0.0
    _previous: float | None = None

    def __call__(self, error: float, dt: float) -> float:
        self._integral = max(
            -self.integral_limit, min(self.integral_limit, self._integral + error * dt)
        )
        derivative = 0.0 if self._previous is None else (error - self._previous) / dt
        self._previous = error
        return self.kp * error + self.ki * self._integral + self.kd * derivative


@dataclass(frozen=True)
class ControlGains:
    speed_kp: float = 0.5  # [1/s] throttle-accel per m/s of speed error
    speed_ki: float = 0.1
    lane_keep_gain: float = 1.2  # [1/s] lateral speed per metre off the lane centre
    heading_kp: float = 4.0  # [1/s] yaw rate per radian of heading error
    heading_kd: float = 0.05
    max_heading: float = 0.35  # [rad] the steepest heading a lane change asks for
    max_speed_error: float = 2.0  # [m/s] the speed reference stays this close (anti-windup)


class LowLevelController:
    """Turns ``(v_y, a_x)`` commands into one vehicle's ``steer`` and ``throttle``."""

    def __init__(self, vehicle: Vehicle, road: Road, gains: ControlGains = ControlGains()):
        self.vehicle = vehicle
        self.road = road
        self.gains = gains
        self.speed_pid = PID(gains.speed_kp, gains.speed_ki)
        self.heading_pid = PID(gains.heading_kp, kd=gains.heading_kd)
        self.speed_reference = vehicle.speed  # [m/s]

    def lateral_speed_target(self, v_y: float) -> float:
        """[m/s] the commanded lateral speed, or lane keeping's when ``v_y`` is 0."""
        if v_y != 0.0:
            return v_y
        y = self.vehicle.y
        centre = float(self.road.lane_center(self.road.lane_of(y)))
        return self.gains.lane_keep_gain * (centre - y)

    def apply(self, v_y: float, a_x: float, dt: float) -> None:
        vehicle, gains, spec = self.vehicle, self.gains, self.vehicle.spec
        speed = vehicle.speed
        # Longitudinal: follow a speed reference that integrates the commanded a_x.
        ref = min(max(self.speed_reference, speed - gains.max_speed_error), speed + gains.max_speed_error)
        accel = a_x + self.speed_pid(ref - speed, dt)
        self.speed_reference = min(max(ref + a_x * dt, 0.0), spec.max_speed)
        vehicle.throttle = max(-1.0, min(1.0, accel / (spec.accel_max if accel >= 0 else spec.brake_max)))
        # Lateral: desired lateral speed -> desired heading -> yaw rate -> steering angle.
        v_lat = self.lateral_speed_target(v_y)
        steer_speed = max(speed, MIN_STEER_SPEED)
        heading_target = math.atan2(v_lat, steer_speed)
        heading_target = max(-gains.max_heading, min(gains.max_heading, heading_target))
        yaw_rate = self.heading_pid(heading_target - vehicle.heading, dt)
        vehicle.steer = math.atan(yaw_rate * spec.wheelbase / steer_speed)
