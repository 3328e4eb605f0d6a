"""The ego learns by DQN in Tianshou's multi-agent recipe; the MVs act at random.

Tianshou plays PettingZoo's AEC API (``parallel_to_aec``) and needs every agent to have
the same observation space: ``observations="shared"`` gives it. One policy per agent,
the ego's a DQN, the MVs' Tianshou's ``RandomPolicy``, under ``MultiAgentPolicyManager``.

    pip install tianshou
    python examples/tianshou_dqn.py --epochs 2
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from pettingzoo.utils.conversions import parallel_to_aec
from tianshou.data import Collector, VectorReplayBuffer
from tianshou.env import DummyVectorEnv, PettingZooEnv
from tianshou.policy import DQNPolicy, MultiAgentPolicyManager, RandomPolicy
from tianshou.trainer import offpolicy_trainer
from tianshou.utils.net.common import Net

import mixed_traffic


def make_env(scenario: str) -> PettingZooEnv:
    return PettingZooEnv(parallel_to_aec(mixed_traffic.parallel_env(scenario, observations="shared")))


def train(scenario: str = "paper-two-lane", epochs: int = 2, steps_per_epoch: int = 200, seed: int = 0) -> dict:
    np.random.seed(seed)
    torch.manual_seed(seed)
    env = make_env(scenario)
    shape = env.observation_space["observation"].shape if hasattr(env.observation_space, "keys") else None
    shape = shape or env.observation_space.shape
    net = Net(shape, env.action_space.n, hidden_sizes=[64, 64])
    ego = DQNPolicy(net, torch.optim.Adam(net.parameters(), lr=1e-3), discount_factor=0.99, target_update_freq=50)
    policies = [ego if agent == "ego" else RandomPolicy() for agent in env.agents]
    policy = MultiAgentPolicyManager(policies, env)
    train_envs = DummyVectorEnv([lambda: make_env(scenario) for _ in range(2)])
    test_envs = DummyVectorEnv([lambda: make_env(scenario)])
    train_envs.seed(seed)
    test_envs.seed(seed + 100)
    train_collector = Collector(policy, train_envs, VectorReplayBuffer(5_000, len(train_envs)), exploration_noise=True)
    test_collector = Collector(policy, test_envs, exploration_noise=True)
    train_collector.collect(n_step=64, random=True)
    result = offpolicy_trainer(
        policy,
        train_collector,
        test_collector,
        max_epoch=epochs,
        step_per_epoch=steps_per_epoch,
        step_per_collect=20,
        episode_per_test=1,
        batch_size=32,
        update_per_step=0.5,
        train_fn=lambda epoch, step: ego.set_eps(0.1),
        test_fn=lambda epoch, step: ego.set_eps(0.0),
        verbose=False,
        show_progress=False,
    )
    train_envs.close()
    test_envs.close()
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-two-lane")
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--steps-per-epoch", type=int, default=200)
    args = parser.parse_args(argv)
    result = train(args.scenario, args.epochs, args.steps_per_epoch)
    print(f"trained {args.epochs} epochs on {args.scenario}: {result['train_step']} steps")


if __name__ == "__main__":
    main()
