"""The ego learns by REINFORCE through TorchRL's PettingZooWrapper; the MVs hold their lane.

TorchRL groups agents; here the ego is one group and every MV the other. The wrapper's
spec check passes on every built-in scenario (``use_mask=True``: every agent is present
from reset, a vehicle not on the road observes zeros and is marked by its
``info["on_road"]``).

    pip install torchrl
    python examples/torchrl_pettingzoo.py --iterations 3
"""

from __future__ import annotations

import argparse

import torch
from torchrl.envs import PettingZooWrapper
from torchrl.envs.utils import check_env_specs

import mixed_traffic

KEEP_LANE = 4  # the MVs' action: keep the lane, hold the speed


def make_env(scenario: str) -> PettingZooWrapper:
    env = mixed_traffic.parallel_env(scenario)
    groups = {"ego": ["ego"], "mvs": [a for a in env.possible_agents if a != "ego"]}
    return PettingZooWrapper(env, use_mask=True, categorical_actions=True, group_map=groups)


def train(scenario: str = "paper-two-lane", iterations: int = 3, steps: int = 200, seed: int = 0) -> list[float]:
    torch.manual_seed(seed)
    env = make_env(scenario)
    check_env_specs(env)
    n_obs = env.observation_spec["ego", "observation"].shape[-1]
    net = torch.nn.Sequential(torch.nn.Linear(n_obs, 64), torch.nn.Tanh(), torch.nn.Linear(64, 9))
    optimiser = torch.optim.Adam(net.parameters(), lr=1e-3)

    def policy(td):
        with torch.no_grad():
            logits = net(td["ego", "observation"])
        td["ego", "action"] = torch.distributions.Categorical(logits=logits).sample()
        td["mvs", "action"] = torch.full(td["mvs", "mask"].shape, KEEP_LANE)
        return td

    returns = []
    for _ in range(iterations):
        rollout = env.rollout(steps, policy=policy, break_when_any_done=False)  # resets at each episode end
        rewards = rollout["next", "ego", "reward"].squeeze(-1).squeeze(-1)  # (steps,)
        done = rollout["next", "done"].squeeze(-1).float()
        to_go, g = torch.zeros_like(rewards), torch.zeros(())
        for t in reversed(range(len(rewards))):  # discounted reward to go, cut at each episode's end
            g = rewards[t] + 0.99 * g * (1.0 - done[t])
            to_go[t] = g
        logits = net(rollout["ego", "observation"]).squeeze(-2)
        log_prob = torch.distributions.Categorical(logits=logits).log_prob(rollout["ego", "action"].squeeze(-1))
        loss = -(log_prob * (to_go - to_go.mean()) / (to_go.std() + 1e-8)).mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        returns.append(float(rewards.sum()))
    env.close()
    return returns


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-two-lane")
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--steps", type=int, default=200)
    args = parser.parse_args(argv)
    for i, total in enumerate(train(args.scenario, args.iterations, args.steps)):
        print(f"iteration {i}: ego reward {total:.1f} over {args.steps} steps")


if __name__ == "__main__":
    main()
