"""Decision situations met in the env, and simulated drivers that log what they decide.

A *decision situation* is a step at which an MV is blocked (a slower leader within
sensing range) and no lane change is under way: for each side lane that exists and has
nobody alongside, the driver weighs changing there (docs/model.md#regret-decisions). :func:`situations_of`
reads them from an MV observation, exactly as :class:`RegretDriver` does;
:func:`simulate_decisions` plays episodes and logs every one with what was decided, for
``mixed-traffic drivers simulate``; the drive tool logs a person's decisions the same way.

**Varied situations.** A scenario replayed as written gives the same few situations
every episode. :func:`simulate_decisions` therefore varies each episode's start (drawn
from the episode's seed): the ego's speed, uniform between the blocked MV's speed and
the scenario's ``reward.v_max``, and the bumper-to-bumper gap from the ego back to that
MV, uniform in ``[0, mv_sensing_range]`` (everything is shifted forward if the ego would
start before its scenario position). The ego then holds its lane and speed, so it
approaches the blocked MV at a constant ``v_f``.

**Noise.** With ``noise = k`` the driver decides C with probability ``sigmoid(k e_ck)``,
drawn afresh at every decision step (so a K is a draw, not a commitment), which makes
the logged decisions follow exactly the model that :func:`mixed_traffic.regret.fit`
fits. Without noise it is :class:`RegretDriver`. With lanes on both sides there is a row
per side, whose decision is that side's own draw (or sign); the driver then changes to
the side drawn C with the larger ``e_ck``.

**Sampled situations.** Physics makes about two decisions an episode (a driver who
changes lanes has nothing more to decide), so thousands take a minute.
:func:`sample_decisions` draws situations directly from the scenario's ranges instead:
the blocked MV's own ``v_s``, ``v_c`` and ``v_b``, ``v_f`` uniform in ``[v_c, v_max]``
and ``d`` uniform in ``[0, mv_sensing_range]``, or nobody approaching (``d = inf``,
``v_f = v_b``) for a tenth of them; each decided as above.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mixed_traffic.drivers.data import DecisionData
from mixed_traffic.drivers.observation import SIDES, MVObs
from mixed_traffic.drivers.regret import RegretParams, net_advantage
from mixed_traffic.drivers.regret_driver import RegretDriver, is_blocked
from mixed_traffic.scenarios import Scenario, ScenarioError, load_scenario

EGO_HOLD = 4  # keep the lane at constant speed
START_TRIES = 20  # draws of a varied start before falling back to the scenario's own


@dataclass(frozen=True)
class Situation:
    """One side of a decision situation: the arguments of ``net_advantage``."""

    side: str  # "left" or "right"
    v_s: float  # [m/s] leader's speed
    v_c: float  # [m/s] own speed
    v_f: float  # [m/s] speed of the vehicle approaching in that lane (v_b if nobody)
    v_b: float  # [m/s] best speed
    d: float  # [m] gap to it, inf if nobody within sensing range


@dataclass
class DecisionLog:
    """Rows of decisions as they are met; :meth:`data` turns them into :class:`DecisionData`."""

    rows: list[tuple[Situation, bool, dict]] = dataclasses.field(default_factory=list)

    def add(self, situation: Situation, changed: bool, **tags) -> None:
        self.rows.append((situation, bool(changed), tags))

    def __len__(self) -> int:
        return len(self.rows)

    def data(self) -> DecisionData:
        situations = [s for s, _, _ in self.rows]
        columns = [np.array([getattr(s, name) for s in situations], dtype=float) for name in SITUATION_FIELDS]
        return DecisionData(*columns, np.array([c for _, c, _ in self.rows], dtype=bool))

    def extra_columns(self) -> dict[str, list]:
        """The tags (episode, mv, time, ...) and the side, as extra CSV columns."""
        names = list(dict.fromkeys(key for _, _, tags in self.rows for key in tags))
        columns = {name: [tags.get(name, "") for _, _, tags in self.rows] for name in names}
        columns["side"] = [s.side for s, _, _ in self.rows]
        return columns


SITUATION_FIELDS = ("v_s", "v_c", "v_f", "v_b", "d")


def situations_of(obs: np.ndarray, sensing_range: float) -> list[Situation]:
    """The decision situations in one MV observation: none unless it is blocked.

    Mirrors :func:`mixed_traffic.drivers.regret_driver.side_advantages`: a side with
    somebody alongside (a negative gap) is no choice, nobody within range reads as
    ``d = inf`` and ``v_f = v_b``.
    """
    if not is_blocked(obs, sensing_range):
        return []
    v_c, v_b, v_s = float(obs[MVObs.SPEED]), float(obs[MVObs.BEST_SPEED]), float(obs[MVObs.LEADER_SPEED])
    found = []
    for side, (_, exists, rear_gap, rear_speed, front_gap, _) in SIDES.items():
        if obs[exists] < 0.5 or obs[rear_gap] < 0.0 or obs[front_gap] < 0.0:
            continue
        d, v_f = float(obs[rear_gap]), float(obs[rear_speed])
        if d >= sensing_range:
            d, v_f = math.inf, v_b
        found.append(Situation(side, v_s, v_c, v_f, v_b, d))
    return found


class LoggingRegretDriver(RegretDriver):
    """A RegretDriver that logs each decision it takes, optionally with logistic noise.

    ``noise = k`` decides C on each side with probability ``sigmoid(k e_ck)``, drawn from
    ``rng``; ``noise = None`` is the plain model (C where ``e_ck > 0``).
    """

    def __init__(self, params: RegretParams, log: DecisionLog, noise: float | None = None, rng=None, **kwargs):
        super().__init__(params, **kwargs)
        self.log = log
        self.noise = noise
        self.rng = rng if rng is not None else np.random.default_rng()
        self.tags: dict = {}  # added to every row: the env loop sets episode, mv, time

    def lane_change_advantage(self, obs: np.ndarray) -> dict[str, float]:
        # RegretDriver.act asks this exactly at decision situations (blocked, no change under way).
        choice = {}
        for s in situations_of(obs, self.sensing_range):
            e = net_advantage(s.v_s, s.v_c, s.v_f, s.v_b, s.d, self.params)
            if self.noise is None:
                changed, preference = e > 0.0, e
            else:
                p_change = 1.0 / (1.0 + math.exp(-min(max(self.noise * e, -700.0), 700.0)))
                changed, preference = bool(self.rng.random() < p_change), p_change
            self.log.add(s, changed, **self.tags)
            choice[s.side] = (1.0 + preference) if changed else -1.0
        return choice


def first_blocked_mv(scenario: Scenario) -> str | None:
    """The first MV that is blocked at the start of the scenario, or None."""
    from mixed_traffic.env.parallel import MixedTrafficParallelEnv

    _, infos = MixedTrafficParallelEnv(scenario).reset(seed=0)
    return next((mv.name for mv in scenario.mvs if infos[mv.name]["blocked"]), None)


def varied_start(scenario: Scenario, blocked: str | None, rng: np.random.Generator) -> Scenario:
    """The scenario with the ego's speed and gap behind ``blocked`` drawn (see the module doc).

    A draw that puts the ego on top of another vehicle is drawn again; after
    ``START_TRIES`` such draws the scenario's own start is used.
    """
    if blocked is None:
        return scenario
    mv = next(m for m in scenario.mvs if m.name == blocked)
    for _ in range(START_TRIES):
        speed = float(rng.uniform(mv.speed, max(scenario.reward.v_max, mv.speed)))
        gap = float(rng.uniform(0.0, scenario.mv_sensing_range))  # [m] bumper to bumper
        ego_x = mv.x - scenario.vehicle.length - gap
        shift = max(scenario.ego.x - ego_x, 0.0)  # keep the ego on the road's start
        mvs = tuple(dataclasses.replace(m, x=m.x + shift) for m in scenario.mvs)
        ego = dataclasses.replace(scenario.ego, x=ego_x + shift, speed=speed)
        try:
            return scenario.with_overrides(ego=ego, mvs=mvs)
        except ScenarioError:  # overlapping vehicles, or a start beyond the road
            continue
    return scenario


NOBODY_SHARE = 0.1  # of sampled situations with nobody approaching


def sample_decisions(
    params: RegretParams,
    scenario: str | Scenario = "paper-two-lane",
    n: int = 2000,
    noise: float | None = None,
    seed: int = 0,
) -> DecisionData:
    """``n`` decisions in situations drawn from the scenario's ranges (see the module doc)."""
    from mixed_traffic.env.parallel import MixedTrafficParallelEnv

    base = load_scenario(scenario)
    blocked = first_blocked_mv(base)
    if blocked is None:
        raise ValueError(f"no MV is blocked at the start of scenario {base.name!r}: nothing to sample around")
    env = MixedTrafficParallelEnv(base)
    observations, _ = env.reset(seed=0)
    obs = observations[blocked]
    v_s, v_c, v_b = float(obs[MVObs.LEADER_SPEED]), float(obs[MVObs.SPEED]), float(obs[MVObs.BEST_SPEED])
    rng = np.random.default_rng(seed)
    v_f = rng.uniform(v_c, max(base.reward.v_max, v_c), n)
    d = rng.uniform(0.0, base.mv_sensing_range, n)
    nobody = rng.random(n) < NOBODY_SHARE
    d[nobody], v_f[nobody] = np.inf, v_b
    e = np.asarray(net_advantage(v_s, v_c, v_f, v_b, d, params), dtype=float)
    if noise is None:
        changed = e > 0.0
    else:
        changed = rng.random(n) < 1.0 / (1.0 + np.exp(-np.clip(noise * e, -700.0, 700.0)))
    full = np.ones(n)
    return DecisionData(v_s * full, v_c * full, v_f, v_b * full, d, changed)


def simulate_decisions(
    params: RegretParams,
    scenario: str | Scenario = "paper-two-lane",
    episodes: int = 100,
    noise: float | None = None,
    seed: int = 0,
    vary: bool = True,
    time_limit: float | None = None,
    settle: float | None = 5.0,
    progress: Callable[[], None] | None = None,
) -> DecisionLog:
    """Play ``episodes`` episodes of the parallel env, every MV a logging RegretDriver with ``params``.

    Episode ``i`` uses seed ``seed + i`` for its start (``vary``) and its noise draws.
    ``time_limit`` [s] shortens episodes (default: the scenario's); an episode also ends
    once no MV has met a decision situation or been changing lanes for ``settle`` [s]
    (None: play to the end). ``progress`` is called after each episode.
    """
    from mixed_traffic.env.parallel import EGO, MixedTrafficParallelEnv

    base = load_scenario(scenario)
    base = base.with_overrides(mvs=tuple(dataclasses.replace(mv, driver=params) for mv in base.mvs))
    if time_limit is not None:
        base = base.with_overrides(time_limit=time_limit)
    blocked = first_blocked_mv(base) if vary else None
    log = DecisionLog()
    for episode in range(episodes):
        rng = np.random.default_rng(seed + episode)
        env = MixedTrafficParallelEnv(varied_start(base, blocked, rng) if vary else base)
        for mv in env.scenario.mvs:
            env.mv_policies[mv.name] = LoggingRegretDriver(
                params,
                log,
                noise,
                rng,
                acceleration=env.scenario.acceleration,
                sensing_range=env.scenario.mv_sensing_range,
            )
        observations, _ = env.reset(seed=seed + episode)
        period, quiet = env.scenario.decision_period, 0.0  # [s] since the last decision or lane change
        while env.agents and (settle is None or quiet < settle):
            rows = len(log)
            now = round(env.decisions * period, 2)
            for name in env.agents:
                if name != EGO:
                    env.mv_policies[name].tags = {"episode": episode, "mv": name, "time": now}
            observations, *_ = env.step(env.with_mv_actions(observations, ego=EGO_HOLD))
            changing = any(env.mv_policies[mv.name].target_lane is not None for mv in env.scenario.mvs)
            quiet = 0.0 if len(log) > rows or changing else quiet + period
        if progress is not None:
            progress()
    return log
