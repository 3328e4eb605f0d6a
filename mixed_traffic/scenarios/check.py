"""Physical sense, checked before the env starts: lanes exist, vehicles are on the road and apart.

A randomised file is checked for every draw at once: a position drawn from
``{uniform = [30, 40]}`` must be on the road and clear of its neighbours anywhere in
[30, 40], so every episode of the family is a valid one. Each check runs when the keys
it reads passed their own checks, so a file's other problems do not hide it.

Overlaps are found lane by lane after a sort by position (O(n log n) in the number of
vehicles): each vehicle that overlaps one listed before it is one problem.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mixed_traffic.scenarios.distributions import Uniform, options, span
from mixed_traffic.scenarios.keys import MAX_VEHICLES
from mixed_traffic.scenarios.model import Problem, RewardConfig, Scenario
from mixed_traffic.scenarios.parse import INVALID


@dataclass(frozen=True)
class Start:
    label: str  # "the ego", "mv 'green'"
    path: str  # "ego", "mvs[0]"
    lane: Any  # an int, a Uniform or a Choice
    low: float  # [m] the smallest x of the vehicle's centre any draw gives
    high: float  # [m] the largest
    group: int  # starts of one [[mvs]] table with count share a group; -1: none


def ok(*values) -> bool:
    """None of ``values`` failed its own check."""
    return all(v is not INVALID for v in values)


def known(table: Any, *keys: str) -> bool:
    """``table`` and each of its ``keys`` passed their own checks."""
    return ok(table) and ok(*(table[k] for k in keys))


# Scenario fields that are keys of a file's tables: an override's problem is named by its field.
FIELD_KEYS = {
    "episode.dt": "dt",
    "episode.decision_steps": "decision_steps",
    "episode.time_limit": "time_limit",
    "episode.terminate_on": "terminate_on",
    "road.speed_limit": "speed_limit",
    "actions.lateral_speed": "lateral_speed",
    "actions.acceleration": "acceleration",
    "sensing.ego_range": "ego_sensing_range",
    "sensing.mv_range": "mv_sensing_range",
}


def check_scenario(s: Scenario) -> list[Problem]:
    """Problems of a concrete scenario (after overrides): its values checked as a file's would be."""
    import dataclasses

    from mixed_traffic.scenarios.export import scenario_to_file
    from mixed_traffic.scenarios.keys import FORMAT
    from mixed_traffic.scenarios.parse import Checker, expected

    checker = Checker("overrides", None)
    resolved = checker.file(scenario_to_file(s))
    problems = []
    for p in checker.problems + check_template(resolved):
        field = FIELD_KEYS.get(p.path)
        if field is not None and p.message.startswith("got "):
            table, name = p.path.split(".")
            key = dataclasses.replace(FORMAT.child(table).child(name), random=False)
            allowed = expected(key).removeprefix("a number ").removeprefix("an integer ")
            p = Problem(field, f"{field} must be {allowed}, got {getattr(s, field)!r}")
        problems.append(p)
    return problems


def check_template(d: dict) -> list[Problem]:
    """Problems of a template; a key that failed its own check is left out of the checks it is part of."""
    road, vehicle, episode = d["road"], d["vehicle"], d["episode"]
    n_lanes = road["lanes"] if known(road, "lanes") else None
    length = span(road["length"])[0] if known(road, "length") else None  # [m] the shortest road a draw gives
    car = vehicle["length"] if known(vehicle, "length") else None
    top = vehicle["max_speed"] if known(vehicle, "max_speed") else None
    problems = []
    if known(road, "lanes", "length", "lane_ends"):
        problems += lane_end_problems(road["lanes"], road["length"], road["lane_ends"])
    if known(road, "lane_width") and known(vehicle, "width") and not vehicle["width"] < road["lane_width"]:
        problems.append(
            Problem(
                "road.lane_width",
                f"lane_width = {road['lane_width']:g} m is not above the vehicles' width "
                f"({vehicle['width']:g} m, [vehicle] width): nobody fits in a lane",
            )
        )
    if known(vehicle, "wheelbase", "length") and vehicle["wheelbase"] > vehicle["length"]:
        problems.append(
            Problem(
                "vehicle.wheelbase",
                f"wheelbase = {vehicle['wheelbase']:g} m is longer than the vehicle ({vehicle['length']:g} m)",
            )
        )
    if known(episode, "dt", "decision_steps", "time_limit"):
        period = episode["dt"] * episode["decision_steps"]
        if span(episode["time_limit"])[0] < period:
            problems.append(
                Problem(
                    "episode.time_limit",
                    f"time_limit = {_range(episode['time_limit'])} s is shorter than one decision period "
                    f"(dt x decision_steps = {period:g} s)",
                )
            )
    if top is not None:
        problems += speed_problems(d, top)
    starts, names, entries = [], [], []
    ego = d["ego"]
    if known(ego, "lane", "x"):
        starts.append(Start("the ego", "ego", ego["lane"], *span(ego["x"]), -1))
    for i, mv in enumerate(d["mvs"] if ok(d["mvs"]) else []):
        name = mv["name"] or f"mv_{i}"
        members = count_problems(mv, i, car, problems)
        if ok(name) and members is not None:
            path = f"mvs[{i}].name"
            names += [(path, name)] if mv["count"] is None else [(path, f"{name}_{k}") for k in range(members)]
        if not known(mv, "lane", "x") or members is None:
            continue
        low, high = span(mv["x"])
        if mv["count"] is None:
            starts.append(Start(f"mv {name!r}", f"mvs[{i}]", mv["lane"], low, high, -1))
            continue
        spacing = mv["spacing"] or 0.0
        for k in range(members):
            shift = k * spacing
            starts.append(Start(f"mv '{name}_{k}'", f"mvs[{i}]", mv["lane"], low + shift, high + shift, i))
    for i, stream in enumerate(d["inflow"] if ok(d["inflow"]) else []):
        prefix = stream["name"] or f"in{i}"
        if ok(prefix, stream["slots"]):
            names += [(f"inflow[{i}].name", f"{prefix}_{k}") for k in range(stream["slots"])]
        if ok(stream["lane"], stream["x"]):
            entries.append(Start(f"inflow inflow[{i}]", f"inflow[{i}]", stream["lane"], stream["x"], stream["x"], -1))
    lane_ends = {}
    if known(road, "lane_ends"):
        lane_ends = {e["lane"]: span(e["x"])[0] for e in road["lane_ends"] if ok(e["lane"], e["x"])}
    problems += place_problems(starts + entries, n_lanes, length, lane_ends, car)
    if car is not None:
        problems += overlap_problems(starts, n_lanes, car)
    problems += name_problems(names)
    if len(names) > MAX_VEHICLES:
        problems.append(
            Problem(
                "mvs",
                f"the file has up to {len(names):,} MVs and inflow vehicles (counts and slots at their largest); "
                f"at most {MAX_VEHICLES:,}",
            )
        )
    problems += reward_problems(d)
    return problems


def speed_problems(d: dict, top: float) -> list[Problem]:
    """Every vehicle speed of the file is at most the vehicles' top speed."""
    problems = []
    tables = [("ego", d["ego"], ("speed",))]
    if ok(d["mvs"]):
        tables += [(f"mvs[{i}]", mv, ("speed", "best_speed")) for i, mv in enumerate(d["mvs"])]
    if ok(d["inflow"]):
        tables += [(f"inflow[{i}]", f, ("speed", "best_speed")) for i, f in enumerate(d["inflow"])]
    for path, table, keys in tables:
        for key in keys:
            if known(table, key) and span(table[key])[1] > top:
                problems.append(
                    Problem(
                        f"{path}.{key}",
                        f"{key} = {_range(table[key])} m/s is above the vehicles' top speed "
                        f"({top:g} m/s, [vehicle] max_speed)",
                    )
                )
    return problems


def count_problems(mv: dict, i: int, car: float | None, problems: list[Problem]) -> int | None:
    """The most MVs the table stands for (None if its count or spacing is wrong); its problems appended."""
    if mv["count"] is None:
        return 1
    if not ok(mv["count"], mv["spacing"]):
        return None
    most = int(span(mv["count"])[1])
    if most > 1 and mv["spacing"] is None:
        problems.append(Problem(f"mvs[{i}].spacing", "missing; count can be above 1, so give spacing (m)"))
        return None
    if most > 1 and car is not None and mv["spacing"] < car:
        problems.append(
            Problem(
                f"mvs[{i}].spacing",
                f"spacing = {mv['spacing']:g} m is below the vehicles' length ({car:g} m): they would overlap",
            )
        )
        return None
    return most


def place_problems(starts: list[Start], n_lanes, length, lane_ends: dict, car) -> list[Problem]:
    """Lanes exist, positions are on the road and before the end of their lane."""
    problems, reported = [], set()
    for s in starts:
        if (s.path, s.group) in reported and s.group >= 0:
            continue  # one problem for a whole [[mvs]] table with count
        found = []
        lanes = _lanes(s.lane, n_lanes) if n_lanes is not None else []
        bad = [lane for lane in lanes if not 0 <= lane < n_lanes]
        if bad:
            found.append(
                Problem(
                    f"{s.path}.lane", f"lane {bad[0]} does not exist (lanes 0..{n_lanes - 1}, the road has {n_lanes})"
                )
            )
        elif length is not None:
            if s.low < 0 or s.high > length:
                found.append(Problem(f"{s.path}.x", f"x = {_span(s)} is off the road (0..{length:g} m)"))
            for lane in lanes:
                if lane in lane_ends and s.high + (car or 0.0) / 2 > lane_ends[lane]:
                    found.append(
                        Problem(
                            f"{s.path}.x",
                            f"x = {_span(s)} is beyond the end of lane {lane} (x = {lane_ends[lane]:g} m)",
                        )
                    )
        if found:
            reported.add((s.path, s.group))
            problems += found
    return problems


def overlap_problems(starts: list[Start], n_lanes, car: float) -> list[Problem]:
    """Vehicles closer than a length in a lane they may share, found per lane after a sort.

    In a lane, starts sorted by their lowest x: one overlaps an earlier one exactly when
    it starts within a length of the largest high x seen so far (of another group).
    """
    by_lane: dict[int, list[int]] = {}
    for index, s in enumerate(starts):
        lanes = _lanes(s.lane, n_lanes) if n_lanes is not None else options(s.lane)
        for lane in lanes:
            if n_lanes is None or 0 <= lane < n_lanes:
                by_lane.setdefault(lane, []).append(index)
    pairs = set()
    for lane in sorted(by_lane):
        order = sorted(by_lane[lane], key=lambda index: starts[index].low)
        best = second = None  # the starts with the largest high so far, the second of another group
        for index in order:
            s = starts[index]
            other = best if best is not None and not _same_group(starts[best], s) else second
            if other is not None and s.low - starts[other].high < car:
                pairs.add((min(index, other), max(index, other)))
            if best is None or s.high > starts[best].high:
                if best is not None and not _same_group(starts[best], s):
                    second = best
                best = index
            elif not _same_group(starts[best], s) and (second is None or s.high > starts[second].high):
                second = index
    problems = []
    for first, later in sorted(pairs, key=lambda pair: (pair[1], pair[0])):
        a, b = starts[first], starts[later]
        problems.append(
            Problem(
                b.path,
                f"{a.label} and {b.label} overlap at the start (x = {_span(a)} and {_span(b)} "
                f"in lane {_range(a.lane)}): centres in a lane must be {car:g} m apart or more",
            )
        )
    return problems


def name_problems(names: list[tuple[str, str]]) -> list[Problem]:
    problems, seen = [], {}
    for path, name in names:
        if name == "ego" or name in seen:
            taken = seen.get(name, "the ego")
            problems.append(Problem(path, f"name {name!r} is taken (by {taken}); names must be unique"))
        seen.setdefault(name, path)
    return problems


def reward_problems(d: dict) -> list[Problem]:
    """v_min < v_target < v_max, wherever v_target and v_max come from."""
    reward, ego, road = d["reward"], d["ego"], d["road"]
    if not (ok(reward, ego, road) and ok(*reward.values(), ego["target_speed"], road["speed_limit"])):
        return []
    problems = []
    givers = [
        (path, value)
        for path, value in (
            ("reward.v_target", reward["v_target"]),
            ("ego.target_speed", ego["target_speed"]),
            ("reward.v_target_of_limit", reward.get("v_target_of_limit")),
        )
        if value is not None
    ]
    for path, _ in givers[1:]:
        problems.append(Problem(path, f"also given as {givers[0][0]}; give one of the three ways of v_target"))
    limit = span(road["speed_limit"])
    v_target = reward["v_target"] if reward["v_target"] is not None else ego["target_speed"]
    if v_target is None and reward.get("v_target_of_limit") is not None:
        fraction = reward["v_target_of_limit"]
        v_target = Uniform(fraction * limit[0], fraction * limit[1])  # every value it takes, one per limit
    v_target = RewardConfig.v_target if v_target is None else v_target
    v_max = reward["v_max"] if reward["v_max"] is not None else road["speed_limit"]
    v_min = reward["v_min"]
    follows = isinstance(v_target, Uniform) and reward["v_max"] is None  # both from each draw's speed limit
    below_max = span(v_target)[1] < span(v_max)[0] or follows  # a fraction < 1 of the limit stays below it
    if not (span(v_min)[1] < span(v_target)[0] and below_max):
        problems.append(
            Problem(
                "reward",
                f"needs v_min < v_target < v_max, got {_range(v_min)}, {_range(v_target)}, {_range(v_max)} m/s "
                "(v_target: [ego] target_speed or v_target_of_limit; v_max: [road] speed_limit)",
            )
        )
    return problems


def lane_end_problems(n_lanes: int, length, lane_ends) -> list[Problem]:
    problems = []
    outer = {0, n_lanes - 1} if n_lanes > 1 else set()
    seen = set()
    ends = [(i, e) for i, e in enumerate(lane_ends) if ok(e["lane"], e["x"])]
    for i, end in ends:
        lane, x = end["lane"], end["x"]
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


def _same_group(a: Start, b: Start) -> bool:
    return a.group >= 0 and a.group == b.group


def _lanes(lane, n_lanes: int) -> list[int]:
    """The lanes a lane value can take, those beyond ``n_lanes`` summed up as one (a uniform may be huge)."""
    if isinstance(lane, Uniform):
        low, high = int(lane.low), int(lane.high)
        return list(range(max(low, 0), min(high, n_lanes) + 1)) + ([low] if low < 0 else [])
    return options(lane)


def _span(s: Start) -> str:
    return f"{s.low:g}" if s.low == s.high else f"{s.low:g}..{s.high:g}"


def _range(value) -> str:
    low, high = span(value)
    return f"{low:g}" if low == high else f"{low:g}..{high:g}"
