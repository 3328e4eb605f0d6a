"""Vehicle bodies: pymunk boxes with ideal-ish tyres and bicycle steering.

Every vehicle has two inputs, ``steer`` (front-wheel angle) and ``throttle`` in [-1, 1].
Before every physics step :func:`tyre_update` turns them into a vehicle's velocity and
force:

- the tyres remove sideways slip, up to what friction allows (so a hard knock can
  still push a car sideways);
- the heading turns as a kinematic bicycle, ``yaw_rate = v tan(steer) / wheelbase``;
- the throttle accelerates (``accel_max``) or brakes (``brake_max``); brakes stop the
  car, they never reverse it; the engine gives nothing beyond ``max_speed``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymunk

GRAVITY = 9.81  # [m/s^2]


@dataclass(frozen=True)
class VehicleSpec:
    length: float = 4.6  # [m]
    width: float = 1.8  # [m]
    mass: float = 1500.0  # [kg]
    wheelbase: float = 2.8  # [m]
    max_steer: float = 0.6  # [rad] the largest front-wheel angle
    accel_max: float = 4.0  # [m/s^2] acceleration at throttle = 1
    brake_max: float = 8.0  # [m/s^2] deceleration at throttle = -1
    tyre_friction: float = 0.9  # lateral friction coefficient of the tyres
    max_speed: float = 40.0  # [m/s]


def make_body(spec: VehicleSpec, x: float, y: float, speed: float, heading: float):
    """A dynamic pymunk body with a box shape, moving at ``speed`` along ``heading``."""
    body = pymunk.Body(spec.mass, pymunk.moment_for_box(spec.mass, (spec.length, spec.width)))
    body.position = (x, y)
    body.angle = heading
    body.velocity = (speed * math.cos(heading), speed * math.sin(heading))
    shape = pymunk.Poly.create_box(body, (spec.length, spec.width))
    shape.friction = 0.5
    shape.elasticity = 0.0
    return body, shape


def tyre_update(spec: VehicleSpec, cos_h, sin_h, v_long, vx, vy, steer, throttle, dt: float):
    """One vehicle's velocity, yaw rate and force for this step, from floats.

    ``cos_h, sin_h``: of its heading; ``v_long``: its speed along the heading (the world
    has them from reading its state). Returns ``(vx, vy, yaw_rate, fx, fy)`` in the world frame.
    """
    v_lat = vy * cos_h - vx * sin_h
    # Tyres: cancel sideways slip, as far as friction allows in one step.
    max_slip_change = spec.tyre_friction * GRAVITY * dt
    v_lat = v_lat - min(max(v_lat, -max_slip_change), max_slip_change)
    # Engine and brakes: never reverse, never beyond the top speed.
    throttle = min(max(throttle, -1.0), 1.0)
    accel = throttle * (spec.accel_max if throttle >= 0.0 else spec.brake_max)
    v_long_ahead = max(v_long, 0.0)
    accel = min(max(accel, -v_long_ahead / dt), (spec.max_speed - v_long) / dt)
    # Steering: a kinematic bicycle.
    yaw_rate = v_long_ahead * math.tan(min(max(steer, -spec.max_steer), spec.max_steer)) / spec.wheelbase
    force = spec.mass * accel
    return (
        v_long_ahead * cos_h - v_lat * sin_h,
        v_long_ahead * sin_h + v_lat * cos_h,
        yaw_rate,
        force * cos_h,
        force * sin_h,
    )
