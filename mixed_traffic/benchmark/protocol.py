"""The messages between the trusted harness and a submission's policy process: data only.

Every message is a frame: a 4-byte little-endian length, then that many bytes. Nothing is
ever unpickled; the harness checks every reply's size, type, keys and order, and a reply
that does not fit is a :class:`ProtocolError` that fails the submission.

Harness to policy (the first byte names the request):

| request | body | the policy replies |
|---|---|---|
| ``T`` task | JSON: the agent (learner or entry point, checkpoint(s), options), scenario, seed | ``{"ok": null}`` |
| ``E`` episode | JSON: the road, the training epoch or null, the checkpoint's index (several) | ``{"ok": null}`` |
| ``A`` act | binary, :func:`encode_act` | ``{"action": N}`` |
| ``F`` finish | binary: the episode's last reward, termination and observation (training only) | ``{"ok": null}`` |
| ``Q`` quit | nothing | nothing |

An act request carries the ego's observation and the traffic snapshot as plain arrays
(what :class:`~mixed_traffic.env.snapshot.TrafficSnapshot` holds), and, while training,
the reward and termination of the previous decision: the policy process feeds the
learner ``observe`` and ``update`` with them before it asks for the next action, in the
order :func:`mixed_traffic.learning.training.play_episode` calls them. Any reply may instead be
``{"error": "one line"}``: the submission's own exception, which fails it.

Policy to harness: a frame of at most :data:`MAX_REPLY` bytes of JSON, one object with
exactly one key.
"""

from __future__ import annotations

import json
import struct

import numpy as np

from mixed_traffic.common.actions import N_ACTIONS

MAX_REPLY = 4096  # [bytes] the longest reply the harness reads
MAX_REQUEST = 60_000  # [bytes] requests stay below a pipe's buffer: writing one never blocks
HEADER = struct.Struct("<I")
ACT_HEAD = struct.Struct("<BBdHdH")  # flags, terminated, reward, vehicles, time, bytes of names
FINISH_HEAD = struct.Struct("<Bd")  # terminated, reward
OBSERVATION_DTYPE = np.float32
SNAPSHOT_DTYPE = np.float64  # x, y, speed, lateral_speed, length, width
MV_OBSERVATION_DTYPE = np.float32
EXPLORE, TRANSITION = 1, 2  # act flags: greedy or exploring; a previous transition comes with it


class ProtocolError(ValueError):
    """A message that is not what the protocol allows at that point."""


def frame(body: bytes) -> bytes:
    return HEADER.pack(len(body)) + body


def json_request(kind: bytes, data: dict) -> bytes:
    return frame(kind + json.dumps(data, allow_nan=False).encode())


def encode_act(observation, snapshot, explore: bool, transition: tuple[float, bool] | None) -> bytes:
    """An act request: the observation, the snapshot's arrays, and (training) the last reward and termination."""
    names = "\0".join(snapshot.names).encode()
    reward, terminated = transition if transition is not None else (0.0, False)
    flags = (EXPLORE if explore else 0) | (TRANSITION if transition is not None else 0)
    n = len(snapshot.names)
    parts = [
        b"A",
        ACT_HEAD.pack(flags, bool(terminated), float(reward), n, float(snapshot.time), len(names)),
        names,
        bytes(-(1 + ACT_HEAD.size + len(names)) % 8),  # the arrays start 8-byte aligned: numpy is slow on others
        np.asarray(observation, OBSERVATION_DTYPE).tobytes(),
    ]
    for name in ("x", "y", "speed", "lateral_speed", "length", "width"):
        parts.append(np.asarray(getattr(snapshot, name), SNAPSHOT_DTYPE).tobytes())
    parts.append(np.asarray(snapshot.mv_observations, MV_OBSERVATION_DTYPE).tobytes())
    return frame(b"".join(parts))


def decode_act(body, observation_size: int, mv_observation_size: int):
    """``(observation, snapshot fields, explore, transition or None)`` of an act request (``body`` from its ``A``)."""
    flags, terminated, reward, n, time, names_length = ACT_HEAD.unpack_from(body, 1)
    at = 1 + ACT_HEAD.size
    names = tuple(bytes(body[at : at + names_length]).decode().split("\0"))
    at += names_length + (-at - names_length) % 8

    def take(dtype, count):
        nonlocal at
        array = np.frombuffer(body, dtype, count, at)
        at += array.nbytes
        return array

    observation = take(OBSERVATION_DTYPE, observation_size)
    arrays = [take(SNAPSHOT_DTYPE, n) for _ in range(6)]
    mv_observations = take(MV_OBSERVATION_DTYPE, (n - 1) * mv_observation_size).reshape(n - 1, mv_observation_size)
    transition = (reward, bool(terminated)) if flags & TRANSITION else None
    return observation, (names, arrays, mv_observations, time), bool(flags & EXPLORE), transition


def encode_finish(reward: float, terminated: bool, observation) -> bytes:
    body = FINISH_HEAD.pack(bool(terminated), float(reward)) + np.asarray(observation, OBSERVATION_DTYPE).tobytes()
    return frame(b"F" + body)


def decode_finish(body: memoryview, observation_size: int):
    terminated, reward = FINISH_HEAD.unpack_from(body, 0)
    observation = np.frombuffer(body, OBSERVATION_DTYPE, observation_size, FINISH_HEAD.size)
    return reward, bool(terminated), observation


def reply(key: str, value=None) -> bytes:
    return frame(json.dumps({key: value}).encode())


def parse_reply(body: bytes, expected: str):
    """The value of a reply that must be ``{expected: ...}``; ``{"error": ...}`` comes back as an exception text."""
    try:
        message = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise ProtocolError(f"it sent a malformed message (not JSON) where {expected!r} was due") from None
    if not isinstance(message, dict) or len(message) != 1:
        raise ProtocolError(f"it sent a malformed message (not one key) where {expected!r} was due")
    ((key, value),) = message.items()
    if key == "error" and isinstance(value, str):
        return PolicyFailure(value)
    if key != expected:
        raise ProtocolError(f"it sent {key[:40]!r} where {expected!r} was due")
    if expected == "ok" and value is not None:
        raise ProtocolError("it sent a malformed 'ok' message")
    if expected == "action":
        if type(value) is not int or not 0 <= value < N_ACTIONS:
            raise ProtocolError(
                f"InvalidAction: act() returned {value!r:.60}; an action is an int in 0..{N_ACTIONS - 1}"
            )
    return value


class PolicyFailure(str):
    """An ``{"error": ...}`` reply: the policy's own one-line account of its failure."""
