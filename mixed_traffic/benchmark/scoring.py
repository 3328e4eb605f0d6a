"""Scores: per scenario from its episode records, overall across scenarios, and the ranking.

| key                        | what                                                                     |
|----------------------------|--------------------------------------------------------------------------|
| ``episodes``               | distinct episodes scored                                                 |
| ``collision_ratio``        | episodes ending in an ego collision with a vehicle / episodes            |
| ``collision_ratio_ci95``   | Wilson 95% interval [low, high] (overall: stratified, see ``stats``);    |
|                            | a deterministic scenario's ratio is exact: [ratio, ratio]                |
| ``off_road_ratio``         | episodes ending with the ego at the road edge / episodes                 |
| ``completion_ratio``       | episodes in which the ego reached the road's end / episodes              |
| ``mean_return``            | mean episode return                                                      |
| ``mean_speed``             | [m/s] mean over episodes of the ego's mean speed                         |
| ``headway_violation_rate`` | decisions with ``reward_parts["headway"] = -1`` / decisions              |
| ``mv_collisions_per_episode``  | MV-MV collisions (distinct pairs) per episode, whoever caused them   |
| ``ego_caused_mv_collisions_per_episode`` | those with the ego near one of the two just before (``episode``) |

Overall figures are means over scenarios, each scenario weighing the same. Ranking: lower
overall collision ratio first, then higher overall mean return, then name.
"""

from __future__ import annotations

from mixed_traffic.benchmark.stats import stratified_wilson, wilson

RANKING_RULE = (
    "Ranked by overall collision ratio (lower first), then overall mean return (higher first); "
    "overall figures are means over the suite's scenarios, each weighing the same."
)
EPISODE_COLUMNS = (
    "seed",
    "outcome",
    "return",
    "steps",
    "mean_speed",
    "progress",
    "headway_violations",
    "mv_collisions",
    "ego_caused_mv_collisions",
    "collided_with",
    "fingerprint",
)
MEAN_KEYS = (
    "collision_ratio",
    "off_road_ratio",
    "completion_ratio",
    "mean_return",
    "mean_speed",
    "headway_violation_rate",
    "mv_collisions_per_episode",
    "ego_caused_mv_collisions_per_episode",
)


def _r(value: float) -> float:
    return round(float(value), 6)


def score_scenario(records: list[dict], seeds_played: int, deterministic: bool) -> dict:
    """Figures of one scenario from its distinct episodes' records."""
    n = len(records)
    collisions = sum(r["outcome"] == "collision" for r in records)
    decisions = sum(r["steps"] for r in records)
    return {
        "episodes": n,
        "seeds_played": seeds_played,
        "deterministic": deterministic,
        "collisions": collisions,
        "collision_ratio": _r(collisions / n),
        "collision_ratio_ci95": [_r(v) for v in ((collisions / n,) * 2 if deterministic else wilson(collisions, n))],
        "off_road_ratio": _r(sum(r["outcome"] == "off-road" for r in records) / n),
        "completion_ratio": _r(sum(r["outcome"] == "reached-end" for r in records) / n),
        "mean_return": _r(sum(r["return"] for r in records) / n),
        "mean_speed": _r(sum(r["mean_speed"] for r in records) / n),
        "headway_violation_rate": _r(sum(r["headway_violations"] for r in records) / max(decisions, 1)),
        "mv_collisions_per_episode": _r(sum(r["mv_collisions"] for r in records) / n),
        "ego_caused_mv_collisions_per_episode": _r(sum(r["ego_caused_mv_collisions"] for r in records) / n),
        "episode_records": {key: [r[key] for r in records] for key in EPISODE_COLUMNS},
    }


def score_overall(scenarios: dict[str, dict]) -> dict:
    """Means over scenarios (each weighing the same), with a stratified Wilson interval."""
    rows = list(scenarios.values())
    k = len(rows)
    overall = {
        "scenarios": k,
        "episodes": sum(r["episodes"] for r in rows),
        "collisions": sum(r["collisions"] for r in rows),
    }
    for key in MEAN_KEYS:
        overall[key] = _r(sum(r[key] for r in rows) / k)
    low, high = stratified_wilson([(r["collisions"], r["episodes"], r["deterministic"]) for r in rows])
    overall["collision_ratio_ci95"] = [_r(low), _r(high)]
    return overall


def rank_key(results: dict) -> tuple:
    overall = results["overall"]
    return overall["collision_ratio"], -overall["mean_return"], results["submission"]["name"]
