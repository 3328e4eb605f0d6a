"""Low-level control: PID loops that turn high-level commands into steering and throttle.

A command is ``(v_y, a_x)``: a lateral speed in m/s (positive to the left) and a
longitudinal acceleration in m/s^2. :class:`LowLevelController` runs the loops of every
vehicle of a world at once, once per physics step, on (n,) arrays.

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

from dataclasses import dataclass

import numpy as np

from mixed_traffic.numeric import clip
from mixed_traffic.world.world import World

MIN_STEER_SPEED = 0.5  # [m/s] below this the bicycle inversion uses this speed


class PID:
    """PID loops on (n,) error arrays, with a clamped integral (anti-windup).

    A term whose gain is 0 is not computed (its integral stays 0): these loops run at
    every physics step, where each numpy call on a few vehicles costs more than its sums.
    """

    def __init__(self, n: int, kp: float, ki: float = 0.0, kd: float = 0.0, integral_limit: float = 1.0):
        self.kp, self.ki, self.kd, self.integral_limit = kp, ki, kd, integral_limit
        self.integral = np.zeros(n)
        self.previous: np.ndarray | None = None

    def __call__(self, error: np.ndarray, dt: float) -> np.ndarray:
        out = self.kp * error
        if self.ki:
            self.integral = clip(self.integral + error * dt, -self.integral_limit, self.integral_limit)
            out = out + self.ki * self.integral
        if self.kd:
            if self.previous is not None:
                out = out + self.kd * ((error - self.previous) / dt)
            self.previous = error
        return out


@dataclass(frozen=True)
class ControlGains:
    speed_kp: float = 0.5  # [1/s] acceleration per m/s of speed error
    speed_ki: float = 0.1  # [1/s^2]
    lane_keep_gain: float = 1.2  # [1/s] lateral speed per metre off the lane centre
    heading_kp: float = 4.0  # [1/s] yaw rate per radian of heading error
    heading_kd: float = 0.05
    max_heading: float = 0.35  # [rad] the steepest heading a lane change asks for
    max_speed_error: float = 2.0  # [m/s] the speed reference stays this close (anti-windup)


class LowLevelController:
    """Turns every vehicle's ``(v_y, a_x)`` command into the world's ``steer`` and ``throttle``."""

    def __init__(self, world: World, gains: ControlGains = ControlGains()):
        self.world = world
        self.gains = gains
        n = world.n_vehicles
        self.speed_pid = PID(n, gains.speed_kp, gains.speed_ki)
        self.heading_pid = PID(n, gains.heading_kp, kd=gains.heading_kd)
        self.speed_reference = world.state().speed.copy()  # (n,) [m/s]

    def add_vehicle(self, speed: float) -> None:
        """Grow the loops by one vehicle (the world's newest), starting at ``speed`` [m/s]."""
        for pid in (self.speed_pid, self.heading_pid):
            pid.integral = np.append(pid.integral, 0.0)
            if pid.previous is not None:
                pid.previous = np.append(pid.previous, 0.0)
        self.speed_reference = np.append(self.speed_reference, speed)

    def lateral_speed_target(self, y: np.ndarray, v_y: np.ndarray) -> np.ndarray:
        """[m/s] the commanded lateral speed, or lane keeping's where ``v_y`` is 0."""
        road = self.world.road
        lane = clip(np.floor(y / road.lane_width), 0, road.n_lanes - 1)  # road.lane_of, as floats
        centre = (lane + 0.5) * road.lane_width  # road.lane_center
        return np.where(v_y != 0.0, v_y, self.gains.lane_keep_gain * (centre - y))

    def apply(self, v_y: np.ndarray, a_x: np.ndarray, dt: float) -> None:
        world, gains, spec = self.world, self.gains, self.world.spec_arrays
        state = world.state()
        speed = state.speed
        # Longitudinal: follow a speed reference that integrates the commanded a_x.
        ref = clip(self.speed_reference, speed - gains.max_speed_error, speed + gains.max_speed_error)
        accel = a_x + self.speed_pid(ref - speed, dt)
        self.speed_reference = clip(ref + a_x * dt, 0.0, spec.max_speed)
        world.throttle = clip(accel / np.where(accel >= 0.0, spec.accel_max, spec.brake_max), -1.0, 1.0)
        # Lateral: desired lateral speed -> desired heading -> yaw rate -> steering angle.
        steer_speed = np.maximum(speed, MIN_STEER_SPEED)
        heading_target = np.arctan2(self.lateral_speed_target(state.y, v_y), steer_speed)
        heading_target = clip(heading_target, -gains.max_heading, gains.max_heading)
        yaw_rate = self.heading_pid(heading_target - state.heading, dt)
        world.steer = np.arctan(yaw_rate * spec.wheelbase / steer_speed)
