"""Vehicle bodies: pymunk boxes with ideal-ish tyres and bicycle steering.

Every vehicle has two inputs, ``steer`` (front-wheel angle) and ``throttle`` in [-1, 1].
Before every physics step :func:`tyre_updates` turns them into a vehicle's velocity and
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


def tyre_updates(specs, cos_h, sin_h, v_long, vx, vy, steer, throttle, dt: float) -> list[float]:
    """Every vehicle's velocity, yaw rate and force for this step, from lists of floats.

    One entry per vehicle in each list: its spec, the cos and sin of its heading, its
    speed along the heading (the world has them from reading its state), its world-frame
    velocity and its inputs. Returns ``vx, vy, yaw_rate, fx, fy`` in the world frame for
    each vehicle in turn: 5 floats a vehicle, what the world writes to pymunk.
    (Clamps are written as comparisons: ``min``/``max`` calls cost more than the
    arithmetic here, and give the same values.)
    """
    out: list[float] = []
    for spec, c, s, v, vx_i, vy_i, angle, pedal in zip(
        specs, cos_h, sin_h, v_long, vx, vy, steer, throttle, strict=True
    ):
        v_lat = vy_i * c - vx_i * s
        # Tyres: cancel sideways slip, as far as friction allows in one step.
        slip = spec.tyre_friction * GRAVITY * dt
        v_lat = v_lat - (-slip if v_lat < -slip else slip if v_lat > slip else v_lat)
        # Engine and brakes: never reverse, never beyond the top speed.
        pedal = -1.0 if pedal < -1.0 else 1.0 if pedal > 1.0 else pedal
        accel = pedal * (spec.accel_max if pedal >= 0.0 else spec.brake_max)
        v_ahead = 0.0 if v < 0.0 else v
        low, high = -v_ahead / dt, (spec.max_speed - v) / dt
        accel = low if accel < low else accel
        accel = high if high < accel else accel
        # Steering: a kinematic bicycle.
        limit = spec.max_steer
        angle = -limit if angle < -limit else limit if angle > limit else angle
        yaw_rate = v_ahead * math.tan(angle) / spec.wheelbase
        force = spec.mass * accel
        out += (v_ahead * c - v_lat * s, v_ahead * s + v_lat * c, yaw_rate, force * c, force * s)
    return out
