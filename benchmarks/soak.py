"""A long run of the ego env with random actions that checks it stays clean.

Plays ``--decisions`` random ego decisions (a seeded ``numpy.random.Generator``) on
``--scenario`` (dense traffic with inflow by default), resetting whenever an episode
ends (episode ``k`` is reset with seed ``seed + k``, so any failure replays on its own),
and checks:

* every observation and reward is finite, and every observation is in the observation space;
* no pymunk body or shape leaks across resets: at every reset the world's space holds the
  scenario's vehicles and road walls, no more; every body, shape and space the env ever made
  is tracked by a weak reference, and after a garbage collection (at every memory sample
  and at the end) only the current episode's are alive;
* resident memory (``/proc/self/statm``) grows by less than ``--max-growth`` (5%) from the
  end of the warm-up (the first 10% of decisions) to its peak over the rest of the run.

Prints a progress bar and a summary; exits 1 if a check failed.

Run::

    python benchmarks/soak.py                           # 1,000,000 decisions on dense-highway
    python benchmarks/soak.py --decisions 20000 --scenario paper-two-lane
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
import weakref
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

import mixed_traffic

PAGE = os.sysconf("SC_PAGE_SIZE")  # [bytes]
SAMPLES = 50  # memory samples (with a garbage collection and a leak check each) over a run
CHUNK = 1000  # decisions between progress-bar updates


def resident_bytes() -> int:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * PAGE


@dataclass
class SoakResult:
    scenario: str
    decisions: int = 0
    episodes: int = 0
    seconds: float = 0.0
    bodies_at_reset: tuple[int, int] = (0, 0)  # (min, max) over resets
    shapes_at_reset: tuple[int, int] = (0, 0)
    most_live_spaces: int = 0  # after a garbage collection; 1 is the current episode's
    rss_after_warmup: int = 0  # [bytes]
    rss_peak: int = 0  # [bytes] after the warm-up
    rss_end: int = 0  # [bytes]
    failures: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def rss_growth(self) -> float:
        """Peak resident memory after the warm-up over that at its end, minus 1."""
        return self.rss_peak / self.rss_after_warmup - 1.0 if self.rss_after_warmup else 0.0

    def summary(self) -> str:
        mib = 2**20
        lines = [
            f"soak: {self.decisions:,} decisions, {self.episodes:,} episodes of {self.scenario} "
            f"in {self.seconds:.0f} s ({self.decisions / max(self.seconds, 1e-9):,.0f} decisions/s)",
            f"  pymunk at each reset: bodies {self.bodies_at_reset[0]}-{self.bodies_at_reset[1]}, "
            f"shapes {self.shapes_at_reset[0]}-{self.shapes_at_reset[1]}; "
            f"live spaces after gc: at most {self.most_live_spaces}",
            f"  resident memory: {self.rss_after_warmup / mib:.1f} MiB after warm-up, "
            f"peak {self.rss_peak / mib:.1f} MiB ({100 * self.rss_growth:+.2f}%), end {self.rss_end / mib:.1f} MiB",
        ]
        lines += [f"  FAILED: {failure}" for failure in self.failures] or ["  all checks passed"]
        return "\n".join(lines)


class _Tracker:
    """Weak references to every pymunk space, body and shape the env builds."""

    def __init__(self):
        self.spaces, self.bodies, self.shapes = weakref.WeakSet(), weakref.WeakSet(), weakref.WeakSet()

    def add(self, space) -> None:
        self.spaces.add(space)
        self.bodies.update(space.bodies)
        self.shapes.update(space.shapes)

    def leaks(self, space) -> str | None:
        """After a full collection, what is alive beyond ``space`` and its contents (None: nothing)."""
        self.add(space)  # with the vehicles that entered since its reset
        gc.collect()
        extra = (len(self.spaces) - 1, len(self.bodies) - len(space.bodies), len(self.shapes) - len(space.shapes))
        if any(extra):
            return f"{extra[0]} old spaces, {extra[1]} bodies and {extra[2]} shapes outlive their episode"
        return None


def soak(
    decisions: int = 1_000_000,
    scenario: str = "dense-highway",
    seed: int = 0,
    warmup: float = 0.1,
    max_growth: float = 0.05,
    progress: bool = True,
    **overrides,
) -> SoakResult:
    """Run the soak (see the module doc) and return what it measured and any failed check."""
    if decisions < 1:
        raise ValueError(f"decisions must be at least 1, got {decisions}")
    if not 0.0 < warmup < 1.0:
        raise ValueError(f"warmup must be a fraction of the run in (0, 1), got {warmup}")
    env = mixed_traffic.ego_env(scenario, **overrides)
    space = env.observation_space
    rng = np.random.default_rng(seed)
    tracker = _Tracker()
    result = SoakResult(scenario)
    failures = result.failures
    bodies, shapes = [], []
    walls = None  # shapes that are not vehicles: the road's, the same at every reset
    warm_at = max(1, int(warmup * decisions))
    sample_every = max(1, (decisions - warm_at) // SAMPLES)

    def check_observation(observation, reward: float, where: str) -> None:
        if not np.all(np.isfinite(observation)) or not np.isfinite(reward):
            failures.append(f"non-finite observation or reward {where}: {observation}, {reward}")
        elif not space.contains(observation):
            failures.append(f"observation outside {space} {where}: {observation}")

    def reset() -> None:
        nonlocal walls
        observation, _ = env.reset(seed=seed + result.episodes)
        world = env.parallel.world
        n_vehicles = 1 + len(env.scenario.mvs)  # the ego and the MVs the episode starts with
        n_bodies, n_shapes = len(world.space.bodies), len(world.space.shapes)
        walls = n_shapes - n_vehicles if walls is None else walls
        if n_bodies != n_vehicles or n_shapes != n_vehicles + walls:
            failures.append(
                f"episode {result.episodes} (seed {seed + result.episodes}): the space holds {n_bodies} bodies and "
                f"{n_shapes} shapes at reset; expected {n_vehicles} and {n_vehicles + walls}"
            )
        bodies.append(n_bodies)
        shapes.append(n_shapes)
        tracker.add(world.space)
        check_observation(observation, 0.0, f"at the reset of episode {result.episodes}")
        result.episodes += 1

    def sample_memory(step: int) -> None:
        leak = tracker.leaks(env.parallel.world.space)
        if leak:
            failures.append(f"after {step:,} decisions: {leak}")
        result.most_live_spaces = max(result.most_live_spaces, len(tracker.spaces))
        rss = resident_bytes()
        if step == warm_at:
            result.rss_after_warmup = rss
        else:
            result.rss_peak = max(result.rss_peak, rss)

    start = time.perf_counter()
    reset()
    bar = tqdm(total=decisions, unit="decision", unit_scale=True, mininterval=1.0, disable=not progress)
    for step in range(1, decisions + 1):
        observation, reward, terminated, truncated, _ = env.step(int(rng.integers(9)))
        check_observation(observation, reward, f"at decision {step:,} (episode {result.episodes - 1})")
        if len(failures) > 20:  # a broken env fails every step: stop early with the first ones
            failures.append("stopped after 20 failures")
            break
        if terminated or truncated:
            tracker.add(env.parallel.world.space)  # with the vehicles that entered during the episode
            reset()
        if step >= warm_at and (step - warm_at) % sample_every == 0:
            sample_memory(step)
        if step % CHUNK == 0:
            bar.update(CHUNK)
    bar.update(step - bar.n)
    bar.close()
    result.decisions = step
    result.seconds = time.perf_counter() - start
    sample_memory(step)
    result.rss_end = resident_bytes()
    result.bodies_at_reset, result.shapes_at_reset = (min(bodies), max(bodies)), (min(shapes), max(shapes))
    if result.rss_after_warmup and result.rss_growth >= max_growth:
        failures.append(
            f"resident memory grew {100 * result.rss_growth:.2f}% after the warm-up (limit {100 * max_growth:.0f}%)"
        )
    env.close()
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--decisions", type=int, default=1_000_000)
    parser.add_argument("--scenario", default="dense-highway")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--warmup", type=float, default=0.1, help="fraction of the run before memory is measured")
    parser.add_argument("--max-growth", type=float, default=0.05, help="allowed resident memory growth")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    result = soak(args.decisions, args.scenario, args.seed, args.warmup, args.max_growth, not args.no_progress)
    print(result.summary())
    return 0 if result.ok else 1


if __name__ == "__main__":
    sys.exit(main())
