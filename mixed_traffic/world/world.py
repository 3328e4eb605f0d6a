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

import gc
import weakref
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pymunk
from pymunk._chipmunk_cffi import ffi, lib
from pymunk.batch import BodyFields, Buffer, get_space_bodies, set_space_bodies

from mixed_traffic.world.road import Road
from mixed_traffic.world.vehicle import SpecArrays, VehicleSpec, make_body, tyre_update

VEHICLE = 1  # pymunk collision types
EDGE = 2
EDGE_RADIUS = 0.1  # [m] the edges are thin walls along the road, a shoulder beyond the lanes
EDGE_OVERHANG = 200.0  # [m] the edges run on past the road's end and before its start
_READ = BodyFields.ANGLE | BodyFields.POSITION | BodyFields.VELOCITY  # 5 floats a body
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


class VehicleState(NamedTuple):
    """Every vehicle's kinematic state, as (n,) arrays.

    A NamedTuple rather than a frozen dataclass: it is built at every physics step, and
    builds four times faster.
    """

    x: np.ndarray  # [m]
    y: np.ndarray  # [m]
    heading: np.ndarray  # [rad]
    vx: np.ndarray  # [m/s] world frame
    vy: np.ndarray  # [m/s] world frame, the lateral speed
    speed: np.ndarray  # [m/s] along the heading
    length: np.ndarray  # [m]
    width: np.ndarray  # [m]


_spaces: weakref.WeakSet[pymunk.Space] = weakref.WeakSet()  # every space not yet freed, dead or alive
_COLLECT_AT_LEAST = 16  # spaces; see _collect_dead_spaces
_collect_at = _COLLECT_AT_LEAST


def _collect_dead_spaces() -> None:
    """Run a full garbage collection once the spaces not yet freed have doubled since the last.

    Every pymunk Body, Shape and CollisionHandler holds a cffi handle to itself, so a dropped
    world is freed only by a full collection, which Python runs by its count of objects: it
    does not see the native memory behind them (about 330 kB a dropped dense-highway world
    after 30 steps: chipmunk's contact buffers, pools and spatial index). Resident memory
    grew 5 kB a reset over 4,000 resets; a full collection takes about 12 ms (a reset 6 ms),
    so one every 16 or more worlds, not every reset.
    """
    global _collect_at
    if len(_spaces) >= _collect_at:
        gc.collect()
        _collect_at = max(_COLLECT_AT_LEAST, 2 * len(_spaces))


class _FreedBuffer(Buffer):
    """A ``pymunk.batch.Buffer`` whose C arrays are freed with it.

    pymunk 7.4's Buffer allocates a float and an int array in C and never frees them: a
    World leaked about 1.8 kB a reset with 25 vehicles (the arrays a state read grows,
    plus 160 B a Buffer), measured with ``mallinfo2`` over 3,000 worlds.
    """

    def __init__(self) -> None:  # not Buffer's: it allocates the arrays with no way to free them
        self._float_arr = ffi.gc(lib.pmFloatArrayNew(0), lib.pmFloatArrayFree)
        self._int_arr = ffi.gc(lib.pmIntArrayNew(0), lib.pmIntArrayFree)
        self._float_buf = self._int_buf = None

    def set_float_buf(self, buffer) -> None:
        # The float array then points at the caller's memory, which it must not free: a
        # plain struct (freed with its Python object, not what it points at) replaces it.
        self._float_arr = ffi.new("pmFloatArray *")
        super().set_float_buf(buffer)


class World:
    def __init__(self, road: Road):
        self.road = road
        _collect_dead_spaces()
        self.space = pymunk.Space()
        _spaces.add(self.space)
        self.space.gravity = (0.0, 0.0)
        self.specs: list[VehicleSpec] = []
        self.steer = np.zeros(0)  # (n,) [rad] front-wheel angles
        self.throttle = np.zeros(0)  # (n,) in [-1, 1]; negative brakes
        self.steps = 0
        self._bodies: list[pymunk.Body] = []
        self._index_of: dict[pymunk.Shape, int] = {}
        self._contacts: list[Contact] = []
        self._state: VehicleState | None = None
        self._cos_sin: tuple[np.ndarray, np.ndarray] | None = None  # of the headings, with the state
        self._spec_arrays: SpecArrays | None = None  # built on demand, see spec_arrays
        self._rows: np.ndarray | None = None  # (n,) each vehicle's row in pymunk's body order
        self._commands = np.zeros((0, 5))  # (bodies, 5) what set_space_bodies writes, pymunk's order
        self._tyre_out = np.zeros((0, 5))  # (n, 5) the tyre update, vehicle order
        self._read, self._write = _FreedBuffer(), _FreedBuffer()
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
    def spec_arrays(self) -> SpecArrays:
        """Every vehicle's spec as (n,) arrays."""
        if self._spec_arrays is None:
            self._spec_arrays = SpecArrays(self.specs)
        return self._spec_arrays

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
        self._spec_arrays = None  # rebuilt when next asked for: not once per vehicle added
        self.steer = np.append(self.steer, 0.0)
        self.throttle = np.append(self.throttle, 0.0)
        self._state = self._rows = None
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
            if self._rows is None:
                self._learn_native_order()
            self._read.clear()
            get_space_bodies(self.space, _READ, self._read)
            records = np.frombuffer(self._read.float_buf(), dtype=np.float64).reshape(-1, 5)
            heading, x, y, vx, vy = records[self._rows].T  # a copy: pymunk reuses its buffer
            cos_h, sin_h = np.cos(heading), np.sin(heading)
            speed = vx * cos_h + vy * sin_h
            sa = self.spec_arrays
            self._state = VehicleState(x, y, heading, vx, vy, speed, sa.length, sa.width)
            self._cos_sin = cos_h, sin_h
        return self._state

    def _learn_native_order(self) -> None:
        """Map pymunk's body order (which includes the static body) to vehicle indices.

        pymunk keeps its bodies in one order while none is added or removed (and none
        sleeps: sleeping is off), so this runs again only after :meth:`add_vehicle`.
        """
        self._read.clear()  # the state's buffer, not a new one
        get_space_bodies(self.space, BodyFields.BODY_ID, self._read)
        ids = np.frombuffer(self._read.int_buf(), dtype=np.uint64).tolist()
        row_of = {body_id: row for row, body_id in enumerate(ids)}
        self._rows = np.array([row_of[body.id] for body in self._bodies], dtype=np.intp)
        self._commands = np.zeros((len(row_of), 5))  # the static body's record stays zero and is ignored
        self._write.set_float_buf(self._commands.ravel())  # pymunk reads this array itself: filled in place
        self._tyre_out = np.zeros((self.n_vehicles, 5))

    def step(self, dt: float) -> list[Contact]:
        """Advance the physics by ``dt`` seconds; return the contacts that began."""
        s = self.state()
        out = self._tyre_out
        (out[:, 0], out[:, 1], out[:, 2], out[:, 3], out[:, 4]) = tyre_update(
            *self._cos_sin, s.speed, s.vx, s.vy, self.steer, self.throttle, self.spec_arrays, dt
        )
        self._commands[self._rows] = out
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
