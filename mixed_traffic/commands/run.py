"""``mixed-traffic run``: play episodes with a simple ego policy and print their outcomes."""

from __future__ import annotations

import json
from collections import Counter

import mixed_traffic
from mixed_traffic.commands.values import COUNT, SEED


def episode_outcome(info: dict, truncated: bool) -> str:
    if info["collision"]:
        return "collision with " + ", ".join(info["collided_with"])
    if info["off_road"]:
        return "off-road"
    if info["reached_end"]:
        return "reached the end"
    return "time limit" if truncated else "running"


def run_episodes(scenario: str, episodes: int, seed: int, policy: str):
    """Play ``episodes`` episodes of the ego env with a simple policy; yield one record each."""
    from mixed_traffic.learner import make_learner

    env = mixed_traffic.ego_env(scenario, mv_infos=True)  # every MV's decision is printed
    ego = make_learner(policy, env.scenario, seed=seed)
    for episode in range(episodes):
        obs, info = env.reset(seed=seed + episode)
        total, steps, terminated, truncated = 0.0, 0, False, False
        lane_changes = Counter()
        while not (terminated or truncated):
            obs, reward, terminated, truncated, info = env.step(ego.act(obs, env.snapshot()))
            total += reward
            steps += 1
            for name, mv in info["mvs"].items():
                if mv["decision"] != "keep":
                    lane_changes[name] += 1
        yield {
            "episode": episode,
            "seed": seed + episode,
            "outcome": episode_outcome(info, truncated),
            "return": round(total, 3),
            "decisions": steps,
            "time_s": round(info["time"], 1),
            "progress": round(info["progress"], 3),
            "mv_lane_change_decisions": dict(lane_changes),
        }


def cmd_run(args) -> int:
    for record in run_episodes(args.scenario, args.episodes, args.seed, args.policy):
        if args.json:
            print(json.dumps(record))
        else:
            print(
                f"episode {record['episode']:3d}  seed {record['seed']:4d}  {record['outcome']:<28}"
                f" return {record['return']:9.1f}  {record['decisions']:4d} decisions"
                f"  {record['time_s']:5.1f} s  progress {record['progress']:.0%}"
            )
    return 0


def register(commands) -> None:
    run = commands.add_parser("run", help="play episodes with a simple ego policy and print their outcomes")
    run.add_argument("--scenario", default="paper-two-lane", help="built-in name or .toml path (default: %(default)s)")
    run.add_argument("--episodes", type=COUNT, default=5, help="how many episodes (default: %(default)s)")
    run.add_argument("--seed", type=SEED, default=0, help="seed of the first episode; episode i uses seed + i")
    run.add_argument(
        "--policy",
        choices=["random", "cruise"],
        default="random",
        help="the ego's policy: uniformly random actions (the default) or cruise (keep the lane and the speed)",
    )
    run.add_argument("--json", action="store_true", help="print one JSON object per episode")
    run.set_defaults(func=cmd_run)
