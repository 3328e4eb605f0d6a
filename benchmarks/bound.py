"""How fast the env could be if its arithmetic cost nothing: the ceiling of compiling it.

The same loop as ``benchmarks/speed.py`` (``ego_env``, random actions, resets included),
twice per scenario: as it is, then with every per-vehicle calculation replaced by a
result worked out once beforehand (``ARITHMETIC``: the tyres, the PID loops, the neighbour
query, the observations, the reward, each MV's ``e_ck`` and blocked test, the drivers'
decisions). What is left is what no faster arithmetic can remove: pymunk's steps and the
batch state read and write, the env's API and dicts, the world built at every reset.
The second figure is therefore an upper bound for compiled per-vehicle code, and the
difference is what the arithmetic costs in Python now.

With the arithmetic replaced the vehicles stand still and no episode ends by itself, so
the stubbed loop resets after as many decisions as an episode lasted on average in the
real loop: both pay for resets at the same rate.

Run::

    python benchmarks/bound.py                      # both scenarios, 4 s each way
    python benchmarks/bound.py --seconds 2 --json bound.json
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import speed  # benchmarks/speed.py, beside this file

import mixed_traffic
from mixed_traffic.drivers import regret_driver
from mixed_traffic.env import observe
from mixed_traffic.env import parallel as parallel_module
from mixed_traffic.world import control
from mixed_traffic.world import world as world_module

ARITHMETIC = [  # (module, attribute): what the stubbed loop replaces by a result worked out beforehand
    (world_module, "tyre_updates"),
    (control.LowLevelController, "apply"),
    (parallel_module, "find_neighbours"),
    (observe, "ego_observation"),
    (observe, "mv_observations"),
    (parallel_module, "reward_parts"),
    (parallel_module, "total_reward"),
    (parallel_module, "side_advantages"),
    (parallel_module, "is_blocked"),
    (regret_driver.RegretDriver, "act"),
]


@contextmanager
def arithmetic_replaced(env) -> Iterator[None]:
    """Replace every entry of ARITHMETIC by the result it gives in ``env``'s current state."""
    penv = env.parallel
    s, world = penv.scenario, penv.world
    k = world.kinematics()
    nb = parallel_module.find_neighbours(k.x, k.y, world.lengths, world.widths, s.road, penv._obstacles)
    seen = k.speed + penv._obstacle_speed
    ego = observe.ego_observation(seen, k.y[0], nb, s.road, s.ego_sensing_range, 0.0, 0.0)
    views = observe.mv_observations(seen, k.y, k.x, nb, s.road, s.mv_sensing_range, penv._best_speed, penv._mv_bounds)
    parts = parallel_module.reward_parts(False, k.speed[0], 0.0, 50.0, 1.0, s.reward)
    advantages = regret_driver.side_advantages(views[0].tolist(), s.mvs[0].driver, s.mv_sensing_range)
    forces = [0.0] * (5 * world.n_vehicles)

    def apply(controller, v_y, a_x, dt):
        controller.world.steer, controller.world.throttle = [0.0] * len(v_y), [0.0] * len(v_y)

    stubs = {
        "tyre_updates": lambda specs, *args: forces[: 5 * len(specs)],
        "apply": apply,
        "find_neighbours": lambda *args: nb,
        "ego_observation": lambda *args: ego.copy(),
        "mv_observations": lambda *args: views.copy(),
        "reward_parts": lambda *args: dict(parts),
        "total_reward": lambda *args: 1.0,
        "side_advantages": lambda *args: dict(advantages),
        "is_blocked": lambda *args: False,
        "act": lambda driver, observation: 4,
    }
    originals = [(owner, name, getattr(owner, name)) for owner, name in ARITHMETIC]
    for owner, name in ARITHMETIC:
        setattr(owner, name, stubs[name])
    try:
        yield
    finally:
        for owner, name, original in originals:
            setattr(owner, name, original)


def run(env, seconds: float, warmup: float, episode_length: int | None = None) -> tuple[float, float]:
    """(microseconds a decision per CPU second, mean decisions per episode); with
    ``episode_length`` the loop also resets after that many decisions."""
    actions = speed.random_actions(speed.N_ACTIONS)
    since_reset = 0

    def step() -> bool:
        nonlocal since_reset
        _, _, terminated, truncated, _ = env.step(next(actions))
        since_reset += 1
        if terminated or truncated or since_reset == episode_length:
            env.reset()
            since_reset = 0
            return True
        return False

    rate, episodes = speed.measure(step, seconds, warmup, clock="cpu")
    decisions = rate * seconds
    return 1e6 / rate, decisions / max(episodes, 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="CPU seconds per measurement (default 4)")
    parser.add_argument("--warmup", type=float, default=1.0, help="warm-up seconds before each measurement")
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args()

    rows = []
    with tempfile.TemporaryDirectory() as folder:
        twenty = Path(folder) / "twenty-mv.toml"
        twenty.write_text(speed.twenty_mv_toml(), encoding="utf-8")
        for label, scenario in (("paper-two-lane", "paper-two-lane"), ("twenty-mv", str(twenty))):
            env = mixed_traffic.ego_env(scenario)
            env.reset(seed=speed.SEED)
            real_us, episode = run(env, args.seconds, args.warmup)
            env.reset(seed=speed.SEED)
            with arithmetic_replaced(env):
                bound_us, _ = run(env, args.seconds, args.warmup, episode_length=max(1, round(episode)))
            vehicles = env.parallel.world.n_vehicles
            env.close()
            rows.append(
                {
                    "scenario": label,
                    "vehicles": vehicles,
                    "decision_us": real_us,
                    "without_arithmetic_us": bound_us,
                    "arithmetic_us": real_us - bound_us,
                    "decisions_per_s": 1e6 / real_us,
                    "bound_decisions_per_s": 1e6 / bound_us,
                    "episode_length": episode,
                }
            )
    print(f"{'scenario':<16}{'vehicles':>9}{'decision':>11}{'no arithmetic':>15}{'now /s':>10}{'bound /s':>10}")
    for r in rows:
        print(
            f"{r['scenario']:<16}{r['vehicles']:>9}{r['decision_us']:>9.1f}us{r['without_arithmetic_us']:>13.1f}us"
            f"{r['decisions_per_s']:>10,.0f}{r['bound_decisions_per_s']:>10,.0f}"
        )
    print("(per CPU second; 'no arithmetic': the same loop with every entry of ARITHMETIC replaced by a fixed result)")
    if args.json:
        args.json.write_text(json.dumps({"time": time.time(), "rows": rows}, indent=2), encoding="utf-8")


if __name__ == "__main__":
    main()
