"""A :class:`~.model.Scenario` back to the file's layout: what ``scenarios show`` prints.

The result, written as TOML, is itself a valid scenario file (``schema = 2``) that loads
to the same scenario: every default spelled out, every distribution drawn (except the
per-vehicle ones of inflow streams).
"""

from __future__ import annotations

import dataclasses
import json

from mixed_traffic.drivers.guard import GuardParams
from mixed_traffic.scenarios.distributions import describe
from mixed_traffic.scenarios.keys import SCHEMA_VERSION
from mixed_traffic.scenarios.model import Scenario
from mixed_traffic.scenarios.population import driver_table, named_drivers


def guard_value(guard: GuardParams) -> bool | dict:
    """``[driver] guard`` as a file says it: false (off), true (every part at its default) or the parts that differ."""
    if not guard.enabled:
        return False
    default = GuardParams()
    parts = {f.name: getattr(guard, f.name) for f in dataclasses.fields(guard)}
    return {k: v for k, v in parts.items() if v != getattr(default, k)} or True


def scenario_to_file(s: Scenario) -> dict:
    road = s.road
    profiles = {name: describe(d) for f in s.inflow for name, d in named_drivers(f.driver).items()}
    return ({"profiles": profiles} if profiles else {}) | {
        "schema": SCHEMA_VERSION,
        "name": s.name,
        "description": s.description,
        "road": {
            "length": road.length,
            "lanes": road.n_lanes,
            "lane_width": road.lane_width,
            "shoulder": road.shoulder,
            "speed_limit": s.speed_limit,
            "lane_ends": [{"lane": e.lane, "x": e.x} for e in road.lane_ends],
        },
        "episode": {
            "dt": s.dt,
            "decision_steps": s.decision_steps,
            "time_limit": s.time_limit,
            "terminate_on": list(s.terminate_on),
        },
        "ego": {"lane": s.ego.lane, "x": s.ego.x, "speed": s.ego.speed},
        "driver": {"guard": guard_value(s.guard)},  # the MVs' guard
        "mvs": [
            {
                "name": m.name,
                "lane": m.lane,
                "x": m.x,
                "speed": m.speed,
                "best_speed": m.best_speed,
                "driver": driver_table(m.driver, m.decision),
            }
            for m in s.mvs
        ],
        "inflow": [
            {
                "name": f.name,
                "lane": f.lane,
                "rate": f.rate,
                "speed": describe(f.speed),
                "best_speed": describe(f.best_speed),
                "driver": describe(f.driver),
                "x": f.x,
                "min_gap": f.min_gap,
                "slots": f.slots,
            }
            for f in s.inflow
        ],
        "actions": {"lateral_speed": s.lateral_speed, "acceleration": s.acceleration},
        "sensing": {"ego_range": s.ego_sensing_range, "mv_range": s.mv_sensing_range},
        "reward": dataclasses.asdict(s.reward),
        "safety": dataclasses.asdict(s.safety),
        "vehicle": dataclasses.asdict(s.vehicle),
    }


def to_toml(data: dict) -> str:
    """Plain values as TOML: scalars first, then tables, then arrays of tables."""
    return _toml_table(data, "")


def _toml_table(data: dict, path: str) -> str:
    scalars = {k: v for k, v in data.items() if not _is_table(v) and not _is_tables(v)}
    lines = [f"{k} = {_toml_value(v)}" for k, v in scalars.items() if v is not None]
    text = "\n".join(lines) + ("\n" if lines else "")
    for key, value in data.items():
        name = f"{path}.{key}" if path else key
        if _is_table(value):
            text += f"\n[{name}]\n" + _toml_table(value, name)
        elif _is_tables(value):
            for item in value:
                text += f"\n[[{name}]]\n" + _toml_table(item, name)
    return text


def _is_table(value) -> bool:
    return isinstance(value, dict) and not ({"uniform", "choice"} & set(value))


def _is_tables(value) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(value)
