"""A :class:`~.parse.Template` and a random generator -> one episode's :class:`~.model.Scenario`.

Values are drawn in the file's order (ego, then each MV, then the rest), so a seed
gives the same episode for as long as the file is unchanged.
"""

from __future__ import annotations

import numpy as np

from mixed_traffic.scenarios.distributions import draw
from mixed_traffic.scenarios.model import EgoSpec, InflowSpec, MVSpec, RewardConfig, SafetyConfig, Scenario
from mixed_traffic.scenarios.parse import Template
from mixed_traffic.world.road import LaneEnd, Road
from mixed_traffic.world.vehicle import VehicleSpec

NOMINAL_SEED = 0  # load_scenario's own draw of a randomised file


def build(template: Template, rng: np.random.Generator | None = None) -> Scenario:
    d = template.data
    rng = rng if rng is not None else np.random.default_rng(NOMINAL_SEED)
    r, road, episode, ego = d["reward"], d["road"], d["episode"], d["ego"]
    ego_spec = EgoSpec(draw(ego["lane"], rng), draw(ego["x"], rng), draw(ego["speed"], rng))
    target = draw(ego["target_speed"], rng)
    mvs = tuple(
        MVSpec(
            mv["name"] or f"mv_{i}",
            draw(mv["lane"], rng),
            draw(mv["x"], rng),
            draw(mv["speed"], rng),
            draw(mv["best_speed"], rng),
            draw(mv["driver"], rng),
        )
        for i, mv in enumerate(d["mvs"])
    )
    speed_limit = draw(road["speed_limit"], rng)
    reward = {k: draw(v, rng) for k, v in r.items() if v is not None}
    reward.setdefault("v_target", 12.5 if target is None else target)
    reward.setdefault("v_max", speed_limit)
    inflow = tuple(
        InflowSpec(
            lane=f["lane"],
            rate=draw(f["rate"], rng),
            speed=f["speed"],
            best_speed=f["best_speed"],
            driver=f["driver"],
            x=f["x"],
            min_gap=draw(f["min_gap"], rng),
            slots=f["slots"],
            name=f["name"] or f"in{i}",
        )
        for i, f in enumerate(d["inflow"])
    )
    return Scenario(
        name=d["name"],
        description=d["description"],
        road=Road(
            draw(road["length"], rng),
            road["lanes"],
            road["lane_width"],
            road["shoulder"],
            tuple(LaneEnd(e["lane"], draw(e["x"], rng)) for e in road["lane_ends"]),
        ),
        ego=ego_spec,
        mvs=mvs,
        dt=episode["dt"],
        decision_steps=episode["decision_steps"],
        time_limit=draw(episode["time_limit"], rng),
        terminate_on=tuple(episode["terminate_on"]),
        speed_limit=speed_limit,
        lateral_speed=draw(d["actions"]["lateral_speed"], rng),
        acceleration=draw(d["actions"]["acceleration"], rng),
        ego_sensing_range=d["sensing"]["ego_range"],
        mv_sensing_range=d["sensing"]["mv_range"],
        reward=RewardConfig(**reward),
        safety=SafetyConfig(**{k: draw(v, rng) for k, v in d["safety"].items()}),
        vehicle=VehicleSpec(**d["vehicle"]),
        inflow=inflow,
        source=template.source,
        template=template,
    )
