"""mixed-traffic: reinforcement learning among modelled human drivers.

import mixed_traffic
env = mixed_traffic.ego_env("paper-two-lane")          # gymnasium.Env, MVs drive themselves
penv = mixed_traffic.parallel_env("paper-two-lane")    # pettingzoo.ParallelEnv, MVs are agents
envs = mixed_traffic.vector_env(4, "paper-two-lane", mode="async")  # gymnasium VectorEnv of ego envs
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

import gymnasium

from mixed_traffic import _gymnasium_hook
from mixed_traffic.drivers.regret import RegretParams
from mixed_traffic.drivers.regret_driver import RegretDriver
from mixed_traffic.env.ego import EgoEnv
from mixed_traffic.env.parallel import MixedTrafficParallelEnv
from mixed_traffic.env.vector import sb3_vec_env, vector_env
from mixed_traffic.scenarios import Scenario, ScenarioError, builtin_names, load_scenario

try:
    __version__ = version("mixed-traffic")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0"

GYM_ID = _gymnasium_hook.GYM_ID


def parallel_env(scenario: str = "paper-two-lane", render_mode: str | None = None, **kwargs) -> MixedTrafficParallelEnv:
    """The PettingZoo parallel env: the ego and every MV are agents (see MixedTrafficParallelEnv).

    ``kwargs``: its options (``infos``, ``mv_end``, ``roster``, ``observations``) and
    overrides of scenario fields.
    """
    return MixedTrafficParallelEnv(scenario, render_mode=render_mode, **kwargs)


def ego_env(scenario: str = "paper-two-lane", render_mode: str | None = None, **kwargs) -> EgoEnv:
    """The Gymnasium env of the ego alone, its MVs on their RegretDriver (see EgoEnv).

    ``kwargs``: ``mv_infos`` and overrides of scenario fields.
    """
    return EgoEnv(scenario, render_mode=render_mode, **kwargs)


# An installed package registers the id in every process as Gymnasium is imported (see
# _gymnasium_hook); importing the package registers it too, as from a source tree.
_gymnasium_hook.register(gymnasium.envs.registration)

__all__ = [
    "GYM_ID",
    "EgoEnv",
    "MixedTrafficParallelEnv",
    "RegretDriver",
    "RegretParams",
    "Scenario",
    "ScenarioError",
    "builtin_names",
    "ego_env",
    "load_scenario",
    "parallel_env",
    "sb3_vec_env",
    "vector_env",
    "__version__",
]
