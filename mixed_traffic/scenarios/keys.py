"""The scenario format, defined once: every key, its type, default, range, unit and meaning.

Every number has a range: a file within them never crashes, hangs or gives a non-finite
observation (ranges between keys, such as speeds within the vehicles' ``max_speed``, are
checked in :mod:`~.check`).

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

from mixed_traffic.drivers.decision import MAX_K, RULES
from mixed_traffic.drivers.regret import RegretParams
from mixed_traffic.scenarios.model import TERMINATIONS, InflowSpec, RewardConfig, SafetyConfig, Scenario
from mixed_traffic.scenarios.population import MAX_SPREAD
from mixed_traffic.scenarios.profile import REGRET_LIMITS
from mixed_traffic.world.road import Road
from mixed_traffic.world.vehicle import VehicleSpec

SCHEMA_VERSION = 2  # the current version; files may also say 1
SCHEMA_VERSIONS = (1, 2)
REQUIRED = object()  # the default of a key that must be given
MAX_LANES = 16
MAX_SLOTS = 1000  # inflow vehicles a stream may send
MAX_COUNT = 1000  # MVs one [[mvs]] table may stand for
MAX_VEHICLES = 20_000  # MVs and inflow slots of a file, all tables together (a step then takes ~1.5 s)
MAX_LENGTH = 100_000.0  # [m] of road
MAX_SPEED = 100.0  # [m/s] any speed in the file; vehicle speeds are also held to [vehicle] max_speed
MAX_TIME = 3600.0  # [s] of an episode
MAX_DISTANCE = 1000.0  # [m] gaps, sensing ranges


@dataclass(frozen=True)
class Key:
    """One key of the format.

    ``kind``: ``number``, ``integer``, ``string``, ``boolean``, ``terminations`` (a list of
    strings), ``table``, ``tables`` (an array of tables), ``driver`` (a profile name or
    a table of regret parameters), ``profiles`` (a table of named driver tables),
    ``spread`` (a number or a table of numbers by regret parameter) or ``population``
    (a table of weights by profile name).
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
    choices: tuple[str, ...] = ()  # a string key's allowed values (none: any string)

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


def speed(name, doc, default=REQUIRED, **kw) -> Key:
    """A speed [m/s] in 0..MAX_SPEED (a vehicle's is also held to [vehicle] max_speed)."""
    return Key(name, "number", doc, default, "m/s", 0.0, maximum=MAX_SPEED, random=True, **kw)


REGRET_KEYS = tuple(
    Key(
        f.name,
        "number",
        REGRET_LIMITS[f.name][2],
        f.default,
        REGRET_LIMITS[f.name][0],
        minimum=0.0,
        maximum=REGRET_LIMITS[f.name][1],
        random=True,
    )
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
DECISIONS_KEY = Key(
    "decisions",
    "string",
    "how the drivers decide at a decision situation: logit (change with probability sigmoid(k e_ck), "
    "drawn once per blocked spell) or deterministic (when e_ck > 0); default: the profile's [decision]; "
    "in [driver]: for every vehicle of the file",
    None,
    choices=RULES,
)
K_KEY = Key(
    "k",
    "number",
    "decisiveness of the logit rule, P(C) = sigmoid(k e_ck); default: the profile's (the pilot subject's 1.0); "
    "in [driver]: for every vehicle of the file",
    None,
    minimum=0.0,
    exclusive=True,
    maximum=MAX_K,
)
SPREAD_KEY = Key(
    "spread",
    "spread",
    "each vehicle draws its regret parameters around the profile's: value x exp(N(0, spread)), a lognormal "
    "with the profile's value as its median; a number (every parameter) or a table by parameter "
    "({tau_s = 0.3, beta1 = 0.2})",
    None,
    minimum=0.0,
    maximum=MAX_SPREAD,
    since=2,
)
POPULATION_KEY = Key(
    "population",
    "population",
    "each vehicle draws its driver from these profiles with these weights (summing to 1): "
    "{cautious = 0.3, average = 0.5, aggressive = 0.2}; instead of profile and the regret keys",
    None,
    since=2,
)
DRIVER_TABLE = (PROFILE_KEY, *REGRET_KEYS, SPREAD_KEY, POPULATION_KEY, DECISIONS_KEY, K_KEY)

ROAD = Key(
    "road",
    "table",
    "the road: straight, along +x, lanes numbered from the right (lane 0)",
    keys=(
        Key(
            "length",
            "number",
            "length; the ego's episode ends here",
            REQUIRED,
            "m",
            0.0,
            True,
            maximum=MAX_LENGTH,
            random=True,
        ),
        Key("lanes", "integer", "number of lanes", REQUIRED, minimum=1, maximum=MAX_LANES),
        positive("lane_width", "width of a lane; must be above [vehicle] width", Road, unit="m", maximum=10.0),
        non_negative(
            "shoulder", "paved margin between the outer lanes and the edge walls", Road, unit="m", maximum=10.0
        ),
        positive(
            "speed_limit",
            "the road's speed limit: the reward's v_max unless [reward] sets it",
            Scenario,
            unit="m/s",
            maximum=MAX_SPEED,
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
                Key(
                    "x",
                    "number",
                    "where the wall across the lane stands",
                    REQUIRED,
                    "m",
                    0.0,
                    True,
                    maximum=MAX_LENGTH,
                    random=True,
                ),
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
        Key("dt", "number", "physics step", default(Scenario, "dt"), "s", minimum=0.001, maximum=0.2),
        Key(
            "decision_steps",
            "integer",
            "physics steps an action is held (decision period = dt x this)",
            2,
            minimum=1,
            maximum=100,
        ),
        positive(
            "time_limit",
            "the episode is truncated after this; at least one decision period",
            Scenario,
            unit="s",
            maximum=MAX_TIME,
            random=True,
        ),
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
        Key("lane", "integer", "starting lane", REQUIRED, minimum=0, maximum=MAX_LANES - 1, random=True),
        Key(
            "x",
            "number",
            "starting position of the vehicle's centre",
            REQUIRED,
            "m",
            0.0,
            maximum=MAX_LENGTH,
            random=True,
        ),
        speed("speed", "starting speed; at most [vehicle] max_speed"),
        Key(
            "target_speed",
            "number",
            "the speed the reward aims at (the reward's v_target); default 12.5, "
            "or [reward] v_target_of_limit times the speed limit",
            None,
            "m/s",
            0.0,
            True,
            maximum=MAX_SPEED,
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
        Key(
            "name",
            "string",
            "agent name; default mv_0, mv_1, ... by position in the file (with count: NAME_0, NAME_1, ...)",
            None,
        ),
        Key("lane", "integer", "starting lane", REQUIRED, minimum=0, maximum=MAX_LANES - 1, random=True),
        Key(
            "x",
            "number",
            "starting position of the vehicle's centre (with count: the first one's)",
            REQUIRED,
            "m",
            0.0,
            maximum=MAX_LENGTH,
            random=True,
        ),
        speed("speed", "starting speed; at most [vehicle] max_speed"),
        speed("best_speed", "v_b, the driver's best (desired) speed; at most [vehicle] max_speed"),
        Key("driver", "driver", "this MV's driver; default: the scenario's [driver]", None),
        Key(
            "count",
            "integer",
            "this table stands for this many MVs in its lane, spacing apart ahead of x, each drawing its own "
            "speed, best_speed and driver; a distribution draws the number per episode",
            None,
            minimum=0,
            maximum=MAX_COUNT,
            random=True,
            since=2,
        ),
        Key(
            "spacing",
            "number",
            "with count: centre-to-centre distance between consecutive MVs of the table "
            "(at least [vehicle] length); required when count can exceed 1",
            None,
            "m",
            0.0,
            True,
            maximum=MAX_DISTANCE,
            since=2,
        ),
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
        Key("lane", "integer", "the lane vehicles enter", REQUIRED, minimum=0, maximum=MAX_LANES - 1),
        Key("rate", "number", "mean arrival rate", REQUIRED, "vehicles/hour", 0.0, True, maximum=10000.0, random=True),
        speed("speed", "entry speed, drawn per vehicle; at most [vehicle] max_speed"),
        speed("best_speed", "v_b, drawn per vehicle; at most [vehicle] max_speed"),
        Key("driver", "driver", "drivers of the stream; default: the scenario's [driver]", None),
        non_negative("x", "where a vehicle's centre enters", InflowSpec, unit="m", maximum=MAX_LENGTH),
        non_negative(
            "min_gap",
            "free road needed ahead of and behind the entry",
            InflowSpec,
            unit="m",
            maximum=MAX_DISTANCE,
            random=True,
        ),
        Key("slots", "integer", "at most this many vehicles enter (agents)", 10, minimum=1, maximum=MAX_SLOTS),
    ),
)
ACTIONS = Key(
    "actions",
    "table",
    "the size of the Discrete(9) actions",
    {},
    keys=(
        positive("lateral_speed", "v_y of a lane-change action", Scenario, unit="m/s", maximum=10.0, random=True),
        positive(
            "acceleration", "a_x of an accelerate or brake action", Scenario, unit="m/s^2", maximum=20.0, random=True
        ),
    ),
)
SENSING = Key(
    "sensing",
    "table",
    "how far drivers see",
    {},
    keys=(
        positive(
            "ego_range", "beyond this the ego sees nobody", Scenario, "ego_sensing_range", "m", maximum=MAX_DISTANCE
        ),
        positive(
            "mv_range",
            "beyond this an MV's driver sees nobody",
            Scenario,
            "mv_sensing_range",
            "m",
            maximum=MAX_DISTANCE,
        ),
    ),
)
REWARD_DOCS = {  # key: (unit, largest allowed value, meaning)
    "w_s": ("", 1e6, "weight of r_s (-1 on a collision)"),
    "w_v": ("", 1e6, "weight of r_v (speed near v_target)"),
    "w_c": ("", 1e6, "weight of r_c (-1 when off the lane centre by d_c or more)"),
    "w_h": ("", 1e6, "weight of r_h (-1 when the headway is short)"),
    "d_c": ("m", 10.0, "lane-centring threshold"),
    "d_s": ("m", MAX_DISTANCE, "headway distance below which r_h = -1"),
    "t_min": ("s", 100.0, "time headway below which r_h = -1"),
    "v_target": ("m/s", MAX_SPEED, "speed of the largest r_v (or set [ego] target_speed, or v_target_of_limit)"),
    "v_min": ("m/s", MAX_SPEED, "r_v is 0 at and below this"),
    "v_max": ("m/s", MAX_SPEED, "r_v is 0 above this; default: [road] speed_limit"),
}
REWARD = Key(
    "reward",
    "table",
    "the ego's reward weights and thresholds (the paper's Table as defaults)",
    {},
    keys=(
        *(
            dataclasses.replace(
                non_negative(
                    f.name,
                    REWARD_DOCS[f.name][2],
                    RewardConfig,
                    unit=REWARD_DOCS[f.name][0],
                    maximum=REWARD_DOCS[f.name][1],
                    random=True,
                ),
                default=None if f.name in ("v_target", "v_max") else f.default,
            )
            for f in dataclasses.fields(RewardConfig)
        ),
        Key(
            "v_target_of_limit",
            "number",
            "v_target as a fraction of [road] speed_limit (of each episode's, if it is drawn); "
            "instead of v_target or [ego] target_speed",
            None,
            minimum=0.0,
            exclusive=True,
            maximum=1.0,
            since=2,
        ),
    ),
)
SAFETY = Key(
    "safety",
    "table",
    "the safety supervisor's prediction",
    {},
    keys=(
        positive("t_pred", "prediction horizon", SafetyConfig, unit="s", maximum=10.0, random=True),
        non_negative(
            "d_s",
            "same-lane gap below which a projection is unsafe",
            SafetyConfig,
            unit="m",
            maximum=MAX_DISTANCE,
            random=True,
        ),
        Key(
            "prediction",
            "string",
            "how the MVs' lane changes are predicted: regret (the paper's), none (only changes under way), "
            "constant (every MV keeps its lateral speed), oracle (each MV's own next action), "
            "worst-case (every MV may be in any lane it can reach within the horizon)",
            default(SafetyConfig, "prediction"),
            choices=("regret", "none", "constant", "oracle", "worst-case"),
            since=2,
        ),
        Key(
            "driver_model",
            "driver_model",
            "the regret parameters the supervisor assumes for every MV: table-i (the paper's Table I driver), "
            "scenario (the parameters the scenario's MVs share: an oracle of parameters), or the path of a "
            "driver profile file (one drivers fit wrote), relative to the scenario file",
            default(SafetyConfig, "driver_model"),
            since=2,
        ),
    ),
)
VEHICLE_DOCS = {  # key: (unit, smallest, largest allowed value, meaning)
    "length": ("m", 1.0, 20.0, "length of every vehicle"),
    "width": ("m", 0.5, 5.0, "width; must be below [road] lane_width"),
    "mass": ("kg", 100.0, 100000.0, "mass"),
    "wheelbase": ("m", 0.5, 20.0, "wheelbase of the steering bicycle; at most the length"),
    "max_steer": ("rad", 0.05, 1.2, "largest front-wheel angle"),
    "accel_max": ("m/s^2", 0.1, 20.0, "acceleration at full throttle"),
    "brake_max": ("m/s^2", 0.1, 20.0, "deceleration at full brake"),
    "tyre_friction": ("", 0.1, 2.0, "lateral friction coefficient of the tyres"),
    "max_speed": ("m/s", 1.0, MAX_SPEED, "top speed; every vehicle speed of the file must be at most this"),
}
VEHICLE = Key(
    "vehicle",
    "table",
    "the body of every vehicle",
    {},
    keys=tuple(
        Key(
            f.name,
            "number",
            VEHICLE_DOCS[f.name][3],
            f.default,
            VEHICLE_DOCS[f.name][0],
            minimum=VEHICLE_DOCS[f.name][1],
            maximum=VEHICLE_DOCS[f.name][2],
        )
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
