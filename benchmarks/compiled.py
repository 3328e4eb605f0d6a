"""What compiled per-vehicle code would give: the physics substep in C, checked and timed.

The speed goal of 20,000 decisions/s with 3 vehicles and 5,000 with 21 is out of reach of the
arithmetic in Python (``benchmarks/bound.py``: with it replaced by fixed results the env
would do 26,600 and 9,600). Whether to take compiled code is the project's decision, so
this script measures, on one part, what it would give and whether it keeps every result:

1. It compiles, with cffi (pymunk's own dependency) and the machine's C compiler, one
   function that does a physics substep for every vehicle: the state read from pymunk's
   batch buffer, the PID loops of ``LowLevelController.apply`` and the tyres of
   ``tyre_updates``, the same operations in the same order on doubles, with the C
   library's cos, sin, tan, atan and atan2 that Python's ``math`` calls, and no fused
   multiply-add (``-ffp-contract=off``).
2. It plays reference runs (``--decisions`` random decisions with resets on six built-in
   scenarios, two seeds each) with the Python code and again with the C substep, and
   compares every position, velocity, observation, reward, termination and info: they
   must be identical bit for bit.
3. It times the loop of ``benchmarks/speed.py`` (``ego_env``, per CPU second) both ways,
   in alternation, and gives the medians.

The C substep is installed by replacing ``LowLevelController.apply`` (which then runs the
kernel and leaves the world's new velocities and forces in its write buffer) and
``World.step`` (which writes them and steps pymunk); it is a measurement, not the library.

Run::

    python benchmarks/compiled.py                    # check 1,500 decisions a run, then 5 x 2 s each way
    python benchmarks/compiled.py --decisions 300 --rounds 3 --json compiled.json
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import speed  # benchmarks/speed.py, beside this file
from pymunk._chipmunk_cffi import lib as chipmunk

import mixed_traffic
from mixed_traffic.world import control
from mixed_traffic.world import world as world_module
from mixed_traffic.world.vehicle import GRAVITY

REFERENCE_SCENARIOS = [
    "paper-two-lane",
    "dense-highway",
    "lane-drop",
    "paper-random",
    "heterogeneous-drivers",
    "stop-and-go",
]
GAIN_FIELDS = (  # the order the kernel reads them in
    "max_speed_error",
    "integral_limit",
    "speed_kp",
    "speed_ki",
    "lane_keep_gain",
    "max_heading",
    "heading_kp",
    "heading_kd",
)
SPEC_FIELDS = ("mass", "wheelbase", "max_steer", "accel_max", "brake_max", "tyre_friction", "max_speed")

DECLARATION = """
void substep(int n, const double *state, int first, const double *spec, double *reference, double *integral,
             double *previous, const double *v_y, const double *a_x, double *steer, double *throttle,
             double *out, const double *gains, double lane_width, double top_lane, double dt);
"""

# The arithmetic of LowLevelController.apply, then of tyre_updates, for vehicle i.
SOURCE = """
#include <math.h>
#define GRAVITY %(gravity)r
#define MIN_STEER_SPEED %(min_steer_speed)r
#define CLAMP(v, lo, hi) ((lo) > (v) ? (lo) : (hi) < (v) ? (hi) : (v))

void substep(int n, const double *state, int first, const double *spec, double *reference, double *integral,
             double *previous, const double *v_y, const double *a_x, double *steer, double *throttle,
             double *out, const double *gains, double lane_width, double top_lane, double dt)
{
    double max_error = gains[0], limit = gains[1], kp = gains[2], ki = gains[3], keep_gain = gains[4];
    double max_heading = gains[5], heading_kp = gains[6], heading_kd = gains[7];
    for (int i = 0; i < n; i++) {
        const double *p = spec + 7 * i;  /* in the order of SPEC_FIELDS */
        double mass = p[0], wheelbase = p[1], max_steer = p[2], accel_max = p[3], brake_max = p[4];
        double tyre_friction = p[5], max_speed = p[6];
        /* World.kinematics */
        double heading = state[5 * i], y = state[5 * i + 2], vx = state[5 * i + 3], vy = state[5 * i + 4];
        double c = cos(heading), s = sin(heading);
        double speed = vx * c + vy * s;
        /* LowLevelController.apply: longitudinal */
        double ref = reference[i];
        ref = (speed - max_error) > ref ? (speed - max_error) : ref;
        ref = (speed + max_error) < ref ? (speed + max_error) : ref;
        double error = ref - speed;
        double sum = CLAMP(integral[i] + error * dt, -limit, limit);
        double accel = a_x[i] + (kp * error + ki * sum);
        ref = ref + a_x[i] * dt;
        ref = 0.0 > ref ? 0.0 : ref;
        reference[i] = max_speed < ref ? max_speed : ref;
        integral[i] = sum;
        double pedal = accel / (accel >= 0.0 ? accel_max : brake_max);
        pedal = CLAMP(pedal, -1.0, 1.0);
        /* LowLevelController.apply: lateral */
        double wanted_vy = v_y[i];
        if (wanted_vy == 0.0) {
            double lane = floor(y / lane_width);
            lane = CLAMP(lane, 0.0, top_lane);
            wanted_vy = keep_gain * ((lane + 0.5) * lane_width - y);
        }
        double steer_speed = MIN_STEER_SPEED > speed ? MIN_STEER_SPEED : speed;
        double wanted = CLAMP(atan2(wanted_vy, steer_speed), -max_heading, max_heading);
        double heading_error = wanted - heading;
        double yaw = first ? heading_kp * heading_error
                           : heading_kp * heading_error + heading_kd * ((heading_error - previous[i]) / dt);
        previous[i] = heading_error;
        double angle = atan(yaw * wheelbase / steer_speed);
        steer[i] = angle;
        throttle[i] = pedal;
        /* tyre_updates */
        double v_lat = vy * c - vx * s;
        double slip = tyre_friction * GRAVITY * dt;
        v_lat = v_lat - (v_lat < -slip ? -slip : v_lat > slip ? slip : v_lat);
        pedal = pedal < -1.0 ? -1.0 : pedal > 1.0 ? 1.0 : pedal;
        double push = pedal * (pedal >= 0.0 ? accel_max : brake_max);
        double v_ahead = speed < 0.0 ? 0.0 : speed;
        double low = -v_ahead / dt, high = (max_speed - speed) / dt;
        push = push < low ? low : push;
        push = high < push ? high : push;
        angle = angle < -max_steer ? -max_steer : angle > max_steer ? max_steer : angle;
        double yaw_rate = v_ahead * tan(angle) / wheelbase;
        double force = mass * push;
        out[5 * i] = v_ahead * c - v_lat * s;
        out[5 * i + 1] = v_ahead * s + v_lat * c;
        out[5 * i + 2] = yaw_rate;
        out[5 * i + 3] = force * c;
        out[5 * i + 4] = force * s;
    }
}
"""


def build(folder: Path):
    """Compile the kernel into ``folder``; return its cffi module (``.ffi``, ``.lib``)."""
    from cffi import FFI

    ffi = FFI()
    ffi.cdef(DECLARATION)
    source = SOURCE % {"gravity": GRAVITY, "min_steer_speed": control.MIN_STEER_SPEED}
    ffi.set_source("_mixed_traffic_substep", source, extra_compile_args=["-O2", "-ffp-contract=off"], libraries=["m"])
    try:
        library = ffi.compile(tmpdir=str(folder))
    except Exception as error:  # no compiler or no Python headers
        sys.exit(f"could not compile the C substep ({type(error).__name__}: {error}); it needs a C compiler")
    spec = importlib.util.spec_from_file_location("_mixed_traffic_substep", library)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class _Kernel:
    """One controller's loops in C arrays, resized when the world grows (inflow)."""

    def __init__(self, ffi, controller):
        world, g = controller.world, controller.gains
        n = self.n = world.n_vehicles
        self.spec = ffi.new("double[]", [getattr(spec, f) for spec in world.specs for f in SPEC_FIELDS])
        self.reference = ffi.new("double[]", controller.speed_reference)
        self.integral = ffi.new("double[]", controller.speed_integral)
        self.first = controller.heading_error is None
        self.previous = ffi.new("double[]", [0.0] * n if self.first else controller.heading_error)
        self.v_y, self.a_x = ffi.new("double[]", n), ffi.new("double[]", n)
        self.steer, self.throttle = ffi.new("double[]", n), ffi.new("double[]", n)
        self.gains = ffi.new("double[]", [getattr(g, f) for f in GAIN_FIELDS])

    def to_lists(self, ffi, controller) -> None:
        """Put the loops' state back into the controller's lists."""
        controller.speed_reference = ffi.unpack(self.reference, self.n)
        controller.speed_integral = ffi.unpack(self.integral, self.n)
        controller.heading_error = None if self.first else ffi.unpack(self.previous, self.n)


@contextmanager
def compiled_substep(module) -> Iterator[None]:
    """Run every physics substep through the C kernel while inside the block."""
    ffi, lib = module.ffi, module.lib
    Controller, World = control.LowLevelController, world_module.World
    originals = Controller.apply, Controller.add_vehicle, World.step

    def apply(controller, v_y, a_x, dt):
        world = controller.world
        kernel = getattr(controller, "_kernel", None)
        if kernel is None or kernel.n != world.n_vehicles:
            kernel = controller._kernel = _Kernel(ffi, controller)
        if world._records is None:
            world._learn_native_order()
        assert world._in_order, "the prototype reads pymunk's buffer in the vehicles' order"
        kernel.v_y[0 : kernel.n], kernel.a_x[0 : kernel.n] = v_y, a_x
        read = world._read
        read.floats.num = read.ints.num = 0
        chipmunk.cpSpaceEachBody(world.space._space, world_module._GET, read.data)
        lib.substep(
            kernel.n, read.floats.arr, kernel.first, kernel.spec, kernel.reference, kernel.integral,
            kernel.previous, kernel.v_y, kernel.a_x, kernel.steer, kernel.throttle, world._write.values,
            kernel.gains, world.road.lane_width, float(world.road.n_lanes - 1), dt,
        )  # fmt: skip
        kernel.first = False
        world.steer, world.throttle = ffi.unpack(kernel.steer, kernel.n), ffi.unpack(kernel.throttle, kernel.n)
        world._substep_ready = True

    def add_vehicle(controller, speed_now):
        kernel = getattr(controller, "_kernel", None)
        if kernel is not None:
            kernel.to_lists(ffi, controller)
            controller._kernel = None
        originals[1](controller, speed_now)

    def step(world, dt):
        if not getattr(world, "_substep_ready", False):  # stepped without the controller
            return originals[2](world, dt)
        world._substep_ready = False
        write = world._write
        write.writes.num = 0
        chipmunk.cpSpaceEachBody(world.space._space, world_module._SET, write.data)
        world._contacts = []
        world.space.step(dt)
        world.steps += 1
        world._kinematics = world._state = None
        return world._contacts

    Controller.apply, Controller.add_vehicle, World.step = apply, add_vehicle, step
    try:
        yield
    finally:
        Controller.apply, Controller.add_vehicle, World.step = originals


def reference_runs(decisions: int) -> dict[str, list]:
    """Everything the parallel env returns over random decisions with resets, per scenario and seed."""
    runs = {}
    for scenario in REFERENCE_SCENARIOS:
        for seed in range(2):
            env = mixed_traffic.parallel_env(scenario)
            observations, infos = env.reset(seed=seed)
            rng = np.random.default_rng(seed)
            record = [repr(infos)]
            for _ in range(decisions):
                actions = env.with_mv_actions(observations, ego=int(rng.integers(9)))
                observations, rewards, terminations, truncations, infos = env.step(actions)
                state = env.world.state()
                kinematics = np.concatenate([state.x, state.y, state.vx, state.vy]).tobytes()
                views = {name: view.tobytes() for name, view in observations.items()}
                record.append((kinematics, views, rewards, terminations, truncations, repr(infos)))
                if not env.agents:
                    observations, infos = env.reset()
                    record.append(repr(infos))
            env.close()
            runs[f"{scenario}/{seed}"] = record
    return runs


def timed(module, seconds: float, warmup: float, scenario: str, rounds: int) -> tuple[float, float]:
    """Median decisions per CPU second (Python, C substep), measured in alternation, ``rounds`` each."""
    python, compiled = [], []
    for _ in range(rounds):  # alternating: this machine's speed swings from minute to minute
        python.append(speed.measure(speed.ego_env_stepper(scenario), seconds, warmup, clock="cpu")[0])
        with compiled_substep(module):
            compiled.append(speed.measure(speed.ego_env_stepper(scenario), seconds, warmup, clock="cpu")[0])
    return statistics.median(python), statistics.median(compiled)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--decisions", type=int, default=1500, help="decisions a reference run (default 1500)")
    parser.add_argument("--seconds", type=float, default=2.0, help="CPU seconds per timing (default 2)")
    parser.add_argument("--rounds", type=int, default=5, help="timings each way, alternating (default 5)")
    parser.add_argument("--warmup", type=float, default=1.0, help="warm-up seconds before each timing")
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as folder:
        module = build(Path(folder))
        python_runs = reference_runs(args.decisions)
        with compiled_substep(module):
            compiled_runs = reference_runs(args.decisions)
        differ = [name for name in python_runs if python_runs[name] != compiled_runs[name]]
        records = sum(len(run) for run in python_runs.values())
        verdict = f"{len(differ)} of {len(python_runs)} runs differ: {differ}" if differ else "all identical"
        print(f"reference runs, Python and C substep: {verdict} ({records:,} records, {len(python_runs)} runs)")

        twenty = Path(folder) / "twenty-mv.toml"
        twenty.write_text(speed.twenty_mv_toml(), encoding="utf-8")
        scenarios = [("paper-two-lane", "paper-two-lane"), ("twenty-mv", str(twenty))]
        python_rate, compiled_rate = {}, {}
        for label, path in scenarios:
            python_rate[label], compiled_rate[label] = timed(module, args.seconds, args.warmup, path, args.rounds)

    print(f"{'scenario':<16}{'Python /s':>11}{'C substep /s':>14}{'saved a decision':>18}")
    for label, _ in scenarios:
        saved = 1e6 / python_rate[label] - 1e6 / compiled_rate[label]
        print(f"{label:<16}{python_rate[label]:>11,.0f}{compiled_rate[label]:>14,.0f}{saved:>15.1f} us")
    print(f"(ego_env decisions per CPU second, the loop of benchmarks/speed.py; medians of {args.rounds}, alternating)")
    if args.json:
        figures = {"time": time.time(), "identical": not differ, "differ": differ, "records": records}
        figures.update(python=python_rate, compiled=compiled_rate)
        args.json.write_text(json.dumps(figures, indent=2), encoding="utf-8")
    if differ:
        sys.exit(1)


if __name__ == "__main__":
    main()
