"""The Gymnasium env of the ego alone; its MVs are driven by their policies.

| Action space      | ``Discrete(9)``: ``3 * lateral + longitudinal`` (see :mod:`mixed_traffic.common.actions`) |
|-------------------|-------------------------------------------------------------------------------------|
| Observation space | ``Box(-1, 1, (12,), float32)``: the affordance indicators of :mod:`~mixed_traffic.env.observe` |
| Reward            | ``w_s r_s + w_v r_v + w_c r_c + w_h r_h``; the parts are in ``info["reward_parts"]`` |
| Starting state    | the scenario's; ``reset(seed=...)`` seeds the episode's random draws                 |
| Episode end       | terminated on collision, off-road or the road's end; truncated at the time limit     |
| Arguments         | ``scenario`` (a built-in name or a ``.toml`` path), ``render_mode``, ``mv_infos``, overrides |

``info`` is the ego's info of :class:`~mixed_traffic.env.parallel.MixedTrafficParallelEnv`
with ``infos="full"``: ``collision``, ``collided_with`` (names), ``off_road``,
``reached_end``, ``speed``, ``progress``, ``x``, ``lane``, ``time``, ``reward_parts`` and
``mv_collisions`` (pairs of names); Gymnasium's vector envs batch it (``make_vec``, sync and
async). ``mv_infos=True`` adds ``info["mvs"]``, every MV's info by name (its ``decision``,
``e_ck``, ``changing_to``: a lane or None, ...), which Gymnasium's own batching cannot take
(a lane in one sub-env, None in the next): :func:`mixed_traffic.vector_env` can.
A keyword that is neither an argument nor a scenario field raises ``TypeError``, naming
what is allowed.

Registered with Gymnasium as ``"MixedTraffic-v0"`` in every process of an installed
package, as Gymnasium is imported (``mixed_traffic/_gymnasium_hook.py``), and when
:mod:`mixed_traffic` is imported; ``"mixed_traffic:MixedTraffic-v0"`` works without the hook.

Version history: v0, first release.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np

from mixed_traffic.common.actions import KEEP_LANE, split
from mixed_traffic.env.parallel import EGO, MixedTrafficParallelEnv, check_keywords
from mixed_traffic.scenarios import Scenario


class EgoEnv(gym.Env):
    metadata = MixedTrafficParallelEnv.metadata

    def __init__(
        self,
        scenario: str | Scenario = "paper-two-lane",
        render_mode: str | None = None,
        *,
        mv_infos: bool = False,
        **overrides,
    ):
        check_keywords(type(self).__name__, overrides, ("scenario", "render_mode", "mv_infos"))
        if not isinstance(mv_infos, bool):
            raise ValueError(f"mv_infos must be True or False, got {mv_infos!r}")
        self.parallel = MixedTrafficParallelEnv(
            scenario,
            render_mode=render_mode,
            infos="full" if mv_infos else "ego",
            roster="on_road",
            mv_end="own",
            **overrides,
        )
        self.render_mode = render_mode
        self.observation_space = self.parallel.observation_space(EGO)
        self.action_space = self.parallel.action_space(EGO)
        self._observations = None
        self._mv_actions = None  # the MVs' actions for the next step, once snapshot() has asked for them
        self._snapshot = None

    @property
    def scenario(self) -> Scenario:
        """This episode's scenario (a randomised file draws a new one at every reset)."""
        return self.parallel.scenario

    @property
    def ego_brake_deceleration(self) -> float | None:
        """[m/s^2] how hard the ego's brake action decelerates from the next step on; None (the
        default): the scenario's ``acceleration``. See MixedTrafficParallelEnv."""
        return self.parallel.ego_brake_deceleration

    @ego_brake_deceleration.setter
    def ego_brake_deceleration(self, value: float | None) -> None:
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0):
            raise ValueError(f"ego_brake_deceleration must be None or a positive number of m/s^2, got {value!r}")
        self.parallel.ego_brake_deceleration = None if value is None else float(value)

    @property
    def mv_policies(self):
        """The MVs' policies, by name; replace one to change how that MV drives."""
        return self.parallel.mv_policies

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._observations, infos = self.parallel.reset(seed=seed, options=options)
        self._mv_actions = self._snapshot = None
        return self._observations[EGO], infos[EGO]

    def step(self, action):
        if self._observations is None:
            raise RuntimeError("call reset() before step()")
        if isinstance(action, np.ndarray) and action.ndim == 0:  # what stable-baselines3 passes
            action = action.item()
        mv_actions = self._mv_actions  # asked for by snapshot(), or asked for now
        if mv_actions is None:
            mv_actions = self.parallel.with_mv_actions(self._observations)
        actions = {**mv_actions, EGO: action}  # the parallel env checks it
        observations, rewards, terminations, truncations, infos = self.parallel.step(actions)
        self._observations = observations
        self._mv_actions = self._snapshot = None
        return observations[EGO], rewards[EGO], terminations[EGO], truncations[EGO], infos[EGO]

    def snapshot(self):
        """The traffic as of the last reset or step; see MixedTrafficParallelEnv.snapshot.

        It also carries ``mv_lateral_actions``, the lateral part of the action each MV's
        policy takes at the next step: the policies are asked here, once, and the next
        step carries out those very actions (so an episode is the same whether or not
        its snapshots are taken).
        """
        if self._snapshot is None:
            snapshot = self.parallel.snapshot()
            if self._mv_actions is None:
                self._mv_actions = self.parallel.with_mv_actions(self._observations)
            lateral = [split(self._mv_actions.get(name, KEEP_LANE))[0] for name in snapshot.names[1:]]
            self._snapshot = dataclasses.replace(snapshot, mv_lateral_actions=np.array(lateral, dtype=np.intp))
        return self._snapshot

    def render(self, mode: str | None = None):
        return self.parallel.render(mode)

    def close(self):
        self.parallel.close()
