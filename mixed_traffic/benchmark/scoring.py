"""Scores: per scenario from its episode records, overall across scenarios, and the ranking.

| key                        | what                                                                     |
|----------------------------|--------------------------------------------------------------------------|
| ``episodes``               | distinct episodes scored                                                 |
| ``failure_ratio``          | (suite v2 on) episodes ending in a crash, with a vehicle or the road     |
|                            | edge (outcome collision or off-road) / episodes; its ``_ci95`` likewise  |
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
overall failure ratio first (suite v1: collision ratio), then higher overall mean return,
then name. An episode ends at its first collision or off-road, so a collision ratio alone
rewards leaving the road early; the failure ratio counts both ends alike.
"""

from __future__ import annotations

from mixed_traffic.benchmark.stats import stratified_wilson, wilson

RANKING_RULE = (  # suite v1's
    "Ranked by overall collision ratio (lower first), then overall mean return (higher first); "
    "overall figures are means over the suite's scenarios, each weighing the same."
)
FAILURE_RANKING_RULE = (
    "Ranked by overall failure ratio (episodes ending in a crash, with a vehicle or the road edge; "
    "lower first), then overall mean return (higher first); overall figures are means over the "
    "suite's scenarios, each weighing the same."
)
FAILURE_OUTCOMES = ("collision", "off-road")  # the ends the failure ratio counts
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


def _ratio(count: int, n: int, deterministic: bool) -> tuple[float, list[float]]:
    return _r(count / n), [_r(v) for v in ((count / n,) * 2 if deterministic else wilson(count, n))]


def score_scenario(records: list[dict], seeds_played: int, deterministic: bool, failures: bool = False) -> dict:
    """Figures of one scenario from its distinct episodes' records; ``failures``: with the
    failure ratio (suites ranked by it)."""
    n = len(records)
    collisions = sum(r["outcome"] == "collision" for r in records)
    decisions = sum(r["steps"] for r in records)
    failure = {}
    if failures:
        failed = sum(r["outcome"] in FAILURE_OUTCOMES for r in records)
        ratio, ci95 = _ratio(failed, n, deterministic)
        failure = {"failures": failed, "failure_ratio": ratio, "failure_ratio_ci95": ci95}
    return {
        "episodes": n,
        "seeds_played": seeds_played,
        "deterministic": deterministic,
        **failure,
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
    failures = bool(rows) and all("failure_ratio" in r for r in rows)
    if failures:
        overall["failures"] = sum(r["failures"] for r in rows)
        overall["failure_ratio"] = _r(sum(r["failure_ratio"] for r in rows) / k)
    for key in MEAN_KEYS:
        overall[key] = _r(sum(r[key] for r in rows) / k)
    low, high = stratified_wilson([(r["collisions"], r["episodes"], r["deterministic"]) for r in rows])
    overall["collision_ratio_ci95"] = [_r(low), _r(high)]
    if failures:
        low, high = stratified_wilson([(r["failures"], r["episodes"], r["deterministic"]) for r in rows])
        overall["failure_ratio_ci95"] = [_r(low), _r(high)]
    return overall


def score_per_checkpoint(scenarios: dict[str, dict], checkpoints: list[str]) -> dict[str, dict]:
    """A submission with several checkpoints: per checkpoint, the overall figures of the
    episodes it played (env seed ``s``: checkpoint ``s mod n``,
    :func:`~mixed_traffic.benchmark.submission.checkpoint_index`). A fixed scenario scored
    as one distinct episode counts that episode for each: its probe, which spans every
    checkpoint, gave the very same episode every time."""
    from mixed_traffic.benchmark.submission import checkpoint_index

    rows = {}
    for name, scored in scenarios.items():
        columns = scored["episode_records"]
        rows[name] = [dict(zip(columns, row, strict=True)) for row in zip(*columns.values(), strict=True)]
    per_checkpoint = {}
    for k, checkpoint in enumerate(checkpoints):
        own = {}
        for name, scored in scenarios.items():
            mine = rows[name]
            if not scored["deterministic"]:
                mine = [r for r in mine if checkpoint_index(r["seed"], len(checkpoints)) == k]
            if mine:
                failures = "failure_ratio" in scored
                own[name] = score_scenario(mine, len(mine), scored["deterministic"], failures=failures)
        per_checkpoint[checkpoint] = score_overall(own) if own else {"scenarios": 0, "episodes": 0}
    return per_checkpoint


def ranking_metric(results: dict) -> str:
    """The overall figure that ranks ``results``: ``failure_ratio`` where they carry it, else
    ``collision_ratio`` (suite v1)."""
    return "failure_ratio" if "failure_ratio" in results["overall"] else "collision_ratio"


def ranking_rule(metric: str) -> str:
    return FAILURE_RANKING_RULE if metric == "failure_ratio" else RANKING_RULE


def rank_key(results: dict) -> tuple:
    overall = results["overall"]
    return overall[ranking_metric(results)], -overall["mean_return"], results["submission"]["name"]
