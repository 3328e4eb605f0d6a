"""The Gymnasium env of the ego alone; its MVs are driven by their policies.

| Action space      | ``Discrete(9)``: ``3 * lateral + longitudinal`` (see :mod:`mixed_traffic.actions`) |
|-------------------|-------------------------------------------------------------------------------------|
| Observation space | ``Box(-1, 1, (12,), float32)``: the affordance indicators of :mod:`~mixed_traffic.env.observe` |
| Reward            | ``w_s r_s + w_v r_v + w_c r_c + w_h r_h``; the parts are in ``info["reward_parts"]`` |
| Starting state    | the scenario's; ``reset(seed=...)`` seeds the episode's random draws                 |
| Episode end       | terminated on collision, off-road or the road's end; truncated at the time limit     |
| Arguments         | ``scenario`` (a built-in name or a ``.toml`` path), ``render_mode``, overrides       |

``info`` is the ego's info of :class:`~mixed_traffic.env.parallel.MixedTrafficParallelEnv`:
``collision``, ``collided_with``, ``off_road``, ``reached_end``, ``speed``, ``progress``,
``reward_parts``, ``mv_collisions`` and ``mvs`` (each MV's ``decision``, ``e_ck``, ...).

Version history: v0, first release.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from mixed_traffic.env.parallel import EGO, MixedTrafficParallelEnv
from mixed_traffic.scenario import Scenario


class EgoEnv(gym.Env):
    metadata = MixedTrafficParallelEnv.metadata

    def __init__(self, scenario: str | Scenario = "paper-two-lane", render_mode: str | None = None, **overrides):
        self.parallel = MixedTrafficParallelEnv(scenario, render_mode=render_mode, **overrides)
        self.render_mode = render_mode
        self.observation_space = self.parallel.observation_space(EGO)
        self.action_space = self.parallel.action_space(EGO)
        self._observations = None

    @property
    def scenario(self) -> Scenario:
        """This episode's scenario (a randomised file draws a new one at every reset)."""
        return self.parallel.scenario

    @property
    def mv_policies(self):
        """The MVs' policies, by name; replace one to change how that MV drives."""
        return self.parallel.mv_policies

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._observations, infos = self.parallel.reset(seed=seed, options=options)
        return self._observations[EGO], infos[EGO]

    def step(self, action):
        if self._observations is None:
            raise RuntimeError("call reset() before step()")
        if isinstance(action, np.ndarray) and action.ndim == 0:  # what stable-baselines3 passes
            action = action.item()
        actions = self.parallel.with_mv_actions(self._observations, ego=action)  # the parallel env checks it
        observations, rewards, terminations, truncations, infos = self.parallel.step(actions)
        self._observations = observations
        return observations[EGO], rewards[EGO], terminations[EGO], truncations[EGO], infos[EGO]

    def snapshot(self):
        """The traffic as of the last reset or step; see MixedTrafficParallelEnv.snapshot."""
        return self.parallel.snapshot()

    def render(self):
        return self.parallel.render()

    def close(self):
        self.parallel.close()
