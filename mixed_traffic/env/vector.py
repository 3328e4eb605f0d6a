"""Many ego envs at once: a Gymnasium ``VectorEnv``, and stable-baselines3's own ``VecEnv``.

| Function        | Returns                                                                      |
|-----------------|------------------------------------------------------------------------------|
| ``vector_env``  | ``gymnasium.vector.SyncVectorEnv`` (``mode="sync"``) or ``AsyncVectorEnv``   |
|                 | (``"async"``, one worker process per sub-env) of :class:`EgoEnv`              |
| ``sb3_vec_env`` | stable-baselines3's ``DummyVecEnv`` (``"sync"``) or ``SubprocVecEnv``         |
|                 | (``"async"``), each sub-env in SB3's ``Monitor``                             |

Spaces: ``observation_space`` is ``Box(-1, 1, (num_envs, 12), float32)``, ``action_space``
``MultiDiscrete([9] * num_envs)``; ``single_observation_space`` and ``single_action_space``
are the ego env's.

Seeds follow Gymnasium (and SB3): ``reset(seed=s)`` resets sub-env ``i`` with seed ``s + i``.
A sub-env that ends resets itself without a seed, so its next episode is drawn from its own
generator and a whole run replays from ``s``: sub-env ``i`` plays exactly what a single
``EgoEnv`` reset with ``s + i`` plays under the same actions. Sync and async give the same
trajectories.

Autoreset is Gymnasium's ``"NextStep"`` by default: the step after an episode ends returns
the next episode's first observation (reward 0, not terminated), ignoring its action.

Infos are batched as Gymnasium does (a dict of arrays over sub-envs, with ``_key`` masks).
Every MV's info (``info["mvs"]``) is most of that cost in dense traffic (44% of a sync step
on ``dense-highway``): ``mv_infos=False`` leaves it out.

Each sub-env's :meth:`EgoEnv.snapshot` (what the safety supervisor checks an action
against): ``envs.call("snapshot")``, a tuple over sub-envs, in sync and async mode alike
(async pickles it back from the workers); with SB3, ``vec.env_method("snapshot")``.
"""

from __future__ import annotations

import functools
from typing import Any

import gymnasium as gym
import numpy as np

from mixed_traffic.env.ego import EgoEnv
from mixed_traffic.env.parallel import check_keywords

MODES = ("sync", "async")
VECTOR_ENV_ARGUMENTS = ("num_envs", "scenario", "mode", "render_mode", "mv_infos", "autoreset_mode", "context")


class _InfoMixin:
    """Batch infos whose values change type across sub-envs, and batch them faster.

    Gymnasium types an info's batch array by the first sub-env that reports it, so an MV's
    ``changing_to`` (a lane, or None when it is not changing lanes) read as an int array
    fails on the None of the next sub-env, and a float after an int would be truncated. The
    array is widened first: to float for a float after ints, else to an object array.

    Otherwise this is Gymnasium 1.x's ``VectorEnv._add_info``, the same arrays and ``_key``
    masks, but a mask is made only when a key is new (Gymnasium makes one for every key at
    every step and drops it: 27 ``numpy.zeros`` calls a step without the MVs' infos, a
    quarter of a sync step on paper-two-lane).
    """

    def _add_info(self, vector_infos: dict[str, Any], env_info: dict[str, Any], env_num: int) -> dict[str, Any]:
        for key, value in env_info.items():
            if key == "final_obs":  # Gymnasium keeps these unbatched, in an object array
                array = vector_infos.get(key)
                if array is None:
                    array = np.empty(self.num_envs, dtype=object)  # all None, as np.full(..., None) makes it
                array[env_num] = value
            elif isinstance(value, dict):
                array = self._add_info(vector_infos.get(key, {}), value, env_num)
            else:
                array = vector_infos.get(key)
                if array is None:
                    array = _batch_array(value, self.num_envs)
                elif isinstance(array, np.ndarray) and not _fits(array, value):
                    array = _widened(array, value)
                array[env_num] = value
            mask_key = f"_{key}"
            mask = vector_infos.get(mask_key)
            if mask is None:
                mask = np.zeros(self.num_envs, dtype=np.bool_)
            mask[env_num] = True
            vector_infos[key], vector_infos[mask_key] = array, mask
        return vector_infos


def _batch_array(value: Any, num_envs: int) -> np.ndarray:
    """A new batch array for an info's value, typed as Gymnasium types it."""
    if type(value) in (int, float, bool) or issubclass(type(value), np.number):
        return np.zeros(num_envs, dtype=type(value))
    if isinstance(value, np.ndarray):  # every sub-env's of the same shape
        return np.zeros((num_envs, *value.shape), dtype=value.dtype)
    return np.empty(num_envs, dtype=object)  # all None (numpy.full costs 1.5 us more)


def _fits(array: np.ndarray, value: Any) -> bool:
    kind = array.dtype.kind
    if kind == "O":
        return True
    if isinstance(value, np.ndarray):
        return value.shape == array.shape[1:] and np.can_cast(value.dtype, array.dtype)
    if kind == "b":
        return isinstance(value, bool | np.bool_)
    if kind in "iu":
        return isinstance(value, int | np.integer)  # a bool is an int
    if kind == "f":
        return isinstance(value, int | float | np.integer | np.floating)
    return False


def _widened(array: np.ndarray, value: Any) -> np.ndarray:
    if array.dtype.kind in "biu" and array.ndim == 1 and isinstance(value, float | np.floating):
        return array.astype(float)
    widened = np.empty(len(array), dtype=object)
    for i, item in enumerate(array):
        widened[i] = item
    return widened


def _make_ego_env(scenario: str, render_mode: str | None, mv_infos: bool, overrides: dict) -> gym.Env:
    return EgoEnv(scenario, render_mode=render_mode, mv_infos=mv_infos, **overrides)


class SyncVectorEnv(_InfoMixin, gym.vector.SyncVectorEnv):
    """``gymnasium.vector.SyncVectorEnv`` whose infos may change type across sub-envs."""


class AsyncVectorEnv(_InfoMixin, gym.vector.AsyncVectorEnv):
    """``gymnasium.vector.AsyncVectorEnv`` whose infos may change type across sub-envs."""


def _check(num_envs: Any, mode: Any) -> None:
    if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
        raise ValueError(f"num_envs must be an integer of at least 1, got {num_envs!r}")
    if mode not in MODES:
        raise ValueError(f"mode must be one of {list(MODES)}, got {mode!r}")


def vector_env(
    num_envs: int,
    scenario: str = "paper-two-lane",
    mode: str = "sync",
    *,
    render_mode: str | None = None,
    mv_infos: bool = True,
    autoreset_mode: str | gym.vector.AutoresetMode = gym.vector.AutoresetMode.NEXT_STEP,
    context: str | None = None,
    **overrides,
) -> gym.vector.VectorEnv:
    """``num_envs`` ego envs of ``scenario`` as one Gymnasium ``VectorEnv`` (see the module doc).

    ``mode="sync"`` steps them one after another in this process; ``"async"`` runs each in
    its own worker process (``context``: the multiprocessing start method, default the
    platform's). ``autoreset_mode`` is Gymnasium's (``"NextStep"``, ``"SameStep"``,
    ``"Disabled"``). ``mv_infos=False`` drops every MV's info (``info["mvs"]``), the bulk of
    the batching cost. ``render_mode`` and the scenario ``overrides`` go to every sub-env.
    """
    _check(num_envs, mode)
    check_keywords("vector_env", overrides, VECTOR_ENV_ARGUMENTS)  # here, not in a worker
    make = functools.partial(_make_ego_env, scenario, render_mode, mv_infos, overrides)
    env_fns = [make] * int(num_envs)
    if mode == "sync":
        if context is not None:
            raise ValueError(f"context is for mode='async' only, got context={context!r} with mode='sync'")
        return SyncVectorEnv(env_fns, autoreset_mode=autoreset_mode)
    return AsyncVectorEnv(env_fns, autoreset_mode=autoreset_mode, context=context)


def sb3_vec_env(
    num_envs: int,
    scenario: str = "paper-two-lane",
    mode: str = "sync",
    *,
    seed: int | None = None,
    mv_infos: bool = False,
    **overrides,
):
    """stable-baselines3's ``VecEnv`` of ``num_envs`` ego envs (needs ``stable-baselines3``).

    ``"sync"`` is a ``DummyVecEnv``, ``"async"`` a ``SubprocVecEnv``; every sub-env is
    wrapped in SB3's ``Monitor`` (episode returns in ``info["episode"]``). SB3 seeds as
    Gymnasium does: sub-env ``i`` starts from ``seed + i``. This is
    ``stable_baselines3.common.env_util.make_vec_env(EgoEnv, ...)``, so SB3's autoreset
    (the final observation in ``info["terminal_observation"]``) applies. ``mv_infos`` is
    :class:`EgoEnv`'s (``info["mvs"]``, left out by default).
    """
    _check(num_envs, mode)
    try:
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv
    except ImportError as error:
        raise ImportError("sb3_vec_env needs stable-baselines3: pip install stable-baselines3") from error
    EgoEnv(scenario, mv_infos=mv_infos, **overrides).close()  # a bad scenario or override fails here
    return make_vec_env(
        EgoEnv,
        n_envs=int(num_envs),
        seed=seed,
        env_kwargs={"scenario": scenario, "mv_infos": mv_infos, **overrides},
        vec_env_cls=DummyVecEnv if mode == "sync" else SubprocVecEnv,
    )
