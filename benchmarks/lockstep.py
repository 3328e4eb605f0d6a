"""One worker's hand-off to its policy process, K tasks at a time, against the bare env.

    python benchmarks/lockstep.py --lockstep 1 8 --submission cruise     # 3 v2 scenarios, 2 tasks each

Plays the same tasks (``--tasks`` per scenario of ``--episodes`` public seeds each) the way a
worker does (:func:`mixed_traffic.benchmark.lockstep.play`, one sandboxed policy process,
``--unsandboxed`` without bubblewrap) once for each K of ``--lockstep``, then the same
episodes with the bare env in this process (``reset`` and ``step`` with the submission's
learner built here, asked without a snapshot: for a policy that reads none, the same
decisions). It prints the worker's CPU time, the policy process's, their sum and the wall
time, each over the bare env's CPU time. No pool, no rounds: what K does to a decision's cost.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from pathlib import Path

from evaluate import bare_decisions  # benchmarks/evaluate.py, beside this script

from mixed_traffic.benchmark import get_suite, load_submission
from mixed_traffic.benchmark.lockstep import play
from mixed_traffic.benchmark.sandbox import Limits, PolicyProcess, Task, stage_submission


class Tasks:
    """What the pool would send a worker: every task, then None; collects nothing of what comes back."""

    def __init__(self, tasks: list[Task]):
        self.queue = [*enumerate(tasks), None]

    def poll(self) -> bool:  # None only once the worker has played every task, as the pool sends it
        return bool(self.queue) and self.queue[0] is not None

    def recv(self):
        return self.queue.pop(0)

    def send(self, message) -> None:
        pass


def bare_env(tasks: list[Task], learner: str) -> tuple[float, int]:
    decisions, started = 0, time.process_time()
    for task in tasks:
        decisions += bare_decisions(task.scenario, task.seeds, learner, task.learner_seed)
    return time.process_time() - started, decisions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--submission", default="cruise")
    parser.add_argument("--root", default="leaderboard/submissions")
    parser.add_argument("--suite", default="v2")
    parser.add_argument("--scenarios", nargs="+", default=["paper-random", "dense-highway", "stop-and-go"])
    parser.add_argument("--tasks", type=int, default=2, help="tasks per scenario")
    parser.add_argument("--episodes", type=int, default=10, help="episodes per task")
    parser.add_argument("--lockstep", type=int, nargs="+", default=[1, 8])
    parser.add_argument("--unsandboxed", action="store_true")
    args = parser.parse_args()
    suite = get_suite(args.suite)
    submission = load_submission(Path(args.root) / args.submission)
    tasks = []
    for name in args.scenarios:
        seeds = suite.episode_seeds(name)
        for k in range(args.tasks):
            first = k * args.episodes
            chunk = tuple(seeds[first : first + args.episodes])
            tasks.append(Task(suite.source(name), chunk, learner_seed=seeds[first], first_episode=first))
    staged = stage_submission(submission)
    runs = []
    try:
        for lockstep in args.lockstep:
            process = PolicyProcess(staged, Limits(), sandboxed=not args.unsandboxed)
            try:
                policy, worker, wall = process.cpu_seconds(), time.process_time(), time.perf_counter()
                play(Tasks(tasks), submission, Limits(), process, lockstep)
                wall, worker = time.perf_counter() - wall, time.process_time() - worker
                policy = process.cpu_seconds() - policy
            finally:
                process.close()
            runs.append({"lockstep": lockstep, "worker_cpu": worker, "policy_cpu": policy, "wall": wall})
    finally:
        shutil.rmtree(Path(staged).parent, ignore_errors=True)
    bare, decisions = bare_env(tasks, submission.learner)
    for run in runs:
        run.update({f"{key}_over_bare": round(run[key] / bare, 2) for key in ("worker_cpu", "policy_cpu", "wall")})
        run["cpu_over_bare"] = round((run["worker_cpu"] + run["policy_cpu"]) / bare, 2)
        run.update({key: round(run[key], 2) for key in ("worker_cpu", "policy_cpu", "wall")})
    report = {"submission": args.submission, "decisions": decisions, "bare_cpu_seconds": round(bare, 2)}
    report.update(load_average=[round(x, 2) for x in os.getloadavg()], runs=runs)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
