"""Decisions per second of ``mixed_traffic.vector_env``, sync against async, for 1, 2 and 4 envs.

Figures are decisions per second over all sub-envs: a vector step of ``n`` envs counts
``n`` decisions. Each measurement builds the vector env, resets it with a seed, warms up for
``--warmup`` s, then steps random actions (a seeded ``numpy.random.Generator``) for
``--seconds`` of wall-clock time; sub-envs reset themselves when an episode ends
(Gymnasium's autoreset), and infos are batched as Gymnasium does, with every MV's info and
without (``mv_infos=False``). The single ``ego_env`` row is the same loop without a vector
env (resets by hand), for the cost of the vector layer itself.

``async`` runs one worker process per sub-env: on a 2-core machine it can at most double
the throughput, and it pays a pipe round trip per step (the infos, with every MV's, are
pickled back), so it gains most where a step costs most (``dense-highway``).

Run::

    python benchmarks/vector.py                               # both scenarios, ~2 min
    python benchmarks/vector.py --scenarios dense-highway --envs 1 2 --seconds 2 --json vector.json
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

import mixed_traffic


def rate_single(scenario: str, seconds: float, warmup: float, seed: int = 0) -> float:
    env = mixed_traffic.ego_env(scenario)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)

    def run(duration: float) -> int:
        steps, end = 0, time.perf_counter() + duration
        while time.perf_counter() < end:
            _, _, terminated, truncated, _ = env.step(int(rng.integers(9)))
            if terminated or truncated:
                env.reset()
            steps += 1
        return steps

    run(warmup)
    start = time.perf_counter()
    steps = run(seconds)
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def rate_vector(
    scenario: str, num_envs: int, mode: str, seconds: float, warmup: float, mv_infos: bool = True, seed: int = 0
) -> float:
    envs = mixed_traffic.vector_env(num_envs, scenario, mode, mv_infos=mv_infos)
    rng = np.random.default_rng(seed)
    envs.reset(seed=seed)

    def run(duration: float) -> int:
        steps, end = 0, time.perf_counter() + duration
        while time.perf_counter() < end:
            envs.step(rng.integers(9, size=num_envs))
            steps += 1
        return steps

    run(warmup)
    start = time.perf_counter()
    steps = run(seconds)
    rate = steps * num_envs / (time.perf_counter() - start)
    envs.close()
    return rate


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenarios", nargs="+", default=["paper-two-lane", "dense-highway"])
    parser.add_argument("--envs", nargs="+", type=int, default=[1, 2, 4])
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--warmup", type=float, default=1.0)
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args(argv)

    print(f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} at the start")
    print("| scenario | envs | sync | async | async / sync | sync, no MV infos | async, no MV infos | async / sync |")
    print("|---|---|---|---|---|---|---|---|")
    rows = []
    for scenario in args.scenarios:
        single = rate_single(scenario, args.seconds, args.warmup)
        print(f"| {scenario} | `ego_env`, no vector | {single:,.0f} | | | | | |", flush=True)
        rows.append({"scenario": scenario, "envs": 0, "single": single})
        for n in args.envs:
            row = {"scenario": scenario, "envs": n}
            cells = []
            for mv_infos, suffix in ((True, ""), (False, "_no_mv_infos")):
                for mode in ("sync", "async"):
                    row[mode + suffix] = rate_vector(scenario, n, mode, args.seconds, args.warmup, mv_infos)
                cells += [f"{row['sync' + suffix]:,.0f}", f"{row['async' + suffix]:,.0f}"]
                cells.append(f"{row['async' + suffix] / row['sync' + suffix]:.2f}x")
            print(f"| {scenario} | {n} | " + " | ".join(cells) + " |", flush=True)
            rows.append(row)
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    if args.json:
        with open(args.json, "w") as out:
            json.dump(rows, out, indent=2)


if __name__ == "__main__":
    main()
