"""The pymunk world: a road with solid edges and the vehicles on it.

It knows nothing of agents, drivers or rewards. Vehicles are referred to by their index,
in the order they were added. Every vehicle's inputs are the arrays :attr:`World.steer`
and :attr:`World.throttle`; its state is read, for all vehicles at once, with
:meth:`World.state` (pymunk's batch API, so the cost barely grows with traffic).
Contact callbacks only record events; :meth:`World.step` returns them.

A fresh ``pymunk.Space`` is built for every world: pymunk caches contact impulses, so a
rebuilt space is what makes an episode replay exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymunk
from pymunk.batch import BodyFields, Buffer, get_space_bodies, set_space_bodies

from mixed_traffic.world.road import Road
from mixed_traffic.world.vehicle import SpecArrays, VehicleSpec, make_body, tyre_update

VEHICLE = 1  # pymunk collision types
EDGE = 2
EDGE_RADIUS = 0.1  # [m] the edges are thin walls along the road, a shoulder beyond the lanes
EDGE_OVERHANG = 200.0  # [m] the edges run on past the road's end and before its start
_READ = BodyFields.BODY_ID | BodyFields.ANGLE | BodyFields.POSITION | BodyFields.VELOCITY
_WRITE = BodyFields.VELOCITY | BodyFields.ANGULAR_VELOCITY | BodyFields.FORCE


@dataclass(frozen=True)
class Contact:
    """A contact that began during a step: vehicle ``a`` with vehicle ``b`` (a < b), or the edge."""

    a: int
    b: int | None  # None: the road edge
    step: int  # the world's step count when it began

    @property
    def off_road(self) -> bool:
        return self.b is None


@dataclass(frozen=True)
class VehicleState:
    """Every vehicle's kinematic state, as (n,) arrays."""

    x: np.ndarray  # [m]
    y: np.ndarray  # [m]
    heading: np.ndarray  # [rad]
    vx: np.ndarray  # [m/s] world frame
    vy: np.ndarray  # [m/s] world frame, the lateral speed
    speed: np.ndarray  # [m/s] along the heading
    length: np.ndarray  # [m]
    width: np.ndarray  # [m]


class World:
    def __init__(self, road: Road):
        self.road = road
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.specs: list[VehicleSpec] = []
        self.steer = np.zeros(0)  # (n,) [rad] front-wheel angles
        self.throttle = np.zeros(0)  # (n,) in [-1, 1]; negative brakes
        self.steps = 0
        self._bodies: list[pymunk.Body] = []
        self._index_of: dict[pymunk.Shape, int] = {}
        self._contacts: list[Contact] = []
        self._state: VehicleState | None = None
        self._native_order: np.ndarray | None = None  # vehicle index of each body, pymunk's order
        self._body_ids: np.ndarray | None = None
        self._read, self._write = Buffer(), Buffer()
        self._add_edges()
        self.space.on_collision(VEHICLE, VEHICLE, begin=self._on_vehicles)
        self.space.on_collision(VEHICLE, EDGE, begin=self._on_edge)

    def _add_edges(self) -> None:
        """An edge wall along each side; where an outer lane ends, a wall across it and the edge moves in."""
        road = self.road
        start, end = -EDGE_OVERHANG, road.length + EDGE_OVERHANG
        for lane, outer, inner in (
            (0, -road.shoulder, road.lane_width),
            (road.n_lanes - 1, road.width + road.shoulder, road.width - road.lane_width),
        ):
            x_end = road.lane_end(lane)
            if x_end > road.length:
                self._add_wall((start, outer), (end, outer))
                continue
            self._add_wall((start, outer), (x_end, outer))
            self._add_wall((x_end, outer), (x_end, inner))
            self._add_wall((x_end, inner), (end, inner))

    def _add_wall(self, a: tuple[float, float], b: tuple[float, float]) -> None:
        edge = pymunk.Segment(self.space.static_body, a, b, EDGE_RADIUS)
        edge.collision_type = EDGE
        edge.friction = 0.5
        self.space.add(edge)

    @property
    def n_vehicles(self) -> int:
        return len(self.specs)

    def add_vehicle(self, spec: VehicleSpec, x: float, y: float, speed: float, heading: float = 0.0) -> int:
        """Put a vehicle on the road and return its index."""
        body, shape = make_body(spec, x, y, speed, heading)
        shape.collision_type = VEHICLE
        self.space.add(body, shape)
        index = len(self.specs)
        self._index_of[shape] = index
        self._bodies.append(body)
        self.specs.append(spec)
        self.spec_arrays = SpecArrays(self.specs)
        self.steer = np.append(self.steer, 0.0)
        self.throttle = np.append(self.throttle, 0.0)
        self._state = self._native_order = None
        return index

    def _on_vehicles(self, arbiter: pymunk.Arbiter, space, data) -> None:
        a, b = sorted(self._index_of[s] for s in arbiter.shapes)
        self._contacts.append(Contact(a, b, self.steps))

    def _on_edge(self, arbiter: pymunk.Arbiter, space, data) -> None:
        shape = next(s for s in arbiter.shapes if s.collision_type == VEHICLE)
        self._contacts.append(Contact(self._index_of[shape], None, self.steps))

    def state(self) -> VehicleState:
        """The state now (read once per step, then cached)."""
        if self._state is None:
            self._read.clear()
            get_space_bodies(self.space, _READ, self._read)
            ids = np.frombuffer(self._read.int_buf(), dtype=np.int64)
            if self._native_order is None or not np.array_equal(ids, self._body_ids):
                self._learn_native_order(ids)
            records = np.frombuffer(self._read.float_buf(), dtype=np.float64).reshape(-1, 5)
            record = np.empty((self.n_vehicles, 5))
            record[self._native_order] = records[self._is_vehicle]
            heading, x, y, vx, vy = record.T
            speed = vx * np.cos(heading) + vy * np.sin(heading)
            sa = self.spec_arrays
            self._state = VehicleState(x, y, heading, vx, vy, speed, sa.length, sa.width)
        return self._state

    def _learn_native_order(self, ids: np.ndarray) -> None:
        """Map pymunk's body order (which includes the static body) to vehicle indices."""
        position = {body.id: i for i, body in enumerate(self._bodies)}
        self._is_vehicle = np.array([i in position for i in ids.tolist()], dtype=bool)
        self._native_order = np.array([position[i] for i in ids.tolist() if i in position], dtype=np.intp)
        self._body_ids = ids.copy()

    def step(self, dt: float) -> list[Contact]:
        """Advance the physics by ``dt`` seconds; return the contacts that began."""
        s = self.state()
        vx, vy, yaw_rate, fx, fy = tyre_update(s.heading, s.vx, s.vy, self.steer, self.throttle, self.spec_arrays, dt)
        record = np.zeros((len(self._is_vehicle), 5))  # the static body's record is ignored
        record[self._is_vehicle] = np.stack([vx, vy, yaw_rate, fx, fy], axis=1)[self._native_order]
        self._write.set_float_buf(record.ravel())
        set_space_bodies(self.space, _WRITE, self._write)
        self._contacts = []
        self.space.step(dt)
        self.steps += 1
        self._state = None
        return self._contacts

    def corners(self, index: int) -> list[tuple[float, float]]:
        """[m] the four corners of a vehicle's footprint, in world coordinates."""
        body, shape = self._bodies[index], next(iter(self._bodies[index].shapes))
        return [tuple(body.local_to_world(v)) for v in shape.get_vertices()]
