"""Decisions per second of mixed-traffic, next to highway-env doing the same work.

One decision is one ``env.step``: 2 physics steps of 0.1 s in mixed-traffic, and
``simulation_frequency=10`` / ``policy_frequency=5`` (also 2 steps of 0.1 s) in highway-env.
Rendering is off everywhere. Each measurement warms up, then steps for ``--seconds`` of
wall-clock time with random actions (a seeded ``numpy.random.Generator``), resetting when
an episode ends; resets are part of the measured loop, as they are in training.

Cases, each with 2 and with 20 other vehicles:

* ``ego_env``: ``mixed_traffic.ego_env(...)``, the Gymnasium env; MVs driven internally.
* ``parallel_env``: ``mixed_traffic.parallel_env(...)``, the PettingZoo env; MV actions from
  ``env.with_mv_actions(observations, ego=a)``.
* ``highway-fast-v0`` (when ``import highway_env`` works): 2 lanes, the same number of other
  vehicles, discrete meta actions. Note that highway-fast-v0 checks collisions only for the
  controlled vehicle (others pass through each other); mixed-traffic's pymunk world checks all.

The 2-vehicle case is the built-in ``paper-two-lane`` scenario; the 20-vehicle case is a
scenario file written to a temporary folder (2 lanes, 1000 m, 20 MVs at 25 m spacing per lane).

After the table, the safety supervisor's cost per decision against one env step, timed
side by side in one loop (random proposals, supervised, on both scenarios).

Run::

    python benchmarks/speed.py                    # the table, ~5 s per measurement
    python benchmarks/speed.py --seconds 2 --json speed.json
    python benchmarks/speed.py --profile          # cProfile of ego_env with 20 MVs instead
    python benchmarks/speed.py --clock cpu        # per CPU second: steadier on a shared machine
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

import mixed_traffic

SEED = 0
N_ACTIONS = 9  # mixed-traffic's Discrete(9)

# --- the 20-MV scenario -----------------------------------------------------------------

# Best speeds of each lane's MVs from the back to the front: most are followed by (so stuck
# behind) a slower one.
BEST_SPEEDS = [14.0, 8.0, 12.5, 6.0, 11.0, 9.5, 15.0, 7.0, 13.0, 10.0]


def twenty_mv_toml() -> str:
    """A 1000 m, 2-lane road, the ego at x = 20 m and 10 MVs per lane ahead of it, 25 m apart."""
    lines = [
        "schema = 1",
        'name = "twenty-mv"',
        'description = "Benchmark: 20 MVs on two lanes, 25 m apart in each lane."',
        "",
        "[road]",
        "length = 1000.0",
        "lanes = 2",
        "lane_width = 3.5",
        "",
        "[ego]",
        "lane = 1",
        "x = 20.0",
        "speed = 8.0",
    ]
    for lane, first_x in ((0, 45.0), (1, 57.5)):  # lanes staggered by 12.5 m
        for i, best in enumerate(BEST_SPEEDS):
            lines += [
                "",
                "[[mvs]]",
                f'name = "mv{lane}_{i}"',
                f"lane = {lane}",
                f"x = {first_x + 25.0 * i}",
                f"speed = {min(best, 8.0)}",
                f"best_speed = {best}",
            ]
    return "\n".join(lines) + "\n"


# --- the timing loop --------------------------------------------------------------------


def warm_up(step: Callable[[], bool], seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        step()


CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}  # --clock


def measure(step: Callable[[], bool], seconds: float, warmup: float, clock: str = "wall") -> tuple[float, int]:
    """Decisions per second of ``step()`` (one decision per call) over ``seconds``, and episodes ended.

    ``clock="cpu"`` counts this process's CPU time instead of wall time: steadier where other
    jobs share the cores (the process's time off the CPU is not counted).
    """
    warm_up(step, warmup)
    now_fn = CLOCKS[clock]
    n = episodes = 0
    start = now_fn()
    end = start + seconds
    now = start
    while now < end:
        episodes += step()
        n += 1
        now = now_fn()
    return n / (now - start), episodes


def random_actions(n_actions: int, seed: int = SEED, block: int = 4096) -> Iterator[int]:
    """Uniform random actions as plain ints, drawn from a seeded generator a block at a time.

    One ``Generator.integers`` call costs about 2 us, as much as a tenth of a decision
    here: drawing 4,096 at once keeps the random numbers out of what is measured, for
    mixed-traffic and highway-env alike.
    """
    rng = np.random.default_rng(seed)
    while True:
        yield from rng.integers(n_actions, size=block).tolist()


def ego_env_stepper(scenario: str) -> Callable[[], bool]:
    """One decision of the Gymnasium ego env with a random action, resetting on episode end."""
    env = mixed_traffic.ego_env(scenario)
    actions = random_actions(N_ACTIONS)
    env.reset(seed=SEED)

    def step():
        _, _, terminated, truncated, _ = env.step(next(actions))
        if terminated or truncated:
            env.reset()
            return True
        return False

    return step


def parallel_env_stepper(scenario: str) -> Callable[[], bool]:
    """One decision of the PettingZoo env: the ego's random action, the MVs' from their policies."""
    env = mixed_traffic.parallel_env(scenario)
    ego_actions = random_actions(N_ACTIONS)
    state = {}
    state["obs"], _ = env.reset(seed=SEED)

    def step():
        actions = env.with_mv_actions(state["obs"], ego=next(ego_actions))
        state["obs"], *_ = env.step(actions)
        if not env.agents:
            state["obs"], _ = env.reset()
            return True
        return False

    return step


def supervisor_cost(scenario: str, seconds: float, warmup: float, clock: str = "wall") -> dict[str, float]:
    """Microseconds per decision of the safety supervisor (judge, check and reachable, as
    SafeRL's act does) and of the env step, in one loop of random proposals sent to the env
    after the supervisor's replacement; and their ratio (the baselines issue: under 0.2)."""
    from mixed_traffic.safety import SafetySupervisor

    env = mixed_traffic.ego_env(scenario)
    supervisor = SafetySupervisor.from_scenario(env.scenario)
    proposals = random_actions(N_ACTIONS)
    env.reset(seed=SEED)
    now_fn = CLOCKS[clock]
    spent = {"supervisor": 0.0, "env_step": 0.0}

    def step():
        proposal = next(proposals)
        t0 = now_fn()
        snapshot = env.snapshot()
        judgement = supervisor.judge(snapshot)
        verdict = supervisor.check(proposal, snapshot, judgement)
        supervisor.reachable(snapshot, judgement)
        t1 = now_fn()
        _, _, terminated, truncated, _ = env.step(verdict.replacement)
        if terminated or truncated:
            env.reset()
        t2 = now_fn()
        spent["supervisor"] += t1 - t0
        spent["env_step"] += t2 - t1
        return terminated or truncated

    warm_up(step, warmup)
    spent.update(supervisor=0.0, env_step=0.0)
    decisions = 0
    end = now_fn() + seconds
    while now_fn() < end:
        step()
        decisions += 1
    figures = {key: value / decisions * 1e6 for key, value in spent.items()}
    figures["ratio"] = figures["supervisor"] / figures["env_step"]
    return figures


HIGHWAY_ID = "highway-fast-v0"
HIGHWAY_KEYS = [
    "lanes_count",
    "vehicles_count",
    "simulation_frequency",
    "policy_frequency",
    "duration",
    "offscreen_rendering",
    "action",
    "other_vehicles_type",
]


def highway_env_stepper(vehicles: int) -> Callable[[], bool]:
    """One decision of highway-fast-v0 set up like mixed-traffic, with random meta actions."""
    import gymnasium
    import highway_env  # noqa: F401  (registers the envs)

    config = {
        "lanes_count": 2,
        "vehicles_count": vehicles,
        "simulation_frequency": 10,  # [Hz]: physics steps of 0.1 s
        "policy_frequency": 5,  # [Hz]: 2 physics steps a decision
        "duration": 1000,  # [s]: episodes end by crashing, as in mixed-traffic they end by the road's end
        "offscreen_rendering": True,
        "action": {"type": "DiscreteMetaAction"},
    }
    env = gymnasium.make(HIGHWAY_ID, config=config, render_mode=None)
    env.unwrapped.configure(config)  # make sure; takes effect at reset
    env.reset(seed=SEED)
    effective = {k: env.unwrapped.config[k] for k in HIGHWAY_KEYS}
    wrong = {k: (effective[k], v) for k, v in config.items() if effective[k] != v}
    if wrong:
        raise RuntimeError(f"highway-env ignored config keys (effective, wanted): {wrong}")
    others = [v for v in env.unwrapped.road.vehicles if v not in env.unwrapped.controlled_vehicles]
    unchecked = sum(not v.check_collisions for v in others)
    print(f"  {HIGHWAY_ID} config: {effective}; {len(others)} other vehicles, {unchecked} without collision checks")
    actions = random_actions(env.action_space.n)

    def step():
        _, _, terminated, truncated, _ = env.step(next(actions))
        if terminated or truncated:
            env.reset()
            return True
        return False

    return step


def highway_available() -> bool:
    try:
        import highway_env  # noqa: F401
    except Exception as error:  # noqa: BLE001  (any import failure means: skip it)
        print(f"highway-env not available ({type(error).__name__}: {error}); skipping it")
        return False
    return True


# --- the report -------------------------------------------------------------------------


def run_all(seconds: float, warmup: float, twenty_path: str, clock: str = "wall") -> dict:
    scenarios = {2: "paper-two-lane", 20: twenty_path}
    names = {2: "paper-two-lane", 20: "twenty-mv"}
    figures: dict[str, float] = {}
    episodes: dict[str, int] = {}  # episodes ended while timing: resets are in the loop
    rows = []  # (case, env, vehicles)
    for vehicles, scenario in scenarios.items():
        for env_name, stepper in (("ego_env", ego_env_stepper), ("parallel_env", parallel_env_stepper)):
            case = f"{env_name}/{names[vehicles]}"
            print(f"measuring {case} ...", flush=True)
            figures[case], episodes[case] = measure(stepper(scenario), seconds, warmup, clock)
            rows.append((case, env_name, vehicles))
    if highway_available():
        for vehicles in scenarios:
            case = f"{HIGHWAY_ID}/{vehicles}"
            print(f"measuring {case} ...", flush=True)
            figures[case], episodes[case] = measure(highway_env_stepper(vehicles), seconds, warmup, clock)
            rows.append((case, HIGHWAY_ID, vehicles))
    ratios = {}
    for case, env_name, vehicles in rows:
        reference = figures.get(f"{HIGHWAY_ID}/{vehicles}")
        if env_name != HIGHWAY_ID and reference:
            ratios[f"{env_name}/{vehicles}"] = figures[case] / reference
    print_table(rows, figures, episodes, ratios)
    supervisor = {}
    for vehicles, scenario in scenarios.items():
        print(f"measuring the safety supervisor on {names[vehicles]} ...", flush=True)
        supervisor[names[vehicles]] = cost = supervisor_cost(scenario, seconds, warmup, clock)
        print(
            f"  supervisor {cost['supervisor']:.1f} us, env step {cost['env_step']:.1f} us a decision: "
            f"{cost['ratio']:.2f} of a step (target: under 0.20)"
        )
    return {**figures, "ratios": ratios, "supervisor": supervisor}


def print_table(rows, figures, episodes, ratios) -> None:
    print()
    print(f"{'env':<32} {'vehicles':>8} {'decisions/s':>12} {'episodes':>9} {'vs highway-env':>15}")
    print("-" * 80)
    for case, env_name, vehicles in rows:
        ratio = ratios.get(f"{env_name}/{vehicles}")
        shown = f"{ratio:.2f}x" if ratio is not None else ""
        print(f"{case:<32} {vehicles:>8} {figures[case]:>12.1f} {episodes[case]:>9} {shown:>15}")
    print("(vehicles: other vehicles besides the ego; episodes: ended, and reset, while timing;")
    print(" ratio: mixed-traffic / highway-env decisions per second)")


def profile(seconds: float, warmup: float, twenty_path: str) -> None:
    """cProfile of the ego_env case with 20 MVs: top 25 by cumulative and by total time."""
    step = ego_env_stepper(twenty_path)
    warm_up(step, warmup)
    profiler = cProfile.Profile()
    n = 0
    end = time.perf_counter() + seconds
    profiler.enable()
    while time.perf_counter() < end:
        step()
        n += 1
    profiler.disable()
    print(f"ego_env/twenty-mv: {n} decisions profiled in ~{seconds:g} s (cProfile slows it down)")
    stats = pstats.Stats(profiler).strip_dirs()
    for key in ("cumulative", "tottime"):
        print(f"\n=== top 25 by {key} ===")
        stats.sort_stats(key).print_stats(25)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="timing budget per measurement (default 5)")
    parser.add_argument("--warmup", type=float, default=1.0, help="warm-up seconds before each measurement")
    parser.add_argument("--json", metavar="PATH", help="also write the figures to this JSON file")
    parser.add_argument(
        "--clock", choices=sorted(CLOCKS), default="wall", help="decisions per wall second (default) or per CPU second"
    )
    parser.add_argument(
        "--profile", action="store_true", help="instead of the table, cProfile ego_env with 20 MVs for --seconds"
    )
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory() as folder:
        twenty_path = str(Path(folder) / "twenty-mv.toml")
        Path(twenty_path).write_text(twenty_mv_toml(), encoding="utf-8")
        if args.profile:
            profile(args.seconds, args.warmup, twenty_path)
            return
        results = run_all(args.seconds, args.warmup, twenty_path, args.clock)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
