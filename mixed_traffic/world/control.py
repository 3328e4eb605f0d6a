"""Low-level control: PID loops that turn high-level commands into steering and throttle.

A command is ``(v_y, a_x)``: a lateral speed in m/s (positive to the left) and a
longitudinal acceleration in m/s^2. :class:`LowLevelController` runs the loops of every
vehicle of a world once per physics step, vehicle by vehicle on plain floats (as the
world's tyre update does; see :mod:`mixed_traffic.world.world` for why).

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

from mixed_traffic.world.world import World

MIN_STEER_SPEED = 0.5  # [m/s] below this the bicycle inversion uses this speed


@dataclass(frozen=True)
class ControlGains:
    speed_kp: float = 0.5  # [1/s] acceleration per m/s of speed error
    speed_ki: float = 0.1  # [1/s^2]
    lane_keep_gain: float = 1.2  # [1/s] lateral speed per metre off the lane centre
    heading_kp: float = 4.0  # [1/s] yaw rate per radian of heading error
    heading_kd: float = 0.05
    max_heading: float = 0.35  # [rad] the steepest heading a lane change asks for
    max_speed_error: float = 2.0  # [m/s] the speed reference stays this close (anti-windup)
    integral_limit: float = 1.0  # [m/s * s] the speed loop's integral stays within this


class LowLevelController:
    """Turns every vehicle's ``(v_y, a_x)`` command into the world's ``steer`` and ``throttle``.

    Per vehicle: a PI loop on speed (its integral clamped: anti-windup) and a PD loop on
    heading (no derivative at the very first step, which has no previous error).
    """

    def __init__(self, world: World, gains: ControlGains = ControlGains()):
        self.world = world
        self.gains = gains
        self.speed_reference = list(world.kinematics().speed)  # [m/s]
        self.speed_integral = [0.0] * world.n_vehicles  # of the speed error [m/s * s]
        self.heading_error: list[float] | None = None  # the previous step's [rad], for the D term

    def add_vehicle(self, speed: float) -> None:
        """Grow the loops by one vehicle (the world's newest), starting at ``speed`` [m/s]."""
        self.speed_reference.append(speed)
        self.speed_integral.append(0.0)
        if self.heading_error is not None:
            self.heading_error.append(0.0)

    def apply(self, v_y, a_x, dt: float) -> None:
        """Set every vehicle's steering and throttle from its command; ``v_y``, ``a_x``: one float each."""
        world, g = self.world, self.gains
        lane_width, top_lane = world.road.lane_width, world.road.n_lanes - 1
        max_error, limit, kp, ki = g.max_speed_error, g.integral_limit, g.speed_kp, g.speed_ki
        keep_gain, max_heading, heading_kp, heading_kd = g.lane_keep_gain, g.max_heading, g.heading_kp, g.heading_kd
        k = world.kinematics()
        first = self.heading_error is None
        previous = k.speed if first else self.heading_error  # (unused at the first step)
        references, integrals, errors, steers, throttles = [], [], [], [], []
        for spec, vy_cmd, ax, ref, integral, prev, speed, y, heading in zip(
            world.specs,
            v_y,
            a_x,
            self.speed_reference,
            self.speed_integral,
            previous,
            k.speed,
            k.y,
            k.heading,
            strict=True,
        ):
            # (Clamps are comparisons: min/max calls cost more than this arithmetic, same values.)
            # Longitudinal: follow a speed reference that integrates the commanded a_x.
            low, high = speed - max_error, speed + max_error
            ref = low if low > ref else ref
            ref = high if high < ref else ref
            error = ref - speed
            integral = integral + error * dt
            integral = -limit if -limit > integral else limit if limit < integral else integral
            accel = ax + (kp * error + ki * integral)
            ref = ref + ax * dt
            ref = 0.0 if 0.0 > ref else ref
            references.append(spec.max_speed if spec.max_speed < ref else ref)
            integrals.append(integral)
            pedal = accel / (spec.accel_max if accel >= 0.0 else spec.brake_max)
            throttles.append(-1.0 if -1.0 > pedal else 1.0 if 1.0 < pedal else pedal)
            # Lateral: desired lateral speed -> desired heading -> yaw rate -> steering angle.
            if vy_cmd == 0.0:  # lane keeping: back to the centre of the lane the vehicle is in
                lane = math.floor(y / lane_width)
                lane = 0 if 0 > lane else top_lane if top_lane < lane else lane
                vy_cmd = keep_gain * ((lane + 0.5) * lane_width - y)
            steer_speed = MIN_STEER_SPEED if MIN_STEER_SPEED > speed else speed
            wanted = math.atan2(vy_cmd, steer_speed)
            wanted = -max_heading if -max_heading > wanted else max_heading if max_heading < wanted else wanted
            error = wanted - heading
            yaw_rate = heading_kp * error if first else heading_kp * error + heading_kd * ((error - prev) / dt)
            errors.append(error)
            steers.append(math.atan(yaw_rate * spec.wheelbase / steer_speed))
        self.speed_reference, self.speed_integral, self.heading_error = references, integrals, errors
        world.steer, world.throttle = steers, throttles
