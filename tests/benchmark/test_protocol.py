import numpy as np
import pytest

import mixed_traffic
from mixed_traffic.benchmark import protocol
from mixed_traffic.env.observe import EGO_OBS_SIZE, MV_OBS_SIZE


@pytest.mark.parametrize(
    "body, expected, message",
    [
        (b"\x80\x03cos\nsystem\n.", "action", "not JSON"),  # a pickle
        (b'{"action": 4, "record": {}}', "action", "not one key"),
        (b"[4]", "action", "not one key"),
        (b'{"ok": null}', "action", "sent 'ok' where 'action' was due"),
        (b'{"action": 4}', "ok", "sent 'action' where 'ok' was due"),
        (b'{"ok": "ready"}', "ok", "malformed 'ok'"),
        (b'{"action": true}', "action", "returned True"),
        (b'{"action": 4.0}', "action", "returned 4.0"),
        (b'{"action": 9}', "action", "returned 9"),
        (b'{"action": -1}', "action", "returned -1"),
    ],
)
def test_a_reply_that_is_not_what_is_due_is_refused(body, expected, message):
    with pytest.raises(protocol.ProtocolError, match=message):
        protocol.parse_reply(body, expected)


def test_replies_that_are_due_are_read_and_an_error_is_the_policys_line():
    assert protocol.parse_reply(b'{"action": 8}', "action") == 8
    assert protocol.parse_reply(b'{"ok": null}', "ok") is None
    failure = protocol.parse_reply(b'{"error": "RuntimeError: broke"}', "action")
    assert isinstance(failure, protocol.PolicyFailure) and failure == "RuntimeError: broke"


def test_an_act_request_carries_the_observation_and_snapshot_exactly():
    env = mixed_traffic.ego_env("dense-highway")
    observation, _ = env.reset(seed=3)
    for _ in range(20):
        observation, *_ = env.step(4)
    snapshot = env.snapshot()
    message = protocol.encode_act(observation, snapshot, True, (-1.25, False))
    body = bytearray(message[4:])
    got, (names, arrays, mv_observations, time), explore, transition = protocol.decode_act(
        body, EGO_OBS_SIZE, MV_OBS_SIZE
    )
    assert got.tobytes() == observation.tobytes() and names == snapshot.names and time == snapshot.time
    for name, array in zip(("x", "y", "speed", "lateral_speed", "length", "width"), arrays, strict=True):
        assert array.dtype == getattr(snapshot, name).dtype and np.array_equal(array, getattr(snapshot, name))
        assert array.ctypes.data % 8 == 0  # aligned: numpy's fast paths
    assert mv_observations.tobytes() == snapshot.mv_observations.tobytes()
    assert explore and transition == (-1.25, False)
    assert len(message) < protocol.MAX_REQUEST
