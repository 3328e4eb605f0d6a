import numpy as np
import pytest
import torch

import mixed_traffic

sb3 = pytest.importorskip("stable_baselines3")
from stable_baselines3.common.logger import Logger  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv  # noqa: E402


def train_ppo(seed: int, steps: int = 256):
    vec = mixed_traffic.sb3_vec_env(2, "paper-two-lane", seed=seed)
    model = sb3.PPO("MlpPolicy", vec, n_steps=64, batch_size=64, n_epochs=2, seed=seed, device="cpu")
    model.set_logger(Logger(folder=None, output_formats=[]))  # SB3's default makes a folder in /tmp
    initial = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=steps)
    return model, initial


def weights(model) -> list[torch.Tensor]:
    return [p.detach() for p in model.policy.parameters()]


def test_ppo_trains_on_the_sb3_vec_env_and_the_same_seed_gives_the_same_weights():
    model, initial = train_ppo(seed=0)
    assert model.num_timesteps == 256
    assert any(not torch.equal(a, b) for a, b in zip(initial, weights(model), strict=True)), "PPO did not update"
    episodes = list(model.ep_info_buffer)  # from SB3's Monitor: random early actions end episodes fast
    assert episodes and all(np.isfinite(e["r"]) and e["l"] >= 1 for e in episodes)
    actions, _ = model.predict(model.env.reset(), deterministic=True)
    assert actions.shape == (2,) and ((0 <= actions) & (actions < 9)).all()

    again, _ = train_ppo(seed=0)
    assert all(torch.equal(a, b) for a, b in zip(weights(model), weights(again), strict=True))
    other, _ = train_ppo(seed=1)
    assert any(not torch.equal(a, b) for a, b in zip(weights(model), weights(other), strict=True))


@pytest.mark.parametrize(("mode", "cls"), [("sync", DummyVecEnv), ("async", SubprocVecEnv)])
def test_sb3_sub_env_i_starts_from_seed_plus_i(mode, cls):
    vec = mixed_traffic.sb3_vec_env(2, "paper-random", mode, seed=40)
    assert isinstance(vec, cls)
    observations = vec.reset()
    steps = [vec.step(np.array([4, 7]))[:3] for _ in range(8)]
    snapshots = vec.env_method("snapshot")
    vec.close()
    assert observations.shape == (2, 12)
    for i, action in enumerate((4, 7)):
        env = mixed_traffic.ego_env("paper-random")
        np.testing.assert_array_equal(observations[i], env.reset(seed=40 + i)[0])
        for observation, reward, done in steps:
            expected, r, terminated, truncated, _ = env.step(action)
            assert done[i] == (terminated or truncated)
            if done[i]:  # SB3 resets at once and returns the next episode's first observation
                expected, _ = env.reset()
            np.testing.assert_array_equal(observation[i], expected)
            assert np.float32(reward[i]) == np.float32(r)  # DummyVecEnv keeps rewards as float32
        np.testing.assert_array_equal(snapshots[i].x, env.snapshot().x)


def test_sb3_vec_env_rejects_a_bad_mode():
    with pytest.raises(ValueError, match="mode must be one of"):
        mixed_traffic.sb3_vec_env(2, mode="subproc")
