"""The pymunk world: a road with solid edges and the vehicles on it.

It knows nothing of agents, drivers or rewards. Vehicles are referred to by their index,
in the order they were added. Every vehicle's inputs are the lists :attr:`World.steer`
and :attr:`World.throttle`; its state is read for all vehicles at once through pymunk's
batch API (one C call), as lists of floats (:meth:`World.kinematics`, what the env's
per-decision code reads) or as numpy arrays (:meth:`World.state`, for analysis). Contact
callbacks only record events; :meth:`World.step` returns them.

Why lists and a loop over vehicles rather than numpy: with the few vehicles of a
scenario, a numpy call costs 0.5-1 us whatever the size of its arrays, while the
arithmetic of one vehicle's tyres is a few dozen float operations at about 30 ns each;
a loop over vehicles in plain Python is faster up to well beyond 20 vehicles, and its
cost per vehicle stays the same from 3 to 100 (``benchmarks/scaling.py``). Its
transcendental functions are ``math``'s (the platform's C library), not numpy's SIMD
ones, whose last bits differ between CPUs with and without AVX-512.

A fresh ``pymunk.Space`` is built for every world: pymunk caches contact impulses, so a
rebuilt space is what makes an episode replay exactly. :meth:`World.close` frees it at
once (the env closes its world at every reset); a world that is only dropped waits for a
full garbage collection.
"""

from __future__ import annotations

import gc
import importlib.metadata
import math
import weakref
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pymunk

from mixed_traffic.world.road import Road
from mixed_traffic.world.vehicle import VehicleSpec, make_body, tyre_updates

# The world reads and writes bodies through pymunk's batch API and its cffi module, whose
# layout is pymunk's own business: which releases give the layout below is checked once,
# here, by _check_batch_layout (pymunk 7.3 has the same names but another field order).
SUPPORTED_PYMUNK = ">=7.4,<7.5"


class PymunkVersionError(ImportError):
    """The installed pymunk does not read and write bodies the way the world expects."""


def _unsupported(why: str) -> PymunkVersionError:
    try:
        installed = importlib.metadata.version("pymunk")
    except importlib.metadata.PackageNotFoundError:
        installed = getattr(pymunk, "version", "unknown")
    return PymunkVersionError(
        f"mixed-traffic needs pymunk {SUPPORTED_PYMUNK} (installed: {installed}): {why}; "
        f'install a supported release, for example pip install "pymunk{SUPPORTED_PYMUNK}"'
    )


try:
    from pymunk._chipmunk_cffi import ffi, lib
    from pymunk.batch import BodyFields
except ImportError as error:
    raise _unsupported(f"its batch API is not there ({error})") from None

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


class Kinematics(NamedTuple):
    """Every vehicle's kinematic state as lists of floats: index i is vehicle i."""

    x: list[float]  # [m]
    y: list[float]  # [m]
    heading: list[float]  # [rad]
    vx: list[float]  # [m/s] world frame
    vy: list[float]  # [m/s] world frame, the lateral speed
    speed: list[float]  # [m/s] along the heading
    cos_h: list[float]  # of the heading
    sin_h: list[float]


class VehicleState(NamedTuple):
    """Every vehicle's kinematic state and size as (n,) numpy arrays (:meth:`World.state`)."""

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
try:
    _GET = ffi.addressof(lib, "pmSpaceBodyGetIteratorFuncBatched")  # pymunk's batch iterators
    _SET = ffi.addressof(lib, "pmSpaceBodySetIteratorFuncBatched")
except (AttributeError, ffi.error) as error:
    raise _unsupported(f"its batch iterators are not there ({error})") from None


def _collect_dead_spaces() -> None:
    """Run a full garbage collection once the spaces not yet freed have doubled since the last.

    Every pymunk Body, Shape and CollisionHandler holds a cffi handle to itself, so a dropped
    world is freed only by a full collection, which Python runs by its count of objects: it
    does not see the native memory behind them (about 330 kB a dropped dense-highway world
    after 30 steps: chipmunk's contact buffers, pools and spatial index). Resident memory
    grew 5 kB a reset over 4,000 resets; a full collection takes about 12 ms (a reset 6 ms),
    so one every 16 or more worlds, not every reset. (One every 64 worlds made resident
    memory grow 6 kB a reset over 2,000 paper-two-lane resets: not done.) A world closed
    with :meth:`World.close`, as the env closes its own, is freed at once and never counts
    here; this is for worlds that are only dropped.
    """
    global _collect_at
    if len(_spaces) >= _collect_at:
        gc.collect()
        _collect_at = max(_COLLECT_AT_LEAST, 2 * len(_spaces))


class _Batch:
    """What pymunk's batch API reads into or writes from, as cffi structs freed with this object.

    (pymunk 7.4's ``pymunk.batch.Buffer`` allocates its C arrays and never frees them: a
    World leaked about 1.8 kB a reset with 25 vehicles, measured with ``mallinfo2``; and
    its helpers allocate a struct at every call.) Reading appends to C-owned arrays that
    grow as needed; writing reads ``size`` floats from :attr:`values`.
    """

    def __init__(self, fields: BodyFields, size: int = 0):
        self.floats = ffi.gc(lib.pmFloatArrayNew(0), lib.pmFloatArrayFree)
        self.ints = ffi.gc(lib.pmIntArrayNew(0), lib.pmIntArrayFree)
        self.data = ffi.new("pmBatchedData *")
        self.data.fields = fields.value
        self.data.intArray = self.ints
        self.data.floatArray = self.floats
        if size:  # a write: pymunk reads the floats from our own array
            self.values = ffi.new("cpFloat[]", size)
            self.writes = ffi.new("pmFloatArray *")
            self.writes.arr, self.writes.max, self.writes.num = self.values, size, size
            self.data.floatArray = self.writes

    def read(self, space: pymunk.Space) -> list[float]:
        self.floats.num = self.ints.num = 0
        lib.cpSpaceEachBody(space._space, _GET, self.data)
        return ffi.unpack(self.floats.arr, self.floats.num)

    def read_ints(self, space: pymunk.Space) -> list[int]:
        self.read(space)
        return ffi.unpack(self.ints.arr, self.ints.num)

    def write(self, space: pymunk.Space, values: list[float]) -> None:
        self.values[0 : len(values)] = values
        self.writes.num = 0  # pymunk's setter reads from the start, counting up
        lib.cpSpaceEachBody(space._space, _SET, self.data)


def _check_batch_layout() -> None:
    """Read and write one known body through the batch API; raise PymunkVersionError if the
    fields are not where the world reads and writes them (run once, at import: ~50 us)."""
    space = pymunk.Space()
    body = pymunk.Body(2.0, 3.0)
    body.position, body.angle, body.velocity = (11.0, 12.0), 0.25, (13.0, 14.0)
    space.add(body, pymunk.Circle(body, 1.0))
    read = _Batch(_READ).read(space)
    ids = _Batch(BodyFields.BODY_ID).read_ints(space)
    if body.id not in ids or len(read) != 5 * len(ids):
        raise _unsupported(f"a batch read of {len(ids)} bodies gave {len(read)} floats, not 5 a body")
    record = read[5 * ids.index(body.id) : 5 * ids.index(body.id) + 5]
    if record != [0.25, 11.0, 12.0, 13.0, 14.0]:
        raise _unsupported(f"a body with angle 0.25, position (11, 12), velocity (13, 14) read as {record}")
    write = _Batch(_WRITE, 5 * len(ids))
    values = [0.0] * (5 * len(ids))
    values[5 * ids.index(body.id) : 5 * ids.index(body.id) + 5] = [21.0, 22.0, 0.5, 23.0, 24.0]
    write.write(space, values)
    written = [*body.velocity, body.angular_velocity, *body.force]
    if written != [21.0, 22.0, 0.5, 23.0, 24.0]:
        raise _unsupported(f"writing velocity (21, 22), spin 0.5, force (23, 24) gave {written}")


_check_batch_layout()


class World:
    def __init__(self, road: Road):
        self.road = road
        _collect_dead_spaces()
        self.space = pymunk.Space()
        _spaces.add(self.space)
        self.space.gravity = (0.0, 0.0)
        self.specs: list[VehicleSpec] = []
        self.lengths: list[float] = []  # [m] each vehicle's, from its spec
        self.widths: list[float] = []
        self.steer: list[float] = []  # [rad] each vehicle's front-wheel angle
        self.throttle: list[float] = []  # in [-1, 1]; negative brakes
        self.steps = 0
        self._bodies: list[pymunk.Body] = []
        self._index_of: dict[pymunk.Shape, int] = {}
        self._contacts: list[Contact] = []
        self._kinematics: Kinematics | None = None  # read once a step, when first asked for
        self._state: VehicleState | None = None  # the same as arrays, when asked for
        self._records: list[int] | None = None  # each vehicle's first float in pymunk's body order
        self._in_order = False  # whether those are 0, 5, 10, ...: the vehicles first, as added
        self._read = _Batch(_READ)
        self._write: _Batch | None = None  # sized by the number of bodies, in _learn_native_order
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
        self._check_open()
        body, shape = make_body(spec, x, y, speed, heading)
        shape.collision_type = VEHICLE
        self.space.add(body, shape)
        index = len(self.specs)
        self._index_of[shape] = index
        self._bodies.append(body)
        self.specs.append(spec)
        self.lengths.append(spec.length)
        self.widths.append(spec.width)
        self.steer.append(0.0)
        self.throttle.append(0.0)
        self._kinematics = self._state = self._records = None
        return index

    def _on_vehicles(self, arbiter: pymunk.Arbiter, space, data) -> None:
        a, b = sorted(self._index_of[s] for s in arbiter.shapes)
        self._contacts.append(Contact(a, b, self.steps))

    def _on_edge(self, arbiter: pymunk.Arbiter, space, data) -> None:
        shape = next(s for s in arbiter.shapes if s.collision_type == VEHICLE)
        self._contacts.append(Contact(self._index_of[shape], None, self.steps))

    def kinematics(self) -> Kinematics:
        """The state now as lists of floats (read once per step, then cached)."""
        if self._kinematics is None:
            self._check_open()
            if self._records is None:
                self._learn_native_order()
            records = self._read.read(self.space)  # 5 floats a body, in pymunk's order
            if self._in_order:  # the vehicles first, in the order they were added: slices
                end = len(self._records) * 5
                heading, x, y = records[0:end:5], records[1:end:5], records[2:end:5]
                vx, vy = records[3:end:5], records[4:end:5]
            else:
                heading, x, y, vx, vy = ([records[r + field] for r in self._records] for field in range(5))
            cos_h = [math.cos(h) for h in heading]
            sin_h = [math.sin(h) for h in heading]
            speed = [a * c + b * s for a, b, c, s in zip(vx, vy, cos_h, sin_h, strict=True)]
            self._kinematics = Kinematics(x, y, heading, vx, vy, speed, cos_h, sin_h)
        return self._kinematics

    def state(self) -> VehicleState:
        """The state now as (n,) numpy arrays, with every vehicle's length and width."""
        if self._state is None:
            rows = np.array([*self.kinematics()[:6], self.lengths, self.widths], dtype=float).reshape(8, -1)  # one call
            self._state = VehicleState(*rows)
        return self._state

    def _learn_native_order(self) -> None:
        """Map pymunk's body order (which includes the static body) to vehicle indices.

        pymunk keeps its bodies in one order while none is added or removed (and none
        sleeps: sleeping is off), so this runs again only after :meth:`add_vehicle`.
        """
        ids = _Batch(BodyFields.BODY_ID).read_ints(self.space)
        row_of = {body_id: row for row, body_id in enumerate(ids)}
        self._records = [5 * row_of[body.id] for body in self._bodies]
        self._in_order = self._records == list(range(0, 5 * len(self._bodies), 5))
        # The static body's record stays zero and is ignored.
        self._commands = [0.0] * (5 * len(ids))
        self._write = _Batch(_WRITE, len(self._commands))

    def step(self, dt: float) -> list[Contact]:
        """Advance the physics by ``dt`` seconds; return the contacts that began."""
        self._check_open()
        k = self.kinematics()
        values = tyre_updates(self.specs, k.cos_h, k.sin_h, k.speed, k.vx, k.vy, self.steer, self.throttle, dt)
        if not self._in_order:  # each vehicle's 5 floats where pymunk lists its body
            commands = self._commands
            for i, r in enumerate(self._records):
                commands[r : r + 5] = values[5 * i : 5 * i + 5]
            values = commands
        self._write.write(self.space, values)  # the vehicles first: the static body's stay zero
        self._contacts = []
        self.space.step(dt)
        self.steps += 1
        self._kinematics = self._state = None
        return self._contacts

    def close(self) -> None:
        """Free the world's pymunk objects now; a closed world cannot step or be read.

        pymunk's bodies, shapes and collision handlers each hold a cffi handle to
        themselves, and the space holds this world's callbacks: cycles that only a full
        garbage collection frees (see :func:`_collect_dead_spaces`). Dropping those
        handles (nothing reads them once the world no longer steps) leaves no cycle, so
        the space and everything in it is freed as soon as the last reference goes: the
        env closes its world at every reset. Closing twice does nothing.
        """
        space = self.space
        if space is None:
            return
        for body in (*space.bodies, space.static_body):
            body._data_handle = None
        for shape in space.shapes:
            shape._h = None
        for handler in space._handlers.values():
            handler._userData = None
        space._handlers.clear()
        self.space = None
        self._bodies, self._index_of = [], {}
        self._kinematics = self._state = None

    def _check_open(self) -> None:
        if self.space is None:
            raise RuntimeError("this World was closed (World.close(), which the env calls at every reset)")

    def corners(self, index: int) -> list[tuple[float, float]]:
        """[m] the four corners of a vehicle's footprint, in world coordinates."""
        body, shape = self._bodies[index], next(iter(self._bodies[index].shapes))
        return [tuple(body.local_to_world(v)) for v in shape.get_vertices()]
