"""Crashes between two MVs per 100 episodes, with the rule-based ego, on every built-in scenario.

The rule-based ego (``agents/rule_based.py``) is a considerate driver that never forces
anyone to brake hard, so a crash between two MVs in its episodes is the modelled
traffic's own. Each scenario plays ``--episodes`` episodes (seeds 0, 1, ...), and
``--random-episodes`` on the scenarios whose episodes differ by seed (a randomised
family, inflow, or noisy decisions); every contact between two MVs that begins is counted once, with the
cause the env's rich info gives it (``info["ego"]["mv_crashes"]``, see
``mixed_traffic/env/crashes.py``). The table goes to stdout; ``--json`` writes the figures
(rewritten atomically after every scenario, so a killed run keeps what it measured).

Run::

    python benchmarks/mv_crashes.py                          # 20 / 200 episodes a scenario
    python benchmarks/mv_crashes.py --episodes 5 --random-episodes 20 --json crashes.json
    python benchmarks/mv_crashes.py --scenario dense-highway --guard off   # the traffic without its guard
    python benchmarks/mv_crashes.py --guard off --decisions deterministic  # the MVs as suite v1 has them
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter

import mixed_traffic
from mixed_traffic.common.fileio import atomic_write_text
from mixed_traffic.drivers.guard import GUARD_OFF, GuardParams
from mixed_traffic.env.crashes import CAUSES
from mixed_traffic.learner import make_learner
from mixed_traffic.scenarios import builtin_names


def varies_by_seed(env) -> bool:
    """Whether the scenario's episodes differ by seed: a randomised family, inflow, or drivers who decide by chance."""
    env.reset(seed=0)
    noisy = any(driver.decision.noisy for driver in env.drivers.values())
    return env.template.is_random or bool(env.template.inflow) or noisy


def play(env, learner, seed: int) -> list[dict]:
    """One episode with the rule-based ego; every MV-MV crash that began, with its cause and time."""
    observations, _ = env.reset(seed=seed)
    crashes = []
    while env.agents:
        ego = learner.act(observations["ego"], env.snapshot())
        observations, _, _, _, infos = env.step(env.with_mv_actions(observations, ego=ego))
        now = infos["ego"]["time"]
        crashes += [crash | {"seed": seed, "time": round(now, 3)} for crash in infos["ego"]["mv_crashes"]]
    return crashes


def measure(name: str, episodes: int, random_episodes: int, overrides: dict) -> dict:
    env = mixed_traffic.parallel_env(name, infos="full", **overrides)
    n = random_episodes if varies_by_seed(env) else episodes
    learner = make_learner("rule-based", env.template)
    start = time.perf_counter()
    crashes, with_crash = [], 0
    for seed in range(n):
        found = play(env, learner, seed)
        crashes += found
        with_crash += bool(found)
    env.close()
    causes = Counter(crash["cause"] for crash in crashes)
    return {
        "scenario": name,
        "episodes": n,
        "mv_crashes": len(crashes),
        "per_100_episodes": round(100.0 * len(crashes) / n, 2),
        "episodes_with_a_crash": with_crash,
        "causes": {cause: causes[cause] for cause in CAUSES if causes[cause]},
        "seconds": round(time.perf_counter() - start, 1),
        "crashes": crashes,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20, help="episodes of a scenario that plays one episode")
    parser.add_argument("--random-episodes", type=int, default=200, help="episodes of a scenario that varies by seed")
    parser.add_argument("--scenario", action="append", help="a built-in scenario name or a path (repeatable)")
    parser.add_argument(
        "--guard",
        choices=("scenario", "on", "off"),
        default="scenario",
        help="the MVs' guard: as the scenario says, or all on / off",
    )
    parser.add_argument(
        "--decisions",
        choices=("scenario", "deterministic", "logit"),
        default="scenario",
        help="every driver's decision rule: as the scenario says, or all one rule",
    )
    parser.add_argument("--json", help="write the figures here")
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.random_episodes < 1:
        parser.error("--episodes and --random-episodes must be at least 1")
    overrides = {} if args.guard == "scenario" else {"guard": GuardParams() if args.guard == "on" else GUARD_OFF}
    if args.decisions != "scenario":
        overrides["decisions"] = args.decisions
    results = []
    print(f"{'scenario':<28} {'episodes':>8} {'crashes':>8} {'per 100':>8} {'with one':>8}  causes")
    for name in args.scenario or builtin_names():
        try:
            result = measure(name, args.episodes, args.random_episodes, overrides)
        except (ValueError, OSError) as error:
            print(f"mv_crashes: {error}", file=sys.stderr)
            return 2
        results.append(result)
        causes = ", ".join(f"{cause} {count}" for cause, count in result["causes"].items()) or "-"
        print(
            f"{name:<28} {result['episodes']:>8} {result['mv_crashes']:>8} {result['per_100_episodes']:>8.2f} "
            f"{result['episodes_with_a_crash']:>8}  {causes}",
            flush=True,
        )
        if args.json:
            atomic_write_text(
                args.json,
                json.dumps({"guard": args.guard, "decisions": args.decisions, "results": results}, indent=1) + "\n",
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
