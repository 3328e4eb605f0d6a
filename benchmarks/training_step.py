"""Where a training decision's time goes: env step, safety supervisor, acting, the mini-batch update.

Runs SafeRL (safe-ddqn) training decisions on ``paper-two-lane`` exactly as the training
loop does (one torch thread), timing each part separately with ``time.perf_counter``, and
prints microseconds per decision and the supervisor's cost as a fraction of one env step
(the baselines issue asks for under a fifth). The traffic snapshot the supervisor reads is
timed on its own: the env builds it only when asked (``env.snapshot()``), so only a
supervised learner pays for it.

    python benchmarks/training_step.py                # ~20 s
    python benchmarks/training_step.py --decisions 5000 --json step.json
"""

from __future__ import annotations

import argparse
import json
import time

import torch
from mixed_traffic.agents.ddqn import SafeDDQN

import mixed_traffic
from mixed_traffic.learner import Transition


def measure(decisions: int, seed: int = 0) -> dict[str, float]:
    torch.set_num_threads(1)
    env = mixed_traffic.ego_env("paper-two-lane")
    learner = SafeDDQN(env.scenario, seed=seed)
    learner.begin_epoch(500)  # epsilon half-way: a mix of greedy and random actions
    totals = dict.fromkeys(("env_step", "snapshot", "supervisor", "act_network", "update", "observe"), 0.0)
    observation, _ = env.reset(seed=seed)
    episode = 0
    for n in range(decisions + 300):
        if n == 300:  # warm-up done (buffer past learning_starts)
            totals = dict.fromkeys(totals, 0.0)
        t0 = time.perf_counter()
        proposed = super(SafeDDQN, learner).act(observation, explore=True)
        t1 = time.perf_counter()
        snapshot = env.snapshot()  # built when asked for: only a supervised learner pays for it
        t1s = time.perf_counter()
        judgement = learner.supervisor.judge(snapshot)  # what SafeDDQN.act does: judge once, then
        verdict = learner.supervisor.check(proposed, snapshot, judgement)  # the verdict and
        learner.supervisor.reachable(snapshot, judgement)  # the actions the next target may use
        t2 = time.perf_counter()
        next_observation, reward, terminated, truncated, _ = env.step(verdict.replacement)
        t3 = time.perf_counter()
        learner.observe(Transition(observation, verdict.replacement, reward, next_observation, terminated))
        t4 = time.perf_counter()
        learner.update()
        t5 = time.perf_counter()
        for key, seconds in zip(totals, (t3 - t2, t1s - t1, t2 - t1s, t1 - t0, t5 - t4, t4 - t3), strict=True):
            totals[key] += seconds
        observation = next_observation
        if terminated or truncated:
            episode += 1
            observation, _ = env.reset(seed=seed + episode)
    per_decision = {key: value / decisions * 1e6 for key, value in totals.items()}
    per_decision["total"] = sum(per_decision.values())
    per_decision["supervisor_over_env_step"] = per_decision["supervisor"] / per_decision["env_step"]
    per_decision["with_snapshot_over_env_step"] = (
        per_decision["supervisor"] + per_decision["snapshot"]
    ) / per_decision["env_step"]
    return per_decision


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--decisions", type=int, default=8000)
    parser.add_argument("--json", metavar="PATH", help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    figures = measure(args.decisions)
    print(f"safe-ddqn training on paper-two-lane, {args.decisions} decisions, one torch thread")
    print(f"{'part':<28}{'us / decision':>14}{'share':>8}")
    for key in ("env_step", "snapshot", "supervisor", "act_network", "observe", "update"):
        print(f"{key:<28}{figures[key]:>14.1f}{figures[key] / figures['total']:>8.0%}")
    print(f"{'total':<28}{figures['total']:>14.1f}")
    print(f"supervisor / env step: {figures['supervisor_over_env_step']:.2f} (target: under 0.20)")
    print(f"supervisor and the snapshot it reads / env step: {figures['with_snapshot_over_env_step']:.2f}")
    print(f"=> {1e6 / figures['total']:.0f} training decisions/s")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(figures, handle, indent=2)


if __name__ == "__main__":
    main()
