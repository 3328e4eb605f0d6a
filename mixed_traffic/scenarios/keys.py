"""The scenario format, defined once: every key, its type, default, unit and meaning.

The loader validates files against :data:`FORMAT`, the JSON Schema for editors is
generated from it (:func:`mixed_traffic.scenarios.reference.json_schema`), and so is the
key reference of ``docs/scenarios.md``. Defaults are read from the dataclasses they
fill, so they are never written twice.

Schema versions: ``schema = 1`` files (the first format) are still read; keys marked
``since=2`` and distributions need ``schema = 2``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from mixed_traffic.drivers.regret import RegretParams
from mixed_traffic.scenarios.model import TERMINATIONS, InflowSpec, RewardConfig, SafetyConfig, Scenario
from mixed_traffic.world.road import Road
from mixed_traffic.world.vehicle import VehicleSpec

SCHEMA_VERSION = 2  # the current version; files may also say 1
SCHEMA_VERSIONS = (1, 2)
REQUIRED = object()  # the default of a key that must be given
MAX_LANES = 16
MAX_SLOTS = 1000  # inflow vehicles a stream may send


@dataclass(frozen=True)
class Key:
    """One key of the format.

    ``kind``: ``number``, ``integer``, ``string``, ``boolean``, ``terminations`` (a list of
    strings), ``table``, ``tables`` (an array of tables), ``driver`` (a profile name or
    a table of regret parameters) or ``profiles`` (a table of named driver tables).
    """

    name: str
    kind: str
    doc: str
    default: Any = REQUIRED
    unit: str = ""
    minimum: float | None = None
    exclusive: bool = False  # the minimum itself is not allowed
    maximum: float | None = None
    random: bool = False  # may be a distribution (schema 2)
    since: int = 1
    keys: tuple[Key, ...] = ()

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def child(self, name: str) -> Key:
        return next(k for k in self.keys if k.name == name)


def default(cls, name: str):
    """The default of dataclass ``cls``'s field ``name``."""
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    return f.default


def positive(name, doc, cls, field=None, unit="", **kw) -> Key:
    return Key(name, "number", doc, default(cls, field or name), unit, minimum=0.0, exclusive=True, **kw)


def non_negative(name, doc, cls, field=None, unit="", **kw) -> Key:
    return Key(name, "number", doc, default(cls, field or name), unit, minimum=0.0, **kw)


REGRET_DOCS = {
    "sigma1": ("", "scale of the sinh part of the regret effect q"),
    "sigma2": ("", "curvature of the regret effect"),
    "sigma3": ("", "linear part of the regret effect"),
    "eta1": ("m^2/s^2", "weight of the speed gain in the utility gap du_nc"),
    "beta1": ("", "probability weighting w(p): scale (larger: more pessimistic)"),
    "beta2": ("", "probability weighting w(p): curvature"),
    "tau_s": ("s", "time to collision above which a lane change is judged safe"),
}
REGRET_KEYS = tuple(
    Key(f.name, "number", REGRET_DOCS[f.name][1], f.default, REGRET_DOCS[f.name][0], minimum=0.0, random=True)
    for f in dataclasses.fields(RegretParams)
)
PROFILE_KEY = Key(
    "profile",
    "string",
    "start from this driver profile (a name from [profiles], a built-in profile, or a path); "
    "the regret keys beside it override its values",
    None,
    since=2,
)
DRIVER_TABLE = (PROFILE_KEY, *REGRET_KEYS)

ROAD = Key(
    "road",
    "table",
    "the road: straight, along +x, lanes numbered from the right (lane 0)",
    keys=(
        Key("length", "number", "length; the ego's episode ends here", REQUIRED, "m", 0.0, True, random=True),
        Key("lanes", "integer", "number of lanes", REQUIRED, minimum=1, maximum=MAX_LANES),
        positive("lane_width", "width of a lane", Road, unit="m"),
        non_negative("shoulder", "paved margin between the outer lanes and the edge walls", Road, unit="m"),
        positive(
            "speed_limit",
            "the road's speed limit: the reward's v_max unless [reward] sets it",
            Scenario,
            unit="m/s",
            since=2,
            random=True,
        ),
        Key(
            "lane_ends",
            "tables",
            "outer lanes that end (a lane drop): a wall across the lane at x, traffic must merge",
            (),
            since=2,
            keys=(
                Key("lane", "integer", "the lane that ends: 0 (rightmost) or the leftmost", REQUIRED, minimum=0),
                Key("x", "number", "where the wall across the lane stands", REQUIRED, "m", 0.0, True, random=True),
            ),
        ),
    ),
)
EPISODE = Key(
    "episode",
    "table",
    "episode settings",
    {},
    keys=(
        positive("dt", "physics step", Scenario, unit="s"),
        Key("decision_steps", "integer", "physics steps an action is held (decision period = dt x this)", 2, minimum=1),
        positive("time_limit", "the episode is truncated after this", Scenario, unit="s", random=True),
        Key(
            "terminate_on",
            "terminations",
            f"what ends the ego's episode early, any of {', '.join(TERMINATIONS)}",
            list(TERMINATIONS),
            since=2,
        ),
    ),
)
EGO = Key(
    "ego",
    "table",
    "the learner's vehicle",
    keys=(
        Key("lane", "integer", "starting lane", REQUIRED, minimum=0, random=True),
        Key("x", "number", "starting position of the vehicle's centre", REQUIRED, "m", 0.0, random=True),
        Key("speed", "number", "starting speed", REQUIRED, "m/s", 0.0, random=True),
        Key(
            "target_speed",
            "number",
            "the speed the reward aims at (the reward's v_target); default 12.5",
            None,
            "m/s",
            0.0,
            True,
            random=True,
            since=2,
        ),
    ),
)
MVS = Key(
    "mvs",
    "tables",
    "the human-driven vehicles at the start, each a RegretDriver agent",
    (),
    keys=(
        Key("name", "string", "agent name; default mv_0, mv_1, ... by position in the file", None),
        Key("lane", "integer", "starting lane", REQUIRED, minimum=0, random=True),
        Key("x", "number", "starting position of the vehicle's centre", REQUIRED, "m", 0.0, random=True),
        Key("speed", "number", "starting speed", REQUIRED, "m/s", 0.0, random=True),
        Key("best_speed", "number", "v_b, the driver's best (desired) speed", REQUIRED, "m/s", 0.0, random=True),
        Key("driver", "driver", "this MV's driver; default: the scenario's [driver]", None),
    ),
)
DRIVER = Key(
    "driver",
    "driver",
    "the default driver of every MV: a profile name, or a table (profile + regret parameters); "
    "default: pilot-subject, the paper's Table I",
    None,
)
PROFILES = Key(
    "profiles",
    "profiles",
    "named drivers of this file, [profiles.NAME] tables like [driver]; MVs use them by name",
    {},
    since=2,
)
INFLOW = Key(
    "inflow",
    "tables",
    "traffic that enters during the episode: a Poisson stream per table",
    (),
    since=2,
    keys=(
        Key("name", "string", "agents of the stream are NAME_0, NAME_1, ...; default in0, in1, ...", None),
        Key("lane", "integer", "the lane vehicles enter", REQUIRED, minimum=0),
        Key("rate", "number", "mean arrival rate", REQUIRED, "vehicles/hour", 0.0, True, random=True),
        Key("speed", "number", "entry speed, drawn per vehicle", REQUIRED, "m/s", 0.0, random=True),
        Key("best_speed", "number", "v_b, drawn per vehicle", REQUIRED, "m/s", 0.0, random=True),
        Key("driver", "driver", "drivers of the stream; default: the scenario's [driver]", None),
        non_negative("x", "where a vehicle's centre enters", InflowSpec, unit="m"),
        non_negative("min_gap", "free road needed ahead of and behind the entry", InflowSpec, unit="m", random=True),
        Key("slots", "integer", "at most this many vehicles enter (agents)", 10, minimum=1, maximum=MAX_SLOTS),
    ),
)
ACTIONS = Key(
    "actions",
    "table",
    "the size of the Discrete(9) actions",
    {},
    keys=(
        positive("lateral_speed", "v_y of a lane-change action", Scenario, unit="m/s", random=True),
        positive("acceleration", "a_x of an accelerate or brake action", Scenario, unit="m/s^2", random=True),
    ),
)
SENSING = Key(
    "sensing",
    "table",
    "how far drivers see",
    {},
    keys=(
        positive("ego_range", "beyond this the ego sees nobody", Scenario, "ego_sensing_range", "m"),
        positive("mv_range", "beyond this an MV's driver sees nobody", Scenario, "mv_sensing_range", "m"),
    ),
)
REWARD_DOCS = {
    "w_s": ("", "weight of r_s (-1 on a collision)"),
    "w_v": ("", "weight of r_v (speed near v_target)"),
    "w_c": ("", "weight of r_c (-1 when off the lane centre by d_c or more)"),
    "w_h": ("", "weight of r_h (-1 when the headway is short)"),
    "d_c": ("m", "lane-centring threshold"),
    "d_s": ("m", "headway distance below which r_h = -1"),
    "t_min": ("s", "time headway below which r_h = -1"),
    "v_target": ("m/s", "speed of the largest r_v (or set [ego] target_speed)"),
    "v_min": ("m/s", "r_v is 0 at and below this"),
    "v_max": ("m/s", "r_v is 0 above this; default: [road] speed_limit"),
}
REWARD = Key(
    "reward",
    "table",
    "the ego's reward weights and thresholds (the paper's Table as defaults)",
    {},
    keys=tuple(
        dataclasses.replace(
            non_negative(f.name, REWARD_DOCS[f.name][1], RewardConfig, unit=REWARD_DOCS[f.name][0], random=True),
            default=None if f.name in ("v_target", "v_max") else f.default,
        )
        for f in dataclasses.fields(RewardConfig)
    ),
)
SAFETY = Key(
    "safety",
    "table",
    "the safety supervisor's prediction",
    {},
    keys=(
        positive("t_pred", "prediction horizon", SafetyConfig, unit="s", random=True),
        non_negative("d_s", "same-lane gap below which a projection is unsafe", SafetyConfig, unit="m", random=True),
    ),
)
VEHICLE_DOCS = {
    "length": ("m", "length of every vehicle"),
    "width": ("m", "width"),
    "mass": ("kg", "mass"),
    "wheelbase": ("m", "wheelbase of the steering bicycle"),
    "max_steer": ("rad", "largest front-wheel angle"),
    "accel_max": ("m/s^2", "acceleration at full throttle"),
    "brake_max": ("m/s^2", "deceleration at full brake"),
    "tyre_friction": ("", "lateral friction coefficient of the tyres"),
    "max_speed": ("m/s", "top speed"),
}
VEHICLE = Key(
    "vehicle",
    "table",
    "the body of every vehicle",
    {},
    keys=tuple(
        positive(f.name, VEHICLE_DOCS[f.name][1], VehicleSpec, unit=VEHICLE_DOCS[f.name][0])
        for f in dataclasses.fields(VehicleSpec)
    ),
)
FORMAT = Key(
    "",
    "table",
    "a scenario file",
    keys=(
        Key("schema", "integer", f"version of the format: {SCHEMA_VERSION} (1 is still read)", REQUIRED, minimum=1),
        Key("name", "string", "the scenario's name", REQUIRED),
        Key("description", "string", "one line that `mixed-traffic scenarios list` shows", ""),
        ROAD,
        EPISODE,
        EGO,
        MVS,
        DRIVER,
        PROFILES,
        INFLOW,
        ACTIONS,
        SENSING,
        REWARD,
        SAFETY,
        VEHICLE,
    ),
)
