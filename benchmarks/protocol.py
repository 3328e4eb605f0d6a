"""What the policy's own process costs per decision: the same decisions in-process and over the protocol.

    python benchmarks/protocol.py --episodes 5 --learner rule-based    # dense-highway, sandboxed

It records the observations and snapshots of ``--episodes`` episodes of ``--scenario``
played by ``--learner`` in this process, then asks for the action of every recorded
decision twice, in alternation (``--repeats`` rounds, medians reported): from the learner
in this process, and from the same learner in a :class:`~mixed_traffic.benchmark.sandbox.PolicyProcess`
(bubblewrap, or ``--unsandboxed``), one act request per decision.
The difference per decision is the protocol's overhead: encoding, two pipe transfers,
decoding, the snapshot rebuilt. It also times the policy process's start (bubblewrap,
Python, the harness's imports) and checks that both gave the same actions.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import mixed_traffic
from mixed_traffic.benchmark import protocol
from mixed_traffic.benchmark.lockstep import episode_request, task_request
from mixed_traffic.benchmark.sandbox import Limits, PolicyProcess, stage_submission
from mixed_traffic.benchmark.submission import load_submission
from mixed_traffic.learner import make_learner


def record(scenario: str, learner_name: str, episodes: int) -> list[list[tuple]]:
    env = mixed_traffic.ego_env(scenario)
    runs = []
    for seed in range(episodes):
        learner = make_learner(learner_name, env.scenario, seed=seed)
        observation, _ = env.reset(seed=seed)
        decisions, done = [], False
        while not done:
            snapshot = env.snapshot()
            action = learner.act(observation, snapshot)
            decisions.append((observation, snapshot, action))
            observation, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
        runs.append(decisions)
    return runs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="dense-highway")
    parser.add_argument("--learner", default="rule-based")
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--unsandboxed", action="store_true")
    args = parser.parse_args()
    runs = record(args.scenario, args.learner, args.episodes)
    n = sum(len(r) for r in runs)
    with tempfile.TemporaryDirectory() as parent:
        folder = Path(parent) / "bench"
        folder.mkdir()
        (folder / "submission.toml").write_text(f'name = "bench"\n[agent]\nlearner = "{args.learner}"\n')
        submission = load_submission(folder)
        staged = stage_submission(str(folder))
        started = time.perf_counter()
        process = PolicyProcess(staged, Limits(), sandboxed=not args.unsandboxed)
        startup = time.perf_counter() - started
        try:
            local_times, remote_times, same = [], [], True
            for _ in range(args.repeats):
                seconds = 0.0
                for seed, decisions in enumerate(runs):
                    learner = make_learner(args.learner, mixed_traffic.ego_env(args.scenario).scenario, seed=seed)
                    t = time.perf_counter()
                    for observation, snapshot, _ in decisions:
                        learner.act(observation, snapshot)
                    seconds += time.perf_counter() - t
                local_times.append(seconds / n)
                seconds = 0.0
                for seed, decisions in enumerate(runs):
                    process.start_episode()
                    process.request(task_request(submission, 0, args.scenario, seed), "ok")
                    process.request(episode_request(0, decisions[0][1].road, None), "ok")
                    t = time.perf_counter()
                    for observation, snapshot, action in decisions:
                        request = protocol.encode_act(observation, snapshot, False, None)
                        same &= process.request(request, "action") == action
                    seconds += time.perf_counter() - t
                remote_times.append(seconds / n)
        finally:
            process.close()
            shutil.rmtree(Path(staged).parent, ignore_errors=True)
    local, remote = statistics.median(local_times), statistics.median(remote_times)
    report = {
        "scenario": args.scenario,
        "learner": args.learner,
        "sandboxed": not args.unsandboxed,
        "decisions": n,
        "in_process_us": round(local * 1e6, 1),
        "policy_process_us": round(remote * 1e6, 1),
        "overhead_us": round((remote - local) * 1e6, 1),
        "startup_seconds": round(startup, 2),
        "same_actions": same,
    }
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
