"""Scores: per scenario from its episode records, overall across scenarios, and the ranking.

| key                        | what                                                                     |
|----------------------------|--------------------------------------------------------------------------|
| ``score``                  | (results format 2) the mean driving score of the episodes, each in       |
|                            | [0, 1] (:mod:`~mixed_traffic.benchmark.driving`); ``score_ci95`` its 95% |
|                            | interval (normal, from the episodes' spread; overall: stratified)        |
| ``harsh_brakes_per_episode`` | (format 2) MVs forced into harsh braking behind the ego, per episode   |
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

Overall figures are means over scenarios, each scenario weighing the same. Ranking
(:func:`rank_key`): a higher overall driving score first, then a lower failure ratio, then
the name. Results of format 1, made before the driving score, carry none: they rank after
every scored result, by their old rule, a lower failure ratio first (suite v1: collision
ratio), then a higher mean return. An episode ends at its first collision or off-road, so a
collision ratio alone rewards leaving the road early; the failure ratio counts both ends
alike, and neither rewards driving: a policy that stands still fails in no episode, which
is why the score ranks.
"""

from __future__ import annotations

import math

from mixed_traffic.benchmark.stats import Z95, stratified_wilson, wilson

SCORE_RANKING_RULE = (
    "Ranked by overall driving score (higher first; each episode's in [0, 1]: the share of the road "
    "the episode allowed that the ego covered, 0 for a crash, less for MVs it made crash or brake "
    "harshly and for tailgating), then overall failure ratio (lower first); overall figures are means "
    "over the suite's scenarios, each weighing the same."
)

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
EPISODE_COLUMNS_2 = (  # results format 2: the episode's index instead of its seed, and the score's parts
    "episode",
    *EPISODE_COLUMNS[1:],
    "distance",
    "allowed",
    "harsh_brakes",
    "score",
)
FORMATS = (1, 2)
CURRENT_FORMAT = 2


def episode_columns(format: int) -> tuple[str, ...]:
    """The per-episode columns results of ``format`` keep."""
    return EPISODE_COLUMNS if format == 1 else EPISODE_COLUMNS_2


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


def mean_interval(values: list[float], exact: bool) -> tuple[float, list[float]]:
    """The mean of ``values`` and its 95% normal interval, clipped to [0, 1]; ``exact``: no spread."""
    n = len(values)
    mean = sum(values) / n
    if exact or n < 2:
        half = 0.0 if exact else 1.0
    else:
        variance = sum((v - mean) ** 2 for v in values) / (n - 1)
        half = Z95 * math.sqrt(variance / n)
    return _r(mean), _clipped(mean, half)


def _clipped(mean: float, half: float) -> list[float]:
    """``mean +- half`` within [0, 1], rounded as results keep it."""
    return [_r(max(0.0, mean - half)), _r(min(1.0, mean + half))]


def _score_figures(records: list[dict], deterministic: bool) -> dict:
    score, ci95 = mean_interval([r["score"] for r in records], deterministic)
    n = len(records)
    return {
        "score": score,
        "score_ci95": ci95,
        "score_sd": _r(math.sqrt(sum((r["score"] - score) ** 2 for r in records) / max(n - 1, 1))),
        "harsh_brakes_per_episode": _r(sum(r["harsh_brakes"] for r in records) / n),
    }


def score_scenario(
    records: list[dict], seeds_played: int, deterministic: bool, failures: bool = False, format: int | None = None
) -> dict:
    """Figures of one scenario from its distinct episodes' records; ``failures``: with the
    failure ratio (suites ranked by it); ``format`` 2: with the driving score, and the episode
    records' columns of :data:`EPISODE_COLUMNS_2` (None: 2 where the records have a score)."""
    if format is None:
        format = 2 if records and "score" in records[0] else 1
    n = len(records)
    collisions = sum(r["outcome"] == "collision" for r in records)
    decisions = sum(r["steps"] for r in records)
    failure = {}
    if failures:
        failed = sum(r["outcome"] in FAILURE_OUTCOMES for r in records)
        ratio, ci95 = _ratio(failed, n, deterministic)
        failure = {"failures": failed, "failure_ratio": ratio, "failure_ratio_ci95": ci95}
    scored = _score_figures(records, deterministic) if format != 1 else {}
    return {
        "episodes": n,
        "seeds_played": seeds_played,
        "deterministic": deterministic,
        **scored,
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
        "episode_records": {key: [r[key] for r in records] for key in episode_columns(format)},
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
    if rows and all("score" in r for r in rows):
        overall["score"] = _r(sum(r["score"] for r in rows) / k)
        overall["score_ci95"] = _stratified_mean_interval(rows)
        overall["harsh_brakes_per_episode"] = _r(sum(r["harsh_brakes_per_episode"] for r in rows) / k)
    for key in MEAN_KEYS:
        overall[key] = _r(sum(r[key] for r in rows) / k)
    low, high = stratified_wilson([(r["collisions"], r["episodes"], r["deterministic"]) for r in rows])
    overall["collision_ratio_ci95"] = [_r(low), _r(high)]
    if failures:
        low, high = stratified_wilson([(r["failures"], r["episodes"], r["deterministic"]) for r in rows])
        overall["failure_ratio_ci95"] = [_r(low), _r(high)]
    return overall


def _stratified_mean_interval(rows: list[dict]) -> list[float]:
    """95% normal interval of the mean over scenarios of their mean scores (each weighing the
    same): the variance of the stratified mean, ``sum(sd_j^2 / n_j) / k^2``."""
    k = len(rows)
    mean = sum(r["score"] for r in rows) / k
    variance = sum(0.0 if r["deterministic"] else r["score_sd"] ** 2 / r["episodes"] for r in rows) / (k * k)
    return _clipped(mean, Z95 * math.sqrt(variance))


def score_per_checkpoint(scenarios: dict[str, dict], checkpoints: list[str]) -> dict[str, dict]:
    """A submission with several checkpoints: per checkpoint, the overall figures of the
    episodes it played (env seed ``s``: checkpoint ``s mod n``,
    :func:`~mixed_traffic.benchmark.submission.checkpoint_index`; results format 2: episode ``i``
    of a scenario, checkpoint ``i mod n``, for held-out seeds are not in the results). A fixed scenario scored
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
            format = 2 if "score" in scored else 1
            if not scored["deterministic"]:
                column = "seed" if format == 1 else "episode"
                mine = [r for r in mine if checkpoint_index(r[column], len(checkpoints)) == k]
            if mine:
                failures = "failure_ratio" in scored
                own[name] = score_scenario(mine, len(mine), scored["deterministic"], failures=failures, format=format)
        per_checkpoint[checkpoint] = score_overall(own) if own else {"scenarios": 0, "episodes": 0}
    return per_checkpoint


def ranking_metric(results: dict) -> str:
    """The overall figure that ranks ``results``: ``score`` where they carry it (format 2), else
    ``failure_ratio`` where they carry it, else ``collision_ratio`` (suite v1)."""
    overall = results["overall"]
    if "score" in overall:
        return "score"
    return "failure_ratio" if "failure_ratio" in overall else "collision_ratio"


def ranking_rule(metric: str) -> str:
    if metric == "score":
        return SCORE_RANKING_RULE
    return FAILURE_RANKING_RULE if metric == "failure_ratio" else RANKING_RULE


def rank_key(results: dict) -> tuple:
    """Scored results first, by score (higher first), then failure ratio; the unscored after them
    by their old rule (the ranking ratio, then mean return)."""
    overall, name = results["overall"], results["submission"]["name"]
    if "score" in overall:
        return 0, -overall["score"], overall.get("failure_ratio", overall["collision_ratio"]), name
    return 1, overall[ranking_metric(results)], -overall["mean_return"], name
