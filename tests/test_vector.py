import gymnasium as gym
import numpy as np
import pytest

import mixed_traffic
from mixed_traffic.env.vector import SyncVectorEnv

SHORT = {"time_limit": 3.0}  # 15 decisions: several autoresets in a short run


def actions_for(num_envs: int, steps: int, seed: int = 7) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 9, (steps, num_envs))


def run_vector(envs, seed: int, actions: np.ndarray):
    """Observations (steps + 1, n, 12), rewards, terminations, truncations (steps, n)."""
    observation, _ = envs.reset(seed=seed)
    observations, rewards, terminations, truncations = [observation], [], [], []
    for action in actions:
        observation, reward, terminated, truncated, _ = envs.step(action)
        observations.append(observation)
        rewards.append(reward)
        terminations.append(terminated)
        truncations.append(truncated)
    envs.close()
    return tuple(np.array(a) for a in (observations, rewards, terminations, truncations))


def run_single(scenario: str, seed: int, actions: np.ndarray, **overrides):
    """One EgoEnv under the same actions, reset as Gymnasium's NextStep autoreset does."""
    env = mixed_traffic.ego_env(scenario, **overrides)
    observation, _ = env.reset(seed=seed)
    observations, rewards, terminations, truncations = [observation], [], [], []
    done = False
    for action in actions:
        if done:
            observation, _ = env.reset()
            reward, terminated, truncated = 0.0, False, False
        else:
            observation, reward, terminated, truncated, _ = env.step(int(action))
        done = terminated or truncated
        observations.append(observation)
        rewards.append(reward)
        terminations.append(terminated)
        truncations.append(truncated)
    return tuple(np.array(a) for a in (observations, rewards, terminations, truncations))


def test_sub_env_i_replays_a_single_env_reset_with_seed_plus_i_bit_for_bit():
    actions = actions_for(3, 50)
    vector = run_vector(mixed_traffic.vector_env(3, "paper-random", **SHORT), 100, actions)
    assert vector[2].any() or vector[3].any(), "the run should cross resets"
    for i in range(3):
        single = run_single("paper-random", 100 + i, actions[:, i], **SHORT)
        for batch, one in zip(vector, single, strict=True):
            np.testing.assert_array_equal(batch[:, i], one)


def test_sub_envs_with_different_seeds_play_different_episodes():
    observations = run_vector(mixed_traffic.vector_env(2, "paper-random"), 0, actions_for(2, 1))[0]
    assert not np.array_equal(observations[0, 0], observations[0, 1])


def test_sync_and_async_give_identical_trajectories_and_infos():
    actions = actions_for(2, 40)
    runs = {}
    for mode in ("sync", "async"):
        envs = mixed_traffic.vector_env(2, "dense-highway", mode, time_limit=4.0)
        envs.reset(seed=5)
        trajectory = []
        for action in actions:
            observation, reward, terminated, truncated, info = envs.step(action)
            trajectory.append((observation, reward, terminated, truncated, info["x"], info["speed"]))
        envs.close()
        runs[mode] = trajectory
    for sync, asynchronous in zip(runs["sync"], runs["async"], strict=True):
        for a, b in zip(sync, asynchronous, strict=True):
            np.testing.assert_array_equal(a, b)


def test_vector_spaces_batch_the_ego_env_spaces():
    envs = mixed_traffic.vector_env(4)
    assert envs.num_envs == 4
    assert envs.single_observation_space == mixed_traffic.ego_env().observation_space
    assert envs.observation_space.shape == (4, 12)
    assert envs.action_space == gym.spaces.MultiDiscrete([9] * 4)
    observation, _ = envs.reset(seed=0)
    assert observation.shape == (4, 12) and observation.dtype == np.float32
    envs.close()


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_call_snapshot_gives_each_sub_env_snapshot(mode):
    envs = mixed_traffic.vector_env(2, "paper-random", mode)
    envs.reset(seed=3)
    envs.step(np.array([4, 7]))
    snapshots = envs.call("snapshot")
    envs.close()
    assert len(snapshots) == 2
    for i, action in enumerate((4, 7)):
        env = mixed_traffic.ego_env("paper-random")
        env.reset(seed=3 + i)
        env.step(action)
        expected = env.snapshot()
        assert snapshots[i].names == expected.names
        np.testing.assert_array_equal(snapshots[i].x, expected.x)
        np.testing.assert_array_equal(snapshots[i].mv_observations, expected.mv_observations)


def test_infos_batch_when_a_value_changes_type_across_sub_envs():
    envs = SyncVectorEnv([mixed_traffic.ego_env] * 3)
    infos = {}
    for i, info in enumerate(({"lane": 1, "v": 2}, {"lane": None, "v": 2.5}, {"lane": 0, "v": 3})):
        infos = envs._add_info(infos, {"mv": info}, i)
    envs.close()
    assert list(infos["mv"]["lane"]) == [1, None, 0]
    assert infos["mv"]["v"].tolist() == [2.0, 2.5, 3.0]


@pytest.mark.parametrize("num_envs", [0, -1, 1.5, True, "2"])
def test_num_envs_must_be_a_positive_integer(num_envs):
    with pytest.raises(ValueError, match="num_envs must be an integer of at least 1"):
        mixed_traffic.vector_env(num_envs)


def test_unknown_mode_is_an_error_that_lists_the_modes():
    with pytest.raises(ValueError, match=r"mode must be one of \['sync', 'async'\], got 'threads'"):
        mixed_traffic.vector_env(2, mode="threads")


def test_a_start_method_with_sync_mode_is_an_error():
    with pytest.raises(ValueError, match="context is for mode='async' only"):
        mixed_traffic.vector_env(2, context="spawn")


def test_a_bad_scenario_or_override_fails_before_any_worker_starts():
    with pytest.raises(mixed_traffic.ScenarioError, match="unknown scenario"):
        mixed_traffic.vector_env(2, "no-such-road", "async")


def test_without_mv_infos_the_trajectories_are_the_same_and_infos_have_no_mvs():
    actions = actions_for(2, 20)
    with_mvs = run_vector(mixed_traffic.vector_env(2, "paper-random", **SHORT), 9, actions)
    envs = mixed_traffic.vector_env(2, "paper-random", mv_infos=False, **SHORT)
    _, info = envs.reset(seed=9)
    assert "mvs" not in info and "speed" in info
    assert len(envs.call("snapshot")) == 2  # through the wrapper that drops the MVs' infos
    without = run_vector(envs, 9, actions)
    for a, b in zip(with_mvs, without, strict=True):
        np.testing.assert_array_equal(a, b)


def _assert_same_batch(ours, theirs, path="infos"):
    assert type(ours) is type(theirs), path
    if isinstance(ours, dict):
        assert ours.keys() == theirs.keys(), path
        for key in ours:
            _assert_same_batch(ours[key], theirs[key], f"{path}[{key!r}]")
    elif isinstance(ours, np.ndarray):
        assert ours.dtype == theirs.dtype and ours.shape == theirs.shape, path
        if ours.dtype == object:
            for a, b in zip(ours, theirs, strict=True):
                _assert_same_batch(a, b, path)
        else:
            assert ours.tobytes() == theirs.tobytes(), path
    else:
        assert ours == theirs, path


def test_infos_batch_as_gymnasiums_own_add_info_does():
    # Ours re-implements gymnasium.vector.VectorEnv._add_info (faster, and widening arrays);
    # where no value changes type across sub-envs, the batch must be Gymnasium's, key for
    # key and dtype for dtype, every MV's info included.
    envs = mixed_traffic.vector_env(3, "dense-highway")
    sub_envs = [mixed_traffic.ego_env("dense-highway", mv_infos=True) for _ in range(3)]
    env_infos = [env.reset(seed=4)[1] for env in sub_envs]  # the same episode thrice
    keys = 0
    for action in actions_for(1, 20)[:, 0]:
        ours, theirs = {}, {}
        for i in (0, 2):  # sub-env 1 reports nothing this step: its masks stay False
            ours = envs._add_info(ours, env_infos[i], i)
            theirs = gym.vector.VectorEnv._add_info(envs, theirs, env_infos[i], i)
        _assert_same_batch(ours, theirs)
        keys += len(ours) + len(ours["mvs"])
        env_infos = [env.step(int(action))[4] for env in sub_envs]
    envs.close()
    assert keys > 20 * 24  # every MV's info was batched
