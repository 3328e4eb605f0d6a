"""The messages between the trusted harness and a submission's policy process: data only.

Every message is a frame: a 4-byte little-endian length, then that many bytes. Nothing is
ever unpickled; the harness checks every reply's size, type, keys and order, and a reply
that does not fit is a :class:`ProtocolError` that fails the submission.

Harness to policy (the first byte names the request):

| request | body | the policy replies |
|---|---|---|
| ``T`` task | JSON: slot, agent (learner or entry point, checkpoint(s), options), scenario, seed | ``{"ok": null}`` |
| ``E`` episode | JSON: slot, road, the training epoch or null, the checkpoint's index (several) | ``{"ok": null}`` |
| ``A`` act | binary, :func:`encode_act` (slot 0) | ``{"action": N}`` |
| ``B`` batch | binary, :func:`encode_batch`: one act request per slot | ``{"actions": [N, ...]}`` |
| ``F`` finish | binary: slot, the episode's last reward, termination, observation (training) | ``{"ok": null}`` |
| ``Q`` quit | nothing | nothing |

A policy process holds one learner per **slot** (lockstep evaluation: a worker plays several
tasks side by side, one in each slot); ``T`` builds a slot's learner, ``E`` and ``F`` name
the slot they are for, and a batch asks every slot in it for its action in one round trip.
Its reply lists the actions in the batch's order; where the submission fails in one slot it
replies ``{"failed": [slot, "one line"]}`` instead.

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
FINISH_HEAD = struct.Struct("<HBd")  # slot, terminated, reward
BATCH_HEAD = struct.Struct("<H5x")  # act requests in the batch; with the kind byte 8 bytes: the entries start aligned
ENTRY_HEAD = struct.Struct("<H2xI")  # slot, bytes of its act request (which is padded to 8)
MAX_SLOTS = 64  # the most slots a policy process holds: their actions fit in one reply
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


def encode_batch(requests: list[tuple[int, bytes]]) -> bytes:
    """A batch of ``(slot, act request)``: each request as :func:`encode_act` framed it, its frame's
    length dropped and its body padded to 8 bytes, so that every array in it stays aligned."""
    parts = [b"B", BATCH_HEAD.pack(len(requests))]
    for slot, request in requests:
        body = request[HEADER.size :]
        parts += [ENTRY_HEAD.pack(slot, len(body)), body, bytes(-len(body) % 8)]
    return frame(b"".join(parts))


def decode_batch(body) -> list[tuple[int, memoryview]]:
    """``[(slot, act request body)]`` of a batch (``body`` from its ``B``), each body as :func:`decode_act` reads it."""
    view = memoryview(body)
    (count,) = BATCH_HEAD.unpack_from(view, 1)
    at, entries = 1 + BATCH_HEAD.size, []
    for _ in range(count):
        slot, length = ENTRY_HEAD.unpack_from(view, at)
        at += ENTRY_HEAD.size
        entries.append((slot, view[at : at + length]))
        at += length + (-length % 8)
    return entries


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


def encode_finish(slot: int, reward: float, terminated: bool, observation) -> bytes:
    head = FINISH_HEAD.pack(slot, bool(terminated), float(reward))
    return frame(b"F" + head + np.asarray(observation, OBSERVATION_DTYPE).tobytes())


def decode_finish(body: memoryview, observation_size: int):
    """``(slot, (reward, terminated, observation))`` of a finish request (``body`` after its ``F``)."""
    slot, terminated, reward = FINISH_HEAD.unpack_from(body, 0)
    observation = np.frombuffer(bytes(body[FINISH_HEAD.size :]), OBSERVATION_DTYPE, observation_size)
    return slot, (reward, bool(terminated), observation)


def reply(key: str, value=None) -> bytes:
    return frame(json.dumps({key: value}).encode())


def parse_reply(body: bytes, expected: str, count: int = 1):
    """The value of a reply that must be ``{expected: ...}`` (``actions``: ``count`` of them);
    ``{"error": ...}`` and ``{"failed": [slot, ...]}`` come back as a :class:`PolicyFailure`."""
    try:
        message = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise ProtocolError(f"it sent a malformed message (not JSON) where {expected!r} was due") from None
    if not isinstance(message, dict) or len(message) != 1:
        raise ProtocolError(f"it sent a malformed message (not one key) where {expected!r} was due")
    ((key, value),) = message.items()
    if key == "error" and isinstance(value, str):
        return PolicyFailure(value)
    if key == "failed" and expected == "actions":
        if not (isinstance(value, list) and len(value) == 2 and type(value[0]) is int and isinstance(value[1], str)):
            raise ProtocolError("it sent a malformed 'failed' message")
        return PolicyFailure(value[1], slot=value[0])
    if key != expected:
        raise ProtocolError(f"it sent {key[:40]!r} where {expected!r} was due")
    if expected == "ok" and value is not None:
        raise ProtocolError("it sent a malformed 'ok' message")
    if expected == "action":
        if type(value) is not int or not 0 <= value < N_ACTIONS:
            raise ProtocolError(
                f"InvalidAction: act() returned {value!r:.60}; an action is an int in 0..{N_ACTIONS - 1}"
            )
    if expected == "actions":
        if not isinstance(value, list) or len(value) != count:
            raise ProtocolError(f"it sent a malformed 'actions' message (not a list of {count})")
        for action in value:
            if type(action) is not int or not 0 <= action < N_ACTIONS:
                raise ProtocolError(
                    f"InvalidAction: act() returned {action!r:.60}; an action is an int in 0..{N_ACTIONS - 1}"
                )
    return value


class PolicyFailure(str):
    """An ``{"error": ...}`` reply: the policy's own one-line account of its failure; ``slot``:
    the slot it names (a batch's ``failed`` reply), else None."""

    def __new__(cls, text: str, slot: int | None = None):
        failure = super().__new__(cls, text)
        failure.slot = slot
        return failure
