"""Double DQN for the ego in one file, CleanRL's way: a dataclass of settings, the loop top to bottom.

The ego env through Gymnasium's own vector env (``gymnasium.make_vec``); only torch and
gymnasium are needed. Terminations, not truncations, stop the bootstrap.

    python examples/cleanrl_dqn.py --total-timesteps 2000
"""

from __future__ import annotations

import argparse
import dataclasses
import random

import gymnasium as gym
import numpy as np
import torch
from torch import nn

import mixed_traffic  # noqa: F401  (registers "MixedTraffic-v0")


@dataclasses.dataclass(frozen=True)
class Args:
    scenario: str = "paper-two-lane"
    """the built-in scenario (or a .toml path)"""
    seed: int = 0
    """seeds the envs, the buffer's sampling and the network"""
    num_envs: int = 2
    """sub-envs of the vector env"""
    total_timesteps: int = 2000
    """vector steps times num_envs"""
    learning_rate: float = 1e-3
    buffer_size: int = 10_000
    gamma: float = 0.99
    batch_size: int = 64
    learning_starts: int = 200
    """steps of random play before learning"""
    train_frequency: int = 4
    target_frequency: int = 200
    """steps between copies of the online network into the target"""
    epsilon_start: float = 1.0
    epsilon_end: float = 0.05
    exploration_fraction: float = 0.5
    """share of total_timesteps over which epsilon falls"""


def q_network(n_obs: int, n_actions: int) -> nn.Module:
    return nn.Sequential(nn.Linear(n_obs, 128), nn.ReLU(), nn.Linear(128, 128), nn.ReLU(), nn.Linear(128, n_actions))


def train(args: Args) -> list[float]:
    """Train; return every finished episode's return."""
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    envs = gym.make_vec(
        "MixedTraffic-v0",
        num_envs=args.num_envs,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP},
        scenario=args.scenario,
    )
    n_obs, n_actions = envs.single_observation_space.shape[0], envs.single_action_space.n
    online, target = q_network(n_obs, n_actions), q_network(n_obs, n_actions)
    target.load_state_dict(online.state_dict())
    optimiser = torch.optim.Adam(online.parameters(), lr=args.learning_rate)

    size = args.buffer_size
    buf_obs = np.zeros((size, n_obs), np.float32)
    buf_next = np.zeros((size, n_obs), np.float32)
    buf_action = np.zeros(size, np.int64)
    buf_reward = np.zeros(size, np.float32)
    buf_done = np.zeros(size, np.float32)  # terminated only
    stored = 0

    obs, _ = envs.reset(seed=args.seed)
    returns, running = [], np.zeros(args.num_envs)
    steps = args.total_timesteps // args.num_envs
    for step in range(steps):
        fraction = min(1.0, step / max(1, args.exploration_fraction * steps))
        epsilon = args.epsilon_start + fraction * (args.epsilon_end - args.epsilon_start)
        with torch.no_grad():
            greedy = online(torch.as_tensor(obs)).argmax(dim=1).numpy()
        explore = rng.random(args.num_envs) < epsilon
        actions = np.where(explore, rng.integers(0, n_actions, args.num_envs), greedy)
        next_obs, rewards, terminated, truncated, infos = envs.step(actions)
        ended = terminated | truncated
        real_next = next_obs.copy()  # SameStep autoreset: the episode's last observation is in the infos
        for i in np.flatnonzero(ended):
            real_next[i] = infos["final_obs"][i]
        for i in range(args.num_envs):
            j = stored % size
            buf_obs[j], buf_next[j], buf_action[j] = obs[i], real_next[i], actions[i]
            buf_reward[j], buf_done[j] = rewards[i], float(terminated[i])
            stored += 1
        running += rewards
        for i in np.flatnonzero(ended):
            returns.append(float(running[i]))
            running[i] = 0.0
        obs = next_obs

        if step >= args.learning_starts and step % args.train_frequency == 0:
            idx = rng.integers(0, min(stored, size), args.batch_size)
            o, a, r = torch.as_tensor(buf_obs[idx]), torch.as_tensor(buf_action[idx]), torch.as_tensor(buf_reward[idx])
            n, d = torch.as_tensor(buf_next[idx]), torch.as_tensor(buf_done[idx])
            with torch.no_grad():  # Double DQN: the online net picks, the target net values
                best = online(n).argmax(dim=1, keepdim=True)
                y = r + args.gamma * target(n).gather(1, best).squeeze(1) * (1.0 - d)
            q = online(o).gather(1, a.unsqueeze(1)).squeeze(1)
            loss = nn.functional.smooth_l1_loss(q, y)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
        if step % args.target_frequency == 0:
            target.load_state_dict(online.state_dict())
    envs.close()
    return returns


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for field in dataclasses.fields(Args):
        parser.add_argument(f"--{field.name.replace('_', '-')}", type=type(field.default), default=field.default)
    args = Args(**vars(parser.parse_args(argv)))
    returns = train(args)
    print(f"{len(returns)} episodes; last returns: {[round(r, 1) for r in returns[-5:]]}")


if __name__ == "__main__":
    main()
