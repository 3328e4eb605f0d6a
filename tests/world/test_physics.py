import gc
import weakref

import numpy as np
import pytest

from mixed_traffic.world.control import LowLevelController
from mixed_traffic.world.road import Road
from mixed_traffic.world.vehicle import VehicleSpec
from mixed_traffic.world.world import World

DT = 0.1
ROAD = Road(length=1000.0, n_lanes=2, lane_width=3.5)


class OneVehicle:
    """A world with one vehicle and its controller; ``drive(v_y, a_x)`` is one physics step."""

    def __init__(self, speed, lane=0, road=ROAD):
        self.world = World(road)
        self.world.add_vehicle(VehicleSpec(), 20.0, float(road.lane_center(lane)), speed)
        self.controller = LowLevelController(self.world)

    def drive(self, v_y, a_x):
        self.controller.apply(np.array([v_y]), np.array([a_x]), DT)
        contacts = self.world.step(DT)
        self.state = self.world.state()
        return contacts

    def __getattr__(self, name):  # x, y, speed, heading, vy of the vehicle
        return float(getattr(self.world.state(), name)[0])


@pytest.mark.parametrize("a_x", [2.0, -2.0, 0.0])
def test_commanded_acceleration_is_tracked(a_x):
    vehicle = OneVehicle(10.0)
    speeds = []
    for _ in range(20):
        vehicle.drive(0.0, a_x)
        speeds.append(vehicle.speed)
    assert speeds[-1] == pytest.approx(10.0 + a_x * 2.0, abs=0.05)
    assert np.diff(speeds) == pytest.approx(np.full(19, a_x * DT), abs=0.02)


def test_braking_stops_without_reversing():
    vehicle = OneVehicle(3.0)
    for _ in range(40):
        vehicle.drive(0.0, -2.0)
        assert vehicle.speed >= 0.0
    assert vehicle.speed == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("speed", [5.56, 12.5, 16.67, 25.0])
@pytest.mark.parametrize("direction", [+1, -1])
def test_lane_change_ends_centred_in_new_lane(speed, direction):
    start_lane = 0 if direction > 0 else 1
    target = start_lane + direction
    vehicle = OneVehicle(speed, lane=start_lane)
    centre = float(ROAD.lane_center(target))
    overshoot = 0.0
    for _ in range(100):  # 10 s: 1.8 m/s until in the new lane, then lane keeping
        v_y = 1.8 * direction if ROAD.lane_of(vehicle.y) != target else 0.0
        vehicle.drive(v_y, 0.0)
        overshoot = max(overshoot, direction * (vehicle.y - centre))
    assert overshoot < 0.5  # the lane-centring threshold d_c
    assert vehicle.y == pytest.approx(centre, abs=0.05)
    assert abs(vehicle.heading) < 0.01
    assert vehicle.speed == pytest.approx(speed, abs=0.05)


def test_lateral_command_moves_sideways_at_the_commanded_speed():
    vehicle = OneVehicle(12.5)
    for _ in range(10):
        vehicle.drive(1.8, 0.0)
    assert vehicle.vy == pytest.approx(1.8, abs=0.1)


def test_rear_end_contact_is_recorded():
    world = World(ROAD)
    world.add_vehicle(VehicleSpec(), 20.0, 1.75, 15.0)
    world.add_vehicle(VehicleSpec(), 35.0, 1.75, 0.0)
    contacts = []
    for _ in range(20):
        contacts += world.step(DT)
    assert [(c.a, c.b) for c in contacts] == [(0, 1)]
    assert not contacts[0].off_road


def test_edge_contact_is_recorded_as_off_road():
    vehicle = OneVehicle(10.0, lane=1)
    contacts = []
    for _ in range(20):
        contacts += vehicle.drive(1.8, 0.0)
    assert contacts and contacts[0].off_road and contacts[0].a == 0


def test_a_fresh_world_replays_exactly():
    def run():
        world = World(ROAD)
        world.add_vehicle(VehicleSpec(), 20.0, 1.75, 15.0)
        world.add_vehicle(VehicleSpec(), 32.0, 2.5, 3.0, heading=0.1)
        for _ in range(30):
            world.step(DT)
        state = world.state()
        return np.stack([state.x, state.y, state.heading, state.vx, state.vy]).tolist()

    assert run() == run()


def test_the_state_reads_the_same_by_slices_and_by_each_vehicles_record():
    world = World(ROAD)
    for i in range(4):
        world.add_vehicle(VehicleSpec(), 20.0 + 15.0 * i, 1.75 + 3.5 * (i % 2), 5.0 + i, heading=0.01 * i)
    for _ in range(5):
        world.step(DT)
    assert world._in_order  # pymunk lists the vehicles first, in the order they were added
    by_slices = world.kinematics()
    world._in_order, world._kinematics = False, None
    assert world.kinematics() == by_slices
    assert world.state().x.tolist() == by_slices.x


def test_commands_write_the_same_by_one_block_and_by_each_vehicles_record():
    worlds = []
    for by_records in (False, True):
        world = World(ROAD)
        for i in range(4):
            world.add_vehicle(VehicleSpec(), 20.0 + 15.0 * i, 1.75 + 3.5 * (i % 2), 5.0 + i, heading=0.01 * i)
        world.kinematics()  # learns pymunk's order
        world._in_order = not by_records
        world.steer, world.throttle = [0.1, -0.05, 0.0, 0.3], [0.5, -0.5, 1.0, 0.0]
        for _ in range(5):
            world.step(DT)
        worlds.append(world)
    in_block, by_record = (w.kinematics() for w in worlds)
    assert in_block == by_record and in_block.heading[0] != 0.0


def _crash_two_vehicles() -> World:
    """A world whose two vehicles have collided (so chipmunk holds arbiters between them)."""
    world = World(ROAD)
    world.add_vehicle(VehicleSpec(), 20.0, 1.75, 15.0)
    world.add_vehicle(VehicleSpec(), 26.0, 1.75, 0.0)
    controller = LowLevelController(world)
    for _ in range(10):
        controller.apply([0.0, 0.0], [0.0, 0.0], DT)
        world.step(DT)
    return world


def test_a_closed_world_is_freed_without_a_garbage_collection():
    world = _crash_two_vehicles()
    space = weakref.ref(world.space)
    bodies = [weakref.ref(b) for b in world._bodies]
    dropped = weakref.ref(_crash_two_vehicles().space)  # dropped, not closed: held by reference cycles
    gc.disable()
    try:
        world.close()
        world.close()  # twice: nothing more happens
        assert space() is None and all(b() is None for b in bodies)
        assert dropped() is not None
    finally:
        gc.enable()
    gc.collect()
    assert dropped() is None


def test_a_closed_world_refuses_to_step_or_be_read():
    world = _crash_two_vehicles()
    world.close()
    for use in (
        lambda: world.step(DT),
        world.kinematics,
        world.state,
        lambda: world.add_vehicle(VehicleSpec(), 0, 1.75, 0),
    ):
        with pytest.raises(RuntimeError, match="closed"):
            use()


def test_the_env_frees_the_last_episodes_world_at_reset():
    import mixed_traffic

    env = mixed_traffic.parallel_env("paper-two-lane")
    observations, _ = env.reset(seed=0)
    for _ in range(5):
        observations, *_ = env.step(env.with_mv_actions(observations, ego=4))
    space = weakref.ref(env.world.space)
    gc.disable()
    try:
        env.reset(seed=1)
        assert space() is None
        replay = env.world.state().x.copy()
    finally:
        gc.enable()
    env.reset(seed=1)
    assert np.array_equal(env.world.state().x, replay)
    env.close()
