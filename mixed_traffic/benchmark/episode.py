"""One evaluation episode: the ego's learner drives, and the harness records what scoring needs.

Besides :func:`mixed_traffic.learning.training.play_episode`'s figures, an episode records its
headway violations (decisions with ``reward_parts["headway"] < 0``), its MV-MV collisions
and those of them near the ego (:data:`NEAR_EGO_RANGE`, :data:`NEAR_EGO_WINDOW`), and a
fingerprint of its trajectory (first observation, the ego's actions, outcome and return) to tell distinct episodes
from repeats, and what the driving score (:mod:`~mixed_traffic.benchmark.driving`) reads: how far the
ego got (``distance``) of what the episode allowed (``allowed``), the MVs behind it forced to brake
harshly (``harsh_brakes``), and the ``score`` itself.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Generator
from typing import Any

import numpy as np

from mixed_traffic.benchmark.driving import BEHIND_RANGE, HARSH_DECELERATION, episode_score
from mixed_traffic.common.actions import N_ACTIONS
from mixed_traffic.learner import Learner, Transition
from mixed_traffic.learning.training import outcome_of

NEAR_EGO_RANGE = 10.0  # [m] centre to centre: the ego is "near" an MV within this distance
NEAR_EGO_WINDOW = 2.0  # [s] an MV-MV collision counts as ego-caused if the ego was near one of the two this recently


class InvalidAction(ValueError):
    """A learner returned something that is not an action index in 0..8."""


def checked_action(action: Any) -> int:
    if isinstance(action, bool) or not isinstance(action, (int, np.integer)) or not 0 <= int(action) < N_ACTIONS:
        raise InvalidAction(f"act() returned {action!r:.60}; an action is an int in 0..{N_ACTIONS - 1}")
    return int(action)


class _NearEgo:
    """When each MV was last within NEAR_EGO_RANGE of the ego."""

    def __init__(self):
        self.last_near: dict[str, float] = {}

    def update(self, snapshot) -> None:
        distance = np.hypot(snapshot.x[1:] - snapshot.x[0], snapshot.y[1:] - snapshot.y[0])
        for i in np.flatnonzero(distance < NEAR_EGO_RANGE):
            self.last_near[snapshot.names[i + 1]] = snapshot.time

    def involved(self, pair: tuple[str, str], now: float) -> bool:
        return any(now - self.last_near.get(mv, -np.inf) <= NEAR_EGO_WINDOW for mv in pair)


class _HarshBrakes:
    """MVs behind the ego that brake harder than HARSH_DECELERATION: each spell counts once."""

    def __init__(self, snapshot):
        self.speeds = self._mv_speeds(snapshot)
        self.braking: set[str] = set()
        self.count = 0

    @staticmethod
    def _mv_speeds(snapshot) -> dict[str, float]:
        return dict(zip(snapshot.names[1:], snapshot.speed[1:].tolist(), strict=True))

    def update(self, snapshot, period: float) -> None:
        ego_x, ego_y, ego_half = snapshot.x[0], snapshot.y[0], snapshot.length[0] / 2
        lane_width = snapshot.road.lane_width
        braking = set()
        for i, name in enumerate(snapshot.names[1:], start=1):
            before = self.speeds.get(name)
            if before is None or (before - snapshot.speed[i]) / period <= HARSH_DECELERATION:
                continue
            gap = ego_x - ego_half - (snapshot.x[i] + snapshot.length[i] / 2)
            if snapshot.x[i] < ego_x and gap <= BEHIND_RANGE and abs(snapshot.y[i] - ego_y) < lane_width:
                braking.add(name)
        self.count += len(braking - self.braking)
        self.braking = braking
        self.speeds = self._mv_speeds(snapshot)


def evaluate_episode(
    env, learner: Learner, seed: int, explore: bool = False, begin: Callable[[Any], None] = lambda snapshot: None
) -> dict[str, Any]:
    """Play one episode with env seed ``seed``; return its record (plain JSON values).

    Greedy by default; with ``explore`` (the training track) the learner also observes
    and updates after every decision, as in :func:`mixed_traffic.learning.training.play_episode`.
    ``learner`` is anything with a learner's ``act``, ``observe`` and ``update``; ``begin`` is
    called with the first snapshot, after the env's reset.
    """

    brake = getattr(learner, "brake_deceleration", lambda: None)  # a Learner's; a bare policy has none

    def learn(transition: Transition) -> None:
        learner.observe(transition)
        learner.update()

    steps = episode_steps(env, seed, explore, begin, learn)
    try:
        observation, snapshot = next(steps)
        while True:
            action = learner.act(observation, snapshot, explore=explore)
            observation, snapshot = steps.send((action, brake()))
    except StopIteration as done:
        return done.value


def episode_steps(
    env,
    seed: int,
    explore: bool = False,
    begin: Callable[[Any], None] = lambda snapshot: None,
    learn: Callable[[Transition], None] = lambda transition: None,
) -> Generator[tuple[Any, Any], Any, dict[str, Any]]:
    """:func:`evaluate_episode` as a generator, for a caller that gathers the decisions of several
    episodes before it has their actions (lockstep evaluation): it yields ``(observation,
    snapshot)`` for every decision, is sent the action, and returns the episode's record.
    The action may come as ``(action, brake_deceleration)``: the ego's brake then decelerates
    that hard (``None``: the scenario's; a supervisor's harder fallback, in process). With
    ``explore``, ``learn`` takes each transition after its step."""
    observation, info = env.reset(seed=seed)
    first = env.snapshot()
    begin(first)
    trace = hashlib.sha1(np.asarray(observation, dtype=np.float32).tobytes())
    near = _NearEgo()
    near.update(first)
    harsh = _HarshBrakes(first)
    scenario = env.scenario
    start_x = float(first.x[0])
    allowed = min(first.road.length - start_x, scenario.speed_limit * scenario.time_limit)
    actions = bytearray()
    total, steps, speeds, headway = 0.0, 0, 0.0, 0
    mv_pairs: set[tuple[str, str]] = set()
    caused: set[tuple[str, str]] = set()
    terminated = truncated = False
    while not (terminated or truncated):
        sent = yield observation, env.snapshot()
        action, brake = sent if isinstance(sent, tuple) else (sent, None)
        action = checked_action(action)
        env.ego_brake_deceleration = brake
        next_observation, reward, terminated, truncated, info = env.step(action)
        if explore:
            learn(Transition(observation, action, reward, next_observation, terminated))
        observation = next_observation
        snapshot = env.snapshot()
        for pair in map(tuple, info["mv_collisions"]):
            if pair not in mv_pairs and near.involved(pair, snapshot.time):
                caused.add(pair)
            mv_pairs.add(pair)
        near.update(snapshot)
        harsh.update(snapshot, scenario.decision_period)
        actions.append(action)
        total += reward
        speeds += info["speed"]
        headway += info["reward_parts"]["headway"] < 0
        steps += 1
    outcome = outcome_of(info, truncated)
    trace.update(bytes(actions) + f"{outcome} {total:.6f}".encode())
    record = {
        "seed": seed,
        "outcome": outcome,
        "return": round(total, 6),
        "steps": steps,
        "mean_speed": round(speeds / max(steps, 1), 6),
        "progress": round(info["progress"], 6),
        "headway_violations": headway,
        "mv_collisions": len(mv_pairs),
        "ego_caused_mv_collisions": len(caused),
        "collided_with": info["collided_with"] or None,
        "fingerprint": trace.hexdigest()[:16],
        "distance": round(float(info["x"]) - start_x, 6),
        "allowed": round(float(allowed), 6),
        "harsh_brakes": harsh.count,
    }
    record["score"] = episode_score(record)
    return record
