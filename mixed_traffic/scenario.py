"""Scenarios: the one place where a scenario file becomes a :class:`Scenario`.

A scenario is a TOML file. Built-in ones live in the repository's ``scenarios/`` folder
and ship inside the package as ``mixed_traffic._scenarios``; ``load_scenario`` takes a
built-in name (``"paper-two-lane"``) or a path to a ``.toml`` file. A minimal file::

    schema = 1
    name = "my-road"
    description = "One MV ahead of the ego."

    [road]
    length = 300.0   # m
    lanes = 2
    lane_width = 3.5 # m

    [ego]
    lane = 1
    x = 20.0         # m, centre of the vehicle
    speed = 10.0     # m/s

    [[mvs]]
    name = "slow"
    lane = 1
    x = 60.0
    speed = 6.0
    best_speed = 6.0

Optional tables, with the paper's values as defaults: ``[episode]`` (dt, decision_steps,
time_limit), ``[actions]`` (lateral_speed, acceleration), ``[reward]`` (see
:class:`RewardConfig`), ``[safety]`` (t_pred, d_s), ``[sensing]`` (ego_range, mv_range),
``[driver]`` (the default regret parameters, the fields of
:class:`~mixed_traffic.regret.RegretParams`); an MV may carry its own ``driver`` table.
"""

from __future__ import annotations

import dataclasses
import difflib
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from mixed_traffic.drivers.regret import RegretParams
from mixed_traffic.world.road import Road
from mixed_traffic.world.vehicle import VehicleSpec

SCHEMA_VERSION = 1


class ScenarioError(ValueError):
    """A scenario that cannot be loaded: the message says where and what is allowed."""


@dataclass(frozen=True)
class RewardConfig:
    """The ego's reward r = w_s r_s + w_v r_v + w_c r_c + w_h r_h (SPEC §2, Table §5)."""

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
    """The safety supervisor's prediction (SPEC §3)."""

    t_pred: float = 0.7  # [s] prediction horizon
    d_s: float = 18.0  # [m] same-lane gap below which a projected state is unsafe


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
    lateral_speed: float = 1.8  # [m/s] v_y of a lane-change action
    acceleration: float = 2.0  # [m/s^2] a_x of an accelerate / brake action
    ego_sensing_range: float = 100.0  # [m] beyond this the ego sees nobody
    mv_sensing_range: float = 60.0  # [m] beyond this an MV's driver sees nobody
    reward: RewardConfig = RewardConfig()
    safety: SafetyConfig = SafetyConfig()
    vehicle: VehicleSpec = VehicleSpec()
    source: str = field(default="", compare=False)  # where it was loaded from

    @property
    def decision_period(self) -> float:
        """[s] time between two decisions."""
        return self.dt * self.decision_steps

    @property
    def max_decisions(self) -> int:
        return int(round(self.time_limit / self.decision_period))

    def with_overrides(self, **overrides: Any) -> Scenario:
        """A copy with top-level fields replaced; a table field also takes a dict of its keys."""
        allowed = sorted(f.name for f in dataclasses.fields(self) if f.name not in ("source",))
        changes = {}
        for key, value in overrides.items():
            if key not in allowed:
                raise ScenarioError(
                    f"unknown override {key!r}{_did_you_mean(key, allowed)}; allowed: {', '.join(allowed)}"
                )
            current = getattr(self, key)
            if dataclasses.is_dataclass(current) and isinstance(value, dict):
                value = _build(type(current), value, f"override {key}", base=current)
            elif dataclasses.is_dataclass(current) and not isinstance(value, type(current)):
                raise ScenarioError(f"override {key!r} must be a dict or {type(current).__name__}, got {value!r}")
            changes[key] = value
        updated = dataclasses.replace(self, **changes)
        _check(updated, "overrides")
        return updated


def builtin_folder():
    """The built-in scenarios: the source tree's ``scenarios/``, or its copy in an installed wheel."""
    source_tree = Path(__file__).resolve().parent.parent / "scenarios"
    if (source_tree / "paper-two-lane.toml").is_file():
        return source_tree
    return resources.files("mixed_traffic._scenarios")


def builtin_names() -> list[str]:
    """Names of the scenarios that ship with the package."""
    return sorted(p.name[: -len(".toml")] for p in builtin_folder().iterdir() if p.name.endswith(".toml"))


def load_scenario(scenario: str | Path | Scenario) -> Scenario:
    """A built-in scenario by name, or a scenario file by path."""
    if isinstance(scenario, Scenario):
        return scenario
    text = str(scenario)
    if text.endswith(".toml") or Path(text).is_file():
        path = Path(text)
        if not path.is_file():
            raise ScenarioError(f"scenario file {text!r} does not exist")
        return _parse(path.read_text(encoding="utf-8"), str(path))
    names = builtin_names()
    if text not in names:
        raise ScenarioError(
            f"unknown scenario {text!r}{_did_you_mean(text, names)}; "
            f"built-in scenarios: {', '.join(names)}; or give a path to a .toml file"
        )
    resource = builtin_folder() / f"{text}.toml"
    return _parse(resource.read_text(encoding="utf-8"), f"{text}.toml")


_TABLES = {  # TOML table -> (dataclass, {toml key: field name})
    "road": (Road, {"length": "length", "lanes": "n_lanes", "lane_width": "lane_width", "shoulder": "shoulder"}),
    "ego": (EgoSpec, None),
    "reward": (RewardConfig, None),
    "safety": (SafetyConfig, None),
    "driver": (RegretParams, None),
    "vehicle": (VehicleSpec, None),
}
_SCALARS = {  # TOML table -> {key: Scenario field}
    "episode": {"dt": "dt", "decision_steps": "decision_steps", "time_limit": "time_limit"},
    "actions": {"lateral_speed": "lateral_speed", "acceleration": "acceleration"},
    "sensing": {"ego_range": "ego_sensing_range", "mv_range": "mv_sensing_range"},
}
_TOP = {"schema", "name", "description", "mvs", *_TABLES, *_SCALARS}


def _parse(text: str, source: str) -> Scenario:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(f"{source}: not valid TOML: {error}") from None
    _reject_unknown(data, _TOP, source)
    if data.get("schema") != SCHEMA_VERSION:
        raise ScenarioError(f"{source}: schema must be {SCHEMA_VERSION}, got {data.get('schema')!r}")
    for key in ("name", "road", "ego"):
        if key not in data:
            raise ScenarioError(f"{source}: missing required key {key!r}")
    built = {}
    for table, (cls, renames) in _TABLES.items():
        if table in data:
            values = data[table]
            if not isinstance(values, dict):
                raise ScenarioError(f"{source}: {table} must be a table, got {values!r}")
            if renames:
                _reject_unknown(values, set(renames), f"{source}: {table}")
                values = {renames[k]: v for k, v in values.items()}
            built[table] = _build(cls, values, f"{source}: {table}")
    driver = built.pop("driver", RegretParams())
    mvs = []
    for i, mv in enumerate(data.get("mvs", [])):
        where = f"{source}: mvs[{i}]"
        if not isinstance(mv, dict):
            raise ScenarioError(f"{where} must be a table, got {mv!r}")
        mv = dict(mv)
        mv.setdefault("name", f"mv_{i}")
        own_driver = mv.pop("driver", None)
        if own_driver is not None:
            driver_of_mv = _build(RegretParams, own_driver, f"{where}.driver", base=driver)
        mv["driver"] = driver if own_driver is None else driver_of_mv
        mvs.append(_build(MVSpec, mv, where))
    scalars = {}
    for table, keys in _SCALARS.items():
        values = data.get(table, {})
        _reject_unknown(values, set(keys), f"{source}: {table}")
        scalars.update({keys[k]: v for k, v in values.items()})
    scenario = _build(
        Scenario,
        {"name": data["name"], "description": data.get("description", ""), "mvs": tuple(mvs), **built, **scalars},
        source,
    )
    scenario = dataclasses.replace(scenario, source=source)
    _check(scenario, source)
    return scenario


def _build(cls, values: dict, where: str, base=None):
    """cls(**values) with type checks and error messages that name the key."""
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
    _reject_unknown(values, set(fields), where)
    kwargs = {}
    for key, value in values.items():
        expected = fields[key].type
        kind = expected if isinstance(expected, type) else str(expected)
        if kind in (float, "float") and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = float(value)
        elif kind in (int, "int") and not (isinstance(value, int) and not isinstance(value, bool)):
            raise ScenarioError(f"{where}.{key} must be an integer, got {value!r}")
        elif kind in (float, "float"):
            raise ScenarioError(f"{where}.{key} must be a number, got {value!r}")
        elif kind in (str, "str") and not isinstance(value, str):
            raise ScenarioError(f"{where}.{key} must be a string, got {value!r}")
        kwargs[key] = value
    try:
        return dataclasses.replace(base, **kwargs) if base is not None else cls(**kwargs)
    except TypeError:
        missing = sorted(
            k
            for k, f in fields.items()
            if k not in values and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        )
        if missing:
            raise ScenarioError(f"{where}: missing required keys {missing}") from None
        raise
    except ValueError as error:
        raise ScenarioError(f"{where}: {error}") from None


def _check(s: Scenario, source: str) -> None:
    """Physical sense: lanes exist, vehicles are on the road and do not overlap."""
    problems = []
    for name, value in (
        ("dt", s.dt),
        ("time_limit", s.time_limit),
        ("lateral_speed", s.lateral_speed),
        ("acceleration", s.acceleration),
        ("ego_sensing_range", s.ego_sensing_range),
        ("mv_sensing_range", s.mv_sensing_range),
    ):
        if not value > 0:
            problems.append(f"{name} must be > 0, got {value}")
    if s.decision_steps < 1:
        problems.append(f"decision_steps must be >= 1, got {s.decision_steps}")
    r = s.reward
    if not r.v_min < r.v_target < r.v_max:
        problems.append(f"reward needs v_min < v_target < v_max, got {r.v_min}, {r.v_target}, {r.v_max}")
    starts = [("ego", s.ego.lane, s.ego.x, s.ego.speed)] + [(m.name, m.lane, m.x, m.speed) for m in s.mvs]
    for name, lane, x, speed in starts:
        if not 0 <= lane < s.road.n_lanes:
            problems.append(f"{name}: lane {lane} does not exist (lanes 0..{s.road.n_lanes - 1})")
        if not 0 <= x <= s.road.length:
            problems.append(f"{name}: x = {x} is off the road (0..{s.road.length} m)")
        if speed < 0:
            problems.append(f"{name}: speed must be >= 0, got {speed}")
    for m in s.mvs:
        if m.best_speed < 0:
            problems.append(f"{m.name}: best_speed must be >= 0, got {m.best_speed}")
    names = [m.name for m in s.mvs]
    if len(set(names)) != len(names) or "ego" in names:
        problems.append(f"MV names must be unique and not 'ego', got {names}")
    for i, (a, lane_a, x_a, _) in enumerate(starts):
        for b, lane_b, x_b, _ in starts[i + 1 :]:
            if lane_a == lane_b and abs(x_a - x_b) < s.vehicle.length:
                problems.append(f"{a} and {b} overlap at the start (lane {lane_a}, x = {x_a} and {x_b})")
    if problems:
        raise ScenarioError(f"{source}: " + "; ".join(problems))


def _reject_unknown(values: dict, allowed: set[str], where: str) -> None:
    for key in values:
        if key not in allowed:
            raise ScenarioError(
                f"{where}: unknown key {key!r}{_did_you_mean(key, allowed)}; allowed: {', '.join(sorted(allowed))}"
            )


def _did_you_mean(word: str, options) -> str:
    close = difflib.get_close_matches(word, list(options), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""
