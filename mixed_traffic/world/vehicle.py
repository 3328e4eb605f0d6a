"""One vehicle's body: a pymunk box with ideal-ish tyres and bicycle steering.

The env never touches pymunk directly: it sets ``steer`` and ``throttle`` and reads the
kinematic state. Before every physics step :meth:`Vehicle.apply_tyres` turns those two
inputs into forces and velocities:

- the tyres remove sideways slip, up to what friction allows (so a hard knock can
  still push a car sideways);
- the heading turns as a kinematic bicycle, ``yaw_rate = v tan(steer) / wheelbase``;
- the throttle in [-1, 1] accelerates (``accel_max``) or brakes (``brake_max``); brakes
  stop the car, they never reverse it.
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
    max_steer: float = 0.6  # [rad] steering angle at |steer| = 1
    accel_max: float = 4.0  # [m/s^2] acceleration at throttle = 1
    brake_max: float = 8.0  # [m/s^2] deceleration at throttle = -1
    tyre_friction: float = 0.9  # lateral friction coefficient of the tyres
    max_speed: float = 40.0  # [m/s] the engine gives no more


class Vehicle:
    """A pymunk body and box shape, with the two inputs a driver has."""

    def __init__(self, spec: VehicleSpec, x: float, y: float, speed: float, heading: float = 0.0):
        self.spec = spec
        moment = pymunk.moment_for_box(spec.mass, (spec.length, spec.width))
        self.body = pymunk.Body(spec.mass, moment)
        self.body.position = (x, y)
        self.body.angle = heading
        self.body.velocity = (speed * math.cos(heading), speed * math.sin(heading))
        self.shape = pymunk.Poly.create_box(self.body, (spec.length, spec.width))
        self.shape.friction = 0.5
        self.shape.elasticity = 0.0
        self.steer = 0.0  # [rad] front-wheel angle
        self.throttle = 0.0  # in [-1, 1]; negative brakes

    @property
    def x(self) -> float:
        return self.body.position.x

    @property
    def y(self) -> float:
        return self.body.position.y

    @property
    def heading(self) -> float:
        return self.body.angle

    @property
    def speed(self) -> float:
        """[m/s] longitudinal speed, along the heading."""
        vx, vy = self.body.velocity
        return vx * math.cos(self.body.angle) + vy * math.sin(self.body.angle)

    @property
    def lateral_speed(self) -> float:
        """[m/s] speed along +y in the world frame."""
        return self.body.velocity.y

    def apply_tyres(self, dt: float) -> None:
        """Set this step's force and yaw rate from ``steer`` and ``throttle``."""
        spec = self.spec
        cos_h, sin_h = math.cos(self.body.angle), math.sin(self.body.angle)
        vx, vy = self.body.velocity
        v_long = vx * cos_h + vy * sin_h
        v_lat = -vx * sin_h + vy * cos_h
        # Tyres: cancel sideways slip, as far as friction allows in one step.
        max_slip_change = spec.tyre_friction * GRAVITY * dt
        v_lat -= max(-max_slip_change, min(max_slip_change, v_lat))
        # Engine and brakes: never reverse, never beyond the top speed.
        throttle = max(-1.0, min(1.0, self.throttle))
        accel = throttle * (spec.accel_max if throttle >= 0 else spec.brake_max)
        accel = max(-max(v_long, 0.0) / dt, min(accel, (spec.max_speed - v_long) / dt))
        v_long = max(v_long, 0.0)
        self.body.velocity = (v_long * cos_h - v_lat * sin_h, v_long * sin_h + v_lat * cos_h)
        self.body.force = (spec.mass * accel * cos_h, spec.mass * accel * sin_h)
        # Steering: a kinematic bicycle.
        steer = max(-spec.max_steer, min(spec.max_steer, self.steer))
        self.body.angular_velocity = v_long * math.tan(steer) / spec.wheelbase
