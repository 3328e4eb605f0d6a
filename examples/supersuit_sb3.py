"""One shared PPO policy for every vehicle: SuperSuit's vector recipe into stable-baselines3.

SuperSuit turns the parallel env into a vector env with one slot per agent, which needs
every agent to have the same spaces: ``observations="shared"`` gives them (each agent's
indicators on the ego's scale and its kind). The policy then drives the ego and the MVs.

    pip install supersuit stable-baselines3
    python examples/supersuit_sb3.py --timesteps 2048
"""

from __future__ import annotations

import argparse

import supersuit as ss
from stable_baselines3 import PPO
from stable_baselines3.common.utils import set_random_seed

import mixed_traffic


def train(scenario: str = "paper-two-lane", timesteps: int = 2048, seed: int = 0) -> PPO:
    env = mixed_traffic.parallel_env(scenario, observations="shared")
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(vec, num_vec_envs=2, num_cpus=0, base_class="stable_baselines3")
    # SuperSuit's ConcatVecEnv has no seed(), which PPO(seed=...) would call: seed the
    # network's and the sampling's generators alone.
    set_random_seed(seed)
    model = PPO("MlpPolicy", vec, n_steps=128, batch_size=128, n_epochs=2, verbose=0)
    model.learn(total_timesteps=timesteps)
    vec.close()
    return model


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-two-lane")
    parser.add_argument("--timesteps", type=int, default=2048)
    args = parser.parse_args(argv)
    model = train(args.scenario, args.timesteps)
    print(f"trained {model.num_timesteps} agent steps on {args.scenario}")


if __name__ == "__main__":
    main()
