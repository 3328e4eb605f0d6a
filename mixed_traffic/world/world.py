"""The pymunk world: a road with solid edges and the vehicles on it.

It knows nothing of agents, drivers or rewards. Vehicles are referred to by their index
in :attr:`World.vehicles`. Contact callbacks only record events; whoever steps the world
reads them from the return value of :meth:`World.step`.

A fresh ``pymunk.Space`` is built for every world: pymunk caches contact impulses, so a
rebuilt space is what makes an episode replay exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymunk

from mixed_traffic.world.road import Road
from mixed_traffic.world.vehicle import Vehicle, VehicleSpec

VEHICLE = 1  # pymunk collision types
EDGE = 2
EDGE_RADIUS = 0.1  # [m] the edges are thin walls along the road, a shoulder beyond the lanes
EDGE_OVERHANG = 200.0  # [m] the edges run on past the road's end and before its start


@dataclass(frozen=True)
class Contact:
    """A contact that began during a step: vehicle ``a`` with vehicle ``b``, or the edge."""

    a: int
    b: int | None  # None: the road edge
    step: int  # the world's step count when it began

    @property
    def off_road(self) -> bool:
        return self.b is None


class World:
    def __init__(self, road: Road):
        self.road = road
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.vehicles: list[Vehicle] = []
        self.steps = 0
        self._index_of: dict[pymunk.Shape, int] = {}
        self._contacts: list[Contact] = []
        self._add_edges()
        self.space.on_collision(VEHICLE, VEHICLE, begin=self._on_vehicles)
        self.space.on_collision(VEHICLE, EDGE, begin=self._on_edge)

    def _add_edges(self) -> None:
        start, end = -EDGE_OVERHANG, self.road.length + EDGE_OVERHANG
        for y in (-self.road.shoulder, self.road.width + self.road.shoulder):
            edge = pymunk.Segment(self.space.static_body, (start, y), (end, y), EDGE_RADIUS)
            edge.collision_type = EDGE
            edge.friction = 0.5
            self.space.add(edge)

    def add_vehicle(
        self, spec: VehicleSpec, x: float, y: float, speed: float, heading: float = 0.0
    ) -> int:
        """Put a vehicle on the road and return its index."""
        vehicle = Vehicle(spec, x, y, speed, heading)
        vehicle.shape.collision_type = VEHICLE
        self.space.add(vehicle.body, vehicle.shape)
        self._index_of[vehicle.shape] = len(self.vehicles)
        self.vehicles.append(vehicle)
        return len(self.vehicles) - 1

    def _on_vehicles(self, arbiter: pymunk.Arbiter, space, data) -> None:
        a, b = sorted(self._index_of[s] for s in arbiter.shapes)
        self._contacts.append(Contact(a, b, self.steps))

    def _on_edge(self, arbiter: pymunk.Arbiter, space, data) -> None:
        shape = next(s for s in arbiter.shapes if s.collision_type == VEHICLE)
        self._contacts.append(Contact(self._index_of[shape], None, self.steps))

    def step(self, dt: float) -> list[Contact]:
        """Advance the physics by ``dt`` seconds; return the contacts that began."""
        for vehicle in self.vehicles:
            vehicle.apply_tyres(dt)
        self._contacts = []
        self.space.step(dt)
        self.steps += 1
        return self._contacts

    def state(self) -> dict[str, np.ndarray]:
        """Arrays over vehicles: x, y, heading, speed, lateral speed, length, width."""
        v = self.vehicles
        return {
            "x": np.fromiter((a.x for a in v), float, len(v)),  # (n,) [m]
            "y": np.fromiter((a.y for a in v), float, len(v)),  # (n,) [m]
            "heading": np.fromiter((a.heading for a in v), float, len(v)),  # (n,) [rad]
            "speed": np.fromiter((a.speed for a in v), float, len(v)),  # (n,) [m/s]
            "lateral_speed": np.fromiter((a.lateral_speed for a in v), float, len(v)),
            "length": np.fromiter((a.spec.length for a in v), float, len(v)),  # (n,) [m]
            "width": np.fromiter((a.spec.width for a in v), float, len(v)),  # (n,) [m]
        }
