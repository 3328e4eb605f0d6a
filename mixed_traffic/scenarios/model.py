"""What a scenario is once loaded: frozen dataclasses, one per table of the file."""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from mixed_traffic.drivers.decision import DecisionRule
from mixed_traffic.drivers.guard import GuardParams
from mixed_traffic.drivers.regret import RegretParams
from mixed_traffic.scenarios.distributions import Value
from mixed_traffic.scenarios.population import DEFAULT_NAME, Driver
from mixed_traffic.world.road import Road
from mixed_traffic.world.vehicle import VehicleSpec

if TYPE_CHECKING:
    from mixed_traffic.scenarios.parse import Template

TERMINATIONS = ("collision", "off_road", "road_end")  # what may end the ego's episode
DRIVER_MODELS = ("table-i", "scenario")  # the supervisor's regret parameters by name; or a profile file's path


@dataclass(frozen=True)
class Problem:
    """One thing wrong in a scenario file: where (a key path such as ``mvs[2].lane``) and what.

    ``line``: the file's line of that key (or of the table it is missing from), when known.
    """

    path: str
    message: str
    line: int | None = None

    def __str__(self) -> str:
        text = f"{self.path}: {self.message}" if self.path else self.message
        return text + (f" (line {self.line})" if self.line else "")


class ScenarioError(ValueError):
    """A scenario that cannot be loaded. ``problems`` lists every problem found, ``source`` the file.

    ``str(error)`` is one line; :meth:`lines` gives one line per problem, each starting
    with the file's name. Many problems of one kind (overlaps, say) are cut to the first
    few and a last one that counts the rest ("... and 1,998 more overlaps").
    """

    def __init__(self, message: str | None = None, *, source: str = "", problems: list[Problem] = ()):
        self.source = source
        self.problems = list(problems) or [Problem("", message or "")]
        if message is None:
            count = f"{len(self.problems)} problems: " if len(self.problems) > 1 else ""
            message = f"{source}: {count}" + "; ".join(str(p) for p in self.problems)
        super().__init__(message)

    def lines(self) -> list[str]:
        prefix = f"{self.source}: " if self.source else ""
        return [prefix + str(p) for p in self.problems]


@dataclass(frozen=True)
class RewardConfig:
    """The ego's reward r = w_s r_s + w_v r_v + w_c r_c + w_h r_h (the paper, Sec. IV-A; its values as defaults)."""

    w_s: float = 2000.0  # collision weight
    w_v: float = 10.0  # stable-speed weight
    w_c: float = 3.0  # lane-centring weight
    w_h: float = 15.0  # headway weight
    d_c: float = 0.5  # [m] lane-centring threshold
    d_s: float = 18.0  # [m] safe distance
    t_min: float = 2.0  # [s] minimum time headway
    v_target: float = 12.5  # [m/s]
    v_min: float = 5.56  # [m/s]
    v_max: float = 16.67  # [m/s]


@dataclass(frozen=True)
class SafetyConfig:
    """The safety supervisor's prediction (the paper, Sec. IV-B)."""

    t_pred: float = 0.7  # [s] prediction horizon
    d_s: float = 18.0  # [m] same-lane gap below which a projected state is unsafe
    prediction: str = "regret"  # how MVs' lane changes are predicted: mixed_traffic.safety.PREDICTIONS
    driver_model: str = "table-i"  # the regret parameters assumed for every MV: DRIVER_MODELS or a profile path


@dataclass(frozen=True)
class EgoSpec:
    lane: int
    x: float  # [m] centre
    speed: float  # [m/s]


@dataclass(frozen=True)
class MVSpec:
    name: str
    lane: int
    x: float  # [m] centre
    speed: float  # [m/s]
    best_speed: float  # v_b [m/s]
    driver: RegretParams = RegretParams()
    decision: DecisionRule = DecisionRule()  # how the driver turns e_ck into decisions
    profile: str = DEFAULT_NAME  # the name of the driver's profile (drawn from a population, say)


@dataclass(frozen=True)
class InflowSpec:
    """Vehicles that enter during the episode in one lane, as a Poisson stream.

    ``speed``, ``best_speed`` and ``driver`` may be distributions (a driver also a
    population): each entering vehicle draws its own.
    """

    lane: int
    rate: float  # [vehicles/hour] mean arrival rate
    speed: Value  # [m/s] entry speed
    best_speed: Value  # v_b [m/s]
    driver: Value = Driver()  # a Driver, a DriverFamily, a Population or a Choice of them
    x: float = 2.3  # [m] where a vehicle's centre enters
    min_gap: float = 10.0  # [m] free road needed around the entry point
    slots: int = 10  # at most this many vehicles enter; each is a PettingZoo agent
    name: str = "in0"  # the agents are named f"{name}_{k}"

    @property
    def agent_names(self) -> list[str]:
        return [f"{self.name}_{k}" for k in range(self.slots)]


@dataclass(frozen=True)
class Scenario:
    name: str
    road: Road
    ego: EgoSpec
    mvs: tuple[MVSpec, ...]
    description: str = ""
    dt: float = 0.1  # [s] physics step
    decision_steps: int = 2  # physics steps an action is held
    time_limit: float = 90.0  # [s] the episode is truncated after this
    terminate_on: tuple[str, ...] = TERMINATIONS  # what ends the ego's episode early
    speed_limit: float = 16.67  # [m/s] the road's; the reward's v_max unless [reward] says otherwise
    lateral_speed: float = 1.8  # [m/s] v_y of a lane-change action
    acceleration: float = 2.0  # [m/s^2] a_x of an accelerate / brake action
    ego_sensing_range: float = 100.0  # [m] beyond this the ego sees nobody
    mv_sensing_range: float = 60.0  # [m] beyond this an MV's driver sees nobody
    reward: RewardConfig = RewardConfig()
    safety: SafetyConfig = SafetyConfig()
    vehicle: VehicleSpec = VehicleSpec()
    inflow: tuple[InflowSpec, ...] = ()
    guard: GuardParams = GuardParams()  # the MVs' low-level safety ([driver] guard, its profile's [guard])
    decisions: DecisionRule | None = None  # every driver's decision rule, over its own (an override; None: its own)
    source: str = field(default="", compare=False)  # where it was loaded from
    template: Template | None = field(default=None, compare=False, repr=False)  # the family it was drawn from
    overrides: tuple[tuple[str, Any], ...] = field(default=(), compare=False, repr=False)

    @property
    def decision_period(self) -> float:
        """[s] time between two decisions."""
        return self.dt * self.decision_steps

    @property
    def max_decisions(self) -> int:
        return int(round(self.time_limit / self.decision_period))

    @property
    def possible_mv_names(self) -> list[str]:
        """The names of every MV any episode of the family may start with (a drawn ``count`` at its largest)."""
        if self.template is None or "mvs" in dict(self.overrides):
            return [mv.name for mv in self.mvs]
        from mixed_traffic.scenarios.build import mv_names

        return mv_names(self.template)

    @property
    def is_random(self) -> bool:
        """True when the file draws some of its values per episode (``draw`` gives a new scenario)."""
        return self.template is not None and self.template.is_random

    @property
    def inflow_agents(self) -> list[str]:
        """The names of every vehicle that may enter during the episode, in stream order."""
        return [name for stream in self.inflow for name in stream.agent_names]

    def draw(self, rng: np.random.Generator, drivers: np.random.Generator | None = None) -> Scenario:
        """One episode of this scenario's family: its distributions drawn from ``rng``.

        Populations and spreads of drivers draw from ``drivers`` (default: a stream derived
        from ``rng``'s seed without drawing from it). A scenario without distributions
        returns itself and draws nothing.
        """
        if not self.is_random:
            return self
        from mixed_traffic.scenarios.build import build

        drawn = build(self.template, rng, drivers)
        return drawn.with_overrides(**dict(self.overrides)) if self.overrides else drawn

    def with_overrides(self, **overrides: Any) -> Scenario:
        """A copy with top-level fields replaced; a table field also takes a dict of its keys.

        The overrides also apply to every later :meth:`draw`.
        """
        from mixed_traffic.scenarios.check import check_scenario

        allowed = sorted(f.name for f in dataclasses.fields(self) if f.name not in ("source", "template", "overrides"))
        changes = {}
        for key, value in overrides.items():
            if key not in allowed:
                raise ScenarioError(
                    f"unknown override {key!r}{did_you_mean(key, allowed)}; allowed: {', '.join(allowed)}"
                )
            current = getattr(self, key)
            if key == "decisions" and not isinstance(value, (DecisionRule, type(None))):
                value = _decision_rule(value)
            elif dataclasses.is_dataclass(current) and isinstance(value, dict):
                value = _replace_checked(current, value, f"override {key}")
            elif dataclasses.is_dataclass(current) and not isinstance(value, type(current)):
                raise ScenarioError(f"override {key!r} must be a dict or {type(current).__name__}, got {value!r}")
            changes[key] = value
        updated = dataclasses.replace(self, **changes, overrides=self.overrides + tuple(overrides.items()))
        problems = check_scenario(updated)
        if problems:
            raise ScenarioError(source="overrides", problems=cap(problems))
        return updated


def _replace_checked(current, values: dict, where: str):
    names = {f.name: f for f in dataclasses.fields(current)}
    for key, value in values.items():
        if key not in names:
            raise ScenarioError(f"{where}: unknown key {key!r}{did_you_mean(key, names)}; allowed: {', '.join(names)}")
        if isinstance(getattr(current, key), bool):  # a switch (the guard's parts)
            if not isinstance(value, bool):
                raise ScenarioError(f"{where}.{key} must be True or False, got {value!r}")
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{where}.{key} must be a number, got {value!r}")
    try:
        return dataclasses.replace(current, **{k: type(getattr(current, k))(v) for k, v in values.items()})
    except ValueError as error:
        raise ScenarioError(f"{where}: {error}") from None


def _decision_rule(value) -> DecisionRule:
    """The override ``decisions="deterministic"`` (or ``"logit"``) as a rule (the default k)."""
    try:
        return DecisionRule(value)
    except ValueError as error:
        raise ScenarioError(f"override 'decisions': {error}") from None


def did_you_mean(word: str, options) -> str:
    import difflib

    close = difflib.get_close_matches(word, list(options), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


__all__ = [
    "EgoSpec",
    "InflowSpec",
    "MVSpec",
    "Problem",
    "RewardConfig",
    "SafetyConfig",
    "Scenario",
    "ScenarioError",
    "TERMINATIONS",
]


SHOWN = 10  # problems of one kind shown before the rest are counted


def cap(problems: list[Problem], shown: int = SHOWN) -> list[Problem]:
    """The problems with at most ``shown`` of each kind, and one line that counts the rest of a kind.

    A kind: overlaps, or problems at the same key of different tables (``mvs[*].speed``).
    """
    kinds: dict[str, list[Problem]] = {}
    for p in problems:
        kinds.setdefault(_kind(p), []).append(p)
    out = []
    for p in problems:
        same = kinds[_kind(p)]
        if len(same) <= shown or any(p is q for q in same[:shown]):
            out.append(p)
        elif p is same[shown]:
            rest = len(same) - shown
            what = "overlaps" if _kind(p) == "overlaps" else f"problems at {_kind(p)}"
            out.append(Problem("", f"... and {rest:,} more {what}"))
    return out


def _kind(p: Problem) -> str:
    return "overlaps" if "overlap at the start" in p.message else re.sub(r"\[\d+\]", "[*]", p.path)
