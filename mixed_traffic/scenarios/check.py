"""Physical sense, checked before the env starts: lanes exist, vehicles are on the road and apart.

A randomised file is checked for every draw at once: a position drawn from
``{uniform = [30, 40]}`` must be on the road and clear of its neighbours anywhere in
[30, 40], so every episode of the family is a valid one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mixed_traffic.scenarios.distributions import Uniform, options, span
from mixed_traffic.scenarios.model import TERMINATIONS, Problem, Scenario
from mixed_traffic.scenarios.parse import INVALID


@dataclass(frozen=True)
class Start:
    label: str  # "the ego", "mv 'green'"
    path: str  # "ego", "mvs[0]"
    lane: Any  # an int, a Uniform or a Choice
    x: Any  # [m]


def ok(*values) -> bool:
    """None of ``values`` failed its own check."""
    return all(v is not INVALID for v in values)


def check_template(d: dict) -> list[Problem]:
    """Problems of a template; a key that failed its own check is left out of the checks it is part of."""
    road, ego, vehicle = d["road"], d["ego"], d["vehicle"]
    if not (ok(road, vehicle) and ok(road["lanes"], road["length"], road["lane_ends"], vehicle["length"])):
        return []
    starts, names, inflow = [], [], []
    if ok(ego) and ok(ego["lane"], ego["x"]):
        starts.append(Start("the ego", "ego", ego["lane"], ego["x"]))
    for i, mv in enumerate(d["mvs"] if ok(d["mvs"]) else []):
        name = mv["name"] or f"mv_{i}"
        if ok(name):
            names.append((f"mvs[{i}].name", name))
        if ok(mv["lane"], mv["x"]):
            starts.append(Start(f"mv {name!r}", f"mvs[{i}]", mv["lane"], mv["x"]))
    for i, stream in enumerate(d["inflow"] if ok(d["inflow"]) else []):
        prefix = stream["name"] or f"in{i}"
        if ok(prefix, stream["slots"]):
            names += [(f"inflow[{i}].name", f"{prefix}_{k}") for k in range(stream["slots"])]
        if ok(stream["lane"], stream["x"]):
            inflow.append((f"inflow[{i}]", stream["lane"], stream["x"]))
    lane_ends = [(e["lane"], e["x"]) for e in road["lane_ends"] if ok(e["lane"], e["x"])]
    problems, speeds = [], None
    reward = d["reward"]
    if ok(reward, ego) and ok(*reward.values(), ego["target_speed"], road["speed_limit"]):
        if reward["v_target"] is not None and ego["target_speed"] is not None:
            problems.append(Problem("ego.target_speed", "also given as reward.v_target; give one of the two"))
        v_target = reward["v_target"] if reward["v_target"] is not None else ego["target_speed"]
        v_max = reward["v_max"] if reward["v_max"] is not None else road["speed_limit"]
        speeds = (reward["v_min"], 12.5 if v_target is None else v_target, v_max)
    return problems + check_common(
        road["lanes"], road["length"], lane_ends, vehicle["length"], starts, inflow, names, speeds
    )


def check_scenario(s: Scenario) -> list[Problem]:
    """Problems of a concrete scenario (after overrides)."""
    problems = [
        Problem(name, f"{name} must be > 0, got {value}")
        for name, value in (
            ("dt", s.dt),
            ("time_limit", s.time_limit),
            ("lateral_speed", s.lateral_speed),
            ("acceleration", s.acceleration),
            ("ego_sensing_range", s.ego_sensing_range),
            ("mv_sensing_range", s.mv_sensing_range),
        )
        if not value > 0
    ]
    unknown = [reason for reason in s.terminate_on if reason not in TERMINATIONS]
    if unknown:
        problems.append(Problem("terminate_on", f"got {unknown}, expected any of {', '.join(TERMINATIONS)}"))
    if s.decision_steps < 1:
        problems.append(Problem("decision_steps", f"decision_steps must be >= 1, got {s.decision_steps}"))
    starts = [Start("the ego", "ego", s.ego.lane, s.ego.x)]
    starts += [Start(f"mv {m.name!r}", f"mvs[{i}]", m.lane, m.x) for i, m in enumerate(s.mvs)]
    for i, m in enumerate(s.mvs):
        if m.speed < 0 or m.best_speed < 0:
            problems.append(Problem(f"mvs[{i}]", f"speed and best_speed must be >= 0, got {m.speed}, {m.best_speed}"))
    names = [(f"mvs[{i}].name", m.name) for i, m in enumerate(s.mvs)]
    names += [(f"inflow[{i}].name", n) for i, stream in enumerate(s.inflow) for n in stream.agent_names]
    r = s.reward
    return problems + check_common(
        s.road.n_lanes,
        s.road.length,
        [(e.lane, e.x) for e in s.road.lane_ends],
        s.vehicle.length,
        starts,
        [(f"inflow[{i}]", f.lane, f.x) for i, f in enumerate(s.inflow)],
        names,
        (r.v_min, r.v_target, r.v_max),
    )


def check_common(n_lanes, length, lane_ends, vehicle_length, starts, inflow, names, speeds) -> list[Problem]:
    problems = lane_end_problems(n_lanes, length, lane_ends)
    length = span(length)[0]  # [m] every check holds for the shortest road and lanes a draw gives
    ends = {lane: span(x)[0] for lane, x in lane_ends}
    lanes = f"lanes 0..{n_lanes - 1}, the road has {n_lanes}"
    entries = [Start(f"inflow {path}", path, lane, x) for path, lane, x in inflow]
    for s in starts + entries:
        bad = [lane for lane in _lanes(s.lane, n_lanes + 1) if not 0 <= lane < n_lanes]
        if bad:
            problems.append(Problem(f"{s.path}.lane", f"lane {bad[0]} does not exist ({lanes})"))
            continue
        low, high = span(s.x)
        if low < 0 or high > length:
            problems.append(Problem(f"{s.path}.x", f"x = {_range(s.x)} is off the road (0..{length:g} m)"))
        for lane in _lanes(s.lane, n_lanes):
            if lane in ends and high + vehicle_length / 2 > ends[lane]:
                problems.append(
                    Problem(f"{s.path}.x", f"x = {_range(s.x)} is beyond the end of lane {lane} (x = {ends[lane]:g} m)")
                )
    for i, a in enumerate(starts):
        for b in starts[i + 1 :]:
            if set(_lanes(a.lane, n_lanes)) & set(_lanes(b.lane, n_lanes)) and _closest(a.x, b.x) < vehicle_length:
                problems.append(
                    Problem(
                        b.path,
                        f"{a.label} and {b.label} overlap at the start (x = {_range(a.x)} and {_range(b.x)} "
                        f"in lane {_range(a.lane)}): centres in a lane must be {vehicle_length:g} m apart or more",
                    )
                )
    seen = {}
    for path, name in names:
        if name == "ego" or name in seen:
            taken = seen.get(name, "the ego")
            problems.append(Problem(path, f"name {name!r} is taken (by {taken}); names must be unique"))
        seen.setdefault(name, path)
    if speeds is None:
        return problems
    v_min, v_target, v_max = speeds
    if not span(v_min)[1] < span(v_target)[0] <= span(v_target)[1] < span(v_max)[0]:
        problems.append(
            Problem(
                "reward",
                f"needs v_min < v_target < v_max, got {_range(v_min)}, {_range(v_target)}, {_range(v_max)} m/s "
                "(v_target: [ego] target_speed; v_max: [road] speed_limit)",
            )
        )
    return problems


def lane_end_problems(n_lanes: int, length: float, lane_ends) -> list[Problem]:
    problems = []
    outer = {0, n_lanes - 1} if n_lanes > 1 else set()
    seen = set()
    for i, (lane, x) in enumerate(lane_ends):
        path = f"road.lane_ends[{i}]"
        if lane not in outer:
            allowed = " or ".join(map(str, sorted(outer))) or "none on a one-lane road"
            problems.append(Problem(f"{path}.lane", f"lane {lane} cannot end: only an outer lane can ({allowed})"))
        if lane in seen:
            problems.append(Problem(f"{path}.lane", f"lane {lane} already ends"))
        seen.add(lane)
        if span(x)[1] > span(length)[0]:
            problems.append(Problem(f"{path}.x", f"x = {_range(x)} is beyond the road's end ({_range(length)} m)"))
    if outer and len(lane_ends) >= n_lanes:
        problems.append(Problem("road.lane_ends", "every lane ends; at least one must run to the road's end"))
    return problems


def _lanes(lane, n_lanes: int) -> list[int]:
    """The lanes a lane value can take, those beyond ``n_lanes`` summed up as one (a uniform may be huge)."""
    if isinstance(lane, Uniform):
        low, high = int(lane.low), int(lane.high)
        return list(range(max(low, 0), min(high, n_lanes) + 1)) + ([low] if low < 0 else [])
    return options(lane)


def _closest(a, b) -> float:
    """[m] the smallest distance between two values that may be drawn."""
    (a_lo, a_hi), (b_lo, b_hi) = span(a), span(b)
    return max(0.0, a_lo - b_hi, b_lo - a_hi)


def _range(value) -> str:
    low, high = span(value)
    return f"{low:g}" if low == high else f"{low:g}..{high:g}"
