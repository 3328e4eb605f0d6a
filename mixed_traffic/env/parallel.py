"""The PettingZoo parallel env: the ego and every MV are agents of one pymunk world.

| Agents            | ``"ego"`` and one per MV, named as in the scenario (``"green"``, ``"red"``)   |
|-------------------|--------------------------------------------------------------------------------|
| Action space      | ``Discrete(9)`` for everyone (see :mod:`mixed_traffic.common.actions`)               |
| Ego observation   | ``Box(-1, 1, (12,), float32)``: the paper's affordance indicators              |
| MV observation    | ``Box(low, high, (20,), float32)``: the driver's view in m and m/s (``MVObs``) |
| Ego reward        | the paper's, from named parts (``info["ego"]["reward_*"]``, or ``reward_parts``) |
| MV reward         | 0: MVs are modelled humans; wrap the env to give them one                      |
| Arguments         | ``scenario`` (name or path), ``render_mode``, ``infos``, ``mv_end``, ``roster``, |
|                   | ``observations`` (below), and overrides of scenario fields                   |

Each step: every agent's action becomes a command ``(v_y, a_x)``, the low-level PID
controllers turn it into steering and throttle, and the world steps
``decision_steps`` times (2 by default, at ``dt = 0.1`` s). Then observations,
rewards and infos are read from the world's state and the contacts it recorded.

**Episode end** (``mv_end``). The ego's episode is *terminated* on an ego collision (with
a vehicle: ``collision``; with the road edge: ``off_road``) or when it reaches the road's
end, and *truncated* at the time limit. It is everybody's episode: with
``mv_end="with_ego"`` (the default) every agent ends in the same way at the same step, all
terminated or all truncated, so that multi-agent trainers see the whole episode end
(RLlib's ``terminateds["__all__"]``, SuperSuit's vector envs, TorchRL's ``done``). An MV's
own crash stays in its info. ``mv_end="own"``: at that step an MV that crashed is
terminated, the others truncated (and the ego as above).

**Vehicles not on the road** (``roster``). Vehicles of a scenario's inflow, and MVs of a
drawn count that this episode did not draw, have agent slots in ``possible_agents`` from
the start. With ``roster="fixed"`` (the default) every possible agent is in ``agents``
from ``reset()`` to the episode's end, as RLlib (spaces from the agents at reset),
SuperSuit (no agent may come or go) and TorchRL's masks need: one that is not on the road
observes zeros (inside its space; with ``observations="shared"`` its kind, 1), gets
reward 0 and ``info["on_road"] = False``, and its action is ignored (and may be left out).
With ``roster="on_road"`` a vehicle joins
``agents`` when it enters, never at the step that ends the episode, and one that has not
entered by then is in no dict of that step; after a seeded reset an entering vehicle's
action space is seeded as it enters, from the seed and its index in ``possible_agents``,
so seeded sampling replays for it too.

**Infos** (``infos``). ``"numeric"`` (the default): every agent's info has the same keys,
``NUMERIC_INFO_KEYS``, each a bool, an int or a finite float, so that clients can batch
them (TorchRL, Tianshou, Gymnasium's vector envs):

| key            | meaning                                                                   |
|----------------|---------------------------------------------------------------------------|
| on_road        | the vehicle is on the road (False: not entered yet, every value 0)       |
| collision      | it touched another vehicle during this step                               |
| off_road       | it touched the road edge during this step                                 |
| reached_end    | its x is at or beyond the road's end                                      |
| speed, x       | [m/s], [m] its speed and the x of its centre                              |
| progress       | x / road length                                                           |
| lane           | the lane its centre is in (-1: not on the road)                           |
| time           | [s] since reset                                                           |
| blocked        | an MV with a slower leader in range: it has a lane change to decide       |
| decision       | the lateral part of its action: 0 right, 1 keep, 2 left                   |
| changing_to    | the lane an MV's own RegretDriver is changing to, -1 for none             |
| mv_collisions  | MV-MV pairs in contact during this step (the same for every agent)        |
| reward_*       | the ego's reward parts (collision, speed, centring, headway); 0 for MVs   |

``"full"``: the ego's info holds ``collided_with`` (names), ``reward_parts``,
``mv_collisions`` (pairs of names), ``mv_crashes`` (each contact between two MVs that began
during the step, with its cause: :mod:`mixed_traffic.env.crashes`) and ``mvs``, every MV's
info by name, which holds
``collided_with``, ``blocked``, ``e_ck`` (the regret model's net advantage of each side
lane, which may be infinite), ``decision`` (``"left"``, ``"keep"``,
``"right"``), ``changing_to`` (a lane or None) and ``driver`` (the name of its driver's
profile, drawn from a population, say); each MV's info is that same dict.
:attr:`drivers` holds, after a reset, the episode's driver of every MV and of every vehicle
that is to enter (a :class:`~mixed_traffic.scenarios.population.Driver`: its profile's
name, regret parameters and decision rule).
``"ego"``: the ego's info as with ``"full"`` without ``mvs`` and ``mv_crashes``, the MVs' infos empty
(what :class:`~mixed_traffic.env.ego.EgoEnv` uses, and the cheapest).

**Observations** (``observations``). ``"native"`` (the default): the ego's 12 affordance
indicators and each MV's 20-value driver view in metres, as in the table above.
``"shared"``: every agent observes ``Box(-1, 1, (13,), float32)``, its own 12 indicators
made as the ego's are (the ego's sensing range, the same scales), then its kind, 0 for
the ego and 1 for an MV, so that one policy can drive both kinds (docs/env.md has the
recipes). The MVs' own policies (``with_mv_actions``) still read their driver views.

A keyword that is neither an argument nor a scenario field raises ``TypeError`` naming
what is allowed (clients such as TorchRL probe keywords and catch it). A render mode
needs pygame (the ``render`` extra): without it the env refuses the mode at
construction. ``render()`` takes an optional ``mode``, as some wrappers pass it: None or
the env's ``render_mode``.

**The ego's brake** (:attr:`MixedTrafficParallelEnv.ego_brake_deceleration`). An MV's brake
action decelerates at its policy's ``brake_deceleration`` when its guard asks for more (an
emergency); the ego's brake action decelerates at the scenario's ``acceleration`` unless
whoever drives the ego sets ``ego_brake_deceleration`` [m/s^2] before the step (a safety
supervisor's harder fallback, say). It holds for every step until set back to None.

To drive only the ego, fill the MVs' actions from their policies (``RegretDriver``
by default, in :attr:`MixedTrafficParallelEnv.mv_policies`)::

    env = mixed_traffic.parallel_env()
    observations, infos = env.reset(seed=0)
    while env.agents:
        actions = env.with_mv_actions(observations, ego=4)
        observations, rewards, terminations, truncations, infos = env.step(actions)

``env.world`` is this episode's :class:`~mixed_traffic.world.world.World`; the next
``reset()`` (or ``close()``) closes it and frees its pymunk objects at once, so read what
you need of it before then (a snapshot from ``env.snapshot()`` holds copies and stays valid).

Version history: v0, first release.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from mixed_traffic.common import actions as act
from mixed_traffic.drivers.regret_driver import RegretDriver, is_blocked, side_advantages
from mixed_traffic.env import observe
from mixed_traffic.env.crashes import crash_cause
from mixed_traffic.env.inflow import InflowQueue, schedule
from mixed_traffic.env.neighbours import find_neighbours, lane_end_obstacles
from mixed_traffic.env.reward import reward_parts, total_reward
from mixed_traffic.env.snapshot import TrafficSnapshot
from mixed_traffic.scenarios import Scenario, ScenarioError, load_scenario, population
from mixed_traffic.scenarios.model import did_you_mean
from mixed_traffic.world.control import LowLevelController
from mixed_traffic.world.world import World

EGO = "ego"
LATERAL_NAMES = {act.LEFT: "left", act.KEEP: "keep", act.RIGHT: "right"}

INFO_MODES = ("numeric", "full", "ego")  # see the module doc, "Infos"
MV_END_MODES = ("with_ego", "own")  # how the MVs' episode ends when the ego's does
ROSTER_MODES = ("fixed", "on_road")  # whether vehicles not on the road are agents
OBSERVATION_MODES = ("native", "shared")  # MVs' driver view, or everyone's on the ego's scale
SHARED_OBS_SIZE = observe.EGO_OBS_SIZE + 1  # the ego's indicators, then the agent kind (0 ego, 1 MV)
REWARD_PART_NAMES = ("collision", "speed", "centring", "headway")  # of reward.reward_parts
NUMERIC_INFO_KEYS = (  # every agent's info with infos="numeric", in this order
    "on_road",
    "collision",
    "off_road",
    "reached_end",
    "speed",
    "x",
    "progress",
    "lane",
    "time",
    "blocked",
    "decision",
    "changing_to",
    "mv_collisions",
    *(f"reward_{part}" for part in REWARD_PART_NAMES),
)
ENV_ARGUMENTS = ("scenario", "render_mode", "infos", "mv_end", "roster", "observations")
SCENARIO_FIELDS = tuple(
    sorted(f.name for f in dataclasses.fields(Scenario) if f.name not in ("source", "template", "overrides"))
)


class UnknownArgumentError(ScenarioError, TypeError):
    """A keyword argument that is neither an env argument nor a scenario field.

    A ``TypeError``, as Python raises for an unexpected keyword (clients such as TorchRL
    probe keywords and catch it), and a :class:`ScenarioError`, as an unknown override was.
    """


def check_keywords(owner: str, overrides: dict, own: tuple[str, ...]) -> None:
    """Raise :class:`UnknownArgumentError` for a keyword that is neither in ``own`` nor a scenario field."""
    for key in overrides:
        if key not in SCENARIO_FIELDS:
            raise UnknownArgumentError(
                f"unknown keyword argument {key!r}{did_you_mean(key, SCENARIO_FIELDS + own)}; {owner} takes "
                f"{', '.join(own)} and overrides of the scenario fields {', '.join(SCENARIO_FIELDS)}"
            )


def check_render_mode(render_mode, allowed) -> None:
    """A render mode that is allowed, with pygame installed for it (the ``render`` extra)."""
    if render_mode is not None and render_mode not in allowed:
        raise ValueError(f"render_mode must be one of {allowed} or None, got {render_mode!r}")
    if render_mode is not None and importlib.util.find_spec("pygame") is None:
        raise ModuleNotFoundError(
            f"render_mode={render_mode!r} needs pygame (pygame-ce): pip install 'mixed-traffic[render]'"
        )


def _check_choice(name: str, value, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {list(allowed)}, got {value!r}")


def _is_int(a) -> bool:
    """An int or a numpy integer, not a bool (plain ints, the common case, are told first)."""
    return type(a) is int or (isinstance(a, (int, np.integer)) and not isinstance(a, (bool, np.bool_)))


class MixedTrafficParallelEnv(ParallelEnv):
    metadata = {"name": "mixed_traffic_v0", "render_modes": ["human", "rgb_array"], "render_fps": 5}

    def __init__(
        self,
        scenario: str | Scenario = "paper-two-lane",
        render_mode: str | None = None,
        *,
        infos: str = "numeric",
        mv_end: str = "with_ego",
        roster: str = "fixed",
        observations: str = "native",
        **overrides,
    ):
        check_keywords(type(self).__name__, overrides, ENV_ARGUMENTS)
        check_render_mode(render_mode, self.metadata["render_modes"])
        _check_choice("infos", infos, INFO_MODES)
        _check_choice("mv_end", mv_end, MV_END_MODES)
        _check_choice("roster", roster, ROSTER_MODES)
        _check_choice("observations", observations, OBSERVATION_MODES)
        self.infos, self.mv_end, self.roster, self.observations = infos, mv_end, roster, observations
        self._fixed = roster == "fixed"
        self.template = load_scenario(scenario)  # the file's scenario: a family if it draws values
        if overrides:
            self.template = self.template.with_overrides(**overrides)
        self.scenario = self.template  # this episode's, drawn from the template at every reset
        self.render_mode = render_mode
        s = self.scenario
        # Vehicles that enter later (inflow), or start only in some episodes (a drawn count),
        # have their agent slots from the start.
        self.possible_agents = [EGO] + s.possible_mv_names + s.inflow_agents
        self.agents: list[str] = []
        self.mv_policies = {
            name: RegretDriver(
                acceleration=s.acceleration,
                sensing_range=s.mv_sensing_range,
                guard=s.guard,
                decision_period=s.decision_period,
            )
            for name in self.possible_agents[1:]
        }
        self._own_policies = dict(self.mv_policies)  # a policy put in their place keeps its own parameters
        for mv in s.mvs:
            self.mv_policies[mv.name].params = mv.driver
        self._mv_bounds = observe.mv_observation_bounds(s.road, s.mv_sensing_range)
        if observations == "shared":
            ego_space = mv_space = spaces.Box(-1.0, 1.0, (SHARED_OBS_SIZE,), np.float32)
        else:
            ego_space = spaces.Box(-1.0, 1.0, (observe.EGO_OBS_SIZE,), np.float32)
            mv_space = spaces.Box(*self._mv_bounds, dtype=np.float32)
        self._observation_spaces = {a: ego_space if a == EGO else mv_space for a in self.possible_agents}
        self._waiting_obs = np.zeros(mv_space.shape, np.float32)  # a vehicle not on the road (in the box)
        if observations == "shared":
            self._waiting_obs[-1] = 1.0  # its kind: an MV
        self._waiting_info = dict.fromkeys(NUMERIC_INFO_KEYS, 0.0) | {
            "on_road": False,
            "collision": False,
            "off_road": False,
            "reached_end": False,
            "lane": -1,
            "blocked": False,
            "decision": act.KEEP,
            "changing_to": -1,
            "mv_collisions": 0,
        }
        self._action_spaces = {a: spaces.Discrete(act.N_ACTIONS) for a in self.possible_agents}
        self._renderer = None
        self._last = None  # as of the last reset or step: (names, MV views, time, hits, off-road, lateral)
        self.drivers: dict = {}  # this episode's Driver of every MV and scheduled entrant, by name
        self.ego_brake_deceleration: float | None = None  # [m/s^2] the ego's brake action's; None: acceleration
        self.np_random, _ = seeding.np_random()

    def observation_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        self._check_agent(agent)
        return self._action_spaces[agent]

    def _check_agent(self, agent: str) -> None:
        if agent not in self.possible_agents:
            raise KeyError(f"unknown agent {agent!r}; agents are {self.possible_agents}")

    # --- episode -----------------------------------------------------------------------

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.np_random, _ = seeding.np_random(seed)
        self._space_seed = seed  # entrants' action spaces are seeded from it (see _admit_inflow)
        # Drivers' populations and decisions draw from streams of the episode's seed, not from
        # np_random: they leave the rest of the episode as it is (scenarios.population).
        self._seeds = population.episode_seeds(self.np_random)
        drivers = np.random.default_rng(population.stream(self._seeds, population.POPULATION_STREAM))
        s = self.scenario = self.template.draw(self.np_random, drivers)
        if self._last is not None:
            self.world.close()  # free the last episode's pymunk objects now, not at a garbage collection
        self.world = World(s.road)
        starts = [(s.ego.lane, s.ego.x, s.ego.speed)] + [(mv.lane, mv.x, mv.speed) for mv in s.mvs]
        for lane, x, speed in starts:
            self.world.add_vehicle(s.vehicle, x, float(s.road.lane_center(lane)), speed)
        self.controller = LowLevelController(self.world)
        for policy in self.mv_policies.values():
            if hasattr(policy, "reset"):
                policy.reset()
        self._names = [EGO] + [mv.name for mv in s.mvs]  # the agent of each world vehicle, in world order
        self._drivers = [None] + [mv.driver for mv in s.mvs]  # each MV's regret parameters
        self._best_speed = [mv.best_speed for mv in s.mvs]
        decisions = s.decisions  # an override of every driver's rule, or None
        self.drivers = {mv.name: population.Driver(mv.driver, decisions or mv.decision, mv.profile) for mv in s.mvs}
        for mv in s.mvs:
            self._set_driver(mv.name, mv.driver, mv.decision)
        self._obstacles = lane_end_obstacles(s.road).tolist()  # rows of x, y, length, width
        self._obstacle_speed = [0.0] * len(self._obstacles)  # [m/s] lane ends stand still
        self._inflow = InflowQueue(schedule(s, self.np_random, drivers), s.guard)
        for a in self._inflow.pending:
            self.drivers[a.name] = population.Driver(a.driver, decisions or a.decision, a.profile)
        # roster="fixed": every possible agent from reset to the end; those not on the road wait.
        on_road = set(self._names)
        self._waiting = [a for a in self.possible_agents if a not in on_road] if self._fixed else []
        self.agents = list(self.possible_agents) if self._fixed else list(self._names)
        self.decisions = 0
        self._period, self._max_decisions = s.decision_period, s.max_decisions  # read at every step
        # How far ahead an MV knows a side lane ends: the whole road with the guard's ending_lanes.
        self._horizon = math.inf if s.guard.enabled and s.guard.ending_lanes else s.mv_sensing_range
        self._cut_ins = s.guard.enabled and s.guard.cut_ins  # a side lane's vehicle coming over is a leader
        self._crashed = [False] * len(starts)
        self._entered = [-math.inf] * len(starts)  # [s] when each vehicle entered (inflow)
        hit_by, off_road = self._hits([])
        ends = self._ego_ends(hit_by, off_road)
        observations, _, infos = self._observe([], hit_by, off_road, ends, [act.KEEP] * len(starts))
        return observations, infos

    def _set_driver(self, name: str, driver, decision) -> None:
        """Give the env's own RegretDriver this episode's parameters and decision rule.

        A policy put in its place is left alone. A noisy driver draws from a stream of the
        episode's seed and its agent index, so its decisions replay with the seed whatever
        the other vehicles draw.
        """
        policy = self.mv_policies[name]
        if policy is self._own_policies[name]:
            policy.params = driver
            decision = self.scenario.decisions or decision
            noise = None
            if decision.noisy:
                index = self.possible_agents.index(name)
                noise = population.stream(self._seeds, population.DECISION_STREAM, index)
            policy.decider.set(decision, noise)

    def _admit_inflow(self) -> int:
        """Put the vehicles whose time has come on the road; return how many entered."""
        s, now = self.scenario, self.decisions * self._period
        if not self._inflow.due(now):  # most decisions: no need to read the state as arrays
            return 0
        arrivals = self._inflow.admit(now, self.world.state(), s.road, s.vehicle.length)
        for a in arrivals:
            self.world.add_vehicle(s.vehicle, a.x, float(s.road.lane_center(a.lane)), a.speed)
            self.controller.add_vehicle(a.speed)
            self._names.append(a.name)
            self._drivers.append(a.driver)
            self._best_speed.append(a.best_speed)
            self._crashed.append(False)
            self._entered.append(now)
            self._set_driver(a.name, a.driver, a.decision)
            if self._fixed:
                self._waiting.remove(a.name)
            else:  # it joins the agents now; its action space is seeded as it joins
                self.agents.append(a.name)
                if self._space_seed is not None:
                    self._seed_entrant_space(a.name)
        return len(arrivals)

    def _seed_entrant_space(self, name: str) -> None:
        """Seed an entering vehicle's action space from the reset's seed and its agent index.

        A user (or PettingZoo's ``parallel_seed_test``) seeds the spaces of the agents present
        after ``reset(seed=...)``; a vehicle that enters later could not be seeded then. Its
        space is seeded as it enters, from a stream of its own (the seed and its index in
        ``possible_agents``), so two envs reset with one seed sample the same actions for it.
        The env's own generator is not touched: episodes are the same with or without this.
        """
        stream = np.random.SeedSequence([self._space_seed, self.possible_agents.index(name)])
        self._action_spaces[name].seed(int(stream.generate_state(1)[0]))

    def with_mv_actions(self, observations: dict, ego: int | None = None) -> dict[str, int]:
        """An action for every MV on the road from its policy in ``mv_policies``, plus the ego's.

        The policies read the MVs' driver views: with ``observations="shared"`` they are
        computed here, whatever ``observations`` holds for the MVs.
        """
        if not self.agents:
            return {} if ego is None else {EGO: ego}
        names, policies = self._names[1:], self.mv_policies
        views = self._last[1] if self.observations == "shared" else [observations[name] for name in names]
        actions = {name: int(policies[name].act(view)) for name, view in zip(names, views, strict=True)}
        if ego is not None:
            actions[EGO] = ego
        return actions

    def step(self, actions: dict[str, int]):
        if not self.agents:
            raise RuntimeError("the episode has ended (env.agents is empty); call reset() before step()")
        lateral, longitudinal = self._check_actions(actions)
        s = self.scenario
        v_y = [(k - 1) * s.lateral_speed for k in lateral]
        a_x = [(k - 1) * s.acceleration for k in longitudinal]
        if s.guard.enabled and s.guard.emergency_braking:  # an MV's brake may ask for more in an emergency
            policies = self.mv_policies
            for i, name in enumerate(self._names[1:], start=1):
                if longitudinal[i] == act.BRAKE:
                    a_x[i] = -getattr(policies[name], "brake_deceleration", s.acceleration)
        if self.ego_brake_deceleration is not None and longitudinal[0] == act.BRAKE:
            a_x[0] = -self.ego_brake_deceleration
        contacts = []
        for _ in range(s.decision_steps):
            self.controller.apply(v_y, a_x, s.dt)
            contacts.extend(self.world.step(s.dt))
        self.decisions += 1
        hit_by, off_road = self._hits(contacts)
        ends = self._ego_ends(hit_by, off_road)
        ego_done = any(ends[reason] for reason in s.terminate_on)
        out_of_time = self.decisions >= self._max_decisions and not ego_done
        over = ego_done or out_of_time
        entered = 0 if over else self._admit_inflow()  # nobody enters on the step that ends the episode
        hit_by += [[] for _ in range(entered)]
        off_road += [False] * entered
        lateral += [act.KEEP] * entered
        observations, rewards, infos = self._observe(contacts, hit_by, off_road, ends, lateral)
        if self.mv_end == "with_ego":  # everybody's episode ends as the ego's does
            terminations = dict.fromkeys(self.agents, ego_done)
            truncations = dict.fromkeys(self.agents, out_of_time)
        else:
            terminations = {EGO: ego_done}
            truncations = {EGO: out_of_time}
            for name, crashed in zip(self._names[1:], self._crashed[1:], strict=True):
                terminations[name] = crashed and over
                truncations[name] = over and not crashed
            for name in self._waiting:
                terminations[name], truncations[name] = False, over
        if over:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _check_actions(self, actions: dict[str, int]) -> tuple[list[int], list[int]]:
        """(lateral, longitudinal) parts of every vehicle's action, after checking them.

        With ``roster="fixed"``, an action for a vehicle not on the road is ignored, and may be left out.
        """
        names = self._names
        n = len(actions)
        if n == len(names) or (self._fixed and n == len(names) + len(self._waiting)):
            given = [actions.get(name) for name in names]
        else:
            given = None
        if given is None or None in given:  # an action missing, or one for an agent not on the road
            missing = [a for a in names if a not in actions]
            if missing:
                raise ValueError(
                    f"no action for {missing}; every live agent needs one "
                    "(env.with_mv_actions(observations, ego=a) fills the MVs' from their policies)"
                )
            unknown = sorted(actions.keys() - (self.agents if self._fixed else names))
            if unknown:
                raise ValueError(f"actions for unknown agents {unknown}; the agents are {self.agents}")
            given = [actions[name] for name in names]  # every agent's, one of them None
        indices = []
        for name, a in zip(names, given, strict=True):
            if type(a) is not int or not 0 <= a < act.N_ACTIONS:  # plain ints in range, the common case, pass
                if not _is_int(a) or not 0 <= a < act.N_ACTIONS:
                    raise ValueError(f"action for {name!r} must be an int in 0..{act.N_ACTIONS - 1}, got {a!r}")
                a = int(a)
            indices.append(a)
        return [a // 3 for a in indices], [a % 3 for a in indices]

    # --- reading the world -------------------------------------------------------------

    def _hits(self, contacts) -> tuple[list[list[str]], list[bool]]:
        """For every vehicle on the road: the agents it hit in these contacts, and whether it touched the edge."""
        names = self._names
        hit_by = [[] for _ in names]
        off_road = [False] * len(names)
        for c in contacts:
            if c.off_road:
                off_road[c.a] = True
            else:
                hit_by[c.a].append(names[c.b])
                hit_by[c.b].append(names[c.a])
        return hit_by, off_road

    def _ego_ends(self, hit_by: list[list[str]], off_road: list[bool]) -> dict[str, bool]:
        """For each way the ego's episode can end (the reasons of ``terminate_on``), whether it has now."""
        reached_end = self.world.kinematics().x[0] >= self.scenario.road.length
        return {"collision": bool(hit_by[0]), "off_road": off_road[0], "road_end": reached_end}

    def _observe(self, contacts, hit_by: list[list[str]], off_road: list[bool], ends: dict[str, bool], lateral):
        """Observations, rewards and infos now; ``hit_by``, ``off_road`` (one per vehicle) and ``ends``:
        this step's, from :meth:`_hits` and :meth:`_ego_ends`."""
        s, road = self.scenario, self.scenario.road
        k = self.world.kinematics()
        nb = find_neighbours(k.x, k.y, self.world.lengths, self.world.widths, road, self._obstacles)
        seen_speed = k.speed + self._obstacle_speed  # what drivers see: lane ends too, standing, after the vehicles
        names = self._names
        if contacts:
            self._crashed = [was or out or bool(h) for was, out, h in zip(self._crashed, off_road, hit_by, strict=True)]

        mv_obs = observe.mv_observations(
            seen_speed,
            k.y,
            k.x,
            nb,
            road,
            s.mv_sensing_range,
            self._best_speed,
            self._mv_bounds,
            k.vy,
            self._horizon,
            self._cut_ins,
        )
        if self.observations == "shared":  # everyone's affordance indicators on the ego's scale, and its kind
            steers, throttles, max_steer = self.world.steer, self.world.throttle, s.vehicle.max_steer
            observations = {
                name: observe.shared_observation(
                    seen_speed, k.y[i], nb, road, s.ego_sensing_range, steers[i] / max_steer, throttles[i], i
                )
                for i, name in enumerate(names)
            }
        else:
            steer, throttle = self.world.steer[0] / s.vehicle.max_steer, self.world.throttle[0]
            observations = {
                EGO: observe.ego_observation(seen_speed, k.y[0], nb, road, s.ego_sensing_range, steer, throttle)
            }
            # one row per MV by construction; strict=True would cost 0.6 us (a numpy array ends by raising)
            observations.update(zip(names[1:], mv_obs, strict=False))
        for name in self._waiting:  # roster="fixed": a vehicle not on the road sees zeros
            observations[name] = self._waiting_obs.copy()

        # The ego's reward, from its lane's leader.
        speed, lanes = k.speed, nb.lane
        lane = lanes[0]
        front = nb.front[0][lane]
        front_gap = nb.front_gap[0][lane] if front >= 0 else math.inf
        rel_speed = seen_speed[front] - speed[0] if front >= 0 else 0.0
        if front_gap > s.ego_sensing_range:
            front_gap, rel_speed = math.inf, 0.0
        ego_x, ego_y = k.x[0], k.y[0]
        lane_offset = ego_y - road.lane_center(lane)
        collision = ends["collision"]
        parts = reward_parts(collision or ends["off_road"], speed[0], lane_offset, front_gap, rel_speed, s.reward)
        rewards = dict.fromkeys(self.agents if self._fixed else names, 0.0)
        rewards[EGO] = total_reward(parts, s.reward)
        mv_collisions = sorted({(names[c.a], names[c.b]) for c in contacts if not c.off_road and c.a != 0})
        time = self.decisions * self._period
        self._last = (tuple(names), mv_obs, time, hit_by, off_road, lateral)  # render() and snapshot() read it
        self._snapshot = None  # built when asked for
        if self.infos == "numeric":
            infos = self._numeric_infos(k, lanes, hit_by, off_road, ends, lateral, mv_obs, parts, mv_collisions, time)
            return observations, rewards, infos

        mv_infos = {}
        sensing_range = s.mv_sensing_range
        if self.infos == "ego":
            names = names[:1]  # the MVs' infos are left out
        decisions = [LATERAL_NAMES[k] for k in lateral]
        policies, drivers = self.mv_policies, self.drivers
        rows = mv_obs.tolist()  # plain floats: cheaper to read one by one than numpy rows
        for i, name in enumerate(names[1:], start=1):
            obs = rows[i - 1]
            mv_infos[name] = {
                "collision": bool(hit_by[i]),
                "collided_with": hit_by[i],
                "off_road": off_road[i],
                "blocked": is_blocked(obs, sensing_range),
                "e_ck": side_advantages(obs, self._drivers[i], sensing_range),
                "decision": decisions[i],
                "changing_to": getattr(policies[name], "target_lane", None),
                "driver": drivers[name].name,
                "speed": speed[i],
                "lane": lanes[i],
            }
        infos = {
            EGO: {
                "collision": collision,
                "collided_with": hit_by[0],
                "off_road": ends["off_road"],
                "reached_end": ends["road_end"],
                "speed": speed[0],
                "progress": ego_x / road.length,
                "x": ego_x,
                "lane": lane,
                "time": time,
                "reward_parts": parts,
                "mv_collisions": mv_collisions,
            }
        }
        if self.infos == "full":
            infos[EGO]["mv_crashes"] = self._mv_crashes(contacts, k, lateral, time)
            infos[EGO]["mvs"] = mv_infos
            infos.update(mv_infos)
        else:  # "ego": the MVs' infos are empty
            infos.update((name, {}) for name in self._names[1:])
        for name in self._waiting:
            infos[name] = {"on_road": False}
        return observations, rewards, infos

    def _mv_crashes(self, contacts, k, lateral, time: float) -> list[dict]:
        """Each contact between two MVs that began during this step, with its cause (:mod:`.crashes`)."""
        sideways = [side != act.KEEP for side in lateral]
        pairs = sorted({(c.a, c.b) for c in contacts if not c.off_road and c.a != 0})
        return [crash_cause(self._names, a, b, k.x, k.vy, sideways, self._entered, time) for a, b in pairs]

    def _numeric_infos(self, k, lanes, hit_by, off_road, ends, lateral, mv_obs, parts, mv_collisions, time):
        """Every agent's info as numbers and booleans, the keys of ``NUMERIC_INFO_KEYS`` (see the module doc)."""
        s, names = self.scenario, self._names
        length, sensing_range, policies = s.road.length, s.mv_sensing_range, self.mv_policies
        xs, speeds = k.x, k.speed
        n_pairs = len(mv_collisions)
        rewards = [parts[part] for part in REWARD_PART_NAMES]
        zeros = [0.0] * len(REWARD_PART_NAMES)
        rows = mv_obs.tolist()
        infos = {}
        for i, name in enumerate(names):
            x = float(xs[i])
            if i == 0:
                blocked, changing_to = False, -1
            else:
                blocked = is_blocked(rows[i - 1], sensing_range)
                target = getattr(policies[name], "target_lane", None)
                changing_to = -1 if target is None else int(target)
            infos[name] = dict(
                zip(
                    NUMERIC_INFO_KEYS,
                    (
                        True,
                        bool(hit_by[i]),
                        bool(off_road[i]),
                        x >= length,
                        float(speeds[i]),
                        x,
                        x / length,
                        int(lanes[i]),
                        time,
                        blocked,
                        int(lateral[i]),
                        changing_to,
                        n_pairs,
                        *(rewards if i == 0 else zeros),
                    ),
                    strict=True,
                )
            )
        if self._waiting:
            waiting = self._waiting_info | {"time": time, "mv_collisions": n_pairs}
            for name in self._waiting:
                infos[name] = dict(waiting)
        return infos

    def snapshot(self) -> TrafficSnapshot:
        """The traffic as of the last reset or step (positions, speeds, the MVs' views)."""
        if self._last is None:
            raise RuntimeError("call reset() before snapshot()")
        if self._snapshot is None:
            names, mv_obs, time, *_ = self._last
            state = self.world.state()
            self._snapshot = TrafficSnapshot(
                names,
                self.scenario.road,
                state.x,
                state.y,
                state.speed,
                state.vy,
                state.length,
                state.width,
                mv_obs,
                time,
            )
        return self._snapshot

    # --- rendering ---------------------------------------------------------------------

    def render(self, mode: str | None = None):
        """A frame in ``render_mode`` (set at construction); ``mode``, which some wrappers pass, must be it or None."""
        if mode is not None and mode != self.render_mode:
            raise ValueError(
                f"render_mode is set at construction (here {self.render_mode!r}); render() got mode={mode!r}"
            )
        if self.render_mode is None:
            return None
        if self._last is None:
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            from mixed_traffic.env.render import Renderer

            self._renderer = Renderer(self.scenario, self.render_mode, self.metadata["render_fps"])
        return self._renderer.draw(self.world, self._frame_infos(), self._names)

    def _frame_infos(self) -> dict[str, dict]:
        """What the renderer reads of each vehicle, whatever ``infos`` the env gives."""
        names, mv_obs, time, hit_by, off_road, lateral = self._last
        sensing_range = self.scenario.mv_sensing_range
        frame = {
            EGO: {
                "collision": bool(hit_by[0]),
                "off_road": off_road[0],
                "time": time,
                "speed": float(self.world.kinematics().speed[0]),
            }
        }
        for i, (name, view) in enumerate(zip(names[1:], mv_obs.tolist(), strict=True), start=1):
            frame[name] = {
                "collision": bool(hit_by[i]),
                "off_road": off_road[i],
                "blocked": is_blocked(view, sensing_range),
                "decision": LATERAL_NAMES[lateral[i]],
            }
        return frame

    def close(self):
        if self._last is not None:
            self.world.close()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
