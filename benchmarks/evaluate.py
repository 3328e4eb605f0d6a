"""How long evaluating the baselines takes, against the bare env's time for the same decisions.

    python benchmarks/evaluate.py --workers 1 2 --out /tmp/bench          # the five baselines, suite v1
    python benchmarks/evaluate.py --suite v2 --submissions cruise --workers 2 --episodes 20 \\
        --lockstep 1 8 --bare                                              # lockstep against one task at a time

For each lockstep K and worker count it evaluates every submission in turn (the CLI's path:
sandboxed worker processes, each playing K tasks side by side; ``--lockstep 1``: one at a
time), writes the results to ``OUT/I-lockstep-K/workers-W/NAME.json`` (I: the run's place) and prints the wall time
per submission and in all, the workers' CPU time (theirs and their policy processes'),
the episodes played, and the speed-up over the first worker count. It checks that every
run gave byte-identical results (but for the commit, which moves if someone commits during
the measurement).

``--bare`` also plays, in this process and in the same run, the very episodes each
evaluation played (the same scenarios and seeds) with the bare env: ``reset`` and ``step``
with the actions of the submission's learner built here and asked without a snapshot (so
for a policy that reads none, such as ``cruise``, the same decisions), and prints each
evaluation's time over the bare env's: CPU over CPU, and wall (from the first policy process
ready: the start of the workers, a few seconds, left out) times the workers over CPU.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import mixed_traffic
from mixed_traffic.benchmark import evaluate, get_suite, load_submission, write_results
from mixed_traffic.benchmark.leaderboard import compared
from mixed_traffic.benchmark.results import dumps
from mixed_traffic.learner import make_learner

BASELINES = ["safe-ddqn", "ddqn", "rule-based", "cruise", "random"]


def bare_decisions(scenario: str, seeds: list[int], learner: str, learner_seed: int) -> int:
    """Play ``seeds`` of ``scenario`` with ``learner`` in this process, the env alone; the decisions made."""
    env = mixed_traffic.ego_env(scenario)
    policy = make_learner(learner, env.scenario, seed=learner_seed)
    decisions = 0
    for seed in seeds:
        observation, _ = env.reset(seed=seed)
        done = False
        while not done:
            observation, _, terminated, truncated, _ = env.step(policy.act(observation, None))
            done = terminated or truncated
            decisions += 1
    return decisions


def bare_env(suite, results: dict, learner: str) -> dict:
    """[s] CPU time of the bare env on the episodes ``results`` played, and their decisions."""
    decisions, started = 0, time.process_time()
    for name, figures in results["scenarios"].items():
        seeds = suite.episode_seeds(name)[: figures["seeds_played"]]
        decisions += bare_decisions(suite.source(name), seeds, learner, seeds[0])
    return {"cpu_seconds": round(time.process_time() - started, 3), "decisions": decisions}


def machine() -> dict:
    model = "unknown"
    try:
        with open("/proc/cpuinfo") as handle:
            model = next(line.split(":", 1)[1].strip() for line in handle if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"cpu": model, "cores": os.cpu_count(), "python": platform.python_version()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--lockstep", type=int, nargs="+", default=[8], help="tasks a worker plays side by side")
    parser.add_argument("--submissions", nargs="+", default=BASELINES)
    parser.add_argument("--root", default="leaderboard/submissions")
    parser.add_argument("--suite", default="v1")
    parser.add_argument("--scenarios", nargs="+", help="only these scenarios")
    parser.add_argument("--episodes", type=int, help="narrow each scenario to N seeds (a quicker measurement)")
    parser.add_argument("--bare", action="store_true", help="time the bare env on the same episodes too")
    parser.add_argument("--out", default="/tmp/mixed-traffic-bench")
    args = parser.parse_args()
    suite = get_suite(args.suite)
    report, texts, bare = {}, {}, {}
    for run, lockstep in enumerate(args.lockstep):  # repeat a K to alternate: --lockstep 1 8 1 8
        for workers in args.workers:
            total, row = 0.0, {}
            for name in args.submissions:
                started = time.perf_counter()
                submission = load_submission(Path(args.root) / name)
                narrowed = {"scenarios": args.scenarios, "episodes": args.episodes}
                results, timing = evaluate(submission, suite, workers=workers, lockstep=lockstep, **narrowed)
                seconds = time.perf_counter() - started
                total += seconds
                played = sum(s["seeds_played"] for s in results["scenarios"].values())
                cpu = timing["worker_cpu_seconds"]
                row[name] = {"seconds": round(seconds, 1), "worker_cpu_seconds": cpu, "seeds_played": played}
                if args.bare:
                    if name not in bare:
                        bare[name] = bare_env(suite, results, submission.learner)
                    env = bare[name]["cpu_seconds"]
                    playing = timing["wall_seconds"] - timing.get("ready_seconds", 0.0)  # once a policy is up
                    row[name].update(
                        cpu_over_bare=round(cpu / env, 2), wall_over_bare=round(playing * workers / env, 2)
                    )
                write_results(
                    Path(args.out) / f"{run}-lockstep-{lockstep}" / f"workers-{workers}" / f"{name}.json", results
                )
                texts.setdefault(name, set()).add(dumps(compared(results)))  # all but commit and version
                ratio = f"  x{row[name]['cpu_over_bare']} CPU, x{row[name]['wall_over_bare']} wall" if args.bare else ""
                print(
                    f"lockstep {lockstep}  workers {workers}  {name:12s} {seconds:7.1f} s  {cpu:7.1f} CPU s  "
                    f"{played:5d} episodes{ratio}",
                    flush=True,
                )
            cpu_total = round(sum(r["worker_cpu_seconds"] for r in row.values()), 1)
            report[f"{run}: lockstep {lockstep}, workers {workers}"] = {
                "total_seconds": round(total, 1),
                "worker_cpu_seconds": cpu_total,
                "submissions": row,
            }
    first = next(iter(report.values()))
    for entry in report.values():
        entry["speedup"] = round(first["total_seconds"] / entry["total_seconds"], 2)
    identical = all(len(t) == 1 for t in texts.values())
    load = [round(x, 2) for x in os.getloadavg()]
    summary = {"suite": args.suite, "scenarios": args.scenarios, "episodes": args.episodes, "machine": machine()}
    summary.update(identical_results=identical, load_average=load, bare_env=bare, runs=report)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "benchmark.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
