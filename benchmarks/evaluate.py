"""How long evaluating the baselines on a whole deployment suite takes, and how it scales with workers.

    python benchmarks/evaluate.py --workers 1 2 --out /tmp/bench      # the five baselines, suite v1

For each worker count it evaluates every submission in turn (the CLI's path: sandboxed
worker processes), writes the results to ``OUT/workers-W/NAME.json`` and prints the wall
time per submission and in all, the workers' CPU time (what the wall time would be on
idle cores, times the workers), the episodes played, and the speed-up over the first
worker count. It also checks that every worker count gave byte-identical results (but for the commit,
which moves if someone commits during the measurement).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from mixed_traffic.benchmark import evaluate, get_suite, load_submission, write_results
from mixed_traffic.benchmark.leaderboard import compared
from mixed_traffic.benchmark.results import dumps

BASELINES = ["safe-ddqn", "ddqn", "rule-based", "cruise", "random"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--submissions", nargs="+", default=BASELINES)
    parser.add_argument("--root", default="leaderboard/submissions")
    parser.add_argument("--suite", default="v1")
    parser.add_argument("--episodes", type=int, help="narrow each scenario to N seeds (a quicker measurement)")
    parser.add_argument("--out", default="/tmp/mixed-traffic-bench")
    args = parser.parse_args()
    suite = get_suite(args.suite)
    report, texts = {}, {}
    for workers in args.workers:
        total, row = 0.0, {}
        for name in args.submissions:
            started = time.perf_counter()
            submission = load_submission(Path(args.root) / name)
            results, timing = evaluate(submission, suite, workers=workers, episodes=args.episodes)
            seconds = time.perf_counter() - started
            total += seconds
            played = sum(s["seeds_played"] for s in results["scenarios"].values())
            cpu = timing["worker_cpu_seconds"]
            row[name] = {"seconds": round(seconds, 1), "worker_cpu_seconds": cpu, "seeds_played": played}
            write_results(Path(args.out) / f"workers-{workers}" / f"{name}.json", results)
            texts.setdefault(name, set()).add(dumps(compared(results)))  # all but commit and version
            print(f"workers {workers}  {name:12s} {seconds:7.1f} s  {cpu:7.1f} CPU s  {played:5d} episodes", flush=True)
        cpu_total = round(sum(r["worker_cpu_seconds"] for r in row.values()), 1)
        report[workers] = {"total_seconds": round(total, 1), "worker_cpu_seconds": cpu_total, "submissions": row}
        print(f"workers {workers}  all          {total:7.1f} s", flush=True)
    first = args.workers[0]
    for entry in report.values():
        entry["speedup"] = round(report[first]["total_seconds"] / entry["total_seconds"], 2)
    identical = all(len(t) == 1 for t in texts.values())
    load = [round(x, 2) for x in os.getloadavg()]
    summary = {"suite": args.suite, "episodes": args.episodes, "identical_results": identical, "load_average": load}
    summary["runs"] = report
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "benchmark.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
