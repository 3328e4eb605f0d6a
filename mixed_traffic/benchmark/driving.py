"""The driving score of one episode: how far the ego got of what the episode allowed, times
penalties for what it did on the way. A number in [0, 1]; the board ranks by its mean.

    score = progress * 0.6 ** ego_caused_mv_collisions * 0.8 ** harsh_brakes * (1 - 0.5 * headway_share)
    score = 0 when the episode ends in a collision with a vehicle or at the road edge

| part                        | what                                                                        |
|-----------------------------|-----------------------------------------------------------------------------|
| ``progress``                | ``distance / allowed`` clipped to [0, 1]: ``distance`` [m] is how far along |
|                             | the road the ego's centre moved, ``allowed`` [m] the lesser of the road     |
|                             | left ahead of its start and the speed limit times the time limit            |
| ego collision, off-road     | the score is 0: the episode failed                                          |
| ``ego_caused_mv_collisions``| MV-MV collisions with the ego near one of the two (:mod:`.episode`), x 0.6  |
|                             | each: CARLA's leaderboard penalty for a collision with a vehicle            |
| ``harsh_brakes``            | MVs behind the ego forced into braking harder than                           |
|                             | :data:`HARSH_DECELERATION` (an emergency: their own braking stays at the    |
|                             | 2 m/s^2 of the brake action otherwise), x 0.8 each                          |
| ``headway_share``           | the share of decisions with the leader under 2 s or 18 m ahead (the         |
|                             | reward's ``r_h``); tailgating all episode halves the score                  |

Reaching the road's end scores the progress part 1 however long it took within the time
limit; an episode cut by the time limit scores the share of the road it covered. The
reasons for each part: ``docs/benchmark.md#the-driving-score``.
"""

from __future__ import annotations

FAILED = ("collision", "off-road")  # episode ends that score 0
MV_COLLISION_FACTOR = 0.6  # per MV-MV collision the ego was near (CARLA: collision with a vehicle, 0.60)
HARSH_BRAKE_FACTOR = 0.8  # per MV forced into an emergency stop behind the ego
HEADWAY_WEIGHT = 0.5  # the score lost by tailgating at every decision
HARSH_DECELERATION = 3.0  # [m/s^2] braking harder than this is harsh (about 0.3 g)
BEHIND_RANGE = 30.0  # [m] bumper to bumper: an MV this close behind the ego brakes for it


def progress_part(distance: float, allowed: float) -> float:
    """The share of the allowed distance covered, in [0, 1]."""
    if allowed <= 0.0:
        return 1.0  # nothing to cover: the ego started at the end
    return min(1.0, max(0.0, distance / allowed))


def episode_score(record: dict) -> float:
    """The driving score of one episode record (``outcome``, ``distance``, ``allowed``, ``steps``,
    ``headway_violations``, ``ego_caused_mv_collisions``, ``harsh_brakes``), rounded to 6 places."""
    if record["outcome"] in FAILED:
        return 0.0
    headway_share = record["headway_violations"] / max(record["steps"], 1)
    score = (
        progress_part(record["distance"], record["allowed"])
        * MV_COLLISION_FACTOR ** record["ego_caused_mv_collisions"]
        * HARSH_BRAKE_FACTOR ** record["harsh_brakes"]
        * (1.0 - HEADWAY_WEIGHT * headway_share)
    )
    return round(score, 6)
